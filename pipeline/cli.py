"""The job, as a short list of named steps: load the configuration, plan, open the store,
execute the missing blocks, finish the store, summarise, report.  Exit codes are mapped from
exceptions in one place (``exit_code``)."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import store
from .cluster import ClusterError
from .config import Config, ConfigError, load
from .execute import BlockDone, BlockFailed, Executor, StoreWriteFailed, open_executor
from .plan import Plan, make_plan


class BlocksFailed(Exception):
    """Some blocks' tasks raised; they stay undone for the next run."""


class Interrupted(Exception):
    """The user stopped the run (Ctrl-C); what is done is kept."""


# The exceptions a job ends with, their exit codes (2: the input is wrong) and whether
# their message is an `error:` line.
EXIT_CODES: dict[type[BaseException], tuple[int, bool]] = {
    ConfigError: (2, True),
    store.StoreError: (2, True),
    ClusterError: (2, True),
    StoreWriteFailed: (1, True),
    BlocksFailed: (1, False),
    Interrupted: (130, False),
}


def exit_code(exc: BaseException) -> int:
    """Print the message of an exception that ends the job; return the exit code."""
    for kind, (code, is_error) in EXIT_CODES.items():
        if isinstance(exc, kind):
            print(f"{'error: ' if is_error else ''}{exc}", file=sys.stderr)
            return code
    raise exc


def main(raw: Any) -> int:
    """The entry point: a composed configuration (or a plain mapping) to an exit code."""
    import logging

    # zarr writes chunks in asyncio tasks; when one write fails (a full disk), the others'
    # failures are logged by asyncio as never retrieved, with their tracebacks, after the
    # run's own `error:` line has said what happened.
    logging.getLogger("asyncio").setLevel(logging.CRITICAL)
    try:
        return run(load(raw))
    except tuple(EXIT_CODES) as exc:
        return exit_code(exc)


def run(cfg: Config) -> int:
    """Run the configured job; return the process exit code."""
    try:
        if cfg.cluster.kind == "slurm" and cfg.cluster.dry_run:
            return print_job_script(cfg)
        if cfg.action == "report":
            return report_only(cfg)
        if cfg.sweep.kind == "adaptive":
            return run_adaptive(cfg)
        return run_sweep(cfg)
    except tuple(EXIT_CODES) as exc:
        return exit_code(exc)


def print_job_script(cfg: Config) -> int:
    from .cluster import slurm_cluster

    with slurm_cluster(cfg.cluster) as cluster:
        print(cluster.job_script())
    return 0


def report_only(cfg: Config) -> int:
    url = store.normalize(cfg.store_path())
    if not store.exists(url):
        raise ConfigError(f"`store` {url!r} does not exist; run the sweep first")
    if not str(store.root_attrs(url).get("format", "")).startswith(store.FAMILY):
        raise store.StoreError(
            f"`store` {url!r} is not a cube made by this pipeline; there is nothing to report"
        )
    store.check_whole(url)
    check_report_dir(url, cfg)
    with reading(url):
        summarise(url)
        print(f"report: {write_report(url, cfg)}")
    return 0


@contextlib.contextmanager
def reading(url: str) -> Iterator[None]:
    """Turn a failed read of the cube into a ``StoreError`` naming the chunks that cannot be
    read back, and the way out."""
    try:
        yield
    except (ValueError, OSError, RuntimeError) as exc:
        damage = store.unreadable(url)
        if not damage:
            raise
        try:
            store.undo(url, [d.block for d in damage])
            way = "their blocks are marked not done: run the same sweep again to compute them"
        except Exception:  # noqa: BLE001 - a store we cannot write: the user's way out
            way = "delete those files and run the same sweep again: their blocks are computed"
        raise store.StoreError(f"`store` {url!r}: {store.describe(damage)}; {way}") from exc


def run_sweep(cfg: Config) -> int:
    url = store.normalize(cfg.store_path())
    if cfg.report:
        check_report_dir(url, cfg)  # not after the whole sweep
    with store.exclusive(url):
        return _run_sweep(cfg, url)


