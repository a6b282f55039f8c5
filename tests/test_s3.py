"""Stores on S3, against a real S3 API: moto's server on loopback, started here.  The
pipeline reaches it as a user's would, through fsspec and s3fs, with the endpoint and the
credentials from the standard AWS environment variables (never the config file), in this
process or, where two drivers at once, a paused one or the variables' own reading are the
point, in processes of its own; the workers are real Dask worker processes; the cube is
reopened by plain xarray in a fresh process."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr
from test_pipeline import QUICK, _free_port, serial_reference

pytest.importorskip("s3fs")
pytest.importorskip("moto")


@pytest.fixture(scope="module")
def s3_env():
    """moto's S3 server on 127.0.0.1 and the environment that points at it."""
    port = _free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    env = {
        "AWS_ENDPOINT_URL": f"http://127.0.0.1:{port}",
        "AWS_ACCESS_KEY_ID": "testing",
        "AWS_SECRET_ACCESS_KEY": "testing",
        "AWS_DEFAULT_REGION": "us-east-1",
    }
    try:
        t0 = time.time()
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.time() - t0 > 60:
                    raise
                time.sleep(0.2)
        yield {**os.environ, **env}
    finally:
        server.terminate()
        server.wait(timeout=20)


def _fs(env):
    import s3fs

    return s3fs.S3FileSystem(
        endpoint_url=env["AWS_ENDPOINT_URL"],
        key="testing",
        secret="testing",
        use_listings_cache=False,
    )


@pytest.fixture
def bucket(s3_env, request) -> str:
    name = f"b-{request.node.name.lower().replace('_', '-')[:40]}-{os.getpid()}"
    _fs(s3_env).mkdir(name)
    return name


@pytest.fixture
def here(s3_env, monkeypatch, cli_run):
    """The pipeline's entry point in this process (``cli_run``), with the same standard AWS
    environment variables."""
    for key, value in s3_env.items():
        if key.startswith("AWS_"):
            monkeypatch.setenv(key, value)
    return cli_run


def values(url: str) -> dict:
    """The cube's values, read by xarray in this process."""
    ds = xr.open_zarr(url).load()
    return {k: ds[k].values.tolist() for k in ds.data_vars}


def run(env, *overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *overrides],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )


def reopen(env, url: str) -> dict:
    """The cube's values, read by plain xarray in a fresh process."""
    code = (
        "import json, sys, xarray as xr; ds = xr.open_zarr(sys.argv[1]); "
        "print(json.dumps({k: ds[k].values.tolist() for k in ds.data_vars}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, url], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def assert_same_values(values: dict, reference: xr.Dataset) -> None:
    assert set(values) == set(reference.data_vars)
    for name, got in values.items():
        np.testing.assert_array_equal(
            np.asarray(got, dtype=reference[name].dtype), reference[name].values, err_msg=name
        )


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> xr.Dataset:
    return serial_reference(tmp_path_factory.mktemp("ref"), *QUICK)


def test_a_sweep_on_s3_is_created_written_by_workers_resumed_and_reopened(
    s3_env, here, bucket, reference, tmp_path
):
    url = f"s3://{bucket}/c.zarr"
    local = [
        *QUICK,
        "cluster=local",
        "cluster.n_workers=2",
        "cluster.dashboard_address=:0",
        f"store={url}",
        f"report_dir={tmp_path / 'report'}",
    ]
    out = here(*local)
    assert out.returncode == 0, out.stderr
    assert "found 0 of 9 blocks done" in out.stdout and "computed 81 runs" in out.stdout
    assert_same_values(reopen(s3_env, url), reference)
    again = here(*local)
    assert again.returncode == 0 and "found 9 of 9 blocks done" in again.stdout, again.stderr
    fs = _fs(s3_env)
    assert not fs.exists(f"{bucket}/c.zarr.lock")  # the lease is given back


def test_a_held_lease_refuses_a_second_driver_and_a_stale_one_is_taken_over(s3_env, here, bucket):
    url = f"s3://{bucket}/c.zarr"
    serial = [*QUICK, "cluster=serial", f"store={url}"]
    fs = _fs(s3_env)
    lock = f"{bucket}/c.zarr.lock"
    fs.pipe_file(
        lock,
        json.dumps(
            {"holder": "pid 4242 on elsewhere since then", "token": "x", "renewed": time.time()}
        ).encode(),
    )
    out = here(*serial)
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
    assert "is in use by another run (pid 4242 on elsewhere since then; its lease" in out.stderr
    assert not fs.exists(f"{bucket}/c.zarr")  # nothing made
    # a killed run's lease: stale once it is older than the lease (shortened to 3 s here)
    short = {**s3_env, "VIBRO_RDO_LEASE_SECONDS": "3"}
    time.sleep(3.5)
    out = run(short, *serial)
    assert out.returncode == 0 and "found 0 of 9 blocks done" in out.stdout, out.stderr
    assert not fs.exists(lock)


def test_two_drivers_at_once_on_one_s3_store(s3_env, here, bucket, reference):
    url = f"s3://{bucket}/c.zarr"
    cmd = [sys.executable, "-m", "pipeline", *QUICK, "cluster=serial", f"store={url}"]
    procs = [
        subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=s3_env)
        for _ in range(2)
    ]
    outs = [(p.communicate(timeout=300)[1], p.returncode) for p in procs]
    for stderr, code in outs:
        assert "Traceback" not in stderr, stderr
        assert code == 0 or (code == 2 and "is in use by another run (pid " in stderr), stderr
    assert any(code == 0 for _, code in outs)
    again = here(*QUICK, "cluster=serial", f"store={url}")
    assert again.returncode == 0 and "found 9 of 9 blocks done" in again.stdout, again.stderr
    assert_same_values(values(url), reference)


