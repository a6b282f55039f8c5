"""What every study's job shares: its exceptions, its lines of progress, the report's
location and the reading of a finished cube.  The entry point (``pipeline.cli``) maps the
exceptions to exit codes; the studies (``pipeline.studies``) run the jobs."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from . import store

if TYPE_CHECKING:
    from .config import Config
    from .plan import Plan


class Reports(Protocol):
    """A study, as far as its report goes (``pipeline.studies.Study``)."""

    def report(self, url: str, outdir: Path) -> Path: ...


class BlocksFailed(Exception):
    """Some tasks raised; their runs stay undone for the next run."""


class Interrupted(Exception):
    """The user stopped the run (Ctrl-C); what is done is kept."""


def say(line: str) -> None:
    """A line of the job's output, flushed at once (the output may be a log)."""
    print(line)
    sys.stdout.flush()


class ProgressLog:
    """Progress as lines, for output that is not a terminal (batch jobs, SLURM, CI), where
    the bar is off: a line once both ``every`` seconds and ``step`` of the runs have passed
    since the last one; whatever the share done, a first line once ``every`` seconds have
    passed and then one at least every ``quiet`` seconds (as runs finish), so that a long
    study's log shows it alive; and one at the end (unless ``final`` is off, for a caller
    that says its own).  The rate, and the ETA from it, count from the first runs done, so
    that a compile before them does not make the ETA of a cold start hours long.
    ``clock`` is injectable for tests."""

    def __init__(
        self,
        total: int,
        every: float = 10.0,
        step: float = 0.1,
        quiet: float = 60.0,
        clock: Callable[[], float] = time.monotonic,
        say: Callable[[str], None] | None = None,
        final: bool = True,
    ):
        self.total, self.every, self.step, self.quiet = total, every, step, quiet
        self.clock = clock
        self.say = say or globals()["say"]
        self.final = final
        self.done = 0
        self.t0 = self.t_last = clock()
        self.n_last = 0
        self.lines = 0
        self.first: tuple[float, int] | None = None  # when the first runs were done, how many

    def update(self, n: int) -> None:
        self.done += n
        now = self.clock()
        if self.first is None:
            self.first = (self.t0, 0) if now == self.t0 else (now, self.done)
        since = now - self.t_last
        if (
            (self.done >= self.total and self.final)
            or (since >= self.every and self.done - self.n_last >= self.step * self.total)
            or (since >= (self.quiet if self.lines else self.every) and self.done > self.n_last)
        ):
            self.say(self.line(now))
            self.t_last, self.n_last = now, self.done
            self.lines += 1

    def line(self, now: float) -> str:
        pct = 100 * self.done // max(self.total, 1)
        head = f"progress: {self.done}/{self.total} runs ({pct}%)"
        t1, n1 = self.first or (self.t0, 0)
        if now <= t1 or self.done <= n1:  # only the first runs done yet: no rate
            if self.done >= self.total:
                return f"{head} in {now - self.t0:.0f} s"
            return f"{head}, the first after {now - self.t0:.0f} s, ETA not yet known"
        rate = (self.done - n1) / (now - t1)
        left = self.total - self.done
        return f"{head}, {rate:.0f} runs/s, ETA {left / rate:.0f} s"


class Progress:
    """A computation's progress: a tqdm bar on a terminal, drawn from the first runs done
    (so that what is said before them, such as a compile, is not drawn over), or
    ``ProgressLog`` lines in a log, timed from now; nothing when ``enabled`` is off."""

    def __init__(self, total: int, enabled: bool, leave: bool = True) -> None:
        self.total, self.enabled, self.leave = total, enabled, leave
        self.bar = None
        tty = enabled and sys.stderr.isatty()
        # a bar that does not stay (``leave`` off) is a part whose caller says its end
        self.log = ProgressLog(total, final=leave) if enabled and not tty else None

    def update(self, n: int) -> None:
        if self.log is not None:
            self.log.update(n)
        elif self.enabled:
            if self.bar is None:
                self.bar = progress_bar(self.total, True, leave=self.leave)
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def progress_bar(total: int, enabled: bool, leave: bool = True):
    """A tqdm bar on a terminal (``disable=None``: off in logs and pipes)."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        unit="run",
        disable=None if enabled else True,
        leave=leave,
        smoothing=0.05,
        mininterval=0.5,
        dynamic_ncols=True,
    )


def report_dir(url: str, cfg: Config) -> Path:
    """Where the report goes: ``report_dir``, or beside the store."""
    return Path(cfg.report_dir).expanduser() if cfg.report_dir else store.report_dir_for(url)


def check_report_dir(url: str, cfg: Config) -> None:
    """Refuse, before any run, a report that could not be written."""
    key = "report_dir" if cfg.report_dir else "report_dir (by default beside the store)"
    store.check_writable_dir(report_dir(url, cfg), key)


def write_report(study: Reports, url: str, cfg: Config) -> Path:
    """The study's report of the cube at ``url``, where ``cfg`` puts it; a location that
    cannot be written is a ``StoreError`` saying what to do."""
    where = report_dir(url, cfg)
    try:
        return study.report(url, where)
    except OSError as exc:  # the location went away, or filled up, after the check
        raise store.StoreError(
            f"the report could not be written to {str(where)!r} ({type(exc).__name__}: "
            f"{exc}); set report_dir to a directory you can write, and run action=report"
        ) from None


@contextlib.contextmanager
def reading(url: str, plan: Plan) -> Iterator[None]:
    """Turn a failed read of a grid cube (made for ``plan``) into a ``StoreError`` naming
    the chunks that cannot be read back, and the way out."""
    try:
        yield
    except (ValueError, OSError, RuntimeError) as exc:
        damage = store.unreadable(url, plan)
        if not damage:
            raise
        try:
            store.undo(url, [d.block for d in damage])
            way = "their blocks are marked not done: run the same sweep again to compute them"
        except Exception:  # noqa: BLE001 - a store we cannot write: the user's way out
            way = "delete those files and run the same sweep again: their blocks are computed"
        raise store.StoreError(f"`store` {url!r}: {store.describe(damage)}; {way}") from exc
