"""Where the tasks run: an embedded LocalCluster, a running scheduler, or SLURM jobs."""

from __future__ import annotations

import contextlib
import copy
import os
import shutil
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from .config import ClusterConf


def _print(line: str) -> None:
    print(line, flush=True)


class ClusterError(RuntimeError):
    """The cluster cannot be reached or started; the message says which and what to check."""


def _import_jobqueue():
    """``dask_jobqueue.SLURMCluster``.  Importing dask-jobqueue sets SIGINT to exit the
    process quietly with status 0 (its ``runner`` module does, for its own runner), which
    would make Ctrl-C look like success and skip the driver's own handling: the handler it
    found is put back."""
    import signal
    import threading

    before = signal.getsignal(signal.SIGINT)
    try:
        from dask_jobqueue import SLURMCluster
    except ImportError:  # pragma: no cover - depends on the install
        raise SystemExit(
            "cluster=slurm needs dask-jobqueue: pip install 'vibro-impact-rdo[slurm]'"
        ) from None
    finally:
        main = threading.current_thread() is threading.main_thread()
        if main and before is not None and signal.getsignal(signal.SIGINT) is not before:
            signal.signal(signal.SIGINT, before)
    return SLURMCluster


# A task on a worker that leaves at its lifetime is run again elsewhere, and distributed
# counts that worker as one that died running it: after `allowed-failures` (3 by default)
# the task is failed.  With short lifetimes on a loaded cluster a task can be caught by
# several planned departures, so a SLURM run allows more.
SLURM_ALLOWED_FAILURES = 10


def slurm_cluster(cl: ClusterConf):
    import dask

    dask.config.set({"distributed.scheduler.allowed-failures": SLURM_ALLOWED_FAILURES})
    SLURMCluster = _import_jobqueue()  # the class
    _check_interface(cl)
    kwargs = dict(
        **_job_options(cl),
        scheduler_options={"dashboard_address": cl.dashboard_address},
        job_cls=_job_class(),
    )
    if cl.tls:  # self-signed certificates, made for this run (docs/OPERATIONS.md)
        tls_dir = os.path.expanduser(cl.tls_dir)
        try:
            os.makedirs(tls_dir, mode=0o700, exist_ok=True)
        except OSError as exc:
            raise ClusterError(
                f"`cluster.tls_dir` {cl.tls_dir!r} cannot be made ({exc.strerror}); name a "
                "directory you can write that the workers' nodes see"
            ) from None
        kwargs["security"] = True
        kwargs["shared_temp_directory"] = tls_dir
    return SLURMCluster(**kwargs)


def _check_interface(cl: ClusterConf) -> None:
    """``cluster.interface`` must be one of this host's network interfaces."""
    if not cl.interface:
        return
    import psutil

    if cl.interface not in (have := sorted(psutil.net_if_addrs())):
        raise ClusterError(
            f"`cluster.interface` {cl.interface!r} is not a network interface of this "
            f"host (it has {', '.join(have)}); name one the workers' nodes share, or "
            "null for the host's default"
        )


def _job_options(cl: ClusterConf) -> dict:
    """What each SLURM job is, as dask-jobqueue takes it: its resources, its directives and
    its worker's arguments."""
    # one single-threaded worker per process: numba kernels, no GIL contention
    # (dask-jobqueue gives each cores // processes threads: said again only if not 1)
    args = [] if cl.cores // cl.processes == 1 else ["--nthreads", "1"]
    if life := cl.worker_lifetime():  # leave before SLURM ends the job
        args += ["--lifetime", f"{life[0]}s", "--lifetime-stagger", f"{life[1]}s"]
    out = dict(
        cores=cl.cores,
        processes=cl.processes,
        memory=cl.memory,
        walltime=cl.walltime,
        job_extra_directives=list(cl.job_extra_directives),
        worker_extra_args=args,
    )
    for key in ("queue", "account", "interface"):
        if value := getattr(cl, key):
            out[key] = value
    return out


