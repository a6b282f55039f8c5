"""The SLURM path against a real single-node SLURM (tests/helpers/slurm.py): `dask-worker`
jobs submitted with `sbatch`, one lost to `scancel`, workers that leave before their
walltime and are replaced, and the cube identical to the serial one each time.

Where the machine cannot run SLURM (no root, no packages) these tests skip, unless
``VIBRO_RDO_REQUIRE_SLURM=1`` (as `.ci/run` sets), where that is a failure."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import xarray as xr
from helpers.configs import make
from helpers.runs import assert_same_cube, scaled, sigint_as_at_a_terminal, wait_for_blocks
from helpers.slurm import PARTITION, LocalSlurm, Unavailable

from pipeline import store
from pipeline.execute import open_executor
from pipeline.kernels import warm_kernels
from pipeline.studies import make_plan
from pipeline.studies.blocks import execute

pytestmark = pytest.mark.slurm

# 2 single-core jobs on the 2-CPU node; loopback only; SLURM's own queue
ON_SLURM = [
    "cluster=slurm",
    "cluster.queue=debug",
    "cluster.n_workers=2",
    "cluster.memory=1GB",
    "cluster.interface=lo",
    "progress=false",
]
# 1,629 runs over 2 s of motion, in 279 blocks: long enough on two workers to lose one
# mid-study, and for workers to leave at their lifetime and be replaced before it ends.  A
# worker leaves 10 +/- 2 s after it starts, its job ends some 3 s later, and the driver
# looks every 2 s: the study must last well over 17 s past its first blocks.  Over 1.5 s of
# motion it took 13 s on two workers of an idle machine (their jobs start within a second
# here), and the first departure was seen under a second before its end.  Its serial
# reference (20-odd s) is made while the tests before it run.
STUDY = [
    "sweep=smoke",
    "sweep.samples=90",
    "sweep.chunks.sample=6",
    "sweep.chunks.gap=1",
    "solver=paper_rk4",
    "solver.T=2.0",
    "report=false",
]
STUDY_BLOCKS = 279
# 657 runs over 1.5 s of motion, in 117 blocks, for the study stopped after its first blocks
# and resumed: its serial reference, and what the resumed run computes, take seconds
SMALL_STUDY = [
    "sweep=smoke",
    "sweep.samples=36",
    "sweep.chunks.sample=6",
    "sweep.chunks.gap=1",
    "solver=paper_rk4",
    "solver.T=1.5",
    "report=false",
]
SMALL_BLOCKS = 117
SMOKE = ["sweep=smoke", "report=false"]


def local_slurm(root) -> LocalSlurm:
    """A started single-node SLURM, or the test skipped (failed under
    VIBRO_RDO_REQUIRE_SLURM=1) where none can run."""
    try:
        return LocalSlurm(root).start()
    except Unavailable as exc:
        if os.environ.get("VIBRO_RDO_REQUIRE_SLURM") == "1":
            pytest.fail(f"VIBRO_RDO_REQUIRE_SLURM=1, but no local SLURM: {exc}")
        pytest.skip(f"no local SLURM: {exc}")


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    cluster = local_slurm(tmp_path_factory.mktemp("slurm"))
    try:
        yield cluster
    finally:
        cluster.stop()


@pytest.fixture(autouse=True)
def empty_queue(request):
    """Each test starts with an empty queue, however the one before it ended: its jobs are
    cancelled, and waited for."""
    yield
    if "slurm" not in request.fixturenames:
        return
    cluster = request.getfixturevalue("slurm")
    cluster.run("scancel", "--full", f"--partition={PARTITION}", check=False)
    no_job_left(cluster, timeout=scaled(60))


# The serial cubes the SLURM ones are compared with, by the fixture that names them, in the
# order the module's tests first ask for them.
REFERENCES = {"smoke_reference": SMOKE, "small_reference": SMALL_STUDY, "study_reference": STUDY}

# What the process that makes them runs: the kernels compiled (or loaded) as conftest makes
# them, under its lock (numba's cache is not safe against two processes compiling at once),
# then each serial run, with its exit code written beside its store once it is done.
_SERIAL_RUNS = """
from pathlib import Path
from helpers.kernels import compile_kernels, one_compiler
from helpers.configs import make
from pipeline import cli
with one_compiler():
    compile_kernels()
for root, overrides in {runs!r}:
    cfg = make(*overrides, "cluster=serial", f"store={{root}}/reference.zarr", "progress=false")
    code = cli.run(cfg)
    Path(root, "exit.part").write_text(str(code))
    Path(root, "exit.part").rename(Path(root, "exit"))
