"""What every study with a plan of blocks shares (the grid studies, the Sobol study): the
job of a plan of blocks (open the store, compute the blocks it lacks, close it,
summarise, report), the cube's counts and its check."""

from __future__ import annotations

import contextlib
import sys
import time
from dataclasses import dataclass, field

from .. import store
from ..config import Config, load_recorded
from ..execute import Executor, StoreWriteFailed, run_plan
from ..job import (
    BlocksFailed,
    Interrupted,
    Progress,
    check_report_dir,
    reading,
    write_report,
)
from ..plan import Plan
from ..tasks import BlockDone, BlockFailed
from .base import Study, cases_line, study_executor


class GridStudy(Study):
    """A study whose cube is a grid of blocks, each block one task's runs."""

    def run(self, cfg: Config) -> int:
        url = store.normalize(cfg.store_path())
        if cfg.report:
            check_report_dir(url, cfg)  # not after the whole sweep
        with store.exclusive(url):
            return self._run(cfg, url)

    def _run(self, cfg: Config, url: str) -> int:
        t_start = time.perf_counter()
        plan = self.plan(cfg.sweep)
        resumes = store.check_usable(url, cfg, overwrite=cfg.overwrite)  # before a cluster
        tally = None
        try:
            with contextlib.ExitStack() as stack:
                executor = study_executor(
                    stack, cfg.cluster, resumes=resumes, method=cfg.spec.method
                )
                opened = store.open_for_run(url, plan, cfg, overwrite=cfg.overwrite)
                todo = announce(opened, plan)
                tally = execute(executor, opened.target, plan, todo, cfg)
        except KeyboardInterrupt:  # the runs' own case is in execute
            if tally is None:  # before the first block
                raise Interrupted(
                    f"interrupted before any block was computed; {url} holds "
                    "nothing new: run the same command again"
                ) from None
            # while the cluster shut down, every block done: the cube is closed all the same
            self._finish(opened.target, tally, todo, t_start)
            raise Interrupted(
                "interrupted while the cluster shut down, after the last block; "
                + (
                    f"{len(tally.errors)} blocks did not complete: run the same command again "
                    "to compute them"
                    if tally.errors
                    else f"{url} is complete: `action=report store={url}` reports it"
                )
            ) from None
        self._finish(opened.target, tally, todo, t_start)
        with reading(url, plan):
            self.summarise(url)
            if cfg.report and not tally.errors:
                print(f"report: {write_report(self, url, cfg)}")
        print(f"wall time {time.perf_counter() - t_start:.1f} s")
        if tally.errors:
            raise BlocksFailed(
                f"{len(tally.errors)} blocks did not complete; run the same command again to "
                "compute them"
            )
        return 0

    @staticmethod
    def _finish(target, tally, todo, t_start: float) -> None:
        try:
            finish(target, tally, todo, t_start)
        except OSError as exc:  # a full disk after the last block: every block is recorded
            raise StoreWriteFailed("the cube's closing metadata", exc) from None

    def recorded_plan(self, url: str) -> Plan:
        """The plan of the configuration the cube at ``url`` records (``StoreError`` if it
        records none that can be read)."""
        try:
            return self.plan(load_recorded(store.cube_meta(url).config).sweep)
        except (KeyError, ValueError) as exc:  # ConfigError is a ValueError, as is bad JSON
            raise store.StoreError(
                f"`store` {url!r}: its recorded configuration cannot be read ({exc}); "
                "compute it anew with overwrite=true"
            ) from None

    def check(self, url: str) -> None:
        store.check_format(url, self.kind)  # an earlier format is told before its config
        store.check_whole(url, self.recorded_plan(url))

    def reading(self, url: str):
        return reading(url, self.recorded_plan(url))

    def partial(self, url: str) -> str | None:
        done = store.done_flags(url)  # the completion record
        return (
            None if done.all() else f"a partial cube, {int(done.sum())} of {len(done)} blocks done"
        )

    def summarise(self, url: str) -> None:
        """The cube's counts, whether it is partial, then the study's answer."""
        from ..analysis import open_cube

        ds = open_cube(url, consolidated=False, chunks=None)  # numpy: no dask to import
        status = ds["status"].values
        run_mask = status >= 0
        print(
            f"cube: {url} ({int(run_mask.sum())} runs, {int((status > 0).sum())} not OK); "
            f"open it with xarray.open_zarr({url!r})"
        )
        if int(run_mask.sum()) == 0:
            return
        done = store.done_flags(url)
        if not done.all():
            print(
                f"partial cube: {int(done.sum())} of {len(done)} blocks done; the results "
                "below cover the designs computed so far (run the sweep again to finish it)"
            )
        self.print_answer(ds)

    def print_answer(self, ds) -> None:
        raise NotImplementedError


