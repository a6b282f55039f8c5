"""The adaptive study on the real model (docs/ADAPTIVE.md): its runs the grid plan's for the
same seed, a driver killed or stopped at any write that resumes to the same answer bit for
bit, its store refused, damaged, held or made anew, its report, and plain xarray in a
fresh process."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import zarr
from helpers.adaptive import SMALL, adaptive_optimum, plan_inputs, rounds_stored
from helpers.configs import make
from helpers.runs import assert_same_cube, sigint_as_at_a_terminal, unsealed_root

from pipeline import cli
from pipeline.config import ConfigError
from pipeline.studies.adaptive.cube import AdaptiveCube, data_of
from pipeline.studies.adaptive.lattice import make_lattice


@pytest.fixture(scope="module")
def small_store(tmp_path_factory) -> str:
    """The small study, run once for the module; its store is only read."""
    url = str(tmp_path_factory.mktemp("ref") / "ref.zarr")
    assert cli.run(make(*SMALL, "cluster=serial", f"store={url}")) == 0
    return url


@pytest.fixture(scope="module")
def small_reference(small_store):
    """The small study's answer and cube, undisturbed."""
    return adaptive_optimum(small_store), xr.open_zarr(small_store).load()


@pytest.fixture
def finished(small_store, tmp_path) -> Path:
    """A copy of the finished small study's store, for a test to change."""
    url = tmp_path / "a.zarr"
    shutil.copytree(small_store, url)
    return url