def job_script(cl: ClusterConf) -> tuple[str, str]:
    """The script each SLURM job would run, and a line that says what would be submitted,
    without starting a scheduler (no port is opened, no log line printed): the scheduler's
    address, known once it starts, is written SCHEDULER:PORT."""
    _import_jobqueue()  # its error, with the install hint, if it is missing
    from dask_jobqueue.slurm import SLURMJob

    options = _job_options(cl)
    _check_interface(cl)
    if cl.tls:  # the certificates are made for the run: their paths, as the workers get them
        from distributed.security import Security

        where = os.path.expanduser(cl.tls_dir)
        options["security"] = Security(
            tls_ca_file=os.path.join(where, ".dask-jobqueue.worker.ca_file.XXXXXXXX"),
            tls_worker_cert=os.path.join(where, ".dask-jobqueue.worker.cert.XXXXXXXX"),
            tls_worker_key=os.path.join(where, ".dask-jobqueue.worker.key.XXXXXXXX"),
            require_encryption=True,
        )
        options["protocol"] = "tls://"
    script = SLURMJob(
        scheduler="tls://SCHEDULER:PORT" if cl.tls else "tcp://SCHEDULER:PORT",
        name="SLURMCluster-N",
        **options,
    ).job_script()
    jobs = cl.n_workers or 1
    life = cl.worker_lifetime()
    leaves = f", each worker leaving after {life[0]} s ± {life[1]} s" if life else ""
    summary = (
        f"dry run: would submit {jobs} job{'s' if jobs > 1 else ''} (cluster.n_workers), "
        f"{cl.processes} single-threaded worker process{'es' if cl.processes > 1 else ''} "
        f"per job on {cl.cores} core{'s' if cl.cores > 1 else ''}, walltime {cl.walltime}"
        f"{leaves}; job n's worker is SLURMCluster-n, and SCHEDULER:PORT is the "
        "scheduler's address once it starts"
        + (
            "; the TLS certificates are made in cluster.tls_dir when the run starts"
            if cl.tls
            else ""
        )
    )
    return script, summary


def _job_class():
    """dask-jobqueue's SLURM job, marked closed once cancelled: distributed checks at its
    close that every job it made is, and a job kept alive by a refused ``sbatch``'s
    traceback would otherwise fail that check."""
    from dask_jobqueue.slurm import SLURMJob
    from distributed.core import Status

    class Job(SLURMJob):
        async def close(self):
            await super().close()
            self.status = Status.closed

    return Job


class _Unanswered(RuntimeError):
    """``squeue`` did not answer in the time left to look at the queue."""