"""


@pytest.fixture(scope="module")
def serial_runs(request, tmp_path_factory):
    """The serial references this module's selected tests ask for, made one after the
    other by a process of their own from the first test that asks for one, while the tests
    go on: their SLURM jobs mostly leave the CPU idle as they start and stop, and the half
    minute of serial runs was otherwise waited for, test by test."""
    asked = {
        name
        for item in request.session.items
        if getattr(item, "module", None) is request.module
        for name in item.fixturenames
    }
    roots = {name: tmp_path_factory.mktemp(name) for name in REFERENCES if name in asked}
    runs = [(str(root), REFERENCES[name]) for name, root in roots.items()]
    where = tmp_path_factory.mktemp("serial")
    tests = str(Path(__file__).resolve().parent)  # conftest and test_config
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([tests, os.environ.get("PYTHONPATH", "")])}
    with open(where / "log", "w") as log:
        proc = subprocess.Popen(
            [sys.executable, "-c", _SERIAL_RUNS.format(runs=runs)],
            cwd=where,
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    try:
        yield roots, proc, where / "log"
    finally:
        if proc.poll() is None:  # a test failed before it asked for its reference
            proc.kill()
        proc.wait()


class Reference:
    """The serial cube of ``REFERENCES[name]``, when called: once its run is done, read
    without dask (a third of the time), once."""

    def __init__(self, serial_runs, name: str):
        self.roots, self.proc, self.log = serial_runs
        self.name = name
        self._lock = threading.Lock()
        self._cube: xr.Dataset | None = None

    def __call__(self) -> xr.Dataset:
        with self._lock:
            if self._cube is None:
                self._cube = self._read()
            return self._cube

    def meanwhile(self) -> None:
        """Read it in a thread of its own, while the test waits for its driver."""
        threading.Thread(target=self, name=self.name, daemon=True).start()

    def _read(self) -> xr.Dataset:
        root = self.roots[self.name]
        done, deadline = root / "exit", time.monotonic() + scaled(600)
        while not done.exists() and self.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        ok = done.exists() and done.read_text() == "0"
        assert ok, f"no serial {self.name}:\n{self.log.read_text()}"
        return xr.open_zarr(root / "reference.zarr", consolidated=False, chunks=None).load()


@pytest.fixture(scope="module")
def smoke_reference(serial_runs):
    return Reference(serial_runs, "smoke_reference")


@pytest.fixture(scope="module")
def small_reference(serial_runs):
    return Reference(serial_runs, "small_reference")


@pytest.fixture(scope="module")
def study_reference(serial_runs):
    return Reference(serial_runs, "study_reference")


def start(slurm, tmp_path, *overrides: str, env: dict | None = None) -> subprocess.Popen:
    """`python -m pipeline` on the SLURM cluster, from tmp_path (the jobs' output files)."""
    argv = [
        sys.executable,
        "-m",
        "pipeline",
        *ON_SLURM,
        *overrides,
        f"store={tmp_path / 'cube.zarr'}",
    ]
    return subprocess.Popen(
        argv,
        cwd=tmp_path,
        env={**slurm.env, **(env or {})},
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def finished(proc: subprocess.Popen, timeout: float = 300) -> tuple[str, str, int]:
    try:
        out, err = proc.communicate(timeout=scaled(timeout))
    except subprocess.TimeoutExpired:  # the guard of conftest ends its tree
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"the driver did not end within {scaled(timeout):.0f} s:\n{out}\n{err}")
    return out, err, proc.returncode


def pipeline(slurm, tmp_path, *overrides: str, env: dict | None = None) -> tuple[str, str, int]:
    return finished(start(slurm, tmp_path, *overrides, env=env))


@pytest.fixture
def here(cli_run, monkeypatch, tmp_path):
    """The driver run in this process, on the cluster (conftest's cli_run: no Python to
    start and no modules to import, seconds a run), from tmp_path (the jobs' output files),
    with ``env`` set: (stdout, stderr, exit code).  For the runs nothing has to stop or
    interrupt; the others are `python -m pipeline`."""
    monkeypatch.chdir(tmp_path)

    def go(*overrides: str, env: dict | None = None) -> tuple[str, str, int]:
        for key, value in (env or {}).items():
            monkeypatch.setenv(key, value)
        done = cli_run(*overrides, f"store={tmp_path / 'cube.zarr'}")
        return done.stdout, done.stderr, done.returncode

    return go


def cube(tmp_path) -> xr.Dataset:
    return xr.open_zarr(tmp_path / "cube.zarr", consolidated=False, chunks=None).load()


def no_job_left(slurm, timeout: float = 30) -> None:
    """The driver's exit cancels its jobs: none is left running or pending."""
    t0 = time.monotonic()
    while any(s in ("RUNNING", "PENDING", "COMPLETING") for s in slurm.jobs().values()):
        assert time.monotonic() - t0 < scaled(timeout), slurm.jobs()
        time.sleep(0.2)


def test_a_smoke_sweep_on_slurm_jobs_is_the_serial_cube(slurm, tmp_path, smoke_reference):
    """Over TLS, with certificates made for the run: the workers' jobs read theirs from
    cluster.tls_dir, which holds none once the run is over (every other test here runs
    over TCP, the default).  `python -m pipeline`: the certificates go as its process
    ends, so a driver run in this process would leave them there."""
    certs = tmp_path / "tls"
    out, err, code = pipeline(
        slurm, tmp_path, *SMOKE, "cluster.tls=true", f"cluster.tls_dir={certs}"
    )
    assert code == 0, out + err
    assert_same_cube(smoke_reference(), cube(tmp_path))
    logs = "".join(p.read_text() for p in tmp_path.glob("slurm-*.out"))
    assert re.search(r"Start worker at:\s+tls://", logs), logs
    assert certs.is_dir() and not any(certs.iterdir())
    lines = out.splitlines()
    # it waits for a first worker before it says how many it has
    wait = next(i for i, ln in enumerate(lines) if ln.startswith("dask: waiting up to 60 s"))
    said = re.compile(
        r"dask: [12] workers? so far, of 2 SLURM jobs kept queued or running, "
        r"dashboard http://127\.0\.0\.1:\d+/status"
    )
    count = next(i for i, ln in enumerate(lines) if said.fullmatch(ln))
    assert wait < count
    assert "dask: 0 workers" not in out
    no_job_left(slurm)


def _cancel_own_job_while_loading(victim: str):
    """A kernel loader under which the worker at ``victim`` has its job cancelled
    (`scancel`) as it loads the kernels: a job lost during the warm-up broadcast."""

    def load(method: str, dask_worker=None) -> str:  # client.run passes the worker
        if dask_worker.address == victim:
            subprocess.run(["scancel", os.environ["SLURM_JOB_ID"]], check=True, timeout=60)
            time.sleep(60)  # SLURM ends the job meanwhile
        return warm_kernels(method)

    return load


def test_a_worker_job_cancelled_while_the_kernels_load(
    slurm, tmp_path, monkeypatch, smoke_reference
):
    """The driver goes on with the workers it has, and with the job put in its place.

    The keeper says the job ended in the state squeue gave it at its look (every 2 s):
    CANCELLED, or COMPLETING while SLURM still ends the job's processes (a few tenths of a
    second, longer on a loaded machine); or, had it not looked for distributed's
    lost-worker-timeout (15 s), distributed closes the job and the keeper replaces it as
    such.  Whichever it says, SLURM has a third job: the one put in its place."""
    for key, value in slurm.env.items():
        monkeypatch.setenv(key, value)
    monkeypatch.chdir(tmp_path)  # the jobs' output files
    url = str(tmp_path / "cube.zarr")
    cfg = make(*SMOKE, *ON_SLURM, f"store={url}")
    plan = make_plan(cfg.sweep)
    said: list[str] = []
    before = set(slurm.jobs())
    with open_executor(cfg.cluster, announce=said.append) as executor:
        victim = sorted(executor.client.scheduler_info()["workers"])[0]
        job = executor.client.run(lambda: os.environ["SLURM_JOB_ID"], workers=[victim])[victim]
        replaced = re.compile(
            rf"dask: worker job {job} ended \((CANCELLED|COMPLETING)\); submitting another"
            r"|dask: a worker job was closed after its worker was lost; submitting another"
        )
        executor.loader = _cancel_own_job_while_loading(victim)
        opened = store.open_for_run(url, plan, cfg)
        tally = execute(executor, opened.target, plan, list(plan.blocks), cfg)
        # the study may end before the keeper's next look at the queue: the cancelled job
        # is replaced all the same
        deadline = time.monotonic() + scaled(30)
        while not any(replaced.fullmatch(s) for s in said) and time.monotonic() < deadline:
            time.sleep(0.2)
    assert not tally.errors and tally.runs == plan.n_runs
    assert any(f"worker {victim} was lost while it loaded the kernels" in s for s in said), said
    assert any(replaced.fullmatch(s) for s in said), said
    assert_same_cube(smoke_reference(), cube(tmp_path))
    no_job_left(slurm)
    states = {j: s for j, s in slurm.jobs().items() if j not in before}
    assert job in states and len(states) == 3, states  # the two asked for, and the new one


def test_ctrl_c_on_slurm_keeps_what_is_done_cancels_the_jobs_and_exits_130(slurm, tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "pipeline", *ON_SLURM, *STUDY, f"store={tmp_path / 'cube.zarr'}"],
        cwd=tmp_path,
        env=slurm.env,
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=sigint_as_at_a_terminal,
    )
    wait_for_blocks(str(tmp_path / "cube.zarr"), 5)
    proc.send_signal(signal.SIGINT)
    out, err, code = finished(proc)
    assert code == 130, out + err  # dask-jobqueue's import made it exit 0, quietly
    said = re.search(rf"interrupted: (\d+) of {STUDY_BLOCKS} blocks are in", err + out)
    assert said and int(said.group(1)) >= 5, out + err
    no_job_left(slurm)


