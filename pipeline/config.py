"""The configuration's schema (types and known keys, checked by Hydra) and its value rules.

Hydra validates types and refuses unknown keys against these dataclasses; ``validate``
checks the values (signs, ranges, names) and raises ``ConfigError`` naming the key, the
value and the rule.  Both happen before any store is touched or any worker starts.  After
validation the configuration is plain data (dicts, lists, numbers): that is what reaches
the planner, the store and the workers.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any

from omegaconf import MISSING

import solver

SWEEP_KINDS = ("robust", "sensitivity")
CLUSTER_KINDS = ("local", "address", "slurm", "serial")
ACTIONS = ("run", "report")


class ConfigError(ValueError):
    """A configuration value breaks a rule; the message names the key, value and rule."""


@dataclass
class Linspace:
    start: float = MISSING
    stop: float = MISSING
    num: int = MISSING


@dataclass
class Case:
    """Coefficients of variation of the Gamma-distributed K_i, C_i and K_h1 (MODEL.md s7)."""

    delta_ki: float = 0.0
    delta_ci: float = 0.0
    delta_kh1: float = 0.0


@dataclass
class SweepConf:
    name: str = MISSING
    kind: str = MISSING  # robust | sensitivity
    stiffness_ratio: list[float] = MISSING  # k_h1/m_h, rad^2/s^2
    gap: list[float] = MISSING  # g, m
    # robust
    cases: list[str] = field(default_factory=list)
    case_table: dict[str, Case] = field(default_factory=dict)
    samples: int = 100
    seed: int = 0
    common_random_numbers: bool = True
    c_elec: float = 6.0  # W, the bound on E{pi_elec} (analysis only)
    # sensitivity
    mass_ratio: list[float] = field(default_factory=list)  # m_c/m_h
    eccentricity: Linspace | None = None  # Delta, m
    # fixed physical parameters (solver.Parameters fields) for every run of the sweep
    fixed: dict[str, float] = field(default_factory=dict)
    # chunk (and task) size along each dimension of the cube
    chunks: dict[str, int] = field(default_factory=dict)


@dataclass
class SolverConf:
    method: str = "event"
    T: float = 10.0  # s
    impact_power: str = "penetration"
    rtol: float | None = None  # event
    max_steps: int | None = None
    max_switches: int | None = None  # event
    dt_free: float | None = None  # paper_rk4, s
    dt_impact: float | None = None  # paper_rk4, s
    approach: float | None = None  # paper_rk4, m


@dataclass
class ClusterConf:
    kind: str = "local"  # local | address | slurm | serial (no Dask, in this process)
    n_workers: int | None = None  # local: default one per core; slurm: number of jobs
    address: str | None = None  # address: tcp://HOST:PORT of a running dask scheduler
    dashboard_address: str = ":8787"
    # slurm (dask_jobqueue.SLURMCluster)
    queue: str | None = None
    account: str | None = None
    cores: int = 1
    processes: int = 1
    memory: str = "4GB"
    walltime: str = "01:00:00"
    job_extra_directives: list[str] = field(default_factory=list)
    dry_run: bool = False  # print the job script and exit


@dataclass
class Config:
    sweep: SweepConf = MISSING
    solver: SolverConf = MISSING
    cluster: ClusterConf = MISSING
    store: str | None = None  # local path or fsspec URL; null -> results/<sweep>-<hash>.zarr
    overwrite: bool = False
    progress: bool = True
    action: str = "run"  # run | report
    report: bool = True  # the main job writes a report at its end
    report_dir: str | None = None


def register() -> None:
    """Put the schema in Hydra's ConfigStore as ``schema`` (conf/config.yaml loads it)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="schema", node=Config)


# --- value rules ---------------------------------------------------------------------------


def _fail(key: str, value: Any, rule: str) -> None:
    raise ConfigError(f"`{key}` must be {rule}; got {value!r}")


def _number(key: str, value: Any, *, positive: bool = False, unit: str = "") -> float:
    u = f" {unit}" if unit else ""
    rule = f"finite and > 0{u}" if positive else f"finite and >= 0{u}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(key, value, f"a number, {rule}")
    if not math.isfinite(value) or (value <= 0 if positive else value < 0):
        _fail(key, value, rule)
    return float(value)