def _run_sweep(cfg: Config, url: str) -> int:
    t_start = time.perf_counter()
    plan = make_plan(cfg.sweep)
    store.check_usable(url, cfg, overwrite=cfg.overwrite)  # refusals before the cluster
    try:
        with open_executor(cfg.cluster, announce=_say) as executor:  # no store before it
            opened = store.open_for_run(url, plan, cfg, overwrite=cfg.overwrite)
            todo = announce(opened, plan)
            tally = execute(executor, opened.target, plan, todo, cfg)
    except KeyboardInterrupt:  # before the first block: the runs' own case is in execute
        raise Interrupted(
            f"interrupted before any block was computed; {url} holds "
            "nothing new: run the same command again"
        ) from None
    try:
        finish(opened.target, tally, todo, t_start)
    except OSError as exc:  # a full disk after the last block: every block is recorded
        raise StoreWriteFailed("the cube's closing metadata", exc) from None
    with reading(url):
        summarise(url)
        if cfg.report and not tally.errors:
            print(f"report: {write_report(url, cfg)}")
    print(f"wall time {time.perf_counter() - t_start:.1f} s")
    if tally.errors:
        raise BlocksFailed(
            f"{len(tally.errors)} blocks did not complete; run the same command again to "
            "compute them"
        )
    return 0


def run_adaptive(cfg: Config) -> int:
    """The adaptive study (docs/ADAPTIVE.md): open its store, run the rounds, record and
    print the answer, report."""
    from . import adaptive

    t_start = time.perf_counter()
    study = adaptive.make_study(cfg.sweep)
    url = store.normalize(cfg.store_path())
    if cfg.report:
        check_report_dir(url, cfg)
    with store.exclusive(url):
        store.check_usable(url, cfg, overwrite=cfg.overwrite)  # refusals before the cluster
        return _run_adaptive(cfg, study, url, t_start)


def _run_adaptive(cfg: Config, study, url: str, t_start: float) -> int:
    import json

    from . import adaptive

    try:
        with open_executor(cfg.cluster, announce=_say) as executor:  # no store before it
            cube, origin = store.open_cube(url, study, cfg, cfg.overwrite)
            if origin == "remade":
                print(
                    f"the store at {url} was left before its template was complete "
                    "(nothing had been computed): making it anew"
                )
            if cube.damage:
                print(f"{cube.describe_damage()}: computing again")
            print(f"store: {url} ({origin})")
            print(
                f"plan: adaptive study, cases {', '.join(n for n, _ in study.cases)}; "
                f"{len(study.lattice.start())} starting designs, {study.lattice.levels} "
                f"refinement levels, delta {cfg.sweep.indifference:g} W, target PCS "
                f"{cfg.sweep.pcs:g}, budget {study.max_runs} runs per case, at most "
                f"{len(study.schedule)} rounds"
            )
            sys.stdout.flush()
            runs = adaptive.Runs(study, cube, executor, cfg.spec)
            cases = adaptive.run_rounds(study, runs, say=_say, on_round=cube.write_state)
        optimum = {c.name: adaptive.answer(study, c) for c in cases}
        cube.root.attrs["optimum"] = json.dumps(optimum)
        cube.root.attrs["wall_seconds"] = time.perf_counter() - t_start
        store.finalize(url)
    except KeyboardInterrupt:
        raise Interrupted(
            f"interrupted: the runs computed so far are in {url}; run the same command "
            "again to resume"
        ) from None
    except adaptive.RoundFailed as exc:
        raise BlocksFailed(
            f"{exc}; the runs so far are kept: run the same command again to resume"
        ) from None
    except (store.StoreWriteError, OSError) as exc:  # a full disk, the store gone
        failed = StoreWriteFailed("the adaptive cube", exc)
        failed.args = (
            f"{failed}; the runs stored before it are kept: make room (or fix the store) "
            "and run the same command again",
        )
        raise failed from None
    adaptive.print_answer(optimum, cfg.sweep)
    if cfg.report:
        print(f"report: {write_report(url, cfg)}")
    print(f"wall time {time.perf_counter() - t_start:.1f} s")
    return 0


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
    bar = _progress(total, cfg.progress)
    log = ProgressLog(total) if cfg.progress and bar.disable else None
    try:
        t0 = time.perf_counter()

        def on_done(r: BlockDone) -> None:
            tally.add(r)
            bar.update(r.n_runs)
            if log is not None:
                log.update(r.n_runs)

        tally.errors = executor.run(target, plan, todo, cfg.spec, on_done)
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
        bar.close()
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