def announce(opened: store.Opened, plan: Plan) -> list:
    """Say what the store holds and what is left; return the blocks to compute."""
    url = opened.target.url
    if opened.origin == "remade":
        print(
            f"the store at {url} was left before its completion record was written "
            "(nothing had been computed): making it anew"
        )
    if opened.coordinates:
        print(f"{store.describe_coordinates(list(opened.coordinates))}: written again")
    if opened.damage:
        print(f"{store.describe(list(opened.damage))}: computing again")
    done = opened.done
    todo = [b for b in plan.blocks if not done[b.index]]
    runs_done = sum(b.n_runs for b in plan.blocks if done[b.index])
    print(f"store: {url}")
    print(
        f"plan: {plan.kind} cube {dict(zip(plan.dims, plan.shape, strict=True))}, "
        f"{len(plan.blocks)} blocks, {plan.n_runs} runs"
    )
    if plan.cases:
        print(cases_line(plan.cases))
    print(
        f"found {len(plan.blocks) - len(todo)} of {len(plan.blocks)} blocks done "
        f"({runs_done} runs); computing {len(todo)} blocks ({sum(b.n_runs for b in todo)} runs)"
    )
    sys.stdout.flush()
    return todo


@dataclass
class Tally:
    """What a run computed: blocks done (runs, failures, worker seconds) and blocks whose
    task raised."""

    runs: int = 0
    failed: int = 0
    compute_seconds: float = 0.0
    seconds: float = 0.0  # wall time from the first task, cluster start excluded
    errors: list[BlockFailed] = field(default_factory=list)

    def add(self, r: BlockDone) -> None:
        self.runs += r.n_runs
        self.failed += r.n_failed
        self.compute_seconds += r.seconds


def execute(executor: Executor, target: store.Target, plan: Plan, todo: list, cfg: Config) -> Tally:
    """Run the blocks on the executor, with a progress bar on a terminal and progress lines
    in a log."""
    tally = Tally()
    total = sum(b.n_runs for b in todo)
    progress = Progress(total, cfg.progress)
    try:
        t0 = time.perf_counter()

        def on_done(r: BlockDone) -> None:
            tally.add(r)
            progress.update(r.n_runs)

        tally.errors = run_plan(executor, target, plan, todo, cfg.spec, on_done)
        tally.seconds = time.perf_counter() - t0
    except KeyboardInterrupt:
        n = int(store.done_flags(target.url).sum())
        raise Interrupted(
            f"interrupted: {n} of {len(plan.blocks)} blocks are in {target.url}; run the "
            "same command again to resume"
        ) from None
    except StoreWriteFailed as exc:
        with contextlib.suppress(Exception):
            exc.args = (
                f"{exc}; the blocks recorded before it are kept ("
                f"{int(store.done_flags(target.url).sum())} of {len(plan.blocks)}): "
                "make room (or fix the store) and run the same command again",
            )
        raise
    finally:
        progress.close()
    rate = tally.runs / tally.seconds if tally.seconds > 0 else float("nan")
    print(
        f"computed {tally.runs} runs in {tally.seconds:.1f} s ({rate:.0f} runs/s, warm-up "
        f"included); {tally.failed} runs failed numerically (their status is in the cube)"
    )
    for e in tally.errors:
        print(f"error: block {e.index} raised {type(e.error).__name__}: {e.error}", file=sys.stderr)
    return tally


def finish(target: store.Target, tally: Tally, todo: list, t_start: float) -> None:
    """Record the run's times; consolidate the metadata of a cube that is now whole."""
    if todo:
        store.add_run_time(target.url, tally.compute_seconds, time.perf_counter() - t_start)
    if not tally.errors and (todo or not store.consolidated(target.url)):
        store.finalize(target.url)


__all__ = ["GridStudy", "Tally", "announce", "execute", "finish"]
