"""What a kind of study must say (``Study``), and what finds a finished cube of a kind
beside another (``companion``)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, ClassVar

from .. import store
from ..config import ClusterConf, Config, SweepConf
from ..execute import Executor, open_executor
from ..job import say
from ..kernels import compile_ahead
from ..location import is_local


def run_study(cfg: Config) -> int:
    """The job of another study's configuration (what a study that runs studies, the
    reproduction, calls for each): its exit code, or its error raised."""
    from .registry import study_of  # which imports every study

    return study_of(cfg.sweep).run(cfg)


class Study:
    """A kind of study: its configuration class, its layout (``plan``), its job (``run``:
    the runs of its tasks and its decisions), its summary and its report."""

    conf: ClassVar[type[SweepConf]]
    # whether its job writes a cube (action=report and action=export read one); a study
    # that writes none (the reproduction) answers every action in ``run``
    writes_cube: ClassVar[bool] = True

    @property
    def kind(self) -> str:
        return str(self.conf.kind)

    def plan(self, sweep: SweepConf) -> Any:
        """The layout of the study's cube and of its runs."""
        raise NotImplementedError

    def run(self, cfg: Config) -> int:
        """The job: open the store, compute what it lacks, decide, record, summarise and
        report; the exit code."""
        raise NotImplementedError

    def check(self, url: str) -> None:
        """Raise ``StoreError``, naming what, if the finished cube at ``url`` is not as
        written (read-only: before a report)."""
        raise NotImplementedError

    def reading(self, url: str) -> contextlib.AbstractContextManager:
        """What turns a failed read of the cube into a ``StoreError`` naming the damage
        (nothing, unless the study has its way to name it)."""
        return contextlib.nullcontext()

    def summarise(self, url: str) -> None:
        """Print the cube's counts and its answer."""
        raise NotImplementedError

    def replicate_points(self, ds: Any) -> Any:
        """The points of the independent unit each run's sample belongs to (an RQMC
        replicate's points; 1 for plain draws or a case without uncertainty), as an
        ``xarray.DataArray`` along some of the runs' dimensions; None for a cube without
        samples.  By default per case, from the sampling the cube records."""
        import xarray as xr

        from ..config import UncertainSweep
        from ..report import recorded_config

        sweep = recorded_config(ds).sweep
        if "sample" not in ds["status"].dims or not isinstance(sweep, UncertainSweep):
            return None
        cases = [str(c) for c in ds["case"].values]
        points = [sweep.sampler.points if sweep.case_table[c].random else 1 for c in cases]
        return xr.DataArray(points, dims=("case",), coords={"case": ds["case"].values})

    def partial(self, url: str) -> str | None:
        """What a cube its study has not finished lacks, as a clause ("a partial cube, 3 of
        9 blocks done"); None for a finished one."""
        raise NotImplementedError

    def report(self, url: str, outdir: Path) -> Path:
        """Write ``report.md`` and its figures into ``outdir``; its path."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<{self.kind} study>"


class OnDemand:
    """An executor started at its first ``map`` that has items (by ``start()``, which also
    decides how long it stays open)."""

    def __init__(self, start: Callable[[], Executor]) -> None:
        self._start = start
        self._executor: Executor | None = None

    def map(self, fn: Callable, items: Iterable, **options: Any) -> Iterator:
        items = list(items)
        if not items:
            return iter(())
        if self._executor is None:
            self._executor = self._start()
        return self._executor.map(fn, items, **options)


def cases_line(cases) -> str:
    """What each case draws, for the plan's lines: ``cases: deterministic (no uncertain
    field); kh1_04 (k_i gamma cov 0.1, c_i gamma cov 0.1, k_h1 gamma cov 0.4)``."""

    def laws(u) -> str:  # each input's law and its coefficient of variation, named so
        return ", ".join(f"{f} {u.law(f).law} cov {u.law(f).cov:g}" for f in u.uncertain)

    return "cases: " + "; ".join(
        f"{name} ({laws(u) if u.random else 'no uncertain field'})" for name, u in cases
    )


def study_executor(
    stack: contextlib.ExitStack, cluster: ClusterConf, *, resumes: bool, method: str | None = None
) -> Executor | OnDemand:
    """A study's executor, closed with ``stack``.  Started now, so that no store is made
    for a cluster that is not there; or, for a store that is resumed as it is, at its first
    map that has runs to compute, so that a study that finds them all stored starts no
    cluster (and compiles nothing).  As it starts, this process begins to compile (or load)
    ``method``'s kernels, which the first map needs here before any worker loads them: the
    compile overlaps the cluster's start."""

    def start() -> Executor:
        if method is not None:
            compile_ahead(method)
        return stack.enter_context(open_executor(cluster, announce=say))

    if resumes:
        return OnDemand(start)
    return start()


def companion(url: str, kind: str) -> str | None:
    """A finished cube of the study of ``kind`` beside ``url`` (same directory) computed
    with the same solver settings, the newest if several: a report then includes it."""
    from .registry import BY_KIND  # which imports every study

    study = BY_KIND[kind]
    here = Path(store.normalize(url))
    if not is_local(url) or not here.parent.is_dir():
        return None
    mine = store.cube_meta(url).solver
    found = []
    for cand in here.parent.glob("*.zarr"):  # any name: the kind is what it records
        try:
            rc = store.cube_meta(str(cand)).result_config
            if rc["sweep"]["kind"] != study.kind or rc["solver"] != mine:
                continue
            if not store.done_flags(str(cand)).all():
                continue
            study.check(str(cand))  # its chunks as recorded, or it is left out
        except Exception:  # noqa: BLE001 - not a cube, an unfinished or an older one
            continue
        found.append((cand.stat().st_mtime, str(cand)))
    return max(found)[1] if found else None