class ProgressLog:
    """Progress as lines, for output that is not a terminal (batch jobs, SLURM, CI), where
    the bar is off: a line once both ``every`` seconds and ``step`` of the runs have passed
    since the last one, and one at the end.  ``clock`` is injectable for tests."""

    def __init__(
        self,
        total: int,
        every: float = 10.0,
        step: float = 0.1,
        clock: Callable[[], float] = time.monotonic,
        say=None,
    ):
        self.total, self.every, self.step, self.clock = total, every, step, clock
        self.say = say or _say
        self.done = 0
        self.t0 = self.t_last = clock()
        self.n_last = 0

    def update(self, n: int) -> None:
        self.done += n
        now = self.clock()
        end = self.done >= self.total
        if end or (
            now - self.t_last >= self.every and self.done - self.n_last >= self.step * self.total
        ):
            self.say(self.line(now))
            self.t_last, self.n_last = now, self.done

    def line(self, now: float) -> str:
        elapsed = now - self.t0
        rate = self.done / elapsed if elapsed > 0 else float("nan")
        left = self.total - self.done
        eta = f"{left / rate:.0f} s" if rate > 0 else "unknown"
        pct = 100 * self.done // max(self.total, 1)
        return f"progress: {self.done}/{self.total} runs ({pct}%), {rate:.0f} runs/s, ETA {eta}"


def _say(line: str) -> None:
    print(line)
    sys.stdout.flush()


def report_dir(url: str, cfg: Config) -> Path:
    """Where the report goes: ``report_dir``, or beside the store."""
    return Path(cfg.report_dir) if cfg.report_dir else store.report_dir_for(url)


def check_report_dir(url: str, cfg: Config) -> None:
    """Refuse, before any run, a report that could not be written."""
    key = "report_dir" if cfg.report_dir else "report_dir (by default beside the store)"
    store.check_writable_dir(report_dir(url, cfg), key)


def write_report(url: str, cfg: Config) -> Path:
    from .report import write_report as write

    where = report_dir(url, cfg)
    try:
        return write(url, where)
    except OSError as exc:  # the location went away, or filled up, after the check
        raise store.StoreError(
            f"the report could not be written to {str(where)!r} ({type(exc).__name__}: "
            f"{exc}); set report_dir to a directory you can write, and run action=report"
        ) from None


def _progress(total: int, enabled: bool):
    from tqdm import tqdm

    # disable=None: on when stderr is a terminal, off in logs and pipes
    return tqdm(
        total=total,
        unit="run",
        disable=None if enabled else True,
        smoothing=0.05,
        mininterval=0.5,
        dynamic_ncols=True,
    )


def summarise(url: str) -> None:
    """Print the cube's counts and its answer: the optimum per case (robust) or the largest
    pi_imp (sensitivity), with the parameters the cube was made with."""
    import xarray as xr

    from .analysis import paper_sensitivity_text, robust_optimum, sensitivity_maximum
    from .report import recorded_config

    ds = xr.open_zarr(url, consolidated=False)
    if "design" in ds.dims:
        import json

        from .adaptive import print_answer

        optimum = ds.attrs.get("optimum")
        if optimum is None:
            print(f"adaptive cube: {url} is unfinished: run the same study again to resume it")
            return
        print_answer(json.loads(optimum), recorded_config(ds).sweep)
        return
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
            f"partial cube: {int(done.sum())} of {len(done)} blocks done; the results below "
            "cover the designs computed so far (run the sweep again to finish it)"
        )
    if "case" in ds.dims:
        c_elec = recorded_config(ds).sweep.c_elec
        print(f"optimum per case, E{{pi_elec}} <= {c_elec:g} W:")
        print(
            f"  {'case':<14} {'k_h1/m_h':>9} {'g (m)':>7} {'J = E{pi_imp} (W)':>18} "
            f"{'E{pi_elec} (W)':>14} {'paper':>15}"
        )
        for r in robust_optimum(ds, c_elec):
            paper = "" if r.paper is None else f"({r.paper[0]:g}, {r.paper[1]:g})"
            print(
                f"  {r.case:<14} {r.stiffness_ratio:9g} {r.gap:7g} {r.J:18.1f} "
                f"{r.E_pi_elec:14.3f} {paper:>15}"
            )
        return
    m = sensitivity_maximum(ds)
    if m["index"] is None:
        print("no run of this cube is OK: there is no maximum to report")
        return
    print(
        f"largest pi_imp {m['pi_imp']:.1f} W (pi_elec {m['pi_elec']:.3f} W) at "
        f"m_c/m_h {m['mass_ratio']:g}, k_h1/m_h {m['stiffness_ratio']:g}, "
        f"g {m['gap']:g} m, Delta {m['eccentricity']:.4g} m; the paper: "
        f"{paper_sensitivity_text('')}"
    )
