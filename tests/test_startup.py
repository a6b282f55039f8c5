"""A cold start: the kernels compiled in the driver while the cluster starts (and said when
that took a while), the workers that did not find the driver's cache named in one line,
and progress lines whose rate leaves the compile out."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
from distributed import Client
from helpers.cluster import free_port, start_scheduler, start_worker, stop_all

import solver
from pipeline import execute, kernels
from pipeline.job import ProgressLog
from solver._cache import CacheUse


def test_the_rate_and_eta_count_from_the_first_runs_done():
    """A 15-s compile, then 100 runs a second: the first line does not guess a rate from
    one task after the compile (it was '5 runs/s, ETA 1414 s'), the next ones leave the
    compile out."""
    lines: list[str] = []
    now = [0.0]
    log = ProgressLog(10_000, clock=lambda: now[0], say=lines.append)
    now[0] = 15.0
    log.update(100)
    assert lines == ["progress: 100/10000 runs (1%), the first after 15 s, ETA not yet known"]
    for _ in range(10):
        now[0] += 1.0
        log.update(100)
    assert lines[1] == "progress: 1100/10000 runs (11%), 100 runs/s, ETA 89 s"


def test_a_part_that_says_its_own_end_gets_no_final_line():
    lines: list[str] = []
    now = [0.0]
    log = ProgressLog(500, clock=lambda: now[0], say=lines.append, final=False)
    for _ in range(5):
        now[0] += 0.2
        log.update(100)
    assert lines == []


def _fake_warm(calls: list[str], compiled: int, seconds: float, directory: str | None):
    def warm(method: str) -> dict:
        calls.append(method)
        return {
            "method": method,
            "seconds": seconds,
            "compiled": compiled,
            "directory": directory,
            "host": "here",
        }

    return warm


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """No kernels loaded or started ahead in this process, and a cache directory of the
    test's own."""
    monkeypatch.setattr(kernels, "_LOADED", set())
    monkeypatch.setattr(kernels, "_AHEAD", {})
    monkeypatch.setattr(solver, "kernel_cache", lambda: CacheUse(str(tmp_path), 0, 0))
    return tmp_path


def _child(code: str) -> list[str]:
    return [sys.executable, "-c", code]


def test_the_compile_started_ahead_is_the_one_waited_for(monkeypatch, fresh):
    said: list[str] = []
    report = {"method": "event", "seconds": 14.2, "compiled": 17, "directory": str(fresh)}
    started = []

    def command(method: str) -> list[str]:
        started.append(method)
        return _child(f"import json; print(json.dumps({report!r}))")

    monkeypatch.setattr(kernels, "_ahead_command", command)
    loads: list[str] = []
    monkeypatch.setattr(kernels, "warm_kernels", _fake_warm(loads, 0, 0.5, str(fresh)))
    kernels.compile_ahead("event")
    kernels.compile_ahead("event")  # a second start is the same compile
    got = kernels.warm_here("event", said.append)
    assert started == ["event"] and loads == ["event"] and got["compiled"] == 17
    assert said == [
        f"kernels: compiled for this machine in 14.7 s, once: later runs load them from {fresh}"
    ]
    assert (fresh / "warmed-event").exists()
    kernels.compile_ahead("event")  # this process has them
    kernels._LOADED.clear()
    kernels.compile_ahead("event")  # the cache has them: they load in half a second here
    assert started == ["event"] and not kernels._AHEAD


def test_a_failed_compile_ahead_leaves_the_compile_to_this_process(monkeypatch, fresh):
    said: list[str] = []
    monkeypatch.setattr(kernels, "_ahead_command", lambda m: _child("raise SystemExit(1)"))
    monkeypatch.setattr(kernels, "warm_kernels", _fake_warm([], 17, 12.0, str(fresh)))
    kernels.compile_ahead("paper_rk4")
    got = kernels.warm_here("paper_rk4", said.append)
    assert got["compiled"] == 17 and len(said) == 1 and "12.0 s" in said[0]


def test_the_compile_ahead_is_not_stopped_by_the_wait_for_it(monkeypatch, fresh):
    """The real process's code up to the solver's import (its guard against an orphaned
    run included), then a compile that takes a while: waiting for it must not end it."""
    guard = kernels._AHEAD_CODE.split("import solver")[0]
    report = {"seconds": 1.0, "compiled": 17, "directory": str(fresh), "file": solver.__file__}
    code = guard + f"import json, time; time.sleep(1.5); print(json.dumps({report!r}))"
    monkeypatch.setattr(kernels, "_ahead_command", lambda m: _child(code))
    ahead = kernels._Ahead("event")
    assert ahead.result() == report


def test_a_run_done_at_its_first_update_says_how_long_it_took():
    lines: list[str] = []
    now = [0.0]
    log = ProgressLog(500, clock=lambda: now[0], say=lines.append)
    now[0] = 3.0
    log.update(500)
    assert lines == ["progress: 500/500 runs (100%) in 3 s"]


def test_a_compile_ahead_whose_driver_is_gone_ends_itself(monkeypatch, fresh):
    """Its stdin closes with the driver (a kill -9 included): it exits, not compiles on."""
    guard = kernels._AHEAD_CODE.split("import solver")[0]
    monkeypatch.setattr(
        kernels, "_ahead_command", lambda m: _child(guard + "import time; time.sleep(120)")
    )
    ahead = kernels._Ahead("event")
    try:
        time.sleep(0.5)
        assert ahead.proc.poll() is None
        ahead.proc.stdin.close()
        assert ahead.proc.wait(timeout=30) == 3
    finally:
        if ahead.proc.poll() is None:
            ahead.proc.kill()