class JobKeeper:
    """Keep ``jobs`` worker jobs queued or running while the study runs: a job that ends
    (its workers' lifetime, the walltime, ``scancel``, a failed node) is replaced by a new
    one.  Jobs that keep ending before their worker joins are a ``ClusterError`` from
    ``check()``, not jobs submitted for ever."""

    SECONDS = 2.0  # between looks at the queue
    FAILED_STARTS = 3  # jobs in a row that end before their worker joined

    def __init__(
        self, cluster: Any, jobs: int, say: Callable[[str], None] = _print, timeout: float = 60.0
    ):
        import threading

        self.cluster, self.jobs, self.say = cluster, jobs, say
        self.timeout = timeout  # s without a look at the queue before the run stops
        self.seen: set[str] = set()  # job names whose workers joined
        self.failed: list[str] = []  # ids of jobs in a row that ended before a worker joined
        self.gone: set[str] = set()  # ids of the jobs seen to end
        self.named = 0  # jobs named so far: job-0, job-1, ...
        self.refusals = 0  # submissions in a row that sbatch refused
        self.looked = time.monotonic()  # when the queue was last looked at
        self.error: ClusterError | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="slurm-jobs", daemon=True)

    def __enter__(self) -> JobKeeper:
        return self

    def start(self) -> None:
        """Look at the queue every ``SECONDS`` from now on, until the exit."""
        self._thread.start()

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()

    def check(self) -> None:
        if self.error is not None:
            raise self.error

    def _loop(self) -> None:
        self.looked = time.monotonic()
        why = ""  # why the looks since the last that worked failed: squeue's error, if any
        while not self._stop.wait(self.SECONDS):
            try:
                self.tick()
                self.looked, why = time.monotonic(), ""
            except Exception as exc:  # noqa: BLE001 - a failed look (squeue): look again
                said = " ".join(str(exc).split())[:300]
                if not why or not isinstance(exc, _Unanswered):
                    why = said
                if time.monotonic() - self.looked < self.timeout:
                    self.say(f"dask: cannot look at the SLURM jobs ({said}); trying again")
                    continue
                self.error = ClusterError(
                    f"the SLURM jobs could not be looked at for {self.timeout:g} s "
                    f"(`cluster.worker_timeout`; {why}): is the SLURM controller up "
                    "(`sinfo`)? What is done is kept: run the same command again once it is"
                )
                return

    def states(self) -> dict[str, str]:
        """State of each of this user's jobs that SLURM still lists.  ``squeue`` is given
        what is left of ``timeout`` since the last look that worked (30 s at most), so that
        a controller that is gone, or does not answer, stops the run ``timeout`` s after
        that look, not one more look later (against a controller that is gone, SLURM's
        commands retry it for MessageTimeout, 10 s by default, before they fail)."""
        import subprocess

        left = min(30.0, max(1.0, self.looked + self.timeout - time.monotonic()))
        try:
            out = subprocess.run(
                ["squeue", "--me", "--noheader", "--states=all", "--format=%i %T"],
                capture_output=True,
                text=True,
                timeout=left,
                check=True,
            ).stdout
        except subprocess.CalledProcessError as exc:
            raise RuntimeError(f"squeue: {exc.stderr.strip() or exc}") from None
        except subprocess.TimeoutExpired:
            raise _Unanswered(f"squeue did not answer within {left:.0f} s") from None
        return dict(line.split(None, 1) for line in out.splitlines() if line.strip())

    def tick(self) -> None:
        if self.error is not None or self._stop.is_set():
            return
        names, jobs, spec = self.cluster.sync(self._snapshot)
        self.seen |= {
            n for n in jobs if str(n) in names or any(m.startswith(f"{n}-") for m in names)
        }
        states = self.states()
        ended = {}
        for name, job in jobs.items():
            jid = getattr(job, "job_id", None)
            state = states.get(jid, "ENDED") if jid else "PENDING"
            if jid not in self.gone and state.split()[0] not in LIVE_STATES:
                ended[name] = (jid, state)
        # a job that distributed itself closed and dropped (its worker lost for 15 s)
        lost = spec - set(jobs)
        if self._stop.is_set():
            return
        for name, (jid, _) in ended.items():
            self.gone.add(jid)
            self.failed = [] if name in self.seen else [*self.failed, jid]
        if len(self.failed) >= self.FAILED_STARTS:
            for jid, state in ended.values():
                self.say(f"dask: worker job {jid} ended ({state})")
            self.error = ClusterError(
                f"{len(self.failed)} SLURM worker jobs in a row ended before their Dask "
                f"worker joined (jobs {', '.join(self.failed)}); see their output "
                "(slurm-JOBID.out, by default in the directory the run started in) and check "
                "`cluster.*`; what is done is kept"
            )
            return
        for jid, state in ended.values():
            self.say(f"dask: worker job {jid} ended ({state}); submitting another")
        for _ in lost:
            self.say("dask: a worker job was closed after its worker was lost; submitting another")
        if ended or lost or len(spec) < self.jobs:
            try:
                self.submit([*ended, *lost])
                self.refusals = 0
            except ClusterError as exc:
                self.refusals += 1
                if self.refusals >= self.FAILED_STARTS:
                    self.error = ClusterError(
                        f"{exc}, {self.refusals} times in a row; what is done is kept"
                    )
                else:
                    self.say(f"dask: {exc}; trying again in {self.SECONDS:g} s")

    async def _snapshot(self) -> tuple[set[str], dict[str, Any], set[str]]:
        # in the cluster's event loop, where distributed changes these
        info = self.cluster.scheduler_info.get("workers", {})
        names = {str(w.get("name", "")) for w in info.values()}
        return names, dict(self.cluster.workers), set(self.cluster.worker_spec)

    def submit(self, ended: Iterable[str] = ()) -> None:
        """Replace the ``ended`` jobs and bring the jobs up to ``jobs``, waiting for
        ``sbatch``; jobs it refused are a ``ClusterError`` that quotes it."""
        refused, said = self.cluster.sync(self._submit, list(ended))
        if refused:
            raise ClusterError(
                f"sbatch refused {refused} of the {self.jobs} SLURM worker "
                f"jobs ({said or 'no reason given'})"
            )

    async def _submit(self, ended: list[str]) -> tuple[int, str]:
        # in the cluster's event loop, like its own scaling; each new job has a name never
        # used before, else distributed's clean-up of the old worker would close it
        from distributed.core import Status

        spec = self.cluster.worker_spec
        for name in ended:
            spec.pop(name, None)  # its job is closed (scancel) and dropped below
        while len(spec) < self.jobs:
            spec[f"job-{self.named}"] = copy.copy(self.cluster.new_spec)
            self.named += 1
        said = ""
        try:
            await self.cluster._correct_state()
        except RuntimeError as exc:  # dask-jobqueue's "sbatch exited non-zero"
            said = "; ".join(ln.strip() for ln in str(exc).splitlines() if "error" in ln.lower())
        refused = [
            name
            for name, job in self.cluster.workers.items()
            if getattr(job, "job_id", None) is None
        ]
        for name in refused:
            spec.pop(name, None)
            job = self.cluster.workers.pop(name)
            job.status = Status.failed  # never submitted: nothing to cancel
            self.cluster._created.discard(job)
        return len(refused), said

    def test_submission(self) -> None:
        """``sbatch --test-only`` on the job script: what the queue refuses (a partition,
        an account, a size) is a ``ClusterError`` quoting sbatch, before any job."""
        import subprocess
        import tempfile

        missing = [c for c in ("sbatch", "squeue", "scancel") if shutil.which(c) is None]
        if missing:
            raise ClusterError(
                f"cluster=slurm needs SLURM's commands, and {', '.join(missing)} is not on "
                "PATH; run the driver where jobs can be submitted (a login node)"
            )
        with tempfile.NamedTemporaryFile("w", suffix=".sh") as script:
            script.write(self.cluster.job_script())
            script.flush()
            done = subprocess.run(
                ["sbatch", "--test-only", script.name], capture_output=True, text=True, timeout=60
            )
        if done.returncode != 0:
            said = " ".join(done.stderr.split()) or f"exit code {done.returncode}"
            raise ClusterError(
                f"SLURM refuses the worker jobs ({said}); check `cluster.queue`, "
                "`cluster.account`, `cluster.cores`, `cluster.memory`, `cluster.walltime` and "
                "`cluster.job_extra_directives` against the queue's limits (`sinfo`); what is "
                "done is kept"
            )


