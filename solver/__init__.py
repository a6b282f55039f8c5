"""The motor-cart-hammer-barrier model (docs/MODEL.md) and its integrators.

Numerics only: no I/O, no Dask, no configuration objects.  Public API:

* ``Parameters``: the physical parameters (SI), validated.
* ``simulate``: one run, ``method="event"`` (event-located Dormand-Prince with the sliding
  mode) or ``method="paper_rk4"`` (the paper's scheme).
* ``simulate_batch``: N runs in one jitted call, for the pipeline.
* ``Result``, ``BatchResult``, ``Trajectory``, ``Status``.
* ``solver.nondim``: the paper's dimensionless form.
* ``kernel_cache()``: where the compiled kernels are cached, and what this process compiled.
"""

from ._api import (
    DEFAULT_MODEL,
    DEFAULT_RTOL,
    EVENT_OPTIONS,
    IMPACT_POWERS,
    INTEGRATORS,
    METHODS,
    METRICS,
    MODEL_SWITCHES,
    PAPER_OPTIONS,
    BatchResult,
    Result,
    SolverSpec,
    Trajectory,
    check_steps,
    method_options,
    parameter_rows,
    resolve_options,
    simulate,
    simulate_batch,
    solver_spec,
)
from ._layout import MESSAGES, Status
from ._params import FIELDS, UNITS, Parameters

__all__ = [
    "DEFAULT_RTOL",
    "EVENT_OPTIONS",
    "FIELDS",
    "DEFAULT_MODEL",
    "IMPACT_POWERS",
    "INTEGRATORS",
    "MODEL_SWITCHES",
    "MESSAGES",
    "METHODS",
    "METRICS",
    "PAPER_OPTIONS",
    "BatchResult",
    "Parameters",
    "Result",
    "SolverSpec",
    "Status",
    "Trajectory",
    "UNITS",
    "check_steps",
    "method_options",
    "parameter_rows",
    "resolve_options",
    "simulate",
    "simulate_batch",
    "solver_spec",
    "code_version",
    "kernel_cache",
    "syntax_digest",
]

__version__ = "0.1.0"


def code_version() -> str:
    """The package version and the syntax digest of the solver's computing modules, e.g.
    '0.1.0+3fa2c1d0e9b7': what a stored result was computed with.  An edit that can change
    a result (a kernel, a tableau, a controller constant in the facade) changes it; a
    docstring, a comment or a reformatting does not.  The same digest keys the kernels'
    numba cache (``_cache``)."""
    from ._cache import digest

    return f"{__version__}+{digest()[:12]}"


def syntax_digest(paths) -> str:
    """SHA-256 of Python sources as normalised syntax trees, keyed by definition name
    (docstrings, comments, layout, imports and the files' order left out): the digest the
    code version is made of, for the pipeline's modules too."""
    from ._cache import syntax_digest as digest

    return digest(paths)


def kernel_cache():
    """Where this process's kernels are cached (``directory``; None: uncached, as when no
    location is writable), and how many of their specialisations it has ``compiled`` and
    ``loaded`` from that cache so far: a process that found the cache compiles none."""
    from ._cache import use

    return use()