def test_a_killed_driver_s_jobs_stop_and_the_same_command_resumes(slurm, tmp_path, small_reference):
    # the driver's allocation ends under it: its worker jobs find no scheduler and stop by
    # themselves (dask-jobqueue's --death-timeout, 60 s by default, 10 s here)
    short = {"DASK_JOBQUEUE__SLURM__DEATH_TIMEOUT": "10"}
    proc = start(slurm, tmp_path, *SMALL_STUDY, env=short)
    url = str(tmp_path / "cube.zarr")
    wait_for_blocks(url, 5)
    proc.kill()
    proc.wait()
    kept = int(store.done_flags(url).sum())
    assert 5 <= kept < SMALL_BLOCKS
    small_reference.meanwhile()
    no_job_left(slurm, timeout=60)
    out, err, code = pipeline(slurm, tmp_path, *SMALL_STUDY)
    assert code == 0, out + err
    found = re.search(rf"found (\d+) of {SMALL_BLOCKS} blocks done", out)
    assert found and int(found.group(1)) >= kept, out
    assert_same_cube(small_reference(), cube(tmp_path))
    no_job_left(slurm)


def test_worker_jobs_that_end_mid_study_are_replaced_and_the_cube_is_the_serial_one(
    slurm, tmp_path, study_reference
):
    """Both ways a worker job ends under a study, in one study: one job cancelled
    (`scancel`) as the study starts, and workers that leave at their lifetime, 10 +/- 2 s
    after they start, between tasks, so that their jobs end well before the 30-s walltime
    (on the loaded 2-core machine, a job's start and close added 8 s or more to a 12-s
    lifetime).  The driver puts a new job in the place of each, and the cube is the serial
    one."""
    before = set(slurm.jobs())
    proc = start(slurm, tmp_path, *STUDY, "cluster.walltime=0:30", "cluster.lifetime=0:10")
    url = str(tmp_path / "cube.zarr")
    wait_for_blocks(url, 5)
    victim = slurm.running()[0]
    slurm.run("scancel", victim)
    at_cancel = int(store.done_flags(url).sum())
    study_reference.meanwhile()
    out, err, code = finished(proc)
    assert code == 0, out + err
    assert at_cancel < STUDY_BLOCKS  # it really was mid-study
    assert_same_cube(study_reference(), cube(tmp_path))
    ended = dict(re.findall(r"dask: worker job (\d+) ended \((\w+)\); submitting another", out))
    # the driver may see a job while SLURM is still closing it (COMPLETING): the final
    # states are read once the queue has settled
    assert ended.get(victim) in ("CANCELLED", "COMPLETING"), out + err
    left = {j: s for j, s in ended.items() if j != victim}
    assert left and set(left.values()) <= {"COMPLETED", "COMPLETING"}, out + err
    no_job_left(slurm)
    states = {j: s for j, s in slurm.jobs().items() if j not in before}
    assert len(states) == 2 + len(ended)  # each job that ended had another in its place
    assert states[victim] == "CANCELLED"
    assert {states[j] for j in left} == {"COMPLETED"}  # each worker left, none was killed
    ran = slurm.elapsed()
    assert all(ran[j] < 30 for j in left), ran  # and each left before its walltime