def _grid(key: str, values: Any, *, positive: bool, unit: str) -> list[float]:
    if not isinstance(values, list) or not values:
        _fail(key, values, "a non-empty list of numbers")
    out = [_number(f"{key}[{i}]", v, positive=positive, unit=unit) for i, v in enumerate(values)]
    if len(set(out)) != len(out):
        _fail(key, values, "a list without repeated values")
    return out


def _count(key: str, value: Any, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        _fail(key, value, f"an integer >= {minimum}")
    return value


def validate(cfg: dict[str, Any]) -> dict[str, Any]:
    """Check every value of a resolved configuration; return it (plain data) unchanged."""
    sw = cfg["sweep"]
    kind = sw["kind"]
    if kind not in SWEEP_KINDS:
        _fail("sweep.kind", kind, f"one of {', '.join(SWEEP_KINDS)}")
    _grid("sweep.stiffness_ratio", sw["stiffness_ratio"], positive=True, unit="rad^2/s^2")
    _grid("sweep.gap", sw["gap"], positive=False, unit="m")
    for name, value in sw["fixed"].items():
        if name not in solver.FIELDS:
            _fail(
                f"sweep.fixed.{name}",
                value,
                f"a solver.Parameters field ({', '.join(solver.FIELDS)})",
            )
        try:
            solver.Parameters(**{name: value})
        except ValueError as exc:
            raise ConfigError(f"sweep.fixed.{name}: {exc}") from None
    dims = sweep_dims(kind)
    for dim, size in sw["chunks"].items():
        if dim not in dims:
            _fail(f"sweep.chunks.{dim}", size, f"a chunk size for one of {', '.join(dims)}")
        _count(f"sweep.chunks.{dim}", size)
    if kind == "robust":
        _count("sweep.samples", sw["samples"])
        if isinstance(sw["seed"], bool) or not isinstance(sw["seed"], int) or sw["seed"] < 0:
            _fail("sweep.seed", sw["seed"], "an integer >= 0")
        _number("sweep.c_elec", sw["c_elec"], positive=True, unit="W")
        cases = sw["cases"]
        if not isinstance(cases, list) or not cases:
            _fail("sweep.cases", cases, "a non-empty list of case names")
        for c in cases:
            if c not in sw["case_table"]:
                _fail(
                    "sweep.cases", c, f"a case of sweep.case_table ({', '.join(sw['case_table'])})"
                )
        if len(set(cases)) != len(cases):
            _fail("sweep.cases", cases, "a list without repeated names")
        for c, deltas in sw["case_table"].items():
            for k, v in deltas.items():
                # a Gamma variable's coefficient of variation; beyond 1 its draws pile up
                # at 0 (a zero stiffness), so the rule is 0 <= delta <= 1
                if _number(f"sweep.case_table.{c}.{k}", v) > 1.0:
                    _fail(f"sweep.case_table.{c}.{k}", v, "<= 1 (a coefficient of variation)")
        for k in ("k_h1", "k_i", "c_i", "gap"):
            if k in sw["fixed"]:
                _fail(
                    f"sweep.fixed.{k}",
                    sw["fixed"][k],
                    "left to the sweep (it is a design or uncertain variable)",
                )
    else:
        _grid("sweep.mass_ratio", sw["mass_ratio"], positive=True, unit="")
        ecc = sw["eccentricity"]
        if ecc is None:
            _fail("sweep.eccentricity", ecc, "a linspace {start, stop, num} in m")
        _number("sweep.eccentricity.start", ecc["start"], positive=True, unit="m")
        _number("sweep.eccentricity.stop", ecc["stop"], positive=True, unit="m")
        _count("sweep.eccentricity.num", ecc["num"])
        if ecc["stop"] < ecc["start"] or (ecc["num"] > 1 and ecc["stop"] == ecc["start"]):
            _fail(
                "sweep.eccentricity.stop",
                ecc["stop"],
                f"> start ({ecc['start']}) when num > 1, >= start when num = 1",
            )
        for k in ("k_h1", "m_c", "gap", "eccentricity"):
            if k in sw["fixed"]:
                _fail(f"sweep.fixed.{k}", sw["fixed"][k], "left to the sweep (it is swept)")

    so = cfg["solver"]
    if so["method"] not in solver.METHODS:
        _fail("solver.method", so["method"], f"one of {', '.join(solver.METHODS)}")
    own = solver.EVENT_OPTIONS if so["method"] == "event" else solver.PAPER_OPTIONS
    for k in set(solver.EVENT_OPTIONS) | set(solver.PAPER_OPTIONS):
        if k in so and so[k] is not None and k not in own:
            _fail(
                f"solver.{k}",
                so[k],
                f"unset for method {so['method']!r} (it takes "
                f"{', '.join(sorted(set(own) & set(so)))})",
            )
    try:
        solver.resolve_options(so["method"], so["impact_power"], so["T"], solver_options(so))
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"solver: {exc}") from None

    cl = cfg["cluster"]
    if cl["kind"] not in CLUSTER_KINDS:
        _fail("cluster.kind", cl["kind"], f"one of {', '.join(CLUSTER_KINDS)}")
    if cl["n_workers"] is not None:
        _count("cluster.n_workers", cl["n_workers"])
    if cl["kind"] == "address" and not cl["address"]:
        _fail("cluster.address", cl["address"], "tcp://HOST:PORT of a running dask scheduler")
    if cfg["action"] not in ACTIONS:
        _fail("action", cfg["action"], f"one of {', '.join(ACTIONS)}")
    return cfg