def test_a_partial_resume_on_s3_with_many_chunks_per_directory(s3_env, here, bucket, reference):
    """Blocks beside one another in one directory of the object store, some lost: a resume
    lists them, computes the lost ones again and writes them (a listing cached in the
    process must not answer for the new chunks' sizes)."""
    url = f"s3://{bucket}/c.zarr"
    many = [*QUICK, "cluster=serial", "sweep.chunks.sample=1", f"store={url}"]
    assert here(*many).returncode == 0
    fs = _fs(s3_env)
    lost = (
        sorted(fs.find(f"{bucket}/c.zarr/c_i/c"))[5:8]
        + sorted(fs.find(f"{bucket}/c.zarr/pi_imp/c"))[20:22]
    )
    fs.rm(lost)
    out = here(*many)
    assert out.returncode == 0 and "computing again" in out.stdout, out.stderr
    again = here(*many)
    assert again.returncode == 0 and "found 27 of 27 blocks done" in again.stdout, again.stderr
    assert_same_values(values(url), reference)


def test_an_adaptive_driver_that_loses_its_lease_stops_at_its_next_write(s3_env, bucket):
    """The first driver is paused past its lease (3 s here); a second takes the stale lease
    over and runs.  The first, resumed, stops at its next write with one `error:` line,
    and never writes beside the second."""
    import signal

    from test_adaptive_study import SMALL

    url = f"s3://{bucket}/a.zarr"
    short = {**s3_env, "VIBRO_RDO_LEASE_SECONDS": "3"}
    study = [*SMALL, "sweep.select=[kh1_04]", "sweep.max_runs=300", "cluster=serial"]
    argv = [sys.executable, "-m", "pipeline", *study, f"store={url}"]
    first = subprocess.Popen(
        argv, env=short, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        for line in first.stdout:  # mid-study: its first round is stored
            if line.startswith("round 1:"):
                break
        first.send_signal(signal.SIGSTOP)
        time.sleep(4)  # its lease is stale now
        second = run(short, *study, f"store={url}")
        assert second.returncode == 0, second.stderr
    finally:
        first.send_signal(signal.SIGCONT)
    out, err = first.communicate(timeout=300)
    assert first.returncode == 2, out + err
    assert "Traceback" not in err
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    # stopped past its lease: its renewals are overdue, whatever the second did since
    assert len(errors) == 1 and "lease on the store was last renewed" in errors[0], err


def test_an_unreachable_endpoint_or_missing_credentials_is_one_error_line(s3_env, bucket):
    """botocore's errors are not OSErrors: each is one `error:` line naming the store and
    what to set, exit 2, and nothing is written."""
    url = f"s3://{bucket}/d.zarr"
    keys = ("AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY")
    # no credentials file, profile or instance metadata to fall back on (and no network)
    isolated = {
        "AWS_SHARED_CREDENTIALS_FILE": "/nonexistent",
        "AWS_CONFIG_FILE": "/nonexistent",
        "AWS_EC2_METADATA_DISABLED": "true",
    }
    for env, says in [
        (
            {
                **s3_env,
                "AWS_ENDPOINT_URL": f"http://127.0.0.1:{_free_port()}",
                "AWS_MAX_ATTEMPTS": "1",
            },
            "the object store cannot be reached (Could not connect to the endpoint URL",
        ),
        (
            {**{k: v for k, v in s3_env.items() if k not in keys}, **isolated},
            "no credentials for the object store (Unable to locate credentials); set "
            "AWS_ACCESS_KEY_ID",
        ),
    ]:
        out = run(env, *QUICK, "cluster=serial", f"store={url}")
        lines = [ln for ln in out.stderr.splitlines() if ln.strip() and not ln.startswith("[")]
        assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
        assert len(lines) == 1 and lines[0].startswith(f"error: `store` {url!r}: "), out.stderr
        assert says in lines[0]
    assert not _fs(s3_env).ls(bucket)


@pytest.fixture
def short_lease(here, monkeypatch):
    """This process's leases shortened to 3 s (renewed every 0.5 s, overdue past 2 s)."""
    from pipeline.store import lock

    monkeypatch.setattr(lock, "LEASE_SECONDS", 3.0)
    monkeypatch.setattr(lock, "RENEW_SECONDS", 0.5)
    monkeypatch.setattr(lock, "OVERDUE_SECONDS", 2.0)
    return lock


def _holder_token(env, bucket: str, name: str) -> str:
    return json.loads(_fs(env).cat_file(f"{bucket}/{name}.lock"))["token"]


def test_a_renewal_stalled_after_its_write_never_takes_another_runs_lease_back(
    s3_env, bucket, short_lease, monkeypatch
):
    """Run A's renewal stalls between its PUT and what follows it, past its lease; run B
    takes the stale lease over.  A goes on the ETag its own PUT answered, so its next
    renewal is refused and A has lost the store; B's lease is untouched (an ETag read
    after the stall was B's, and A took the lease back and wrote on beside B)."""
    import threading

    import fsspec.asyn

    lock = short_lease
    url = f"s3://{bucket}/a.zarr"
    stalled, resumed = threading.Event(), threading.Event()
    sync = fsspec.asyn.sync

    def stalling(loop, func, *args, **kwargs):
        answer = sync(loop, func, *args, **kwargs)
        if threading.current_thread().name == "store-lease" and not stalled.is_set():
            stalled.set()
            resumed.wait(30)  # A's renewal is stopped here, its PUT done
        return answer

    monkeypatch.setattr(fsspec.asyn, "sync", stalling)
    with lock.lease(url):
        a = _holder_token(s3_env, bucket, "a.zarr")
        assert stalled.wait(10)
        time.sleep(lock.LEASE_SECONDS + 0.5)  # A's lease is stale now
        with pytest.raises(lock.LeaseLost, match="past 2 s of its 3 s"):
            lock.check_lease(url)  # overdue: A stops writing before B can take over
        b_taken, b_done = threading.Event(), threading.Event()

        def run_b():
            with lock.lease(url):
                b_taken.set()
                b_done.wait(30)

        b = threading.Thread(target=run_b, name="run-b")
        b.start()
        assert b_taken.wait(20)
        b_token = _holder_token(s3_env, bucket, "a.zarr")
        assert b_token != a
        resumed.set()  # A's renewals go on, on the ETag of A's own PUT
        time.sleep(4 * lock.RENEW_SECONDS)
        assert _holder_token(s3_env, bucket, "a.zarr") == b_token  # never taken back
        b_done.set()
        b.join(30)
    with pytest.raises(FileNotFoundError):  # B released it; A removed nothing of B's
        _fs(s3_env).cat_file(f"{bucket}/a.zarr.lock")


HOLDER = """
import sys, time, fsspec
from pipeline.store import lock
url, marks = sys.argv[1], sys.argv[2]
fs = fsspec.core.url_to_fs(url)[0]
with lock.lease(url):
    print("held", flush=True)
    for i in range(100000):
        lock.check_lease(url)  # as a driver does before each write
        fs.pipe_file(f"{marks}/{i:06d}", b"x")
        time.sleep(0.05)
"""


def test_a_process_stopped_past_its_lease_writes_nothing_once_resumed(s3_env, bucket, short_lease):
    """A process holding the lease and writing is stopped (SIGSTOP) past its lease; this
    process takes the stale lease over.  Resumed, the first stops at its next write
    (its renewals are overdue) with LeaseLost: at most the write it was stopped in lands
    beside the new holder's."""
    import signal

    lock = short_lease
    url = f"s3://{bucket}/s.zarr"
    marks = f"{bucket}/marks"
    fs = _fs(s3_env)
    env = {**s3_env, "VIBRO_RDO_LEASE_SECONDS": "3"}
    first = subprocess.Popen(
        [sys.executable, "-c", HOLDER, url, f"s3://{marks}"],
        env=env,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        assert first.stdout.readline().strip() == "held"
        time.sleep(0.5)
        first.send_signal(signal.SIGSTOP)
        time.sleep(lock.LEASE_SECONDS + 0.5)  # stale
        with lock.lease(url):
            before = len(fs.ls(marks, refresh=True))
            first.send_signal(signal.SIGCONT)
            _, err = first.communicate(timeout=60)
            after = len(fs.ls(marks, refresh=True))
    finally:
        first.send_signal(signal.SIGCONT)
        first.kill()
        first.wait(timeout=30)
    assert "LeaseLost" in err and "was last renewed" in err, err
    assert before > 0 and after - before <= 1, (before, after)