# squeue's states of a job that may still run a worker
LIVE_STATES = {
    "PENDING",
    "CONFIGURING",
    "RUNNING",
    "REQUEUED",
    "REQUEUE_HOLD",
    "REQUEUE_FED",
    "RESIZING",
    "SUSPENDED",
    "SIGNALING",
    "STAGE_OUT",
}


def _check_dashboard(address: str | None) -> None:
    """``ClusterError`` unless this machine can listen at the dashboard's host (a port in
    use is another matter: distributed takes a free one and says where)."""
    import socket

    if address is None:
        return
    host = str(address).rpartition(":")[0].strip("[]") or "127.0.0.1"
    try:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
            probe.bind((host, 0))
    except OSError as exc:
        raise ClusterError(
            f"`cluster.dashboard_address` {address!r}: this machine cannot listen at "
            f"{host!r} ({exc.strerror or exc}); give an address of this machine "
            "(127.0.0.1:8787, the default, keeps it on loopback) or null for none"
        ) from None


def _connect(Client: Any, cl: ClusterConf) -> Any:
    """A client of the scheduler at ``cl.address``, connected within ``cl.worker_timeout``:
    distributed's own timeout does not cover an address that accepts the connection but
    never answers as a scheduler (another server's port), where it waits without end."""
    import threading

    done: dict[str, Any] = {}

    def connect() -> None:
        try:
            done["client"] = Client(cl.address, timeout=f"{cl.worker_timeout}s")
        except BaseException as exc:  # noqa: BLE001 - handed to the caller
            done["error"] = exc

    thread = threading.Thread(target=connect, name="dask-connect", daemon=True)
    thread.start()
    thread.join(cl.worker_timeout + 5.0)
    if "error" in done:
        raise done["error"]
    if "client" not in done:
        raise ClusterError(
            f"`cluster.address` {cl.address!r} accepted a connection but did not answer as "
            f"a Dask scheduler within `cluster.worker_timeout` = {cl.worker_timeout:g} s; "
            "check that it is the scheduler's address (`dask scheduler` prints it); what "
            "is done is kept"
        )
    return done["client"]


