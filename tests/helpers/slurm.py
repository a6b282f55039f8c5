"""A real single-node SLURM for the tests: munged, slurmctld and slurmd of the Debian
packages, run in the foreground from a directory of their own (key, socket, state, logs and
``slurm.conf``), on loopback ports that are free, and stopped afterwards.  Nothing of the
machine's own SLURM or munge configuration is read or changed; clients find this one
through ``SLURM_CONF``.

``python tests/helpers/slurm.py DIR`` starts one by hand and prints the ``export`` to use it,
until Ctrl-C.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = ("munged", "slurmctld", "slurmd", "sbatch", "squeue", "scancel", "sinfo")
PARTITION = "debug"


class Unavailable(RuntimeError):
    """This machine cannot run the local SLURM (no root, no packages); the message says
    why."""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def install() -> None:
    """The packages, from scripts/install_slurm.sh, if any command is missing."""
    if all(shutil.which(c) for c in COMMANDS):
        return
    if os.geteuid() != 0:
        raise Unavailable("the SLURM daemons are not installed, and installing them needs root")
    done = subprocess.run(
        ["bash", str(ROOT / "scripts" / "install_slurm.sh")], capture_output=True, text=True
    )
    if done.returncode != 0 or not all(shutil.which(c) for c in COMMANDS):
        raise Unavailable(f"scripts/install_slurm.sh failed: {done.stderr.strip()[-500:]}")


class LocalSlurm:
    """One node (this machine, ``CPUs`` = its cores) in one partition, ``debug``."""

    def __init__(self, root: Path, cpus: int | None = None):
        self.root = Path(root)
        self.cpus = cpus or len(os.sched_getaffinity(0))  # what slurmd will find
        self.conf = self.root / "slurm.conf"
        self.procs: list[subprocess.Popen] = []
        self.env = {**os.environ, "SLURM_CONF": str(self.conf)}

    def start(self, timeout: float = 60.0) -> LocalSlurm:
        if os.geteuid() != 0:
            raise Unavailable("slurmd runs jobs as their users, so it needs root")
        install()
        try:
            self._start(timeout)
        except BaseException:
            self.stop()  # no daemon left behind by a start that failed halfway
            raise
        return self

    def _start(self, timeout: float) -> None:
        munge = self.root / "munge"
        for d in (munge, self.root / "state", self.root / "spool", self.root / "log"):
            d.mkdir(parents=True, exist_ok=True)
        munge.chmod(0o755)  # the socket's directory: munged wants it searchable by all
        key = munge / "munge.key"
        key.write_bytes(os.urandom(1024))
        key.chmod(0o400)
        socket_path = munge / "socket"
        self._daemon(
            [
                "munged",
                "--foreground",
                "--force",
                f"--key-file={key}",
                f"--socket={socket_path}",
                f"--log-file={munge / 'log'}",
                f"--pid-file={munge / 'pid'}",
                f"--seed-file={munge / 'seed'}",
            ]
        )
        self._wait(lambda: socket_path.exists(), timeout, "munged's socket")
        self.conf.write_text(self._conf(socket_path))
        self._daemon(["slurmctld", "-D", "-f", str(self.conf)])
        self._daemon(["slurmd", "-D", "-f", str(self.conf)])
        self._wait(self._idle, timeout, "the node to be idle in `sinfo`")

    def _conf(self, socket_path: Path) -> str:
        host = socket.gethostname().split(".")[0]
        kib = next(
            int(line.split()[1])
            for line in Path("/proc/meminfo").read_text().splitlines()
            if line.startswith("MemTotal:")
        )
        r = self.root
        return "\n".join(
            [
                "ClusterName=local",
                f"SlurmctldHost={host}(127.0.0.1)",
                f"SlurmctldPort={free_port()}",
                f"SlurmdPort={free_port()}",
                "AuthType=auth/munge",
                "CredType=cred/munge",
                f"AuthInfo=socket={socket_path}",
                "SlurmUser=root",
                "SlurmdUser=root",
                f"StateSaveLocation={r / 'state'}",
                f"SlurmdSpoolDir={r / 'spool'}",
                f"SlurmctldPidFile={r / 'slurmctld.pid'}",
                f"SlurmdPidFile={r / 'slurmd.pid'}",
                f"SlurmctldLogFile={r / 'log' / 'slurmctld.log'}",
                f"SlurmdLogFile={r / 'log' / 'slurmd.log'}",
                "ProctrackType=proctrack/linuxproc",
                "TaskPlugin=task/none",
                "SelectType=select/cons_tres",
                "SelectTypeParameters=CR_Core",
                "MpiDefault=none",
                "ReturnToService=2",
                "KillWait=2",  # s from a job's SIGTERM (scancel, its time limit) to its SIGKILL
                # a job submitted is started at the controller's next pass (within 1 s), not
                # held for up to 3 s more to be started with others submitted meanwhile
                "SchedulerParameters=batch_sched_delay=0",
                # s a client (squeue, scancel) retries a controller that is gone before it
                # fails, 10 by default: the test that kills slurmctld waits for them
                "MessageTimeout=5",
                # s that an ended job stays listed (squeue --states=all): a study whose
                # workers left at their lifetime ran 85 jobs over 7 min on a loaded machine
                "MinJobAge=3600",
                "JobAcctGatherType=jobacct_gather/none",
                "AccountingStorageType=accounting_storage/none",
                f"NodeName={host} NodeAddr=127.0.0.1 CPUs={self.cpus} "
                f"RealMemory={kib // 1024 // 2} State=UNKNOWN",
                f"PartitionName={PARTITION} Nodes={host} Default=YES MaxTime=INFINITE State=UP",
                "",
            ]
        )

    def _daemon(self, argv: list[str]) -> None:
        log = open(self.root / "log" / f"{argv[0]}.out", "ab")  # the daemon's
        self.procs.append(
            subprocess.Popen(
                argv, stdout=log, stderr=subprocess.STDOUT, env=self.env, start_new_session=True
            )
        )
        log.close()

    def _idle(self) -> bool:
        for p in self.procs:
            if p.poll() is not None:
                raise Unavailable(
                    f"{p.args[0]} exited with {p.returncode}; see its log in "
                    f"{self.root / 'log'}: {self.logs()[-2000:]}"
                )
        out = self.run("sinfo", "--noheader", "--format=%t", check=False).stdout
        return out.strip() == "idle"

    @staticmethod
    def _wait(ready, timeout: float, what: str) -> None:
        t0 = time.monotonic()
        while not ready():
            if time.monotonic() - t0 > timeout:
                raise Unavailable(f"timed out after {timeout:g} s waiting for {what}")
            time.sleep(0.2)

    def run(self, *argv: str, check: bool = True) -> subprocess.CompletedProcess:
        """A SLURM client command against this cluster."""
        return subprocess.run(
            list(argv), capture_output=True, text=True, env=self.env, check=check, timeout=60
        )

    def jobs(self) -> dict[str, str]:
        """State of each job SLURM lists (ended ones for MinJobAge), by job id."""
        out = self.run("squeue", "--noheader", "--states=all", "--format=%i %T").stdout
        return dict(line.split(None, 1) for line in out.splitlines() if line.strip())

    def elapsed(self) -> dict[str, int]:
        """Seconds each listed job has run (squeue's %M: [D-][H:]M:S)."""
        out = self.run("squeue", "--noheader", "--states=all", "--format=%i %M").stdout
        got = {}
        for line in out.splitlines():
            if line.strip():
                jid, spent = line.split()
                days, _, clock = spent.rpartition("-")
                h, m, sec = ([0, 0] + [int(x) for x in clock.split(":")])[-3:]
                got[jid] = ((int(days or 0) * 24 + h) * 60 + m) * 60 + sec
        return got

    def controller_up(self) -> bool:
        """Whether this cluster's slurmctld runs."""
        return any(p.args[0] == "slurmctld" and p.poll() is None for p in self.procs)

    def running(self) -> list[str]:
        return [j for j, state in self.jobs().items() if state == "RUNNING"]

    def logs(self) -> str:
        return "".join(f.read_text(errors="replace") for f in sorted((self.root / "log").glob("*")))

    def stop(self) -> None:
        # without slurmctld, scancel would retry for 2 x MessageTimeout (18 s) before it
        # failed: the jobs' processes are ended below all the same
        if self.conf.exists() and self.controller_up():
            try:
                self.run("scancel", "--full", f"--partition={PARTITION}", check=False)
            except subprocess.TimeoutExpired:  # slurmctld is gone: its jobs went with it
                pass
        jobs = self._job_processes()  # found while the daemons that ran them are there
        for p in reversed(self.procs):
            p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self._end(jobs)

    def _job_processes(self) -> list:
        """Every process that runs a job of this cluster (slurmstepd and what it started)
        or against it (a driver, found by its ``SLURM_CONF``): a job outlives the daemons
        that ran it."""
        import psutil

        found = {}
        for d in self.procs:
            with contextlib.suppress(psutil.Error):
                found.update({c.pid: c for c in psutil.Process(d.pid).children(recursive=True)})
        for p in psutil.process_iter():
            with contextlib.suppress(psutil.Error):
                if p.pid != os.getpid() and p.environ().get("SLURM_CONF") == str(self.conf):
                    found[p.pid] = p
                elif p.cmdline()[:1] == ["slurmstepd:"] and self._ours(p):
                    found[p.pid] = p  # a job's step daemon, which daemonized
        return list(found.values())

    def _ours(self, step) -> bool:
        """Whether a slurmstepd is this cluster's: it keeps this cluster's slurmd log open,
        and its socket in this cluster's spool directory."""
        root = str(self.root)
        paths = [f.path for f in step.open_files()]
        paths += [str(c.laddr) for c in step.net_connections(kind="unix")]
        return any(p.startswith(root) for p in paths)

    @staticmethod
    def _end(procs: list) -> None:
        import psutil

        for p in procs:
            with contextlib.suppress(psutil.Error):
                p.kill()
        psutil.wait_procs(procs, timeout=10)


if __name__ == "__main__":  # pragma: no cover - by hand
    where = Path(sys.argv[1] if len(sys.argv) > 1 else "local-slurm").resolve()
    cluster = LocalSlurm(where).start()
    print(f"export SLURM_CONF={cluster.conf}   # Ctrl-C stops it", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        cluster.stop()
