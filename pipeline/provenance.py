"""What a cube records about how it was made, and what a resume is compared against.

* The code version: the solver's (``solver.code_version()``) and a digest of the pipeline's
  code that decides what is computed (``DECIDING``): the sampling, the column builder and
  the plan of blocks, the tasks that solve them, and the modules each study package names
  as its own deciding code (the adaptive study's lattice, selection, procedure and runs).
  What prints, draws, serves or prepares (the console lines, reports, figures, the
  executors and their dashboard probe, the kernels' compile-ahead) lives in other
  modules and is left out.  Both are syntax digests (``solver.syntax_digest``):
  normalised syntax trees without docstrings, comments or layout, keyed by definition name
  rather than by file.
  So a docstring edit, a comment, a reformatting, or moving a function from one covered
  module to another keeps the version, and a cube made before it still resumes; a
  changed constant or expression changes it, and the cube is refused, naming both
  versions.  The configuration module is not covered: every value it resolves is
  recorded in ``result_config`` and compared key by key.
* ``result_config``: every value that decides a cube's values, resolved, with the code
  version; ``config_hash`` is its SHA-256, which names the default store.
* ``attributes``: the root attributes of every cube.

Nothing here imports the rest of the pipeline: the configuration reaches it as an object.
"""

from __future__ import annotations

import ast
import hashlib
import json
import subprocess
import uuid
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

import solver

# The shared modules, relative to the package, whose code decides which runs are made with
# which inputs, and where their results go; each study package names its own deciding
# modules in a ``DECIDING`` tuple of its ``__init__.py`` (``study_deciding``).
SHARED_DECIDING = ("sampling.py", "plan.py", "tasks.py")

_HERE = Path(__file__).resolve().parent


def study_deciding(root: Path = _HERE) -> tuple[str, ...]:
    """The deciding modules the study packages name (``studies/<kind>/__init__.py``'s
    ``DECIDING``), relative to the pipeline package; read from their text, not imported."""
    out = []
    for init in sorted((root / "studies").glob("*/__init__.py")):
        for node in ast.parse(init.read_text()).body:
            if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "DECIDING" for t in node.targets
            ):
                names = ast.literal_eval(node.value)
                out += [str(init.parent.relative_to(root) / name) for name in names]
    return tuple(out)


DECIDING = SHARED_DECIDING + study_deciding()
# Read as the pipeline is imported (the code in memory is what they say), digested at the
# first need.
_SOURCES = tuple((_HERE / name).read_bytes() for name in DECIDING)


@cache
def pipeline_digest() -> str:
    """The syntax digest of the deciding modules as they were imported."""
    return solver.syntax_digest(_SOURCES)


def code_version() -> str:
    """The solver's code version and the digest of the pipeline's deciding code, e.g.
    '0.1.0+3fa2c1d0e9b7 pipeline+5c01e2a4d7f3'."""
    return f"{solver.code_version()} pipeline+{pipeline_digest()[:12]}"


def result_config(cfg: Any) -> dict[str, Any]:
    """What determines the cube's values, resolved: what a stored cube is compared against
    on restart.  Grids, the selected cases' coefficients of variation, the sampling, the
    chunks (they define the blocks), every physical parameter (defaults included), the
    solver's settings (defaults included) and the code version.  Cluster, store, progress
    and c_elec (analysis only) are left out: they may change between a run and its
    resumption.  Keys that do not apply to the sweep's kind are left out too."""
    return {
        "sweep": cfg.sweep.resolved(),
        "solver": cfg.spec.as_dict(),
        "code": code_version(),
    }


def canonical(data: Any) -> str:
    """The JSON text configurations are stored and hashed as."""
    return json.dumps(data, sort_keys=True, default=str)


def config_hash(cfg: Any) -> str:
    return hashlib.sha256(canonical(result_config(cfg)).encode()).hexdigest()


def differing_keys(a: Any, b: Any, prefix: str = "") -> list[str]:
    """Dotted keys where two nested configurations differ."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        out: list[str] = []
        for k in sorted(set(a) | set(b), key=str):
            key = f"{prefix}.{k}" if prefix else str(k)
            if k not in a or k not in b:
                out.append(key)
            else:
                out.extend(differing_keys(a[k], b[k], key))
        return out
    return [] if a == b else [prefix]


def git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=_HERE,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def attributes(cfg: Any, form: str) -> dict[str, Any]:
    """The root attributes every cube of this pipeline has: its format, the configuration
    (given and resolved) with its hash, the code that computes it, and a fresh store id;
    a study under uncertainty adds its sampling (``sampling``, and the samples of one
    independent unit, ``points_per_replicate``: 1 for plain draws)."""
    sampler = getattr(cfg.sweep, "sampler", None)
    drawn = (
        {}
        if sampler is None
        else {"sampling": sampler.scheme, "points_per_replicate": sampler.points}
    )
    return {
        "format": form,
        "config": canonical(cfg.as_dict()),
        "result_config": canonical(result_config(cfg)),
        "config_hash": config_hash(cfg),
        "code_version": code_version(),
        "package_version": solver.__version__,
        "git_commit": git_commit() or "unknown",
        "impact_power": cfg.spec.impact_power,
        "store_id": uuid.uuid4().hex,  # tasks check it: a replaced store is never written
        **drawn,
    }
