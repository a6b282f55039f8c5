"""Analysis on synthetic cubes with a known answer; figures and the report on real cubes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from helpers.configs import make

from pipeline import analysis, cli, figures
from pipeline.studies.grid import figures as grid_figures

K = np.array([900.0, 1500.0, 2400.0])
G = np.array([0.004, 0.008, 0.012, 0.016])
C_ELEC = 6.0


def synthetic_robust(n_samples: int = 60, seed: int = 1) -> xr.Dataset:
    """Two cases.  J peaks at (1500, 0.016), which draws E{pi_elec} = 7 W > c_elec, so the
    admissible optimum is (1500, 0.012).  A few runs of the best admissible design 'fail'
    with absurd values that would move the optimum if they leaked into the means."""
    rng = np.random.default_rng(seed)
    base = 1000.0 + 2000.0 * np.exp(-(((K[:, None] - 1500.0) / 600.0) ** 2)) * (1 + 10 * G[None, :])
    elec = np.full((3, 4), 4.0)
    elec[1, 3] = 7.0  # the unconstrained maximum is inadmissible
    common = rng.normal(0.0, 80.0, n_samples)  # common random numbers: shared by designs
    own = rng.normal(0.0, 5.0, (2, 3, 4, n_samples))
    imp = base[None, :, :, None] + common[None, None, None, :] + own
    imp[0] = base[:, :, None]  # case 0 deterministic: no noise
    el = np.broadcast_to(elec[None, :, :, None], imp.shape).copy()
    status = np.zeros(imp.shape, dtype=np.int8)
    status[0, :, :, 1:] = -1  # deterministic: one sample computed
    imp[0, :, :, 1:] = np.nan
    el[0, :, :, 1:] = np.nan
    status[1, 0, 0, :5] = 3  # failures (ZENO) at a poor design, with absurd values
    imp[1, 0, 0, :5] = 1e9
    status[1, 1, 2, :3] = 1  # and at the admissible optimum
    imp[1, 1, 2, :3] = -1e9
    dims = ("case", "stiffness_ratio", "gap", "sample")
    return xr.Dataset(
        {"pi_imp": (dims, imp), "pi_elec": (dims, el), "status": (dims, status)},
        coords={
            "case": ["deterministic", "ki_ci"],
            "stiffness_ratio": K,
            "gap": G,
            "sample": np.arange(n_samples),
            "n_computed": ("case", [1, n_samples]),
        },
    )


def test_the_optimum_is_the_best_admissible_design_and_failures_are_excluded():
    ds = synthetic_robust()
    rows = {r.case: r for r in analysis.robust_optimum(ds, C_ELEC)}
    for case in ("deterministic", "ki_ci"):
        assert (rows[case].stiffness_ratio, rows[case].gap) == (1500.0, 0.012)
    assert rows["ki_ci"].n_failed == 8 and rows["deterministic"].n_failed == 0
    assert rows["ki_ci"].n_admissible == 11
    st = analysis.robust_statistics(ds).sel(case="ki_ci", stiffness_ratio=1500.0, gap=0.012)
    ok = ds.sel(case="ki_ci", stiffness_ratio=1500.0, gap=0.012)["pi_imp"].values[3:]
    assert float(st["J"]) == pytest.approx(ok.mean())
    assert int(st["n_ok"]) == 57
    assert float(st["se_J"]) == pytest.approx(ok.std(ddof=1) / np.sqrt(57))
    # a Student-t interval on the 57 units (the samples of a plain-Monte-Carlo cube)
    t975 = 2.003240718847872  # scipy.stats.t.ppf(0.975, 56)
    assert float(st["J_hi"] - st["J_lo"]) == pytest.approx(2 * t975 * float(st["se_J"]))
    assert float(st["cov_pi_imp"]) == pytest.approx(ok.std(ddof=1) / ok.mean())


def test_the_optimum_carries_its_bootstrap_probability_by_default():
    """As the API's users call it, without n_boot: p_argmax is computed, not NaN."""
    rows = {r.case: r for r in analysis.robust_optimum(synthetic_robust(), C_ELEC)}
    assert rows["deterministic"].p_argmax == 1.0  # no noise: always the best
    assert 0.9 < rows["ki_ci"].p_argmax <= 1.0 and rows["ki_ci"].p_argmax_max >= 0.9
    off = analysis.robust_optimum(synthetic_robust(), C_ELEC, n_boot=0)
    assert np.isnan(off[0].p_argmax)


