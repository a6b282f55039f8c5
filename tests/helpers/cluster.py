"""Real Dask processes on loopback for the tests: a scheduler, workers, and a worker lost
while the kernels load."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import xarray as xr

from helpers.configs import make
from helpers.runs import QUICK, assert_same_cube, serial_reference
from pipeline import store
from pipeline.config import ClusterConf
from pipeline.execute import open_executor
from pipeline.studies.blocks import execute

BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_scheduler(port: int, env: dict | None = None) -> subprocess.Popen:
    """A real `dask scheduler` on 127.0.0.1:``port``, without a dashboard."""
    return subprocess.Popen(
        [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port)]
        + ["--no-dashboard"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def start_worker(address: str, env: dict | None = None) -> subprocess.Popen:
    """A real single-threaded `dask worker` on 127.0.0.1, joined to ``address``."""
    return subprocess.Popen(
        [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--host", "127.0.0.1"]
        + ["--no-dashboard"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def stop_all(procs: list[subprocess.Popen]) -> None:
    """Terminate ``procs``, the last started first, and kill any still up after 20 s."""
    for p in procs[::-1]:
        p.terminate()
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()


def lose_while_loading(victim: str):
    """A kernel loader that ends the worker at ``victim`` as it loads: a worker lost during
    the warm-up broadcast, as a job cancelled 2 s after it joined is."""
    from pipeline.kernels import warm_kernels

    def load(method: str, dask_worker=None) -> str:  # client.run passes the worker
        if dask_worker.address == victim:
            os._exit(1)
        return warm_kernels(method)

    return load


def lose_a_worker_while_loading(tmp_path, cluster: list[str]) -> None:
    from pipeline.studies import make_plan

    ref = serial_reference(tmp_path, *QUICK)
    url = str(tmp_path / "lost.zarr")
    cfg = make(*QUICK, *cluster, f"store={url}", "progress=false")
    plan = make_plan(cfg.sweep)
    said: list[str] = []
    with open_executor(cfg.cluster, announce=said.append) as executor:
        victim = sorted(executor.client.scheduler_info()["workers"])[0]
        executor.loader = lose_while_loading(victim)  # a closure: it goes to them by value
        opened = store.open_for_run(url, plan, cfg)
        tally = execute(executor, opened.target, plan, list(plan.blocks), cfg)
    assert not tally.errors and tally.runs == plan.n_runs
    assert any(f"worker {victim} was lost while it loaded the kernels" in s for s in said), said
    assert_same_cube(ref, xr.open_zarr(url, consolidated=False).load())


def announced(conf: ClusterConf) -> str:
    lines: list[str] = []
    with open_executor(conf, announce=lines.append):
        pass
    (line,) = [ln for ln in lines if ln.startswith("dask: ")]
    return line
