"""The reproduction as a study (``sweep=reproduction``): the paper's sensitivity sweep and
robust study under each model variant, each run as the pipeline runs it alone (its store
under its own default name in ``sweep.results``: a finished one is reused, a stopped one
resumes), the paper's RK4 scheme under the variant closest to the paper, and every
published number measured on the finished cubes (``measures``), written as
``reproduction.md`` with its figures (``report``) and ``reproduction.json``.  It writes no
cube of its own; ``action=report`` measures the stores already there and runs nothing."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import sys
import time
from collections.abc import Callable
from pathlib import Path

from ....config import Config, ConfigError, compose
from ....job import BlocksFailed, Interrupted
from ...base import Study, run_study
from .conf import ReproductionSweep
from .variants import BY_NAME, STUDIES
from .variants import Study as Part

LOG_NAME = "reproduction-runs.log"


class ReproductionStudy(Study):
    conf = ReproductionSweep
    writes_cube = False

    def plan(self, sweep: ReproductionSweep) -> None:
        return None  # no cube: each of its studies has its own plan

    def run(self, cfg: Config) -> int:
        sweep = cfg.sweep
        assert isinstance(sweep, ReproductionSweep)
        if cfg.action == "export":
            raise ConfigError(
                "`action`: sweep=reproduction writes no cube to export; export one of its "
                f"studies' stores in {sweep.results}/ (action=export store=PATH)"
            )
        if cfg.store is not None:
            raise ConfigError(
                f"`store`: sweep=reproduction writes no cube of its own (got {cfg.store!r}); "
                "its studies' stores go to sweep.results"
            )
        own = compose(["sweep=reproduction"], key="sweep")
        for key in ("model", "solver"):  # a model file may set solver keys too: it first
            if getattr(cfg, key) != getattr(own, key):
                raise ConfigError(
                    f"`{key}`: sweep=reproduction sets each variant's model and solver itself; "
                    "give a solver or model key for every study in sweep.overrides, quoted "
                    """for Hydra, as in 'sweep.overrides=["solver.T=5"]'"""
                )
        results = Path(sweep.results).expanduser().resolve()
        out = Path(cfg.report_dir).expanduser().resolve() if cfg.report_dir else None
        return Reproducing(cfg, results, out or results / "reproduction").run(
            analyse_only=cfg.action == "report"
        )


def _argv(part: Part, overrides: tuple[str, ...]) -> tuple[str, ...]:
    """The command line of one of the reproduction's studies: its sweep, the paper's method
    and the overrides."""
    return (f"sweep={part.sweep}", *part.paper_method, *overrides)


class Reproducing:
    """One reproduction: its studies' configurations, runs and stores, then the record."""

    def __init__(self, cfg: Config, results: Path, out: Path) -> None:
        self.cfg = cfg
        self.sweep: ReproductionSweep = cfg.sweep  # type: ignore[assignment]
        self.results = results
        self.out = out
        self.log = results / LOG_NAME
        self.analyse_only = False

    @functools.cache  # noqa: B019 - one reproduction's few configurations, for its life
    def configured(self, part: Part, overrides: tuple[str, ...]) -> Config:
        """The configuration of one study: its sweep with the paper's method and the
        overrides, composed as ``python -m pipeline`` would, on the command's own cluster,
        into its default store under ``results``; no report, no bar."""
        sub = compose(_argv(part, overrides), key=f"the {part.field} study's overrides")
        sub = dataclasses.replace(
            sub,
            cluster=self.cfg.cluster,
            overwrite=self.cfg.overwrite,  # recomputes every study's store
            report=False,  # the reproduction writes its own document
            progress=False,  # the studies' output goes to the log
            action="run",
        )
        return dataclasses.replace(sub, store=str(self.results / Path(sub.store_path()).name))

    def study(self, part: Part, overrides: tuple[str, ...], what: str) -> Path:
        """The store of one study: computed (or resumed, or reused), or for
        ``action=report`` found as it is."""
        sub = self.configured(part, overrides)
        url = Path(str(sub.store))
        if self.analyse_only:
            if not url.exists():
                hint = " or set sweep.rk4=false" if what == "RK4" else ""
                raise ConfigError(
                    f"`action`: report measures the stores there are, and there is no store "
                    f"for {what} {part.sweep} ({url.name} in {self.results}); run it with "
                    f"action=run{hint}"
                )
            return url
        command = " ".join(_argv(part, overrides))
        given = " ".join(overrides) or "(defaults)"
        t0 = time.perf_counter()
        code = 1
        try:
            with self.log.open("a") as fh:
                fh.write(f"$ python -m pipeline {command} store={url}\n")
                fh.flush()
                with contextlib.redirect_stdout(fh), contextlib.redirect_stderr(fh):
                    code = run_study(sub)
        except (KeyboardInterrupt, Interrupted):
            code = 130
        except BaseException:  # its own error line follows; what it printed is in the log
            print(
                f"  {part.sweep:<11} {given}: stopped (its output is in {self.log})",
                file=sys.stderr,
            )
            raise
        took = time.perf_counter() - t0
        if code == 130:
            print(f"  {part.sweep:<11} {given:<62} stopped after {took:.1f} s  {url.name}")
            raise Interrupted("interrupted: every finished block is kept; the same command resumes")
        print(f"  {part.sweep:<11} {given:<62} {took:6.1f} s  {url.name}", flush=True)
        if code != 0:
            raise BlocksFailed(
                f"error: the study {part.sweep} {given} failed (exit {code}); its output is in "
                f"{self.log}"
            )
        return url

    def rk4_overrides(self, variant: str, part: Part) -> tuple[str, ...]:
        """The overrides of a study of the RK4 comparison under ``variant``: the paper's
        scheme, the study reduced, then the given overrides."""
        return (
            *BY_NAME[variant].overrides,
            "solver=paper_rk4",
            *part.rk4_reduced,
            *self.sweep.overrides_of(part.field),
        )

    def pair(self, overrides: Callable[[Part], tuple[str, ...]], what: str):
        """Both studies' stores, each run with ``overrides(study)``."""
        from .measures import Pair

        return Pair(**{p.field: self.study(p, overrides(p), what) for p in STUDIES})

    def run(self, *, analyse_only: bool) -> int:
        from .measures import analyse, choose_rk4_variant, measure
        from .report import write

        self.analyse_only = analyse_only
        names = list(self.sweep.variants)
        variants = [BY_NAME[n] for n in names]
        # every study's configuration composed before any runs: a bad override is told
        # now, not after the studies before it have run
        for v in variants:
            for p in STUDIES:
                self.configured(p, (*v.overrides, *self.sweep.overrides_of(p.field)))
                if self.sweep.rk4:
                    self.configured(p, self.rk4_overrides(v.name, p))
        for where, key in ((self.results, "sweep.results"), (self.out, "report_dir")):
            try:
                where.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise ConfigError(
                    f"`{key}` {str(where)!r} cannot be made ({exc.strerror or exc})"
                ) from None
        print("the event method, per variant:" if not analyse_only else "measuring the stores:")
        stores = {
            v.name: self.pair(
                lambda p, v=v: (*v.overrides, *self.sweep.overrides_of(p.field)), v.name
            )
            for v in variants
        }
        measured = measure(stores, names)
        rk4 = None
        if self.sweep.rk4:
            chosen = choose_rk4_variant(measured, names)
            print(f"the paper's RK4 scheme, under {chosen} (closest to the paper):")
            rk4 = (chosen, self.pair(lambda p: self.rk4_overrides(chosen, p), "RK4"))
        found = analyse(measured, stores, variants, rk4)
        md = write(found, self.out, self.results)
        digest = hashlib.sha256(md.read_bytes()).hexdigest()[:12]
        print(f"wrote {md} ({digest}) and {self.results / 'reproduction.json'}")
        return 0


REPRODUCTION = ReproductionStudy()