def test_a_case_without_uncertainty_has_no_monte_carlo_error():
    st = analysis.robust_statistics(synthetic_robust()).sel(case="deterministic")
    assert float(st["se_J"].max()) == 0.0 and float(st["cov_pi_imp"].max()) == 0.0
    assert int(st["n_ok"].max()) == 1


def test_no_admissible_design_is_reported_as_such():
    rows = analysis.robust_optimum(synthetic_robust(), c_elec=1.0)
    assert [r.case for r in rows] == ["deterministic", "ki_ci"]
    assert all(not r.found and r.n_admissible == 0 for r in rows)


def test_paired_error_sees_through_common_random_numbers():
    ds = synthetic_robust()
    r = {x.case: x for x in analysis.robust_optimum(ds, C_ELEC)}["ki_ci"]
    sub = ds.sel(case="ki_ci")
    a = sub.sel(stiffness_ratio=r.stiffness_ratio, gap=r.gap)
    b = sub.sel(stiffness_ratio=r.runner_up[0], gap=r.runner_up[1])
    both = ((a.status == 0) & (b.status == 0)).values
    d = (a.pi_imp.values - b.pi_imp.values)[both]
    paired = d.std(ddof=1) / np.sqrt(d.size) / r.gap_to_runner_up
    assert r.paired_se_over_gap == pytest.approx(paired) and paired > 0
    assert r.paired_se_over_gap < 0.2 * r.se_over_gap  # the shared noise cancels


def test_bootstrap_is_reproducible_and_a_probability():
    ds = synthetic_robust()
    a = analysis.bootstrap_argmax(ds, C_ELEC, n_boot=300, seed=5)
    b = analysis.bootstrap_argmax(ds, C_ELEC, n_boot=300, seed=5)
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_allclose(a.sum(("stiffness_ratio", "gap")).values, 1.0)
    assert float(a.sel(case="ki_ci", stiffness_ratio=1500.0, gap=0.012)) > 0.9
    assert float(a.sel(case="deterministic", stiffness_ratio=1500.0, gap=0.012)) == 1.0
    assert float(a.sel(case="ki_ci", stiffness_ratio=1500.0, gap=0.016)) == 0.0  # inadmissible


def test_sensitivity_maximum_and_cuts():
    dims = ("mass_ratio", "stiffness_ratio", "gap", "eccentricity")
    coords = {
        "mass_ratio": [0.2, 0.4],
        "stiffness_ratio": K,
        "gap": G,
        "eccentricity": [0.005, 0.01, 0.013],
    }
    shape = tuple(len(v) for v in coords.values())
    imp = np.arange(np.prod(shape), dtype=float).reshape(shape)
    imp[1, 2, 3, 2] = np.nan  # the would-be maximum failed
    status = np.where(np.isnan(imp), 2, 0).astype(np.int8)
    imp[1, 2, 3, 2] = 1e12
    ds = xr.Dataset(
        {"pi_imp": (dims, imp), "pi_elec": (dims, imp / 1e3), "status": (dims, status)},
        coords=coords,
    )
    m = analysis.sensitivity_maximum(ds)
    assert (m["mass_ratio"], m["stiffness_ratio"], m["gap"], m["eccentricity"]) == (
        0.4,
        2400.0,
        0.016,
        0.01,
    )
    assert m["n_failed"] == 1
    good = np.where(status == 0, imp, np.nan)
    assert (m["pi_imp"], m["pi_elec"]) == (good[1, 2, 3, 1], good[1, 2, 3, 1] / 1e3)
    cuts = analysis.sensitivity_cuts(ds)
    assert set(cuts) == set(dims) and cuts["gap"].sizes == {"gap": 4}
    np.testing.assert_array_equal(cuts["gap"]["pi_imp"].values, good[1, 2, :, 1])
    np.testing.assert_array_equal(cuts["eccentricity"]["pi_imp"].values, good[1, 2, 3, :])
    np.testing.assert_array_equal(cuts["mass_ratio"]["pi_elec"].values, good[:, 2, 3, 1] / 1e3)


