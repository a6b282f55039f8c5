"""``action=export`` (pipeline/export.py): one row per run computed, in the figures' units,
from a real cube; and the recipes of docs/API.md, run as they are written."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from helpers.runs import QUICK, run_pipeline

from pipeline.export import column_name, table
from pipeline.studies import table as study_table


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


ROOT = Path(__file__).resolve().parents[1]
SMALL_CASE = ["sweep.cases.mine.r.law=uniform", "sweep.cases.mine.r.cov=0.1"]


@pytest.fixture(scope="module")
def cube(tmp_path_factory) -> Path:
    """The smoke study with a case of one's own: deterministic, ki_ci and kh1_04 and mine,
    4 samples, 9 designs (the deterministic case computes one sample per design)."""
    store = tmp_path_factory.mktemp("export") / "smoke.zarr"
    out = run_pipeline(
        *QUICK,
        "cluster=serial",
        f"store={store}",
        *SMALL_CASE,
        "sweep.select=[deterministic,ki_ci,kh1_04,mine]",
    )
    assert out.returncode == 0, out.stderr
    return store


@pytest.fixture(scope="module")
def adaptive(tmp_path_factory) -> tuple[Path, str]:
    """A small adaptive study (two cases, the 3 x 3 grid, no refinement) and its console."""
    store = tmp_path_factory.mktemp("export") / "adaptive.zarr"
    out = run_pipeline(
        "sweep=adaptive",
        "sweep.select=[deterministic,kh1_04]",
        "sweep.stiffness_ratio=[957,1580,2360]",
        "sweep.gap=[0.006,0.011,0.018]",
        "sweep.refine_levels=0",
        "sweep.max_runs=2000",
        "solver.T=1.0",
        "cluster=serial",
        "report=false",
        f"store={store}",
    )
    assert out.returncode == 0, out.stderr
    return store, out.stdout


def test_the_export_has_one_row_per_run_in_the_figures_units(cube, tmp_path):
    out = run_pipeline("action=export", f"store={cube}", "format=csv", timeout=120)
    assert out.returncode == 0, out.stderr
    path = cube.with_suffix(".csv")
    assert f"export: {path} (117 rows" in out.stdout  # 9 designs x (1 + 3 x 4 samples)
    import pandas as pd

    df = pd.read_csv(path)
    ds = xr.open_zarr(cube)
    assert len(df) == int((ds.status >= 0).sum()) == 9 * (1 + 3 * 4)
    assert df.groupby("case").size().to_dict() == {
        "deterministic": 9,
        "ki_ci": 36,
        "kh1_04": 36,
        "mine": 36,
    }
    # no unrun slot, and no empty cell: every run has every column
    assert not df.isna().any().any()
    assert set(df["status"]) <= {"OK"} and df["sample"].max() == 3  # as the console names it
    # plain draws: each sample its own replicate of one point
    assert (df["replicate"] == df["sample"]).all() and (df["points_per_replicate"] == 1).all()
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())  # not a temporary's 0600
    # the design in its user units (k_h1/m_h, g in mm), the sampled inputs in SI
    assert sorted(df["gap_mm"].unique()) == pytest.approx([6.0, 11.0, 18.0])
    assert sorted(df["stiffness_ratio_rad2_per_s2"].unique()) == [957, 1580, 2360]
    assert {"k_h1_N_per_m", "k_i_N_per_m", "c_i_Ns_per_m", "r_ohm", "pi_imp_W"} <= set(df)
    assert "max_penetration_mm" in df and (df["max_penetration_mm"] < 5).all()
    det = df[df.case == "deterministic"]
    assert (det["k_h1_N_per_m"] == det["stiffness_ratio_rad2_per_s2"] * 0.5).all()
    mine = df[df.case == "mine"]
    assert mine["r_ohm"].nunique() == 4 and (mine["k_i_N_per_m"] == 1e6).all()
    a, b = 0.307 * (1 - 0.1 * 3**0.5), 0.307 * (1 + 0.1 * 3**0.5)
    assert mine["r_ohm"].between(a, b).all()
    # the values are the cube's: one run, looked up by its coordinates
    row = df[(df.case == "kh1_04") & (df.gap_mm == 11.0) & (df["sample"] == 2)].iloc[0]
    want = ds.pi_imp.sel(
        case="kh1_04", gap=0.011, stiffness_ratio=row["stiffness_ratio_rad2_per_s2"], sample=2
    )
    assert row["pi_imp_W"] == pytest.approx(float(want), rel=1e-12)


def test_parquet_holds_the_same_table_with_its_types(cube, tmp_path):
    path = tmp_path / "out" / "t.parquet"
    out = run_pipeline(
        "action=export", f"store={cube}", "format=parquet", f"export_path={path}", timeout=120
    )
    assert out.returncode == 0, out.stderr
    import pandas as pd

    got = pd.read_parquet(path)
    want = study_table(str(cube))
    pd.testing.assert_frame_equal(got, want)
    assert "replicate" in got and "replicate" not in table(xr.open_zarr(cube))
    assert got["n_imp"].dtype == np.int32 and got["status"].dtype.name == "category"


def _export(capsys, *overrides: str) -> tuple[int, str]:
    """The entry point in this process (the command line's own path past Hydra's main):
    its exit code and what it printed to stderr."""
    from helpers.configs import compose_raw

    from pipeline import cli

    code = cli.main(compose_raw("action=export", *overrides))
    return code, capsys.readouterr().err


def test_a_bad_format_or_a_missing_store_is_named(cube, tmp_path, capsys):
    code, err = _export(capsys, f"store={cube}", "format=xlsx")
    assert code == 2 and "`format` must be one of csv, parquet; got 'xlsx'" in err
    missing = tmp_path / "none.zarr"
    code, err = _export(capsys, f"store={missing}")
    assert code == 2 and "does not exist; run the sweep first" in err
    assert not list(tmp_path.iterdir())  # no table, no half-written file


def test_column_names_carry_their_units():
    assert column_name("gap", "m") == "gap_mm"
    assert column_name("stiffness_ratio", "rad^2/s^2") == "stiffness_ratio_rad2_per_s2"
    assert column_name("r_h", "1/m^2") == "r_h_per_m2"
    assert column_name("j_m", "kg m^2") == "j_m_kgm2"
    assert column_name("n_imp", "1") == "n_imp"


def test_the_api_recipes_run_as_written(cube, adaptive, tmp_path):
    """Every python block of docs/API.md, in order, in one fresh process, in a directory
    where results/smoke.zarr is the cube above and results/adaptive.zarr the adaptive one;
    the recipe of a design's mean and interval gives each answer as the study printed it."""
    text = (ROOT / "docs" / "API.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 4
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "smoke.zarr").symlink_to(cube)
    (tmp_path / "results" / "adaptive.zarr").symlink_to(adaptive[0])
    script = "\n\n".join(blocks)
    out = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env={**__import__("os").environ, "PYTHONPATH": str(ROOT)},
    )
    assert out.returncode == 0, out.stderr
    assert "OK runs" in out.stdout and (tmp_path / "one_design.png").stat().st_size > 10_000
    for case in ("deterministic", "kh1_04"):
        (printed,) = [x for x in adaptive[1].splitlines() if x.startswith(f"  {case}: (")]
        answer = re.search(r"J [\d.]+ W \[[\d.]+, [\d.]+\]", printed)[0]
        assert f"{case}: {answer} on " in out.stdout, (printed, out.stdout)