def test_a_driver_whose_workers_run_leaves_cached_kernels_to_them(monkeypatch, fresh):
    """Without ``load`` (the Dask executor) the driver loads nothing the cache holds: after
    the process started ahead filled it, or when a driver marked it before."""
    loads: list[str] = []
    monkeypatch.setattr(kernels, "warm_kernels", _fake_warm(loads, 0, 0.5, str(fresh)))
    report = {"seconds": 11.0, "compiled": 17, "directory": str(fresh), "file": solver.__file__}
    monkeypatch.setattr(
        kernels, "_ahead_command", lambda m: _child(f"import json; print(json.dumps({report!r}))")
    )
    said: list[str] = []
    kernels.compile_ahead("event")
    got = kernels.warm_here("event", said.append, load=False)
    assert loads == [] and got["compiled"] == 17 and len(said) == 1
    assert (fresh / "warmed-event").exists()
    got = kernels.warm_here("event", said.append, load=False)  # marked: nothing to do
    assert loads == [] and got["compiled"] == 0 and len(said) == 1
    (fresh / "warmed-event").write_text("{}")  # the sources touched since (numba would
    kernels.warm_here("event", said.append, load=False)  # recompile): compiled here, so
    assert loads == ["event"]  # that no two workers compile at once
    (fresh / "warmed-event").unlink()  # no marker: the same
    kernels._LOADED.clear()
    kernels.warm_here("event", said.append, load=False)
    assert loads == ["event", "event"]


def test_no_compile_ahead_without_a_cache(monkeypatch, fresh):
    """No writable cache location: what a process of its own compiled would be lost."""
    monkeypatch.setattr(solver, "kernel_cache", lambda: CacheUse(None, 0, 0))
    kernels.compile_ahead("event")
    assert not kernels._AHEAD


def test_kernels_loaded_from_the_cache_are_not_said(monkeypatch, fresh):
    said: list[str] = []
    monkeypatch.setattr(kernels, "warm_kernels", _fake_warm([], 0, 0.6, str(fresh)))
    kernels.warm_here("event", said.append)
    monkeypatch.setattr(kernels, "warm_kernels", _fake_warm([], 17, 14.0, None))
    kernels.warm_here("event", said.append)
    assert said == [
        "kernels: compiled for this machine in 14.0 s, and again in every run: no cache "
        "location is writable (set NUMBA_CACHE_DIR)"
    ]


def test_a_cold_cache_compiles_once_and_says_so(tmp_path):
    """The CLI on an empty NUMBA_CACHE_DIR: the kernels compiled ahead by a process of
    their own, said, and marked in the cache; the next run loads them and says nothing.
    The paper's scheme, the quickest to compile, stands for any method."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    run = [sys.executable, "-m", "pipeline", "sweep=smoke", "sweep.samples=2", "solver.T=0.1"]
    run += ["solver.method=paper_rk4", "cluster=serial", "report=false", "progress=false"]
    first = subprocess.run(
        [*run, f"store={tmp_path / 'a.zarr'}"], env=env, capture_output=True, text=True
    )
    assert first.returncode == 0, first.stderr
    said = [s for s in first.stdout.splitlines() if s.startswith("kernels: ")]
    assert len(said) == 1 and "compiled for this machine in " in said[0], first.stdout
    assert list((tmp_path / "numba").glob("solver-*/warmed-paper_rk4"))
    second = subprocess.run(
        [*run, f"store={tmp_path / 'b.zarr'}"], env=env, capture_output=True, text=True
    )
    assert second.returncode == 0, second.stderr
    assert "kernels: " not in second.stdout


def test_the_workers_that_compiled_for_themselves_are_named():
    driver = {"directory": "/home/u/.cache/numba/solver-ab", "compiled": 17}
    shared = {"w1": {"compiled": 0, "host": "n1"}, "w2": {"compiled": 0, "host": "n2"}}
    assert kernels.cache_not_shared(driver, shared) is None
    apart = {**shared, "w3": {"compiled": 17, "host": "n3"}, "w4": OSError("lost")}
    assert kernels.cache_not_shared(driver, apart) == (
        "kernels: 1 of 4 workers (on n3) compiled them again, as they do not see the cache "
        "at /home/u/.cache/numba/solver-ab: set NUMBA_CACHE_DIR to a directory every node "
        "shares (docs/OPERATIONS.md)"
    )


def test_this_process_reports_its_kernel_cache():
    kernels.warm_kernels("event")  # compiled by the session, so loaded or already here
    use = solver.kernel_cache()
    assert use.directory is not None and use.compiled + use.loaded >= 1
    again = kernels.warm_kernels("event")
    assert again["compiled"] == 0 and again["directory"] == use.directory


def test_a_worker_without_the_drivers_cache_is_said(tmp_path):
    """A real `dask worker` whose NUMBA_CACHE_DIR is its own (as on a node that does not
    share the driver's home) compiles the kernels itself, and the driver says so in one
    line; the paper's scheme, the quickest to compile, stands for any method."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    own = {**env, "NUMBA_CACHE_DIR": str(tmp_path / "node-local")}
    procs = [start_scheduler(port, env), start_worker(address, own)]
    try:
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(1, timeout=120)
            said: list[str] = []
            execute.DaskExecutor(client, say=said.append).warm("paper_rk4")
            apart = [s for s in said if "do not see the cache" in s]
            assert len(apart) == 1 and "1 of 1 workers (on " in apart[0], said
            assert "NUMBA_CACHE_DIR" in apart[0]
            said.clear()  # the worker has them now: a second executor says nothing of it
            execute.DaskExecutor(client, say=said.append).warm("paper_rk4")
            assert not [s for s in said if "do not see the cache" in s], said
    finally:
        stop_all(procs)
