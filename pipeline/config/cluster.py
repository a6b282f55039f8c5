"""Where the runs go: the cluster's configuration (local, a running scheduler, SLURM jobs,
or this process) and its rules (addresses, SLURM times, worker counts)."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

from .rules import _count, _fail, _path, _ReadOnly, _text

CLUSTER_KINDS = ("local", "address", "slurm", "serial")


# A Dask scheduler address: SCHEME://HOST:PORT (HOST a name, an IPv4 or a [IPv6] address).
_ADDRESS = re.compile(r"(?:(?:tcp|tls|ucx|ws|wss)://)?(?:\[[0-9A-Fa-f:.]+\]|[\w.-]+):\d{1,5}")


# The dashboard's address: HOST:PORT, or :PORT or PORT alone (both on every interface; 0 for
# any free port).
_DASHBOARD = re.compile(r"(?:(?:\[[0-9A-Fa-f:.]+\]|[\w.-]+)?:)?\d{1,5}")


_TIME_RULE = "a SLURM time: MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS"


def slurm_seconds(text: str) -> int | None:
    """Seconds of a SLURM time limit (``sbatch --time``'s formats), or None if it is not
    one."""
    m = re.fullmatch(r"(?:(\d+)-)?(\d+)(?::(\d+))?(?::(\d+))?", str(text).strip())
    if m is None:
        return None
    days, a, b, c = (int(g) if g is not None else None for g in m.groups())
    if days is None:  # M, M:S, H:M:S
        h, mi, s = (0, a, b or 0) if c is None else (a, b, c)
    else:  # D-H, D-H:M, D-H:M:S
        h, mi, s = a, b or 0, c or 0
    return (((days or 0) * 24 + h) * 60 + mi) * 60 + s


# A local cluster's workers are processes of this machine: more than this many per core
# only share the cores (and each takes its memory)
WORKERS_PER_CORE = 8


@dataclass
class ClusterConf(_ReadOnly):
    """Where the tasks run."""

    kind: str = "local"  # local | address | slurm | serial (no Dask, in this process)
    n_workers: int | None = None  # local: default one per core; slurm: number of jobs
    address: str | None = None  # address: tcp://HOST:PORT of a running dask scheduler
    # address and slurm: how long to wait (s) to reach the scheduler, then for its first
    # worker, before stopping with an error (a scheduler with no workers waits forever)
    worker_timeout: float = 60.0
    # where the dashboard listens: loopback by default (an SSH tunnel reaches it); ":8787"
    # opens it on every interface; null starts none (docs/OPERATIONS.md)
    dashboard_address: str | None = "127.0.0.1:8787"
    # slurm (dask_jobqueue.SLURMCluster)
    queue: str | None = None
    account: str | None = None
    cores: int = 1
    processes: int = 1
    memory: str = "4GB"
    walltime: str = "01:00:00"
    # how long each worker runs before it leaves its job, so that it leaves on its own and
    # not when SLURM kills the job: null is the walltime less a margin (a tenth of it, 20 s
    # to 10 min); 0 keeps it until the job ends.  Ended jobs are replaced meanwhile.
    lifetime: str | None = None
    interface: str | None = None  # network interface of scheduler and workers: ib0, lo
    job_extra_directives: list[str] = field(default_factory=list)
    # slurm: TLS between scheduler, workers and client, with self-signed certificates made
    # for the run and written for the workers to tls_dir, which their nodes must see
    tls: bool = False
    tls_dir: str = "~/.cache/vibro-rdo/tls"
    dry_run: bool = False  # print the job script and exit

    def __post_init__(self) -> None:
        if self.kind not in CLUSTER_KINDS:
            _fail("cluster.kind", self.kind, f"one of {', '.join(CLUSTER_KINDS)}")
        if self.n_workers is not None:
            _count("cluster.n_workers", self.n_workers)
            cores = os.cpu_count() or 1
            if self.kind == "local" and self.n_workers > WORKERS_PER_CORE * cores:
                _fail(
                    "cluster.n_workers",
                    self.n_workers,
                    f"at most {WORKERS_PER_CORE * cores} for a local cluster "
                    f"({WORKERS_PER_CORE} worker processes per core of this machine's {cores})",
                )
        if self.kind == "address" and not self.address:
            _fail("cluster.address", self.address, "tcp://HOST:PORT of a running dask scheduler")
        if self.address is not None and not _ADDRESS.fullmatch(str(self.address)):
            _fail(
                "cluster.address",
                self.address,
                "SCHEME://HOST:PORT of a running dask scheduler (e.g. tcp://10.0.0.5:8786; "
                "scheme tcp, tls, ucx, ws or wss)",
            )
        _count("cluster.cores", self.cores)
        _count("cluster.processes", self.processes)
        d = self.dashboard_address
        if d is not None and not (
            _DASHBOARD.fullmatch(str(d)) and int(re.split(r"[:\]]", str(d))[-1]) <= 65535
        ):
            _fail(
                "cluster.dashboard_address",
                d,
                "HOST:PORT, or :PORT or PORT (these two on every interface), with PORT in "
                "0..65535 (0: any free port), or null for no dashboard",
            )
        if self.tls and self.kind != "slurm":
            _fail(
                "cluster.tls",
                self.tls,
                "false except with cluster=slurm (a local cluster stays on loopback; for a "
                "scheduler of your own, start it with TLS and give its tls:// address)",
            )
        _path("cluster.tls_dir", self.tls_dir)
        for key in ("queue", "account", "interface", "memory", "walltime", "lifetime"):
            _text(f"cluster.{key}", getattr(self, key))
        if not isinstance(self.job_extra_directives, list):
            _fail("cluster.job_extra_directives", self.job_extra_directives, "a list of text")
        for i, line in enumerate(self.job_extra_directives):
            _text(f"cluster.job_extra_directives[{i}]", line)
        t = self.worker_timeout
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0 < t <= 3600:
            _fail("cluster.worker_timeout", t, "a number of seconds in (0, 3600]")
        self.worker_timeout = float(t)
        if not re.fullmatch(r"\d+(\.\d+)?\s*([kmgtp]i?)?b?", str(self.memory).strip(), re.I):
            _fail("cluster.memory", self.memory, "a size such as 4GB, 500MB or 2GiB")
        if not (wall := slurm_seconds(self.walltime)):
            _fail("cluster.walltime", self.walltime, f"{_TIME_RULE}, above 0")
        if self.lifetime is not None:
            life = slurm_seconds(self.lifetime)
            if life is None or life >= wall:
                _fail(
                    "cluster.lifetime",
                    self.lifetime,
                    f"null, 0 or {_TIME_RULE}, below `cluster.walltime` {self.walltime!r}",
                )
        self._seal()

    def worker_lifetime(self) -> tuple[int, int] | None:
        """(lifetime, stagger) in seconds for each worker of a SLURM job, or None to keep
        it until the job ends.  A worker leaves at lifetime +/- stagger: at most a quarter
        of the way into the margin left before the walltime."""
        wall = slurm_seconds(self.walltime) or 0
        if self.lifetime is None:
            margin = min(max(wall // 10, min(20, wall // 2)), 600)
        else:
            life = slurm_seconds(self.lifetime) or 0
            if life == 0:
                return None
            margin = wall - life
        return wall - margin, min(margin, wall - margin) // 4
