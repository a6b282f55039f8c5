"""The studies on a running Dask scheduler: a real `dask scheduler` and two `dask worker`
processes on 127.0.0.1 (``dask_cluster``), the grid study's cube the serial one, a worker
killed mid-sweep or mid-round, a driver killed and resumed, and plain xarray in a fresh
process.  They are a module of their own so that the scheduler and its workers live only
while these tests run (idle, they still take CPU time from the rest of the suite)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest
import xarray as xr
import zarr
from distributed import Client
from helpers.adaptive import SMALL, adaptive_optimum, rounds_stored
from helpers.cluster import (
    announced,
    free_port,
    lose_a_worker_while_loading,
    start_scheduler,
    start_worker,
    stop_all,
)
from helpers.configs import make
from helpers.runs import (
    QUICK,
    SLOW,
    SLOW_BLOCKS,
    assert_same_cube,
    run_pipeline,
    serial_reference,
    wait_for_blocks,
)

from pipeline import cli, store
from pipeline.config import ClusterConf


@pytest.fixture(scope="module")
def dask_cluster():
    """A real `dask scheduler` and two single-threaded `dask worker`s on loopback."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [start_scheduler(port, env)] + [start_worker(address, env) for _ in range(2)]
    try:
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        yield address
    finally:
        stop_all(procs)


def test_dask_and_serial_executors_give_identical_cubes(tmp_path, dask_cluster):
    ref = serial_reference(tmp_path, *QUICK)
    cfg = make(
        *QUICK,
        "cluster=address",
        f"cluster.address={dask_cluster}",
        f"store={tmp_path / 'dask.zarr'}",
        "progress=false",
    )
    assert cli.run(cfg) == 0
    assert_same_cube(ref, xr.open_zarr(cfg.store, consolidated=False).load())
    assert int((ref["status"] == 0).sum()) == 9 + 2 * 9 * 4


def test_the_cli_on_a_running_scheduler_and_plain_xarray_in_a_fresh_process(tmp_path, dask_cluster):
    url = str(tmp_path / "cube.zarr")
    out = run_pipeline(*QUICK, "cluster=address", f"cluster.address={dask_cluster}", f"store={url}")
    assert out.returncode == 0, out.stderr
    assert "found 0 of 9 blocks done" in out.stdout
    assert "optimum per case" in out.stdout and "deterministic" in out.stdout
    code = (
        "import sys, json, xarray as xr\n"
        f"ds = xr.open_zarr({url!r})\n"
        "print(json.dumps({'dims': dict(ds.sizes), 'vars': sorted(ds.data_vars),"
        " 'units': ds['pi_imp'].attrs['units'], 'ok': int((ds.status == 0).sum()),"
        " 'mods': sorted(m for m in sys.modules if m.split('.')[0] in ('pipeline', 'solver'))}))"
    )
    fresh = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=True
    )
    info = json.loads(fresh.stdout)
    assert info["dims"] == {"case": 3, "stiffness_ratio": 3, "gap": 3, "sample": 4}
    assert {"pi_imp", "pi_elec", "status", "k_h1", "k_i", "c_i"} <= set(info["vars"])
    assert info["units"] == "W" and info["ok"] == 9 + 2 * 9 * 4
    assert info["mods"] == []  # nothing of this project was needed to read it


def test_a_worker_killed_mid_sweep(tmp_path, dask_cluster):
    ref = serial_reference(tmp_path, *SLOW)
    cfg = make(
        *SLOW,
        "cluster=address",
        f"cluster.address={dask_cluster}",
        f"store={tmp_path / 'killed-worker.zarr'}",
        "progress=false",
    )
    result = {}
    job = threading.Thread(target=lambda: result.setdefault("code", cli.run(cfg)))
    job.start()
    wait_for_blocks(cfg.store, 5)
    with Client(dask_cluster) as client:
        pids = client.run(os.getpid)
    victim = sorted(pids.values())[0]
    os.kill(victim, signal.SIGKILL)
    at_kill = int(store.done_flags(cfg.store).sum())
    job.join(timeout=300)
    assert not job.is_alive() and result["code"] == 0
    assert at_kill < SLOW_BLOCKS  # it really was mid-sweep
    assert_same_cube(ref, xr.open_zarr(cfg.store, consolidated=False).load())
    with Client(dask_cluster) as client:  # the nanny brought the worker back
        client.wait_for_workers(2, timeout=60)


def test_a_worker_lost_while_the_kernels_load_on_a_scheduler(tmp_path, dask_cluster):
    """The same on a running scheduler (its fixture started before the test, so that the
    test's own processes are told from it)."""
    lose_a_worker_while_loading(tmp_path, ["cluster=address", f"cluster.address={dask_cluster}"])


def test_the_driver_killed_mid_sweep_resumes(tmp_path, dask_cluster, cli_run):
    ref = serial_reference(tmp_path, *SLOW)
    url = str(tmp_path / "killed-driver.zarr")
    args = [*SLOW, "cluster=address", f"cluster.address={dask_cluster}", f"store={url}"]
    driver = subprocess.Popen(
        [sys.executable, "-m", "pipeline", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        wait_for_blocks(url, 10)
    finally:
        driver.send_signal(signal.SIGKILL)
        driver.wait(timeout=30)
    done_before = int(store.done_flags(url).sum())
    assert 0 < done_before < SLOW_BLOCKS
    out = cli_run(*args)  # the same command
    assert out.returncode == 0, out.stderr
    found = int(out.stdout.split("found ")[1].split(" of ")[0])
    assert found >= done_before and found < SLOW_BLOCKS
    assert f"computing {SLOW_BLOCKS - found} blocks" in out.stdout
    assert_same_cube(ref, xr.open_zarr(url, consolidated=False).load())


def test_no_link_when_the_scheduler_has_no_dashboard(dask_cluster):
    # `dask scheduler --no-dashboard` still serves HTTP (health, metrics), not a dashboard
    assert announced(ClusterConf(kind="address", address=dask_cluster)) == (
        "dask: 2 workers, no dashboard"
    )


def test_a_worker_killed_mid_round_gives_the_same_answer(tmp_path, dask_cluster):
    ref_url = str(tmp_path / "ref.zarr")
    assert cli.run(make(*SMALL, "cluster=serial", f"store={ref_url}")) == 0
    url = str(tmp_path / "worker.zarr")
    cfg = make(*SMALL, "cluster=address", f"cluster.address={dask_cluster}", f"store={url}")
    result = {}
    job = threading.Thread(target=lambda: result.setdefault("code", cli.run(cfg)))
    job.start()
    t0 = time.time()
    while rounds_stored(url) < 2 and time.time() - t0 < 120:
        time.sleep(0.01)
    with Client(dask_cluster) as client:
        victim = sorted(client.run(os.getpid).values())[0]
    os.kill(victim, signal.SIGKILL)
    assert "optimum" not in zarr.open_group(url, mode="r").attrs  # killed mid-study
    job.join(timeout=300)
    assert not job.is_alive() and result["code"] == 0
    assert adaptive_optimum(url) == adaptive_optimum(ref_url)
    with Client(dask_cluster) as client:  # the nanny brings the worker back
        client.wait_for_workers(2, timeout=60)