def test_a_job_the_queue_refuses_is_a_clear_error_and_no_store(slurm, tmp_path, here):
    out, err, code = here(*ON_SLURM, *SMOKE, "cluster.queue=nosuch", env=slurm.env)
    assert code != 0
    assert "SLURM refuses the worker jobs (sbatch: error:" in err
    assert "invalid partition" in (err + out).lower()
    assert "Traceback" not in err
    assert not (tmp_path / "cube.zarr").exists()
    no_job_left(slurm)


def test_jobs_that_end_before_their_worker_joins_are_a_clear_error(slurm, tmp_path, here):
    # SLURM cannot open the jobs' output file, so every job fails as it starts
    out, err, code = here(
        *ON_SLURM,
        *SMOKE,
        'cluster.job_extra_directives=["--output=/nonexistent/x.out"]',
        env=slurm.env,
    )
    assert code != 0
    said = re.search(
        r"error: (\d) SLURM worker jobs in a row ended before their Dask worker "
        r"joined \(jobs ([\d, ]+)\)",
        err,
    )
    assert said and int(said.group(1)) >= 3, err  # 3, or 4 when the last two end together
    failed = re.findall(r"dask: worker job (\d+) ended \(FAILED\)", out)
    assert said.group(2) == ", ".join(failed), out
    assert not (tmp_path / "cube.zarr").exists()
    no_job_left(slurm)


