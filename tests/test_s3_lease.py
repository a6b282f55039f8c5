"""One driver per store on S3, against a real S3 API: moto's server on loopback
(``helpers.s3``).  The lease beside a store: held, stale and taken over, two drivers at
once, a driver paused past its lease, a renewal stalled after its PUT, a process stopped
while it writes; the drivers run in processes of their own where a pause or two at once is
the point."""

# ruff: noqa: F811 - the fixtures of helpers.s3, imported, are the tests' arguments
from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from helpers.runs import QUICK
from helpers.s3 import (  # noqa: F401 - fixtures
    assert_same_values,
    bucket,
    here,
    reference,
    reopen,
    run,
    s3_env,
    s3fs_of,
    values,
)

pytest.importorskip("s3fs")
pytest.importorskip("moto")


def test_a_held_lease_refuses_a_second_driver_and_a_stale_one_is_taken_over(s3_env, here, bucket):
    url = f"s3://{bucket}/c.zarr"
    serial = [*QUICK, "cluster=serial", f"store={url}"]
    fs = s3fs_of(s3_env)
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


def test_an_adaptive_driver_that_loses_its_lease_stops_at_its_next_write(s3_env, bucket):
    """The first driver is paused past its lease (3 s here); a second takes the stale lease
    over and runs.  The first, resumed, stops at its next write with one `error:` line,
    and never writes beside the second."""
    import signal

    from helpers.adaptive import SMALL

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


@pytest.fixture
def short_lease(here, monkeypatch):
    """This process's leases shortened to 3 s (renewed every 0.5 s, overdue past 2 s)."""
    from pipeline.store import lock

    monkeypatch.setattr(lock, "LEASE_SECONDS", 3.0)
    monkeypatch.setattr(lock, "RENEW_SECONDS", 0.5)
    monkeypatch.setattr(lock, "OVERDUE_SECONDS", 2.0)
    return lock


def _holder_token(env, bucket: str, name: str) -> str:
    return json.loads(s3fs_of(env).cat_file(f"{bucket}/{name}.lock"))["token"]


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
        s3fs_of(s3_env).cat_file(f"{bucket}/a.zarr.lock")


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
    fs = s3fs_of(s3_env)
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
