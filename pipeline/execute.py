"""Execution: one primitive, ``Executor.map(fn, items)``, and one recording loop.

``map`` applies ``fn`` to groups of items (a task) and yields each item with its outcome
as its task finishes, keeping a few tasks per worker thread in flight (``TaskSizer`` says
how many items a task takes), checking that the cluster can go on, and cancelling what is
left when the caller stops.  ``record`` is the loop every study records with: it hands
each outcome to the study and flushes what it has gathered at most every few seconds and
whenever the loop ends, however it ends.

The grid studies pass ``tasks.run_blocks`` (``run_plan`` marks a block done only after its
data is written); the adaptive study passes ``tasks.solve_tasks``.  The tasks decide the
values (pipeline/tasks.py); nothing here does, so the code version leaves this module out.
``SerialExecutor`` runs the tasks in this process (for debugging, and as the oracle the
Dask executor is tested against); ``DaskExecutor`` farms them to a ``distributed.Client``.
``open_executor`` picks one for a cluster configuration, the one place that knows the
kinds of cluster.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import functools
import logging
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import solver

from . import store
from .config import ClusterConf
from .kernels import cache_not_shared, warm_here, warm_kernels
from .plan import Block, Plan
from .tasks import BlockDone, BlockFailed, run_blocks


@dataclass
class TaskSizer:
    """How many items a task takes: enough that a task lasts about ``seconds``, from the
    seconds per unit of work (a run) measured on the tasks done so far, each item weighed
    by its units (one item per task until the first has returned); and no more than
    leaves every worker several tasks of what remains.  Items of unequal work (a block of
    a deterministic case holds one run, one of a random case many) are so sized by what
    they hold, not by the last ones measured."""

    seconds: float
    per_unit: float | None = None  # measured seconds of compute per unit of work

    def observe(self, done: list[tuple[float, float]]) -> None:
        """Items done: (seconds, units) each."""
        units = sum(u for _, u in done)
        if units > 0:
            mean = sum(s for s, _ in done) / units
            self.per_unit = mean if self.per_unit is None else 0.7 * self.per_unit + 0.3 * mean

    def size(self, weights: Iterable[float], remaining: int, slots: int) -> int:
        """How many of the next items (``weights``: their units, in order) make a task."""
        if self.per_unit is None or self.per_unit <= 0:
            return 1
        fair = max(1, remaining // (4 * max(slots, 1)))
        want = self.seconds / self.per_unit  # units
        n, total = 0, 0.0
        for w in weights:
            if n >= fair or (n and total + w > want):
                break
            n, total = n + 1, total + w
        return max(1, n)


# The scheduler's cost per task, measured by scripts/bench_scaling.py (docs/SCALING.md), and
# the share of the scheduler's time that tasks may take: a task lasts at least as long as
# the scheduler needs for one task from every worker, divided by that share.
SCHEDULER_SECONDS_PER_TASK = 0.002  # 1.74 ms measured here, rounded up
SCHEDULER_SHARE = 0.1
MIN_TASK_SECONDS = 1.0


def task_seconds(n_threads: int) -> float:
    """How long a task should last on a cluster of ``n_threads`` worker threads."""
    return max(MIN_TASK_SECONDS, n_threads * SCHEDULER_SECONDS_PER_TASK / SCHEDULER_SHARE)


T = TypeVar("T")
Finished = tuple[T, Any] | None  # an item and its outcome (or exception); None: a tick
TaskFn = Callable[[list[T]], list[Any]]  # a task: its items' outcomes, in order


class Executor(Protocol):
    """Runs tasks: ``map(fn, items, method=, grouped=, seconds_of=)`` applies ``fn`` to
    groups of the items and yields ``(item, outcome)`` for each item as its task finishes
    (the outcome is what ``fn`` returned for it, or the exception the task raised), and
    ``None`` when a second has passed with nothing finished.  ``fn`` returns one outcome
    per item, in order; a shorter list leaves the rest for another task.  ``method``: the
    kernels to load first (once per executor and method).  ``grouped``: a task takes as
    many items as last about ``task_seconds()`` (``TaskSizer``, from the seconds
    ``seconds_of`` reads in each outcome and the work ``weight_of`` gives each item);
    otherwise one item a task.  Closing the
    iteration early cancels what is in flight."""

    def map(
        self,
        fn: TaskFn,
        items: Iterable[T],
        *,
        method: str,
        grouped: bool = False,
        seconds_of: Callable[[Any], float | None] = lambda outcome: None,
        weight_of: Callable[[Any], float] = lambda item: 1.0,
    ) -> Iterator[Finished]: ...


def record(
    finished: Iterable[Finished],
    accept: Callable[[Any, Any], None],
    flush: Callable[[], None],
    every: float,
) -> None:
    """The one recording loop: ``accept(item, outcome)`` for each finished item, and
    ``flush()`` at most every ``every`` seconds and whenever the loop ends, however it ends
    (an exception from ``accept`` or the executor, Ctrl-C): what finished before it is
    kept, and the first error is the one raised."""
    last = time.monotonic()
    try:
        for item in finished:
            if item is not None:
                accept(*item)
            if time.monotonic() - last >= every:
                flush()
                last = time.monotonic()
    except BaseException:
        with contextlib.suppress(Exception):  # keep what is done; the first error is told
            flush()
        raise
    flush()


class StoreWriteFailed(Exception):
    """A block's write into the store failed (a full disk, no permission, the store gone):
    the run stops there, the blocks recorded so far are kept."""

    def __init__(self, what: str, error: BaseException):
        told = (
            str(error)
            if isinstance(error, store.StoreWriteError)
            else (f"{type(error).__name__}: {error}")
        )
        super().__init__(f"writing {what} failed: {told}")
        self.error = error


FLUSH_SECONDS = 1.0  # the completion record is written at most this often, and at the end
OnDone = Callable[[BlockDone], None]


def run_plan(
    executor: Executor,
    target: store.Target,
    plan: Plan,
    blocks: Iterable[Block],
    spec: solver.SolverSpec,
    on_done: OnDone,
) -> list[BlockFailed]:
    """Run blocks of a plan into a store on the executor; call ``on_done`` as each block is
    recorded, which is after its data is written, in batches at most every
    ``FLUSH_SECONDS``; return the blocks whose task raised (they stay undone for the next
    run).  A failed write into the store (``StoreWriteError``: a full disk, say) stops the
    run at once: the remaining blocks would fail the same way."""
    blocks = list(blocks)
    if not blocks:  # nothing to compute: nothing to compile
        return []
    light = dataclasses.replace(plan, blocks=())  # what a task needs, a few kB
    errors: list[BlockFailed] = []
    pending: list[tuple[int, tuple[int, ...]]] = []

    def accept(block: Block, outcome: BlockDone | BaseException) -> None:
        if isinstance(outcome, store.StoreWriteError):
            raise StoreWriteFailed(f"block {block.index}", outcome)
        if isinstance(outcome, BaseException):
            errors.append(BlockFailed(block.index, outcome))
            return
        pending.append((block.index, outcome.nbytes))
        on_done(outcome)

    def flush() -> None:
        try:
            store.mark_done(target, pending)
        except OSError as exc:
            raise StoreWriteFailed("the completion record", exc) from None
        pending.clear()

    fn = functools.partial(run_blocks, target, light, spec)
    finished = executor.map(
        fn,
        blocks,
        method=spec.method,
        grouped=True,
        seconds_of=lambda o: o.seconds if isinstance(o, BlockDone) else None,
        weight_of=lambda b: b.n_runs,
    )
    try:
        record(finished, accept, flush, FLUSH_SECONDS)
    finally:
        close = getattr(finished, "close", None)
        if close is not None:  # a run stopped early leaves no task running
            close()
    return errors


def _outcomes(fn: TaskFn, group: list) -> list[Any]:
    """``fn(group)``, or the exception it raised for each of the group's items."""
    try:
        return fn(group)
    except Exception as exc:  # noqa: BLE001 - every item of the task failed
        return [exc] * len(group)


