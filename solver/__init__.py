"""The motor-cart-hammer-barrier model (docs/MODEL.md) and its integrators.

Numerics only: no I/O, no Dask, no configuration objects.  Public API:

* ``Parameters``: the physical parameters (SI), validated.
* ``simulate``: one run, ``method="event"`` (event-located Dormand-Prince with the sliding
  mode) or ``method="paper_rk4"`` (the paper's scheme).
* ``simulate_batch``: N runs in one jitted call, for the pipeline.
* ``Result``, ``BatchResult``, ``Trajectory``, ``Status``.
* ``solver.nondim``: the paper's dimensionless form.
"""

from ._api import (
    DEFAULT_MODEL,
    DEFAULT_RTOL,
    EVENT_OPTIONS,
    IMPACT_POWERS,
    INTEGRATORS,
    METHODS,
    MODEL_SWITCHES,
    PAPER_OPTIONS,
    BatchResult,
    Result,
    SolverSpec,
    Trajectory,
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
    "PAPER_OPTIONS",
    "BatchResult",
    "Parameters",
    "Result",
    "SolverSpec",
    "Status",
    "Trajectory",
    "UNITS",
    "method_options",
    "parameter_rows",
    "resolve_options",
    "simulate",
    "simulate_batch",
    "solver_spec",
]

__version__ = "0.1.0"


def code_version() -> str:
    """The package version and a digest of every source file of ``solver/``, e.g.
    '0.1.0+3fa2c1d0e9b7': what a stored result was computed with.  Any edit of the solver
    (a kernel, a tableau, a controller constant in the facade) changes it; the same
    digest keys the kernels' numba cache (``_cache``)."""
    from ._cache import DIGEST

    return f"{__version__}+{DIGEST[:12]}"