@pytest.mark.parametrize(
    "where, message",
    [
        ("dir", "`export_path` must name a file, not a directory"),
        ("s3://bucket/t.csv", "`export_path` must be a local file"),
        ("ro/t.csv", "cannot be written"),
    ],
)
def test_an_export_path_that_cannot_be_written_is_named(cube, tmp_path, capsys, where, message):
    (tmp_path / "dir").mkdir()
    (tmp_path / "ro").mkdir(mode=0o500)
    target = where if "://" in where else str(tmp_path / where)
    if where.startswith("ro/") and os.geteuid() == 0:
        (tmp_path / "ro").rmdir()
        (tmp_path / "ro").write_text("a file where a directory should be")
    code, err = _export(capsys, f"store={cube}", f"export_path={target}")
    assert code == 2 and message in err, err


def test_an_export_never_writes_into_the_store_it_exports(cube, capsys):
    from helpers.runs import tree_digest

    before = tree_digest(cube)
    code, err = _export(capsys, f"store={cube}", f"export_path={cube / 'zarr.json'}")
    assert code == 2 and "`export_path` must be outside the store it exports" in err
    assert tree_digest(cube) == before


def test_a_sobol_cube_exports_its_design_per_case(tmp_path):
    """A cube with one design per case (Sobol indices) keeps the design in every row."""
    import pandas as pd

    ds = xr.Dataset(
        {
            "pi_imp": (("case", "column", "sample"), np.ones((2, 3, 2))),
            "status": (("case", "column", "sample"), np.zeros((2, 3, 2), np.int8)),
        },
        coords={
            "case": ["a", "b"],
            "column": ["A", "B", "AB:k_i"],
            "sample": [0, 1],
            "stiffness_ratio": ("case", [957.0, 1580.0], {"units": "rad^2/s^2"}),
            "gap": ("case", [0.026, 0.009], {"units": "m"}),
            "cov_k_i": ("case", [0.1, 0.1]),
            "law_k_i": ("case", ["gamma", "gamma"]),
        },
    )
    df = table(ds)
    assert list(df.columns[:5]) == [
        "case",
        "stiffness_ratio_rad2_per_s2",
        "gap_mm",
        "column",
        "sample",
    ]
    assert df.groupby("case", observed=True)["gap_mm"].first().tolist() == pytest.approx(
        [26.0, 9.0]
    )
    assert isinstance(df, pd.DataFrame) and len(df) == 12


def test_an_adaptive_export_gives_each_run_its_replicate_by_its_stage(adaptive):
    """RQMC runs are not independent: each row names its replicate (sample // points) and
    the replicate's points, the screening's (sweep.screen_points) or the selection's
    (sweep.points), 1 for the case without uncertainty."""
    df = study_table(str(adaptive[0]))
    det, rand = df[df.case == "deterministic"], df[df.case == "kh1_04"]
    assert (det.points_per_replicate == 1).all() and (det.replicate == det["sample"]).all()
    by_stage = rand.groupby("stage").points_per_replicate.unique()
    assert [list(v) for v in by_stage] == [[2], [16]]
    assert (rand.replicate == rand["sample"] // rand.points_per_replicate).all()
    assert set(df.status) == {"OK"}


def test_a_report_describes_each_case_with_its_laws(cube, tmp_path, cli_run):
    """A case of one's own is described where the paper's are: its law, spread and mean."""
    out = cli_run("action=report", f"store={cube}", f"report_dir={tmp_path / 'rep'}")
    assert out.returncode == 0, out.stderr
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "| mine | r: uniform, cov 0.1, mean 0.307 | 4 |" in text
    assert "| deterministic | none: every input at its nominal value | 1 |" in text
    assert "k_h1: gamma, cov 0.4, mean the design's" in text  # a design variable's mean