@pytest.fixture(scope="module")
def cubes(tmp_path_factory):
    """A real robust smoke cube and a tiny sensitivity cube, side by side."""
    root = tmp_path_factory.mktemp("cubes")
    robust = make(
        "sweep=smoke",
        "sweep.samples=6",
        "solver.T=2.0",
        "cluster=serial",
        f"store={root / 'robust-smoke.zarr'}",
        "progress=false",
        "report=false",
    )
    sens = make(
        "sweep=sensitivity",
        "sweep.mass_ratio=[0.2,0.4]",
        "sweep.stiffness_ratio=[957,1580]",
        "sweep.gap=[0.006,0.011,0.016]",
        "sweep.eccentricity.num=3",
        "solver.T=2.0",
        "cluster=serial",
        f"store={root / 'sensitivity-tiny.zarr'}",
        "progress=false",
        "report=false",
    )
    assert cli.run(robust) == 0 and cli.run(sens) == 0
    return root, robust, sens


def _png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_every_figure_is_a_non_empty_png(cubes, tmp_path):
    root, robust, sens = cubes
    rds = xr.open_zarr(robust.store)
    sds = xr.open_zarr(sens.store)
    opt = analysis.robust_optimum(rds, 6.0)
    paths = [grid_figures.fig3_sensitivity_map(sds, tmp_path)]
    paths += grid_figures.fig4to7_sensitivity_cuts(sds, tmp_path)
    paths += grid_figures.fig8_9_cost_maps(rds, 6.0, tmp_path, opt)
    paths += grid_figures.fig10to12_optimum_cuts(rds, opt, tmp_path)
    import solver

    p = solver.Parameters(m_c=0.3, m_h=0.5, k_h1=1580 * 0.5, gap=0.011)
    run = solver.simulate(p, T=1.0, record=True)
    paths += figures.time_history(run, p, tmp_path, title="test", window=(0.5, 1.0))
    assert len(paths) == 1 + 4 + 2 + 3 + 2
    for path in paths:
        _png(path)


def test_the_report_command_on_a_smoke_store(cubes, tmp_path, cli_run):
    root, robust, _ = cubes
    out = cli_run(
        "action=report",
        f"store={robust.store}",
        f"report_dir={tmp_path / 'rep'}",
        "sweep=smoke",
        "sweep.samples=6",
        "solver.T=2.0",
    )
    assert out.returncode == 0, out.stderr
    report = tmp_path / "rep" / "report.md"
    assert f"report: {report}" in out.stdout
    text = report.read_text()
    assert "## The answer" in text and "## Beside the paper" in text and "## Provenance" in text
    assert "Does the bound bind?" in text and "- kh1_04: E{Π_elec} ≤ 6 W does not bind" in text
    rds = xr.open_zarr(robust.store)
    opt = {r.case: r for r in analysis.robust_optimum(rds, 6.0)}
    cells = {}
    for line in text.split("## Beside the paper")[0].splitlines():
        parts = [x.strip() for x in line.strip().strip("|").split("|")]
        if parts[0] in opt:
            cells[parts[0]] = parts
    assert set(cells) == set(opt)
    for case, r in opt.items():  # the computed optimum, not a constant
        assert cells[case][1] == f"({r.stiffness_ratio:g}, {r.gap * 1e3:g} mm)"
        assert cells[case][2].startswith(f"{r.J:.0f} [")
    assert cells["ki_ci"][9] == "(957, 18 mm)"  # the paper's, in the column labelled so
    a = rds.attrs
    assert f"`{a['config_hash'][:16]}`" in text and f"`{a['git_commit']}`" in text
    assert f"`{a['code_version']}`" in text
    assert "sensitivity sweep" in text  # the companion cube beside it was found
    figs = [line for line in text.splitlines() if line.startswith("![")]
    histories = [f for f in figs if f.startswith("![time_history_")]
    portraits = [f for f in figs if f.startswith("![phase_portrait_")]
    assert len(histories) == len(portraits) >= 1  # one of each per optimum design
    assert len(figs) == 5 + 2 * len(histories) + 5  # Figs. 8-12, the designs in time, 3-7
    for line in figs:
        _png(tmp_path / "rep" / line.split("(")[1].rstrip(")"))