def sweep_dims(kind: str) -> tuple[str, ...]:
    if kind == "robust":
        return ("case", "stiffness_ratio", "gap", "sample")
    return ("mass_ratio", "stiffness_ratio", "gap", "eccentricity")


def solver_options(so: dict[str, Any]) -> dict[str, Any]:
    """The method options that are set (null means the solver's default)."""
    names = solver.EVENT_OPTIONS if so["method"] == "event" else solver.PAPER_OPTIONS
    return {k: so[k] for k in names if k in so and so[k] is not None}


def result_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """What determines the cube's values, resolved: what a stored cube is compared against
    on restart.  Grids, the selected cases' coefficients of variation, the sampling, the
    chunks (they define the blocks), every physical parameter (defaults included), the
    solver's options (defaults included) and the kernels' code version.  Cluster, store,
    progress and c_elec (analysis only) are left out: they may change between a run and its
    resumption.  Keys that do not apply to the sweep's kind are left out too."""
    sw = cfg["sweep"]
    kind = sw["kind"]
    sweep: dict[str, Any] = {
        "kind": kind,
        "stiffness_ratio": [float(x) for x in sw["stiffness_ratio"]],
        "gap": [float(x) for x in sw["gap"]],
        "chunks": {d: int(sw["chunks"].get(d, 0)) for d in sweep_dims(kind)},
        "fixed": dataclasses.asdict(solver.Parameters(**sw["fixed"])),
    }
    if kind == "robust":
        sweep.update(
            cases={c: {k: float(v) for k, v in sw["case_table"][c].items()} for c in sw["cases"]},
            samples=sw["samples"],
            seed=sw["seed"],
            common_random_numbers=bool(sw["common_random_numbers"]),
        )
    else:
        sweep.update(
            mass_ratio=[float(x) for x in sw["mass_ratio"]],
            eccentricity={k: float(v) for k, v in sw["eccentricity"].items()},
        )
    so = cfg["solver"]
    t_end, options = solver.resolve_options(
        so["method"], so["impact_power"], so["T"], solver_options(so)
    )
    return {
        "sweep": sweep,
        "solver": {
            "method": so["method"],
            "impact_power": so["impact_power"],
            "T": t_end,
            **options,
        },
        "code": solver.code_version(),
    }


def config_hash(cfg: dict[str, Any]) -> str:
    blob = json.dumps(result_config(cfg), sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def differing_keys(a: Any, b: Any, prefix: str = "") -> list[str]:
    """Dotted keys where two nested configurations differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in sorted(set(a) | set(b), key=str):
            key = f"{prefix}.{k}" if prefix else str(k)
            if k not in a or k not in b:
                out.append(key)
            else:
                out.extend(differing_keys(a[k], b[k], key))
        return out
    return [] if a == b else [prefix]