def test_without_slurms_commands_on_path_the_error_says_so(tmp_path, here):
    path = {"PATH": os.path.dirname(sys.executable)}  # the venv's, no sbatch
    out, err, code = here(*SMOKE, *ON_SLURM, env=path)
    assert code == 2, out + err
    assert "cluster=slurm needs SLURM's commands, and sbatch, squeue, scancel is not on PATH" in err
    assert "Traceback" not in err
    assert not (tmp_path / "cube.zarr").exists()


def test_a_queue_that_takes_fewer_jobs_than_asked_runs_on_those_it_took(
    slurm, tmp_path, smoke_reference, here
):
    # an sbatch that takes one job and refuses the next, as a per-user submit limit does
    shim = tmp_path / "bin"
    shim.mkdir()
    (shim / "sbatch").write_text(f"""#!/bin/bash
for a in "$@"; do [ "$a" = --test-only ] && exec {shutil.which("sbatch")} "$@"; done
exec 9>"{shim}/lock"; flock 9
n=$(cat "{shim}/count" 2>/dev/null || echo 0); echo $((n + 1)) > "{shim}/count"
if [ "$n" -ge 1 ]; then
  echo "sbatch: error: Batch job submission failed: Job violates accounting/QOS policy" >&2
  exit 1
fi
exec {shutil.which("sbatch")} "$@"
""")
    (shim / "sbatch").chmod(0o755)
    path = {"PATH": f"{shim}:{os.environ['PATH']}"}
    out, err, code = here(*ON_SLURM, *SMOKE, env={**slurm.env, **path})
    assert code == 0, out + err
    assert (
        "dask: sbatch refused 1 of the 2 SLURM worker jobs (sbatch: error: Batch job "
        "submission failed: Job violates accounting/QOS policy); going on with 1"
    ) in out
    assert re.search(r"dask: 1 worker so far, of 1 SLURM jobs", out), out
    assert "Traceback" not in err, err
    assert_same_cube(smoke_reference(), cube(tmp_path))
    no_job_left(slurm)


def test_an_interface_this_host_lacks_is_named(here):
    out, err, code = here(
        *SMOKE, "cluster=slurm", "cluster.interface=nosuch0", "cluster.dry_run=true"
    )
    assert code == 2, out + err
    assert (
        "`cluster.interface` 'nosuch0' is not a network interface of this host (it has " in err
        and "lo" in err
    )
    assert "Traceback" not in err


def test_a_driver_whose_slurm_controller_goes_away_stops_with_one_error_line(tmp_path):
    """slurmctld killed mid-study (a cluster of its own, so that the others' goes on): the
    driver stops within `cluster.worker_timeout` of its last look at the queue, with one
    `error:` line, and keeps what is done."""
    own = local_slurm(tmp_path / "slurm")
    try:
        # one worker: the study outlasts the driver's 10 s without the controller
        proc = start(own, tmp_path, *STUDY, "cluster.worker_timeout=10", "cluster.n_workers=1")
        url = str(tmp_path / "cube.zarr")
        wait_for_blocks(url, 5)
        controller = next(p for p in own.procs if p.args[0] == "slurmctld")
        controller.kill()
        controller.wait()
        t0 = time.monotonic()
        out, err, code = finished(proc, timeout=180)
        took = time.monotonic() - t0
    finally:
        own.stop()
    assert code == 2, out + err
    errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, err
    assert "the SLURM jobs could not be looked at for 10 s" in errors[0], err
    assert "is the SLURM controller up" in errors[0] and "What is done is kept" in errors[0]
    assert "Traceback" not in err
    # its 10 s (a look is given what is left of them), and the shutdown, whose scancel
    # retries the controller for MessageTimeout (5 s here) before it gives up
    assert took < scaled(45), took
    kept = int(store.done_flags(url).sum())
    assert 5 <= kept < STUDY_BLOCKS