def test_the_main_job_writes_its_report(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline",
            "sweep=smoke",
            "sweep.samples=2",
            "solver.T=1.0",
            "cluster=serial",
            f"store={tmp_path / 'main.zarr'}",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "main-report" / "report.md").exists()
    assert f"report: {tmp_path / 'main-report' / 'report.md'}" in out.stdout


def test_the_report_takes_its_parameters_from_the_cube_not_the_command(tmp_path, cli_run):
    url = tmp_path / "c35.zarr"
    cfg = make(
        "sweep=smoke",
        "sweep.samples=2",
        "sweep.c_elec=3.2",
        "sweep.seed=11",
        "solver.T=0.5",
        "cluster=serial",
        f"store={url}",
        "progress=false",
        "report=false",
    )
    assert cli.run(cfg) == 0
    # the report command with the defaults: c_elec 6 W, seed 20100
    out = cli_run("action=report", f"store={url}", f"report_dir={tmp_path / 'rep'}")
    assert out.returncode == 0, out.stderr
    assert "E{pi_elec} <= 3.2 W" in out.stdout
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "E{Π_elec} ≤ 3.2 W" in text and "![time_history_" in text
    from pipeline.studies.grid.report import load_robust

    robust = load_robust(str(url), n_boot=50)
    assert robust.c_elec == 3.2 and robust.cube.config.sweep.seed == 11
    # with c_elec 3.2 W the admissible set is smaller than with 6 W, and it is what is used
    ds = xr.open_zarr(url)
    assert [r.n_admissible for r in robust.optimum] == [
        r.n_admissible for r in analysis.robust_optimum(ds, 3.2)
    ]
    assert [r.n_admissible for r in robust.optimum] != [
        r.n_admissible for r in analysis.robust_optimum(ds, 6.0)
    ]


def test_the_report_solves_with_the_settings_the_cube_was_computed_with(cubes, tmp_path):
    """Not today's defaults: the cube's resolved record (a null option in the
    configuration took the default of its day, and that value is what the record keeps)."""
    import json
    import shutil

    import zarr

    from pipeline.report import load_cube

    root, robust, _ = cubes
    copy = tmp_path / "copy.zarr"
    shutil.copytree(robust.store, copy)
    group = zarr.open_group(str(copy), mode="r+", use_consolidated=False)
    rc = json.loads(group.attrs["result_config"])
    rc["solver"]["rtol"] = 1e-3
    rc["sweep"]["fixed"]["k_e"] = 0.06
    import hashlib

    from pipeline import store

    text = json.dumps(rc)
    digest = hashlib.sha256(text.encode()).hexdigest()
    store.write_attrs(group, {"result_config": text, "config_hash": digest})  # as computed

    store.finalize(str(copy))  # consolidated again, as a finished cube is
    cube = load_cube(str(copy))
    assert json.loads(cube.ds.attrs["config"])["solver"]["rtol"] is None  # as given
    assert cube.spec.option("rtol") == 1e-3 and cube.base.k_e == 0.06  # as computed
