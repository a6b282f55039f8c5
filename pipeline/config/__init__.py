"""The configuration: its schema and its value rules are one set of dataclasses.

Hydra composes ``conf/`` against these dataclasses, which checks the types and refuses
unknown keys.  ``load`` then turns the composed configuration (or any plain mapping of the
same shape) into instances of them, once, at the entry point; each dataclass checks its own
values in ``__post_init__`` and raises ``ConfigError`` naming the key, the value and the
rule.  Both happen before any store is touched or any worker starts.  Past ``load`` the
layers pass typed objects: a ``Config`` to the entry point, a ``SweepConf`` to planning, a
frozen ``solver.SolverSpec`` (``Config.spec``: the solver's settings and the model's
switches, resolved once) to the executors.
Nothing of Hydra or OmegaConf reaches the workers.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

from omegaconf import MISSING

import solver

from ..provenance import config_hash
from .cluster import ClusterConf
from .rules import ConfigError, _fail, _path, _ReadOnly
from .solving import _METHOD_OPTIONS, ModelConf, SolverConf
from .sweeps import (
    SweepConf,
    UncertainSweep,
)

ACTIONS = ("run", "report", "export", "list")
EXPORT_FORMATS = ("csv", "parquet")  # action=export (pipeline/export.py)


# --- value rules -----------------------------------------------------------------------------


# --- the schema ------------------------------------------------------------------------------


@dataclass
class Config(_ReadOnly):
    """The whole job."""

    sweep: SweepConf = MISSING
    solver: SolverConf = MISSING
    cluster: ClusterConf = MISSING
    model: ModelConf = field(default_factory=ModelConf)
    store: str | None = None  # local path or fsspec URL; null -> results/<sweep>-<hash>.zarr
    overwrite: bool = False
    progress: bool = True
    action: str = "run"  # run | report | export | list
    report: bool = True  # the main job writes a report at its end
    report_dir: str | None = None
    format: str = "csv"  # action=export: csv | parquet
    export_path: str | None = None  # action=export: null -> beside the store, as <store>.<format>

    def __post_init__(self) -> None:
        if self.action not in ACTIONS:
            _fail("action", self.action, f"one of {', '.join(ACTIONS)}")
        _path("store", self.store)
        _path("report_dir", self.report_dir)
        if self.format not in EXPORT_FORMATS:
            _fail("format", self.format, f"one of {', '.join(EXPORT_FORMATS)}")
        if self.action == "export" and self.format == "parquet":
            import importlib.util

            if importlib.util.find_spec("pyarrow") is None:
                _fail(
                    "format",
                    self.format,
                    "csv without pyarrow (parquet needs it: pip install -e '.[parquet]')",
                )
        _path("export_path", self.export_path)
        _ = self.spec  # resolved once, here
        # the steps no run of the sweep can take: its parameters, at its softest suspension
        # (the longest period, so the most lenient bound on T)
        base = self.sweep.base
        softest = dataclasses.replace(base, k_h1=min(self.sweep.stiffness_ratio) * base.m_h)
        try:
            solver.check_steps(self.spec, softest)
        except ValueError as exc:
            raise ConfigError(re.sub(r"`(\w+)`", r"`solver.\1`", str(exc))) from None
        self._seal()

    @cached_property
    def spec(self) -> solver.SolverSpec:
        """The solver's settings and the model's switches, resolved: what every run uses."""
        return self.solver.resolve(self.model.as_dict())

    def store_path(self) -> str:
        """``store``, or results/<sweep>-<hash>.zarr: the same command finds the same store
        (and resumes); a changed configuration gets a store of its own."""
        name = f"{self.sweep.name}-{config_hash(self)[:10]}.zarr"
        return self.store or str(Path("results") / name)

    def as_dict(self) -> dict[str, Any]:
        """Plain data (what a cube records as its configuration).  The cases computed are
        named in order (``sweep.select``): a mapping's order does not survive every JSON
        writer."""
        out = dataclasses.asdict(self)
        if isinstance(self.sweep, UncertainSweep):
            out["sweep"]["select"] = list(self.sweep.selected)
        return out


def sweeps() -> dict[str, type[SweepConf]]:
    """Each kind of study's configuration class, by its kind: the study registry's table
    (``pipeline.studies.registry.SWEEPS``).  Each study keeps its own class beside it; the registry
    is imported here when a configuration is loaded, never when this package is."""
    from ..studies.registry import SWEEPS

    return SWEEPS


def register() -> None:
    """Put the schema in Hydra's ConfigStore: ``schema`` (conf/config.yaml loads it) and
    each kind's sweep schema as ``sweep/<kind>_schema`` (conf/sweep/<kind>.yaml loads it),
    so that Hydra refuses a key the kind does not have."""
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    store = ConfigStore.instance()
    store.store(name="schema", node=Config)
    for kind, cls in sweeps().items():
        node = OmegaConf.structured(cls)
        if issubclass(cls, UncertainSweep):
            # a case of one's own, and a law of one's own, are set from the command line
            # without Hydra's `+`: sweep.cases.mine.r.cov=0.05 (the laws are checked by
            # UncertainSweep)
            for key in ("cases", "uncertain", "designs"):
                if key in node:
                    OmegaConf.set_struct(node[key], False)
        store.store(group="sweep", name=f"{kind}_schema", node=node)


def compose(overrides: list[str] | tuple[str, ...], *, key: str = "overrides") -> Config:
    """The typed configuration ``python -m pipeline OVERRIDES...`` runs, composed by Hydra
    from conf/ (a study that runs other studies composes theirs here).  Inside the
    command's own Hydra run, its search path is used as it is; outside it (a script, a
    test), conf/ is found as the package ``pipeline.conf``.  An override Hydra cannot read
    or compose is a ``ConfigError`` naming ``key``, the override and Hydra's reason."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    register()
    try:
        if GlobalHydra.instance().is_initialized():
            raw = hydra_compose("config", overrides=list(overrides))
        else:
            with initialize_config_module(config_module="pipeline.conf", version_base="1.3"):
                raw = hydra_compose("config", overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"`{key}`: Hydra cannot compose {list(overrides)} ({reason})") from None
    return load(raw)