def first_worker(
    client: Any,
    cl: ClusterConf,
    where: str,
    remedy: str,
    say: Callable[[str], None] = _print,
    check: Callable[[], None] = lambda: None,
) -> None:
    """Wait for ``client``'s first worker up to ``cluster.worker_timeout``, saying what it
    waits for; a ``ClusterError`` naming the wait and the way out if none joins, or
    ``check()``'s as soon as it raises."""
    if client.scheduler_info()["workers"]:
        return
    say(
        f"dask: waiting up to {cl.worker_timeout:g} s (cluster.worker_timeout) for a first "
        f"worker of {where}"
    )
    deadline = time.monotonic() + cl.worker_timeout
    while (left := deadline - time.monotonic()) > 0:
        try:
            client.wait_for_workers(1, timeout=min(left, 1.0))
            return
        except TimeoutError:
            check()
    raise ClusterError(
        f"no Dask worker joined {where} within `cluster.worker_timeout` = "
        f"{cl.worker_timeout:g} s; {remedy}, or raise cluster.worker_timeout; what is "
        "done is kept"
    )


@dataclass
class Connected:
    """An open client; ``check()`` raises a ``ClusterError`` once the cluster cannot go on;
    ``jobs`` is the number of SLURM jobs kept (None elsewhere)."""

    client: Any
    check: Callable[[], None] = lambda: None
    jobs: int | None = None


@contextlib.contextmanager
def open_client(cl: ClusterConf, say: Callable[[str], None] = _print) -> Iterator[Connected]:
    """A ``distributed.Client`` for the cluster configuration, closed on exit."""
    import warnings

    from distributed import Client, LocalCluster

    # A dashboard port in use is taken by another free one, and the line that announces
    # the cluster says where the dashboard really listens (execute.dashboard).
    warnings.filterwarnings("ignore", message=r"Port \d+ is already in use", category=UserWarning)

    if cl.kind == "address" or cl.address:
        try:
            client = _connect(Client, cl)
        except (OSError, ValueError, TypeError) as exc:  # unreachable, or a bad address
            raise ClusterError(
                f"cannot reach the Dask scheduler at `cluster.address` {cl.address!r} ({exc}); "
                "start it (`dask scheduler`) or correct the address; what is done is kept"
            ) from None
        with client:
            first_worker(
                client,
                cl,
                f"the scheduler at {cl.address}",
                f"start one (`dask worker {cl.address}`)",
                say,
            )
            yield Connected(client)
    elif cl.kind == "slurm":
        jobs = cl.n_workers or 1
        with (
            slurm_cluster(cl) as cluster,
            JobKeeper(cluster, jobs, say, cl.worker_timeout) as keeper,
        ):
            keeper.test_submission()
            try:
                keeper.submit()
            except ClusterError as exc:  # a limit on jobs per user: go on with those taken
                if not cluster.workers:
                    raise ClusterError(
                        f"{exc}; check the queue's limits (`sacctmgr show "
                        "qos`); what is done is kept"
                    ) from None
                keeper.jobs = len(cluster.workers)
                say(f"dask: {exc}; going on with {keeper.jobs}")
            keeper.start()
            with Client(cluster) as client:
                first_worker(
                    client,
                    cl,
                    "the SLURM jobs",
                    "check the jobs' state (`squeue`) and the queue's limits",
                    say,
                    keeper.check,
                )
                yield Connected(client, keeper.check, keeper.jobs)
    else:
        import dask

        n = cl.n_workers or os.cpu_count() or 1
        _check_dashboard(cl.dashboard_address)
        # no dashboard: the scheduler's and the workers' HTTP servers serve no page at all
        # (distributed starts them whatever the dashboard; their routes are the pages)
        quiet = {"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}
        with (
            dask.config.set(quiet if cl.dashboard_address is None else {}),
            LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=cl.dashboard_address,
            ) as cluster,
            Client(cluster) as client,
        ):
            yield Connected(client)
