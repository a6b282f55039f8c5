"""The pipeline end to end, with real parts: `dask scheduler` and `dask worker` processes on
127.0.0.1, real Zarr stores under tmp_path, the CLI as a subprocess, and the cubes reopened
by plain xarray in a fresh process."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
import xarray as xr
from distributed import Client
from helpers.cluster import free_port, lose_a_worker_while_loading, start_scheduler
from helpers.configs import make
from helpers.runs import (
    QUICK,
    SLOW,
    SLOW_BLOCKS,
    run_pipeline,
    sigint_as_at_a_terminal,
    tree_digest,
    unsealed_root,
    wait_for_blocks,
)

from pipeline import cli, store
from pipeline.config import ClusterConf
from pipeline.execute import open_executor

BIN = Path(sys.executable).parent


def test_a_worker_lost_while_the_kernels_load_on_a_local_cluster(tmp_path):
    """The run goes on with the workers it has, and the cube is the serial one."""
    lose_a_worker_while_loading(tmp_path, ["cluster=local", "cluster.n_workers=2"])


def test_ctrl_c_keeps_what_is_done_and_exits_130(tmp_path, cli_run):
    url = str(tmp_path / "interrupted.zarr")
    args = [*SLOW, "cluster=serial", f"store={url}"]
    driver = subprocess.Popen(
        [sys.executable, "-m", "pipeline", *args],
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=sigint_as_at_a_terminal,
    )
    try:
        wait_for_blocks(url, 3)
    finally:
        driver.send_signal(signal.SIGINT)
        stdout, stderr = driver.communicate(timeout=60)
    assert driver.returncode == 130, stderr
    n = int(stderr.split("interrupted: ")[1].split(" of ")[0])
    assert 3 <= n < SLOW_BLOCKS and "run the same command again to resume" in stderr
    assert "Traceback" not in stderr
    out = cli_run(*args)  # the same command
    assert out.returncode == 0, out.stderr
    assert f"found {n} of {SLOW_BLOCKS} blocks done" in out.stdout


def test_ctrl_c_while_the_cluster_shuts_down_after_the_last_block_closes_the_cube(
    tmp_path, monkeypatch, cli_run
):
    """A Ctrl-C that reaches the driver as its cluster shuts down, every block done: it
    exits 130 saying so (not that nothing was computed), and the cube is closed, whole and
    reported without a rerun."""
    from pipeline.studies import blocks as grid

    def interrupted():
        raise KeyboardInterrupt

    def executor_interrupted_at_its_close(stack, *args, **kwargs):
        stack.callback(interrupted)  # runs as the stack closes, after every block
        return real(stack, *args, **kwargs)

    real = grid.study_executor
    monkeypatch.setattr(grid, "study_executor", executor_interrupted_at_its_close)
    url = str(tmp_path / "c.zarr")
    out = cli_run(*QUICK, "cluster=serial", f"store={url}")
    assert out.returncode == 130, out.stdout + out.stderr
    assert "interrupted while the cluster shut down, after the last block" in out.stderr
    assert f"{url} is complete" in out.stderr and "before any block" not in out.stderr
    assert store.done_flags(url).all() and store.consolidated(url)
    monkeypatch.undo()
    again = cli_run(*QUICK, "cluster=serial", f"store={url}")
    assert again.returncode == 0 and "found 9 of 9 blocks done" in again.stdout


def test_a_finished_store_is_not_recomputed_and_starts_no_cluster(tmp_path, cli_run):
    url = str(tmp_path / "c.zarr")
    assert cli.run(make(*QUICK, "cluster=serial", f"store={url}")) == 0
    digest = tree_digest(Path(url))
    again = cli_run(*QUICK, "cluster=local", "cluster.n_workers=2", f"store={url}")
    assert again.returncode == 0 and "found 9 of 9 blocks done" in again.stdout
    assert "dask:" not in again.stdout + again.stderr  # what it lacks is known first
    assert tree_digest(Path(url)) == digest


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["sweep.samples=2"], "different configuration (differing keys: sweep.samples)"),
        (["sweep.gap=[-0.01,0.01]"], "`sweep.gap[0]` must be finite and >= 0 m"),
        (
            ["sweep=nonexistent"],
            "error: `sweep` must be one of adaptive, parameters, reproduction, robust, sensitivity",
        ),
        (["sweep.samples=many"], "sweep.samples"),
        (["solver.T=2.0", "sweep.seed=4"], "differing keys: solver.T, sweep.seed"),
    ],
    ids=[
        "config-mismatch",
        "negative-gap",
        "unknown-sweep",
        "non-numeric-samples",
        "two-differences",
    ],
)
def test_bad_runs_fail_clearly_and_leave_the_store_alone(tmp_path, overrides, message):
    url = str(tmp_path / "kept.zarr")
    assert cli.run(make(*QUICK, "cluster=serial", f"store={url}")) == 0  # made in this process
    digest = tree_digest(Path(url))
    out = run_pipeline(*QUICK, "cluster=serial", f"store={url}", *overrides)
    assert out.returncode != 0
    assert message in out.stderr + out.stdout
    assert tree_digest(Path(url)) == digest


def test_overwrite_starts_anew(tmp_path, cli_run):
    url = str(tmp_path / "o.zarr")
    assert cli.run(make(*QUICK, "cluster=serial", f"store={url}")) == 0
    out = cli_run(*QUICK, "cluster=serial", f"store={url}", "sweep.samples=2", "overwrite=true")
    assert out.returncode == 0, out.stderr
    assert xr.open_zarr(url).sizes["sample"] == 2


def test_a_bad_config_never_creates_a_store(tmp_path):
    url = tmp_path / "never.zarr"
    out = run_pipeline(*QUICK, "cluster=serial", f"store={url}", "sweep.samples=0")
    assert out.returncode == 2 and "`sweep.samples` must be an integer >= 1 and" in out.stderr
    assert not url.exists()


def test_multirun_gives_each_job_its_own_store(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline",
            "--multirun",
            *QUICK,
            "sweep.samples=2",
            "cluster=serial",
            "solver.T=0.5,1.0",
            f"hydra.sweep.dir={tmp_path / 'multirun'}",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr
    stores = sorted((tmp_path / "results").glob("smoke-*.zarr"))
    assert len(stores) == 2
    assert {xr.open_zarr(s).attrs["config_hash"] for s in stores}.__len__() == 2


def test_slurm_dry_run_prints_the_job_script():
    out = run_pipeline(
        "cluster=slurm",
        "cluster.dry_run=true",
        "cluster.queue=short",
        "cluster.walltime=00:30:00",
        "cluster.cores=2",
    )
    assert out.returncode == 0, out.stderr
    assert "#SBATCH -p short" in out.stdout and "#SBATCH -t 00:30:00" in out.stdout
    worker = next(line for line in out.stdout.splitlines() if "dask_worker" in line)
    assert worker.split("--nthreads")[-1].split()[0] == "1"  # single-threaded numba workers
    # a 30-min walltime: each worker leaves 27 min +/- 45 s after it starts
    assert "--lifetime 1620s --lifetime-stagger 45s" in worker
    # only the script and its summary: no scheduler started, no Dask log line, no address
    assert out.stdout.strip().splitlines()[-1].startswith("dry run: would submit 4 jobs ")
    assert "INFO" not in out.stdout + out.stderr and "dashboard" not in out.stdout + out.stderr
    assert "dummy-name" not in worker and "tcp://SCHEDULER:PORT" in worker
    default = run_pipeline("cluster=slurm", "cluster.dry_run=true", "cluster.n_workers=3")
    (line,) = [x for x in default.stdout.splitlines() if "dask_worker" in x]
    assert line.count("--nthreads") == 1 and "--nthreads 1" in line
    assert "would submit 3 jobs (cluster.n_workers), 1 single-threaded worker process" in (
        default.stdout
    )
    # with TLS, the worker's line has what a real cluster's has: the protocol and its files
    tls = run_pipeline("cluster=slurm", "cluster.dry_run=true", "cluster.tls=true")
    (line,) = [x for x in tls.stdout.splitlines() if "dask_worker" in x]
    assert "tls://SCHEDULER:PORT" in line and "--protocol tls://" in line
    assert "--tls-ca-file" in line and "--tls-cert" in line and "--tls-key" in line


@pytest.mark.parametrize("scheme", ["file", "memory"])
def test_stores_given_as_fsspec_urls(tmp_path, scheme, capsys):
    url = f"file://{tmp_path}/u.zarr" if scheme == "file" else f"memory://{tmp_path.name}.zarr"
    cfg = make(*QUICK, "cluster=serial", f"store={url}", "progress=false")
    assert cli.run(cfg) == 0
    capsys.readouterr()
    assert cli.run(cfg) == 0  # and resumes from it: nothing left to do
    assert "found 9 of 9 blocks done" in capsys.readouterr().out
    ds = xr.open_zarr(store.normalize(url))
    assert int((ds["status"] == 0).sum()) == 9 + 2 * 9 * 4


def test_overwrite_never_deletes_what_is_not_a_cube(tmp_path):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "data.txt").write_text("precious")
    out = run_pipeline(*QUICK, "cluster=serial", f"store={victim}", "overwrite=true")
    assert out.returncode == 2 and "not a cube made by this pipeline" in out.stderr
    assert (victim / "data.txt").read_text() == "precious"


def test_a_replaced_store_is_never_written_through_old_handles(tmp_path):
    from pipeline.studies import make_plan
    from pipeline.tasks import solve_block

    cfg = make(*QUICK, "cluster=serial", "progress=false")
    url = str(tmp_path / "r.zarr")
    plan = make_plan(cfg.sweep)
    old = store.create(url, plan, cfg)
    block = plan.blocks[1]
    arrays = solve_block(plan, block, cfg.spec)
    sizes = store.write_block(old, plan, block, arrays)  # the handles are now cached
    store.mark_done(old, [(block.index, sizes)])
    other = make_plan(make(*QUICK, "sweep.chunks.gap=1", "cluster=serial").sweep)
    subprocess.run(  # replaced by another process, as a second job would
        [
            sys.executable,
            "-c",
            "import sys, pickle; from pipeline import store; "
            "plan, cfg = pickle.load(sys.stdin.buffer); store.create(sys.argv[1], plan, cfg)",
            url,
        ],
        input=__import__("pickle").dumps((other, cfg)),
        check=True,
    )
    with pytest.raises(store.StoreReplaced):
        store.write_block(old, plan, block, arrays)
    with pytest.raises(store.StoreReplaced):  # the completion record is checked as well
        store.mark_done(old, [(block.index, sizes)])
    assert int(store.done_flags(url).sum()) == 0


def test_a_store_left_before_its_completion_record_is_made_anew(tmp_path):
    import shutil

    from pipeline.studies import make_plan

    url = tmp_path / "half.zarr"
    cfg = make(*QUICK, "cluster=serial", f"store={url}")
    store.create(str(url), make_plan(cfg.sweep), cfg)
    shutil.rmtree(url / "_progress")  # as if killed between the template and the record,
    unsealed_root(url, drop=("complete",))  # before it was marked whole (and sealed)
    out = run_pipeline(*QUICK, "cluster=serial", f"store={url}")
    assert out.returncode == 0, out.stderr
    assert "making it anew" in out.stdout and "found 0 of 9 blocks done" in out.stdout


def test_relative_store_paths_are_made_absolute_for_remote_workers():
    assert store.normalize("results/x.zarr") == os.path.abspath("results/x.zarr")
    assert store.normalize("file:///data/x.zarr") == "/data/x.zarr"
    assert store.normalize("s3://bucket/x.zarr") == "s3://bucket/x.zarr"


def test_a_sensitivity_sweep_whose_runs_all_fail_still_reports(tmp_path):
    out = run_pipeline(
        "sweep=sensitivity",
        "sweep.mass_ratio=[0.4]",
        "sweep.stiffness_ratio=[957]",
        "sweep.gap=[0.01]",
        "sweep.eccentricity.num=2",
        "solver.T=0.001",  # within the step rule (T over DOPRI5's bound: 0.5 steps), yet
        "solver.max_steps=1",  # DOPRI5's first steps are smaller
        "cluster=serial",
        f"store={tmp_path / 's.zarr'}",
        "report=false",
    )
    assert out.returncode == 0, out.stderr
    assert "2 runs failed numerically" in out.stdout and "no run of this cube is OK" in out.stdout


def test_an_unreachable_scheduler_is_a_clear_error(tmp_path):
    port = free_port()  # nothing listens there
    t0 = time.monotonic()
    out = run_pipeline(
        *QUICK,
        f"cluster.address=tcp://127.0.0.1:{port}",
        "cluster.worker_timeout=5",
        f"store={tmp_path / 'a.zarr'}",
    )
    assert time.monotonic() - t0 < 30  # the timeout, the start and the compile-free exit
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert f"cannot reach the Dask scheduler at `cluster.address` 'tcp://127.0.0.1:{port}'" in (
        out.stderr
    )
    assert not (tmp_path / "a.zarr").exists()  # no store before the cluster is reached
    again = run_pipeline(*QUICK, "cluster=serial", f"store={tmp_path / 'a.zarr'}")
    assert again.returncode == 0 and "found 0 of 9 blocks done" in again.stdout


def test_an_address_that_is_not_a_scheduler_is_a_clear_error_within_the_timeout(tmp_path):
    """A port that accepts connections and never answers (another server's): distributed's
    own timeout does not cover it, and the driver waited without end."""
    import threading

    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(16)
    held = []
    threading.Thread(
        target=lambda: held.extend(listener.accept() for _ in range(16)), daemon=True
    ).start()
    port = listener.getsockname()[1]
    try:
        t0 = time.monotonic()
        out = run_pipeline(
            *QUICK,
            f"cluster.address=tcp://127.0.0.1:{port}",
            "cluster.worker_timeout=3",
            f"store={tmp_path / 'a.zarr'}",
        )
        took = time.monotonic() - t0
    finally:
        listener.close()
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
    assert "accepted a connection but did not answer as a Dask scheduler within" in out.stderr
    assert took < 60
    assert not (tmp_path / "a.zarr").exists()


def test_a_scheduler_without_workers_stops_with_a_clear_error(tmp_path):
    """A real `dask scheduler` on loopback with no worker: the driver says what it waits
    for, waits `cluster.worker_timeout`, then stops with one error line (it used to wait
    forever)."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    sched = start_scheduler(port)
    try:
        with Client(address, timeout="60s"):
            pass  # the scheduler is up
        t0 = time.monotonic()
        out = run_pipeline(
            *QUICK,
            f"cluster.address={address}",
            "cluster.worker_timeout=3",
            f"store={tmp_path / 'a.zarr'}",
        )
        waited = time.monotonic() - t0
    finally:
        sched.terminate()
        sched.wait(timeout=20)
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
    assert (
        f"waiting up to 3 s (cluster.worker_timeout) for a first worker of the scheduler "
        f"at {address}" in out.stdout
    )
    assert (
        f"error: no Dask worker joined the scheduler at {address} within "
        "`cluster.worker_timeout` = 3 s; start one"
    ) in out.stderr
    assert 3 <= waited < 60
    assert not (tmp_path / "a.zarr").exists()  # no store before a worker is there


@pytest.mark.parametrize("override", ["+sweep.sampels=50", "+foo=1"], ids=["typo", "top-level"])
def test_the_cli_refuses_a_key_the_schema_does_not_know(tmp_path, override):
    url = tmp_path / "never.zarr"
    out = run_pipeline(*QUICK, "cluster=serial", f"store={url}", override)
    key = override[1:].split("=")[0]
    assert out.returncode == 2 and f"error: `{key}`" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr and not url.exists()


def test_a_malformed_scheduler_address_fails_before_any_store(tmp_path):
    url = tmp_path / "never.zarr"
    out = run_pipeline(*QUICK, "cluster.address=notaurl", f"store={url}")
    assert out.returncode == 2 and "`cluster.address` must be SCHEME://HOST:PORT" in out.stderr
    assert not url.exists()


@pytest.mark.parametrize("what", ["empty-dir", "file", "other-zarr"])
def test_a_report_of_what_is_not_a_cube_is_a_clear_error(tmp_path, what):
    import zarr

    target = tmp_path / "x"
    if what == "empty-dir":
        target.mkdir()
    elif what == "file":
        target.write_text("not a cube")
    else:
        zarr.open_group(str(target), mode="w").create_array("a", shape=(2,), dtype="f8")
    out = run_pipeline("action=report", f"store={target}")
    assert out.returncode == 2 and "is not a cube made by this pipeline" in out.stderr
    assert "Traceback" not in out.stderr


# The dashboard link is printed only when there is a dashboard, and it opens one (bokeh is
# installed with the project): a real LocalCluster, and the real `dask scheduler` above.


def test_the_printed_link_opens_the_dashboard():
    lines: list[str] = []
    conf = ClusterConf(kind="local", n_workers=1, dashboard_address="127.0.0.1:0")
    with open_executor(conf, announce=lines.append):  # opened while the cluster is up
        m = re.fullmatch(r"dask: 1 worker, dashboard (http://127\.0\.0\.1:\d+/status)", lines[-1])
        assert m, lines
        with urllib.request.urlopen(m.group(1), timeout=60) as page:
            status, body = page.status, page.read().decode()
    assert status == 200 and "needs bokeh" not in body and "Dask" in body