def test_a_driver_killed_mid_round_resumes_to_the_same_answer_bit_for_bit(
    tmp_path, small_reference, cli_run
):
    url = str(tmp_path / "killed.zarr")
    args = [*SMALL, "cluster=serial", f"store={url}"]
    driver = subprocess.Popen(
        [sys.executable, "-m", "pipeline", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        t0 = time.time()
        while rounds_stored(url) < 3 and time.time() - t0 < 120:
            time.sleep(0.01)
    finally:
        driver.send_signal(signal.SIGKILL)
        driver.wait(timeout=30)
    assert "optimum" not in zarr.open_group(url, mode="r").attrs  # it was killed midway
    out = cli_run(*args)  # the same command
    assert out.returncode == 0, out.stderr
    assert "(resumed)" in out.stdout
    ref_optimum, ref = small_reference
    assert adaptive_optimum(url) == ref_optimum
    assert_same_cube(ref, xr.open_zarr(url).load())


def test_plain_xarray_in_a_fresh_process_reads_the_adaptive_cube(small_store, tmp_path):
    url = small_store
    code = (
        "import json, sys, xarray as xr\n"
        "ds = xr.open_zarr(sys.argv[1])\n"
        "o = json.loads(ds.attrs['optimum'])\n"
        "print(sorted(ds.dims), sorted(o), ds['stiffness_ratio'].dims, int((ds.status >= 0).sum()))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, url], capture_output=True, text=True, check=True, cwd=tmp_path
    )
    assert "['case', 'design', 'round', 'sample']" in out.stdout
    assert "['deterministic', 'kh1_04']" in out.stdout and "('design',)" in out.stdout
    o = adaptive_optimum(url)
    ds = xr.open_zarr(url)
    assert int((ds.status >= 0).sum()) == sum(v["runs"] for v in o.values())
    for v in o.values():
        assert set(v) >= {
            "stiffness_ratio",
            "gap",
            "J",
            "J_ci",
            "E_pi_elec",
            "pcs",
            "runs",
            "indifference",
            "survivors",
        }
        assert v["runs"] <= 1200


@pytest.mark.parametrize(
    "override, message",
    [
        ("sweep.pcs=1.5", "`sweep.pcs` must be a probability > 0.5 and < 1; got 1.5"),
        ("sweep.max_runs=50", "`sweep.max_runs` must be >= the screening's first 72 runs"),
        ("sweep.indifference=0", "`sweep.indifference` must be finite and > 0 W; got 0.0"),
        ("sweep.refine_levels=9", "`sweep.refine_levels` must be an integer from 0 to 6"),
        ("+sweep.box.gap=[0.007,0.02]", "`sweep.box.gap` must be a box around the starting"),
        ("sweep.growth=1e308", "`sweep.growth` must be <= 10"),
        ("sweep.common_random_numbers=false", "`sweep.common_random_numbers` must be true"),
    ],
)
def test_bad_adaptive_settings_fail_clearly_before_any_store(tmp_path, override, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("(", r"\(")):
        make(*SMALL, override, f"store={tmp_path / 'x.zarr'}")
    assert not (tmp_path / "x.zarr").exists()


def _run(*args: str) -> subprocess.CompletedProcess:
    """The small study in a process of its own (beside a holder of its store's lock)."""
    return subprocess.run(
        [sys.executable, "-m", "pipeline", *SMALL, "cluster=serial", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture
def run(cli_run):
    """The small study through the pipeline's entry point in this process, whose kernels
    are loaded already: a CompletedProcess-like result."""
    return lambda *args: cli_run(*SMALL, "cluster=serial", *args)


def test_a_finished_study_is_not_recomputed_and_a_lost_chunk_is(run, cli_run, finished):
    url = finished
    before = xr.open_zarr(url).load()
    again = cli_run(*SMALL, "cluster=local", "cluster.n_workers=1", f"store={url}")
    assert again.returncode == 0 and "(resumed)" in again.stdout
    assert "computed" not in again.stdout  # every run is in the store
    assert "dask:" not in again.stdout + again.stderr  # so no cluster is started
    chunk = url / "pi_imp" / "c" / "1" / "0" / "0"
    chunk.unlink()  # a lost chunk: its runs read back as NaN with status OK
    out = run(f"store={url}")
    assert out.returncode == 0 and "round 1: computed" in out.stdout
    after = xr.open_zarr(url).load()
    assert_same_cube(before, after)
    assert json.loads(after.attrs["optimum"]) == json.loads(before.attrs["optimum"])


def test_a_second_driver_on_the_same_store_is_refused_and_the_first_finishes(
    small_reference, tmp_path
):
    url = tmp_path / "a.zarr"
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "pipeline", *SMALL, "cluster=serial", f"store={url}"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(3)
    ]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    codes = sorted(code for code, _ in results)
    assert codes[0] == 0, results
    for code, err in results:
        if code:
            assert code == 2 and "is in use by another run (pid " in err, err
    assert adaptive_optimum(str(url)) == small_reference[0]


def test_a_study_where_no_design_is_feasible_says_so(run, tmp_path):
    out = run("sweep.c_elec=0.5", f"store={tmp_path / 'a.zarr'}")
    assert out.returncode == 0, out.stderr
    assert "deterministic: no design is feasible" in out.stdout
    assert "kh1_04: no design is feasible" in out.stdout
    o = adaptive_optimum(str(tmp_path / "a.zarr"))
    assert o["kh1_04"]["J"] is None and o["kh1_04"]["outcome"] == "none feasible"


def test_ctrl_c_keeps_the_runs_and_exits_130(run, tmp_path):
    url = tmp_path / "a.zarr"
    p = subprocess.Popen(
        [sys.executable, "-m", "pipeline", *SMALL, "cluster=serial", f"store={url}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=sigint_as_at_a_terminal,
    )
    t0 = time.time()
    while rounds_stored(str(url)) < 2 and time.time() - t0 < 120:
        time.sleep(0.01)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "interrupted: the runs computed so far are in" in err
    out = run(f"store={url}")
    assert out.returncode == 0 and "(resumed)" in out.stdout


def test_the_report_of_an_adaptive_cube_has_its_answer_map_and_rounds(run, finished, tmp_path):
    url = finished
    out = run("action=report", f"store={url}", f"report_dir={tmp_path / 'rep'}")
    assert out.returncode == 0, out.stderr
    assert "adaptive optimum per case" in out.stdout
    md = (tmp_path / "rep" / "report.md").read_text()
    o = adaptive_optimum(str(url))
    k, g = o["kh1_04"]["stiffness_ratio"], o["kh1_04"]["gap"]
    assert f"| kh1_04 | ({k:.6g}, {g * 1e3:.6g} mm) |" in md  # g in mm, as people read it
    # whether the bound binds, from the designs' runs, for every case
    for case in ("deterministic", "kh1_04"):
        line = next(x for x in md.splitlines() if x.startswith(f"- {case}: E{{Π_elec}} ≤ 6 W"))
        assert ("does not bind" in line) or (" binds: " in line)
        assert "the largest E{Π_elec} over the" in line and "the answer's margin" in line
    for png in ("adaptive_design_map.png", "adaptive_rounds.png"):
        assert f"]({png})" in md and (tmp_path / "rep" / png).stat().st_size > 10_000


class Killed(BaseException):
    """Stands for SIGKILL at a chosen write: nothing after it runs, nothing catches it."""


def test_the_adaptive_runs_are_the_grid_plans_runs_for_the_same_seed(small_reference):
    """One column builder for every study: sample s of a case has the same K_i, C_i and
    K_h1 / (k_h1/m_h) in the adaptive cube's screening as in the grid plan with the same
    seed, at every design (common random numbers), and the same K_h1 at the starting grid's
    designs; the later stages' samples are fresh draws, common to their designs."""
    from pipeline.studies import make_plan

    _, ds = small_reference
    adaptive_sweep = make(*SMALL).sweep
    n = ds.sizes["sample"]
    grid_sweep = make(
        "sweep=robust",
        "sweep.sampling=mc",
        "sweep.select=[deterministic,kh1_04]",
        "sweep.stiffness_ratio=[957,1580,2360]",
        "sweep.gap=[0.006,0.011,0.018]",
        f"sweep.samples={n}",
        f"sweep.seed={adaptive_sweep.seed}",
    ).sweep
    plan = make_plan(grid_sweep)
    grid = plan_inputs(plan)
    m_h = adaptive_sweep.base.m_h
    ratios = list(plan.coords["stiffness_ratio"])
    gaps = list(plan.coords["gap"])
    checked, later = 0, {}
    for c, case in enumerate(ds["case"].values):
        for d in range(ds.sizes["design"]):
            ratio, gap = float(ds["stiffness_ratio"][d]), float(ds["gap"][d])
            have = np.isfinite(ds["k_i"].values[c, d])
            if not have.any():
                continue
            if int(ds["stage"][d]) > 0:
                k_i = ds["k_i"].values[c, d][have]
                first = later.setdefault((c, int(ds["stage"][d])), k_i)
                n = min(len(first), len(k_i))
                assert np.array_equal(first[:n], k_i[:n])  # common to the stage's designs
                assert not np.isin(k_i, grid["k_i"][c, 0, 0]).any() or case == "deterministic"
                continue
            s = np.flatnonzero(have)
            want = {v: grid[v][c, 0, 0, s] for v in grid}
            assert np.array_equal(ds["k_i"].values[c, d, s], want["k_i"]), (case, d)
            assert np.array_equal(ds["c_i"].values[c, d, s], want["c_i"]), (case, d)
            G = ds["k_h1"].values[c, d, s] / (ratio * m_h)
            np.testing.assert_allclose(G, want["k_h1"] / (ratios[0] * m_h), rtol=1e-13)
            if ratio in ratios and gap in gaps:  # a design of the starting grid
                k, g = ratios.index(ratio), gaps.index(gap)
                assert np.array_equal(ds["k_h1"].values[c, d, s], grid["k_h1"][c, k, g, s])
            checked += len(s)
    assert checked > 50 and later  # every stored run of the screening was compared


def _torn_write(self, where, values):
    """Every variable of a batch of runs but the status, then the end."""
    for v in data_of(("k_h1", "k_i", "c_i")):
        if v.name != "status":
            self.root[v.name].set_coordinate_selection(where, values[v.name])
    raise Killed


@pytest.mark.parametrize(
    "where, nth",
    [
        ("register", 1),
        ("register", 3),
        ("write_points", 1),
        ("write_points", 4),
        ("torn write_points", 2),
        ("_resize", 2),
        ("_resize", 7),
        ("write_state", 1),
        ("write_state", 3),
        ("finalize", 1),
    ],
)
def test_a_driver_stopped_at_any_write_resumes_to_the_same_answer(
    tmp_path, monkeypatch, small_reference, where, nth
):
    """Deterministic stops at each kind of store write (the SIGKILL test above stops at a
    random moment): the rerun gives the undisturbed run's answer and cube, bit for bit."""
    from pipeline import store as cubes

    owner, name = (cubes, "finalize") if where == "finalize" else (AdaptiveCube, where)
    if where == "torn write_points":
        owner, name = AdaptiveCube, "write_points"
    original = getattr(owner, name)
    calls = {"n": 0}

    def stop_at_nth(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == nth:
            if where == "torn write_points":
                _torn_write(*args, **kwargs)
            raise Killed
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, stop_at_nth)
    url = str(tmp_path / "stopped.zarr")
    cfg = make(*SMALL, "cluster=serial", f"store={url}")
    with pytest.raises(Killed):
        cli.run(cfg)
    monkeypatch.undo()
    assert cli.run(cfg) == 0
    ref_optimum, ref = small_reference
    assert adaptive_optimum(url) == ref_optimum
    assert_same_cube(ref, xr.open_zarr(url).load())


def test_a_store_held_by_another_run_is_refused_naming_it(tmp_path):
    from pipeline import store as cubes

    url = str(tmp_path / "a.zarr")
    with cubes.exclusive(url):
        out = _run(f"store={url}")
    assert out.returncode == 2
    assert f"`store` '{url}' is in use by another run (pid {os.getpid()} on " in out.stderr
    assert not (tmp_path / "a.zarr").exists()
    assert _run(f"store={url}").returncode == 0  # released with its holder


def test_a_killed_holder_leaves_no_lock(tmp_path, run):
    url = str(tmp_path / "a.zarr")
    code = (
        "import sys, time\nfrom pipeline import store\n"
        "with store.exclusive(sys.argv[1]):\n    print('held', flush=True)\n"
        "    time.sleep(600)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", code, url], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "held"
    assert run(f"store={url}").returncode == 2
    holder.send_signal(signal.SIGKILL)
    holder.wait(timeout=30)
    assert run(f"store={url}").returncode == 0


def test_the_same_cases_in_another_order_are_not_resumed(run, finished):
    url = finished
    out = run(f"store={url}", "sweep.select=[kh1_04,deterministic]")
    assert out.returncode == 2 and "differing keys: sweep.case_order" in out.stderr


def test_a_store_stopped_while_it_was_made_is_made_anew(run, tmp_path):
    from pipeline.studies.adaptive.procedure import make_procedure

    url = tmp_path / "half.zarr"
    cfg = make(*SMALL, "cluster=serial", f"store={url}")
    AdaptiveCube.create(str(url), make_procedure(cfg.sweep), cfg)
    unsealed_root(url, drop=("template",))  # stopped before its template was complete
    out = run(f"store={url}")
    assert out.returncode == 0, out.stderr
    assert "left before its template was complete" in out.stdout and "(remade)" in out.stdout


def test_a_box_larger_than_the_grid_starts_beyond_it_at_the_end_spacing(run, tmp_path):
    lat = make_lattice([1.0, 2.0, 4.0], [0.0, 0.1], 1, {"stiffness_ratio": [0.0001, 6.5]})
    ks = sorted({lat.coords(d)[0] for d in lat.start()})
    assert ks == [1.0, 2.0, 4.0, 6.0]  # 0 is outside (0.0001); 8 beyond 6.5
    url = tmp_path / "a.zarr"
    out = run(f"store={url}", "+sweep.box.gap=[0.001,0.026]")
    assert out.returncode == 0, out.stderr
    assert (
        "a screening of the 15 grid designs" in out.stdout
    )  # 3 x (0.001, the grid's 3 gaps, 0.025)
    ds = xr.open_zarr(url)
    first = ds["added_round"].sel(case="kh1_04").values == 1
    assert sorted(set(np.round(ds["gap"].values[first], 6))) == [0.001, 0.006, 0.011, 0.018, 0.025]


class OutOfOrder:
    """The serial executor's outcomes in reverse order of the tasks (as Dask may return
    them), and a stop after ``stop_after`` results when it is set."""

    def __init__(self, stop_after: int | None = None):
        self.stop_after = stop_after

    def map(self, fn, items, *, method, grouped=False, seconds_of=None):
        for n, item in enumerate(reversed(list(items))):
            if n == self.stop_after:
                raise Killed
            yield item, fn([item])[0]


def _with_executor(monkeypatch, executor) -> None:
    import contextlib

    from pipeline.studies import base

    @contextlib.contextmanager
    def fake(cluster, announce=print):
        yield executor

    monkeypatch.setattr(base, "open_executor", fake)  # what study_executor starts


class LosesOne(OutOfOrder):
    """An executor that never returns the last task's results."""

    def map(self, fn, items, *, method, grouped=False, seconds_of=None):
        for item in list(items)[:-1]:
            yield item, fn([item])[0]


def test_an_executor_that_loses_a_result_is_an_error_not_a_missing_run(
    tmp_path, monkeypatch, cli_run
):
    """Runs the executor never returned are not taken for failed runs: the round fails,
    naming it, and what was returned is kept."""
    _with_executor(monkeypatch, LosesOne())
    url = tmp_path / "lost.zarr"
    out = cli_run(*SMALL, "cluster=serial", f"store={url}")
    assert out.returncode == 1, out.stderr
    assert "the executor returned" in out.stderr and "tasks' results" in out.stderr
    assert (zarr.open_group(str(url), mode="r")["status"][:] >= 0).sum() > 0


@pytest.mark.parametrize("stop_after", [1, 11])
def test_runs_stored_out_of_order_and_in_parts_resume_to_the_same_answer(
    tmp_path, monkeypatch, small_reference, stop_after
):
    """Tasks finishing out of order, stored after each one (FLUSH_RUNS 1), the driver
    stopped mid-round: a design can hold later samples without earlier ones; the rerun
    computes what is missing and gives the undisturbed answer and cube."""
    import pipeline.studies.adaptive.runs as adaptive

    monkeypatch.setattr(adaptive, "FLUSH_RUNS", 1)
    monkeypatch.setattr(adaptive, "TASK_RUNS", 7)  # tasks that split designs' samples
    _with_executor(monkeypatch, OutOfOrder(stop_after))
    url = str(tmp_path / "parts.zarr")
    cfg = make(*SMALL, "cluster=serial", f"store={url}")
    with pytest.raises(Killed):
        cli.run(cfg)
    status = zarr.open_group(url, mode="r")["status"][:]
    assert (status >= 0).sum() >= stop_after  # what finished was stored
    _with_executor(monkeypatch, OutOfOrder())
    assert cli.run(cfg) == 0
    ref_optimum, ref = small_reference
    assert adaptive_optimum(url) == ref_optimum
    assert_same_cube(ref, xr.open_zarr(url).load())


@pytest.mark.parametrize("dim", ["design", "sample", "round"])
def test_a_stop_between_a_resize_and_its_coordinate_resumes(
    tmp_path, monkeypatch, small_reference, dim
):
    """Stopped after the arrays grew along ``dim`` but before the coordinate was written:
    the unfinished store still opens with xarray, and the rerun is whole."""
    original = AdaptiveCube._resize

    def grow_then_stop(self, d, size):
        if d == dim and self.root[dim].shape[0] > 0:
            for name, arr in self.root.arrays():
                dims = arr.metadata.dimension_names or ()
                if d in dims and name != d:
                    shape = list(arr.shape)
                    shape[dims.index(d)] = max(shape[dims.index(d)], size)
                    arr.resize(tuple(shape))
            raise Killed
        return original(self, d, size)

    monkeypatch.setattr(AdaptiveCube, "_resize", grow_then_stop)
    url = str(tmp_path / "torn.zarr")
    cfg = make(*SMALL, "cluster=serial", f"store={url}")
    with pytest.raises(Killed):
        cli.run(cfg)
    monkeypatch.undo()
    AdaptiveCube(url, ["deterministic", "kh1_04"])._resize(dim, 0)  # what a resume does
    xr.open_zarr(url, consolidated=False)  # consistent sizes again
    assert cli.run(cfg) == 0
    ref_optimum, ref = small_reference
    assert adaptive_optimum(url) == ref_optimum
    assert_same_cube(ref, xr.open_zarr(url).load())


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["sweep.screen_looks=101"], "`sweep.screen_looks` must be <= 100; got 101"),
        (
            ["+sweep.box.gap=[0.001,0.026]", "sweep.max_runs=100"],
            "`sweep.max_runs` must be >= the screening's first 120 runs (15 designs",
        ),
        (
            ["sweep.gap=[0.01]", "+sweep.box.gap=[0,0.05]"],
            "`sweep.box.gap` must be left out when sweep.gap has a single value",
        ),
    ],
)
def test_studies_that_could_never_run_are_refused_before_any_store(
    run, tmp_path, overrides, message
):
    out = run(*overrides, f"store={tmp_path / 'x.zarr'}")
    assert out.returncode == 2 and message in out.stderr, out.stderr
    assert not (tmp_path / "x.zarr").exists()


def test_the_report_sets_the_answer_beside_a_grid_study_found_beside_it(run, tmp_path):
    grid = [
        "sweep=robust",
        "sweep.stiffness_ratio=[957,1580,2360]",
        "sweep.gap=[0.006,0.011,0.018]",
        "sweep.select=[deterministic,kh1_04]",
        "sweep.samples=8",
        "solver.T=1.0",
        "report=false",
        "progress=false",
        "cluster=serial",
    ]
    out = subprocess.run(
        [sys.executable, "-m", "pipeline", *grid, f"store={tmp_path / 'robust-small.zarr'}"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert run(f"store={tmp_path / 'adaptive.zarr'}", "report=true").returncode == 0
    md = (tmp_path / "adaptive-report" / "report.md").read_text()
    assert "| (1580, 11 mm), J " in md and "No grid study" not in md


# The small study with RQMC, the main job's sampling: the screenings on replicates of 2
# points, the selection on replicates of 4.
RQMC_SMALL = [
    *(a for a in SMALL if not a.startswith(("sweep.sampling", "sweep.n0", "sweep.screen_n0"))),
    "sweep.sampling=rqmc",
    "sweep.points=4",
    "sweep.n0=3",
    "sweep.screen_points=2",
    "sweep.screen_n0=3",
    "sweep.max_runs=2400",
    "sweep.stiffness_ratio=[957,1250,1580,1950,2360]",
    "sweep.gap=[0.006,0.008,0.011,0.014,0.018]",
    "cluster=serial",
]


def test_an_rqmc_study_stopped_at_its_writes_and_damaged_resumes_to_the_same_answer(
    tmp_path, monkeypatch
):
    """An RQMC cube, its units replicates: stopped at a write mid-study, resumed; then a
    chunk of its runs deleted and one of its decisions truncated, resumed again: each
    rerun gives the undisturbed run's answer and cube, bit for bit, and the cube records
    its sampling and the paper's designs beside the answers."""
    ref_url = str(tmp_path / "ref.zarr")
    assert cli.run(make(*RQMC_SMALL, f"store={ref_url}")) == 0
    ref, ref_optimum = xr.open_zarr(ref_url).load(), adaptive_optimum(ref_url)
    assert ref.attrs["sampling"] == "rqmc" and ref.attrs["points_per_replicate"] == 4
    kh = ref_optimum["kh1_04"]
    assert kh["paper"] == [2360.0, 0.008] and kh["vs_paper_ci"][0] <= kh["vs_paper"]
    counts = ref["round_samples"].sel(case="kh1_04").values
    stage = ref["round_stage"].sel(case="kh1_04").values
    points = np.where(stage == 2, 4, 2)  # the screenings' replicates hold 2 points
    assert (counts[counts > 0] % points[counts > 0] == 0).all()  # whole replicates
    assert {0, 1} <= set(stage[counts > 0].tolist())

    original = AdaptiveCube.write_points
    calls = {"n": 0}

    def stop_at_third(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise Killed
        return original(*args, **kwargs)

    monkeypatch.setattr(AdaptiveCube, "write_points", stop_at_third)
    url = str(tmp_path / "stopped.zarr")
    cfg = make(*RQMC_SMALL, f"store={url}")
    with pytest.raises(Killed):
        cli.run(cfg)
    monkeypatch.undo()
    assert cli.run(cfg) == 0
    assert adaptive_optimum(url) == ref_optimum
    assert_same_cube(ref, xr.open_zarr(url).load())

    (Path(url) / "pi_imp" / "c" / "1" / "0" / "0").unlink()
    left = Path(url) / "left" / "c" / "1" / "0"
    left.write_bytes(left.read_bytes()[:5])
    assert cli.run(cfg) == 0
    assert adaptive_optimum(url) == ref_optimum
    assert_same_cube(ref, xr.open_zarr(url).load())


def test_two_names_of_one_store_take_one_lock(tmp_path):
    """A store and a symlink to it are one store: a run on either holds both."""
    from pipeline import store as cubes

    (tmp_path / "a.zarr").mkdir()
    (tmp_path / "b.zarr").symlink_to(tmp_path / "a.zarr")
    with cubes.exclusive(str(tmp_path / "a.zarr")):
        with pytest.raises(cubes.StoreError, match="is in use by another run"):
            with cubes.exclusive(str(tmp_path / "b.zarr")):
                pass


def test_a_fresh_cube_whose_last_design_opens_a_chunk_is_whole(cli_run, tmp_path):
    """The paper's design, evaluated beside the answer once the rounds are over, can be a
    design entry of its own, the first of a new chunk along the designs: the cube's
    decisions must cover it too, so that a report of the fresh cube finds every chunk (it
    once said "chunks not as written: added_round/c/0/2 (missing)" until a rerun)."""
    import zarr

    from pipeline.studies.adaptive.cube import check

    url = tmp_path / "a.zarr"
    out = cli_run(
        "sweep=adaptive",
        "sweep.select=[all_01,kh1_04]",
        "sweep.stiffness_ratio=[1410,1580,1760,1950,2360]",
        "sweep.gap=[0.007,0.008,0.009,0.010,0.011]",
        "sweep.max_runs=4000",
        "solver.T=8",
        "sweep.chunks={design:8}",
        "report=false",
        "progress=false",
        "cluster=serial",
        f"store={url}",
    )
    assert out.returncode == 0, out.stderr
    root = zarr.open_group(str(url), mode="r")
    n, step = root["design"].shape[0], root["design"].chunks[0]
    assert "runs of its own)" in out.stdout and n % step == 1  # the case this test is about
    check(str(url))  # every chunk as written
    report = cli_run("action=report", f"store={url}", f"report_dir={tmp_path / 'rep'}")
    assert report.returncode == 0, report.stderr