class SerialExecutor:
    """Run the tasks one after the other in this process, one item a task."""

    def __init__(self) -> None:
        self.warmed: set[str] = set()

    def map(
        self,
        fn: TaskFn,
        items: Iterable[T],
        *,
        method: str,
        grouped: bool = False,
        seconds_of: Callable[[Any], float | None] = lambda outcome: None,
        weight_of: Callable[[Any], float] = lambda item: 1.0,
    ) -> Iterator[Finished]:
        queue = collections.deque(items)
        if queue and method not in self.warmed:  # nothing to compute: nothing to compile
            warm_here(method)
            self.warmed.add(method)
        while queue:
            item = queue.popleft()
            results = _outcomes(fn, [item])
            if not results:  # it stopped before the item (a failed write): it is told so
                results = [RuntimeError("the task returned no outcome")]
            yield item, results[0]


class DaskExecutor:
    """Submit tasks to a ``distributed.Client`` and yield their items' outcomes as they
    complete.  A lost worker's tasks are retried elsewhere (``retries``)."""

    def __init__(
        self,
        client,
        retries: int = 2,
        warm: bool = True,
        check: Callable[[], None] = lambda: None,
        say: Callable[[str], None] = print,
        loader: Callable[[str], Any] = warm_kernels,
    ):
        self.client = client
        self.check = check  # raises once the cluster cannot go on (cluster.Connected)
        self.retries = retries
        self.warm_first = warm
        self.say = say
        self.loader = loader  # what loads the kernels in a worker
        self.warmed: set[str] = set()  # the methods whose kernels the workers have loaded

    def warm(self, method: str) -> None:
        """Compile first, here or in the process ``compile_ahead`` started (numba's
        on-disk cache is then warm, and no two workers compile at once), then load the
        kernels once in every worker.  A worker lost
        meanwhile (its job cancelled, its node gone) is said and left out: the run goes on
        with the others, as it does when a worker is lost later; a worker that cannot load
        the kernels is an error."""
        here = warm_here(method, self.say, load=False)
        answers = self.client.run(self.loader, method, on_error="return")
        if line := cache_not_shared(here, answers):
            self.say(line)
        for worker, answer in answers.items():
            if not isinstance(answer, BaseException):
                continue
            if not isinstance(answer, OSError):  # the connection is what a lost worker loses
                raise answer
            self.say(
                f"dask: worker {worker} was lost while it loaded the kernels "
                f"({type(answer).__name__}); going on with the others"
            )

    def map(
        self,
        fn: TaskFn,
        items: Iterable[T],
        *,
        method: str,
        grouped: bool = False,
        seconds_of: Callable[[Any], float | None] = lambda outcome: None,
        weight_of: Callable[[Any], float] = lambda item: 1.0,
    ) -> Iterator[Finished]:
        """Keep each worker thread about two tasks ahead, submitting the next as each
        finishes, so that the scheduler holds a few tasks at any plan size, the first task
        starts at once, and a run stopped early leaves little in flight.  Grouped, a task
        takes as many items as last about ``task_seconds()`` (docs/SCALING.md)."""
        queue = collections.deque(items)
        if not queue:  # nothing to compute: nothing to compile
            return
        if self.warm_first and method not in self.warmed:
            self.warm(method)
            self.warmed.add(method)
        futures: dict[Any, list] = {}
        name = getattr(fn, "func", fn).__name__  # a partial's function names its tasks
        slots = self.slots()
        sizer = TaskSizer(task_seconds(slots // 2))
        checked = time.monotonic()

        def submit() -> None:
            n = 1
            if grouped:
                ahead = (weight_of(x) for x in queue)
                n = min(sizer.size(ahead, len(queue), slots), len(queue))
            if n:
                group = [queue.popleft() for _ in range(n)]
                f = self.client.submit(
                    fn, group, pure=False, retries=self.retries, key=f"{name}-{uuid.uuid4().hex}"
                )
                futures[f] = group

        try:
            for _ in range(slots):
                if queue:
                    submit()
            while futures:
                finished = self._finished(futures)
                if not finished:  # woken by the timeout: for the record's batches
                    yield None
                    continue
                for f in finished:
                    group = futures.pop(f)
                    try:
                        results = f.result()
                    except Exception as exc:  # noqa: BLE001 - every item of the task failed
                        results = [exc] * len(group)
                    sizer.observe(
                        [
                            (s, weight_of(item))
                            for item, r in zip(group, results, strict=False)
                            if (s := seconds_of(r)) is not None
                        ]
                    )
                    if len(results) < len(group):  # it stopped early: the rest go again
                        queue.extendleft(reversed(group[len(results) :]))
                        group = group[: len(results)]
                    yield from zip(group, results, strict=True)
                if time.monotonic() - checked > 5.0:  # workers that joined since
                    slots, checked = self.slots(), time.monotonic()
                    sizer.seconds = task_seconds(slots // 2)
                while queue and len(futures) < slots:
                    submit()
        finally:  # stopped early (a failed write, Ctrl-C, the caller's error): cancel the rest
            self.client.cancel(list(futures))

    def slots(self) -> int:
        """Tasks kept in flight: two per worker thread."""
        workers = self.client.scheduler_info()["workers"].values()
        return max(2, 2 * sum(int(w.get("nthreads", 1)) for w in workers))

    def _finished(self, futures: Iterable[Any]) -> set[Any]:
        """The futures done within ``FLUSH_SECONDS`` (none if none is), after ``check()``:
        the loops that wait on tasks wake at least that often."""
        from distributed import wait

        self.check()
        try:
            return wait(list(futures), timeout=FLUSH_SECONDS, return_when="FIRST_COMPLETED").done
        except TimeoutError:
            return set()


def _listening(dask_scheduler) -> tuple[str, int]:
    """On the scheduler: the address and port its dashboard's server is bound to."""
    server = dask_scheduler.http_server
    return str(server.address), int(server.port)


def dashboard(client) -> str | None:
    """The dashboard's link, as it really listens, if it opens a dashboard from here, else
    None.  A scheduler started without one still serves HTTP (its health and metrics), so
    the link is opened to tell, and a page that says what the dashboard lacks does not
    count.  A dashboard on every interface says so."""
    import urllib.parse
    import urllib.request

    if "dashboard" not in client.scheduler_info().get("services", {}):
        return None
    link, note = client.dashboard_link, ""
    try:  # where the server is bound: the link names the scheduler's host, whatever that is
        host, port = client.run_on_scheduler(_listening)
    except Exception:  # noqa: BLE001 - a scheduler of another version or without it
        host = None
    if host is not None:
        shown = urllib.parse.urlsplit(link).hostname or "127.0.0.1"
        if host not in ("0.0.0.0", "::"):
            shown = host
        else:
            note = " (listening on every interface: `cluster.dashboard_address`)"
        link = f"http://{f'[{shown}]' if ':' in shown else shown}:{port}/status"
    try:
        with urllib.request.urlopen(link, timeout=5) as page:
            ok = page.status == 200 and b"needs bokeh" not in page.read(4096)
    except Exception:  # noqa: BLE001 - no page (404), not reachable from here
        return None
    return link + note if ok else None


@contextlib.contextmanager
def open_executor(
    cluster: ClusterConf, announce: Callable[[str], None] = print
) -> Iterator[Executor]:
    """The executor for a cluster configuration, with its cluster open for the duration."""
    if cluster.kind == "serial":
        yield SerialExecutor()
        return
    import distributed  # noqa: F401 - configures its loggers on import

    from .cluster import open_client

    # Hydra sets the root logger to INFO; distributed's INFO lines drown the progress bar.
    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name.startswith("distributed"):
            logging.getLogger(name).setLevel(logging.WARNING)
    with open_client(cluster, announce) as connected:
        client = connected.client
        n = len(client.scheduler_info()["workers"])
        workers = f"{n} worker{'' if n == 1 else 's'}"
        board = f"dashboard {link}" if (link := dashboard(client)) else "no dashboard"
        if connected.jobs is None:
            announce(f"dask: {workers}, {board}")
        else:  # the rest join as SLURM starts their jobs
            announce(
                f"dask: {workers} so far, of {connected.jobs} SLURM jobs kept queued or "
                f"running, {board}"
            )
        yield DaskExecutor(client, check=connected.check, say=announce)