def sweep_class(cfg: Any) -> type[SweepConf]:
    """The configuration class of a composed configuration's (or a mapping's) sweep, chosen
    by its ``kind``; ``ConfigError`` if it names no kind of study."""
    sweep = cfg.get("sweep") if hasattr(cfg, "get") else None
    kind = sweep.get("kind", MISSING) if hasattr(sweep, "get") else MISSING
    return sweep_kind(kind)


def sweep_kind(kind: str) -> type[SweepConf]:
    """The configuration class of the study ``kind``; ``ConfigError`` if there is none."""
    known = sweeps()
    if kind not in known:
        _fail("sweep.kind", kind, f"one of {', '.join(known)}")
    return known[kind]


def load(cfg: Any) -> Config:
    """A composed configuration (an OmegaConf ``DictConfig``) or a plain mapping of the same
    shape, as a validated ``Config``.  Raises ``ConfigError`` for a bad value; for a key
    the schema does not know or a value of the wrong type, ``ConfigError`` too (Hydra
    reports those at composition already)."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    if isinstance(cfg, Config):
        return cfg
    try:
        if OmegaConf.is_config(cfg):
            # as plain data: a key Hydra let in with `+` must meet the schema here too
            cfg = OmegaConf.to_container(cfg, resolve=True)
        schema = OmegaConf.merge(
            OmegaConf.structured(Config), {"sweep": OmegaConf.structured(sweep_class(cfg))}
        )
        merged = OmegaConf.merge(schema, cfg)
        OmegaConf.resolve(merged)
        out = OmegaConf.to_object(merged)
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None)
        where = f"`{key}`: " if key else ""
        raise ConfigError(f"{where}{str(exc).splitlines()[0]}") from None
    assert isinstance(out, Config)
    return out


def load_recorded(raw: dict[str, Any]) -> Config:
    """The configuration a cube records (its ``config`` attribute, as plain data), typed.
    A cube made before each kind of study had its own class records the fields of every
    kind; the ones its kind does not have are left out (they had their defaults and
    decided nothing)."""
    raw = dict(raw)
    sweep = dict(raw.get("sweep") or {})
    known = {f.name for f in dataclasses.fields(sweep_class(raw))}
    raw["sweep"] = {k: v for k, v in sweep.items() if k in known}
    return load(raw)


__all__ = [
    "ACTIONS",
    "EXPORT_FORMATS",
    "_METHOD_OPTIONS",
    "ClusterConf",
    "Config",
    "ConfigError",
    "ModelConf",
    "SolverConf",
    "SweepConf",
    "UncertainSweep",
    "compose",
    "load",
    "load_recorded",
    "register",
    "sweep_class",
    "sweep_kind",
    "sweeps",
]
