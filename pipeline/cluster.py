"""Where the tasks run: an embedded LocalCluster, a running scheduler, or SLURM jobs."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from typing import Any

from .config import ClusterConf


class ClusterError(RuntimeError):
    """The cluster cannot be reached or started; the message says which and what to check."""


def slurm_cluster(cl: ClusterConf):
    try:
        from dask_jobqueue import SLURMCluster
    except ImportError:  # pragma: no cover - depends on the install
        raise SystemExit(
            "cluster=slurm needs dask-jobqueue: pip install 'vibro-impact-rdo[slurm]'"
        ) from None
    kwargs = dict(
        cores=cl.cores,
        processes=cl.processes,
        memory=cl.memory,
        walltime=cl.walltime,
        job_extra_directives=list(cl.job_extra_directives),
        # one single-threaded worker per process: numba kernels, no GIL contention
        worker_extra_args=["--nthreads", "1"],
    )
    if cl.queue:
        kwargs["queue"] = cl.queue
    if cl.account:
        kwargs["account"] = cl.account
    return SLURMCluster(**kwargs)


def first_worker(client: Any, cl: ClusterConf, where: str, remedy: str,
                 say: Any = print) -> None:  # fmt: skip
    """Wait for ``client``'s first worker up to ``cluster.worker_timeout``, saying what it
    waits for; a ``ClusterError`` naming the wait and the way out if none joins."""
    if client.scheduler_info()["workers"]:
        return
    say(f"dask: waiting up to {cl.worker_timeout:g} s (cluster.worker_timeout) for a first "
        f"worker of {where}", flush=True)  # fmt: skip
    try:
        client.wait_for_workers(1, timeout=cl.worker_timeout)
    except TimeoutError:
        raise ClusterError(
            f"no Dask worker joined {where} within `cluster.worker_timeout` = "
            f"{cl.worker_timeout:g} s; {remedy}, or raise cluster.worker_timeout; what is "
            "done is kept"
        ) from None


@contextlib.contextmanager
def open_client(cl: ClusterConf) -> Iterator[Any]:
    """A ``distributed.Client`` for the cluster configuration, closed on exit."""
    from distributed import Client, LocalCluster

    if cl.kind == "address" or cl.address:
        try:
            client = Client(cl.address, timeout=f"{cl.worker_timeout}s")
        except (OSError, ValueError, TypeError) as exc:  # unreachable, or a bad address
            raise ClusterError(
                f"cannot reach the Dask scheduler at `cluster.address` {cl.address!r} ({exc}); "
                "start it (`dask scheduler`) or correct the address; what is done is kept"
            ) from None
        with client:
            first_worker(client, cl, f"the scheduler at {cl.address}",
                         f"start one (`dask worker {cl.address}`)")  # fmt: skip
            yield client
    elif cl.kind == "slurm":
        with slurm_cluster(cl) as cluster:
            cluster.scale(jobs=cl.n_workers or 1)
            with Client(cluster) as client:
                first_worker(client, cl, "the SLURM jobs",
                             "check the jobs' state (`squeue`) and the queue's limits")
                yield client
    else:
        n = cl.n_workers or os.cpu_count() or 1
        with (
            LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=cl.dashboard_address,
            ) as cluster,
            Client(cluster) as client,
        ):
            yield client
