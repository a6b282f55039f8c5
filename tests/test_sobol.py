"""Sobol indices (sweep=sobol, pipeline/analysis.py ``sobol_indices``): the estimator on
the project's nets against the Ishigami function's known indices, the study's rules, and
a real run whose designs come from the main job's adaptive cube."""

from __future__ import annotations

import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from helpers.configs import make
from helpers.runs import run_pipeline

from pipeline.analysis import sobol_indices
from pipeline.config import ConfigError
from pipeline.sampling import Law, Uncertainty, columns_of, sobol_draws

ROOT = Path(__file__).resolve().parents[1]
A, B = 7.0, 0.1  # the Ishigami function's usual constants
# its indices in closed form (Sobol' and Levitan 1999): V = a^2/8 + b pi^4/5 + b^2 pi^8/18
# + 1/2, V1 = (1 + b pi^4/5)^2 / 2, V2 = a^2/8, V13 = b^2 pi^8 (1/18 - 1/50)
_V = A**2 / 8 + B * math.pi**4 / 5 + B**2 * math.pi**8 / 18 + 0.5
_V1, _V2 = 0.5 * (1 + B * math.pi**4 / 5) ** 2, A**2 / 8
_V13 = B**2 * math.pi**8 * (1 / 18 - 1 / 50)
S1 = np.array([_V1, _V2, 0.0]) / _V
ST = np.array([_V1 + _V13, _V2, _V13]) / _V


def _ishigami_cube(points: int = 256, replicates: int = 16) -> xr.Dataset:
    """A cube of the Sobol study's layout whose runs are the Ishigami function of three
    inputs uniform on [-pi, pi], drawn as the study draws them: uniform multipliers G on
    [0, 2] (cov 1/sqrt 3), x = pi (G - 1)."""
    fields = ("x1", "x2", "x3")
    u = Uncertainty.of(**{f: Law("uniform", 1 / math.sqrt(3)) for f in fields})
    columns = columns_of(fields)
    n = points * replicates
    f = np.empty((len(columns), n))
    for j, col in enumerate(columns):
        g = sobol_draws(5, "ishigami", u, col, np.arange(n), points)
        x = [math.pi * (g[v] - 1.0) for v in fields]
        f[j] = np.sin(x[0]) + A * np.sin(x[1]) ** 2 + B * x[2] ** 4 * np.sin(x[0])
    dims = ("case", "column", "sample")
    data = {name: (dims, f[None]) for name in ("pi_imp", "pi_elec")}
    data["status"] = (dims, np.zeros((1, len(columns), n), np.int8))
    coords = {"case": ["ishigami"], "column": list(columns), "sample": np.arange(n)}
    coords.update({f"cov_{v}": ("case", [1 / math.sqrt(3)]) for v in fields})
    return xr.Dataset(data, coords, attrs={"points_per_replicate": points})


def test_the_indices_of_the_ishigami_function_are_its_known_ones():
    idx = sobol_indices(_ishigami_cube()).sel(case="ishigami", output="pi_imp")
    assert int(sobol_indices(_ishigami_cube())["n_replicates"][0]) == 16
    for key, truth in (("S1", S1), ("ST", ST)):
        est, lo, hi = (idx[k].values for k in (key, f"{key}_lo", f"{key}_hi"))
        assert np.all(np.abs(est - truth) < 0.03), (key, est, truth)
        assert np.all((lo <= truth) & (truth <= hi)), (key, lo, truth, hi)
        assert np.all(hi - lo < 0.1), (key, hi - lo)  # intervals that say something


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["sweep.sampling=mc"], r"`sweep.sampling` must be rqmc for Sobol indices"),
        (["sweep.select=[deterministic]"], r"`sweep.select` must be cases with an uncertain"),
        (["sweep.samples=48"], r"`sweep.samples` must be a multiple of sweep.points \(32\)"),
        (["sweep.samples=32"], r"at least 2 replicates"),
        (
            ["sweep.designs.deterministic=[957,0.02]"],
            r"`sweep.designs.deterministic` must be left out: 'deterministic' is not a selected",
        ),
        (["sweep.designs.ki_ci=[957]"], r"`sweep.designs.ki_ci` must be a design"),
    ],
)
def test_a_bad_sobol_study_is_named(overrides, message):
    with pytest.raises(ConfigError, match=message):
        make("sweep=sobol", *overrides)


def _run(cwd: Path, *overrides: str) -> subprocess.CompletedProcess:
    """The command line in ``cwd`` (whose results/ it reads), this checkout's pipeline."""
    return run_pipeline(*overrides, cwd=cwd, env={**os.environ, "PYTHONPATH": str(ROOT)})


TINY = ["solver.T=1.0", "cluster=serial", "progress=false"]


def test_a_sobol_study_takes_each_cases_optimum_from_the_main_jobs_cube(tmp_path):
    case = ["sweep.select=[kh1_04]"]
    # no adaptive cube yet: one line says what to do
    out = _run(tmp_path, "sweep=sobol", *case, *TINY)
    assert out.returncode == 2 and "`sweep.designs` must give a design" in out.stderr
    assert "run the main job first" in out.stderr and "Traceback" not in out.stderr
    adaptive = [
        "sweep=adaptive",
        *case,
        "sweep.stiffness_ratio=[957,1580,2360]",
        "sweep.gap=[0.006,0.011,0.018]",
        "sweep.refine_levels=0",
        "sweep.max_runs=2000",
        "report=false",
        "store=results/adaptive-small.zarr",
        *TINY,
    ]
    out = _run(tmp_path, *adaptive)
    assert out.returncode == 0, out.stderr
    answer = next(x for x in out.stdout.splitlines() if x.startswith("  kh1_04: ("))
    design = answer.split(";")[0].split(": ")[1]  # "(k, g)"
    out = _run(
        tmp_path,
        "sweep=sobol",
        *case,
        "sweep.samples=16",
        "sweep.points=8",
        "store=sobol.zarr",
        "report_dir=rep",
        *TINY,
    )
    assert out.returncode == 0, out.stderr
    source = "results/adaptive-small.zarr (its study: adaptive, E{pi_elec} <= 6 W)"
    assert f"designs: kh1_04 {design} (the answers for kh1_04 of {source})" in out.stdout
    ds = xr.open_zarr(tmp_path / "sobol.zarr")
    assert list(ds.column.values) == ["A", "B", "AB:k_i", "AB:c_i", "AB:k_h1"]
    assert f"({float(ds.stiffness_ratio[0]):g}, {float(ds.gap[0]) * 1e3:g} mm)" == design
    assert int((ds.status == 0).sum()) == 5 * 16
    idx = sobol_indices(ds)
    assert np.isfinite(idx.ST.sel(output="pi_imp")).all()
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| kh1_04 |" in md and "![sobol_indices](sobol_indices.png)" in md
    assert (tmp_path / "rep" / "sobol_indices.png").stat().st_size > 10_000
    assert "recorded in `results/adaptive-small.zarr`" in md  # the report names its source
    # a chance-constraint study made later answers another question: the default search
    # passes it by for the main job's cube, and naming it is refused in one line naming both
    chance = ["sweep.constraint=probability", "sweep.risk=0.05", "sweep.c_elec=4"]
    again = [a for a in adaptive if not a.startswith("store=")]
    out = _run(tmp_path, *again, "store=results/adaptive-chance.zarr", *chance)
    assert out.returncode == 0, out.stderr
    sobol = ["sweep=sobol", *case, "sweep.samples=16", "sweep.points=8", *TINY]
    out = _run(tmp_path, *sobol, "store=sobol2.zarr", "report=false")
    assert out.returncode == 0, out.stderr
    assert f"(the answers for kh1_04 of {source})" in out.stdout
    out = _run(
        tmp_path, *sobol, "store=sobol3.zarr", "sweep.optimum_from=results/adaptive-chance.zarr"
    )
    assert out.returncode == 2
    (line,) = out.stderr.strip().splitlines()
    assert line == (
        "error: `sweep.optimum_from` results/adaptive-chance.zarr (its study: adaptive, "
        "P(pi_elec > 4 W) <= 0.05) answers another question: its constraint is "
        "P(pi_elec > 4 W) <= 0.05 where this study's is E{pi_elec} <= 6 W; choose a cube "
        "made as this study is configured, or give sweep.designs"
    )
    assert not (tmp_path / "sobol3.zarr").exists()
    # which cube is which: action=list reads what each records, whatever its name
    (tmp_path / "results" / "junk.zarr").mkdir()
    from pipeline import store

    with store.exclusive(str(tmp_path / "results" / "adaptive-chance.zarr")):  # a study writes
        out = _run(tmp_path, "action=list")
    assert out.returncode == 0, out.stderr
    rows = {line.split()[0]: line for line in out.stdout.splitlines()[2:]}
    assert out.stdout.splitlines()[0] == "cubes in results/, newest first (3):"
    small = rows["adaptive-small.zarr"].split()
    assert small[1:3] == ["adaptive", "kh1_04"] and "E{pi_elec} <= 6 W" in rows[small[0]]
    assert "finished, answers for 1 of 1 cases" in rows["adaptive-small.zarr"]
    assert "being written by a study now" in rows["adaptive-chance.zarr"]
    assert "not a cube of this pipeline" in rows["junk.zarr"]
    out = _run(tmp_path, "action=list", "store=.")  # the directory given: the Sobol cubes
    rows = {line.split()[0]: line for line in out.stdout.splitlines()[2:]}
    assert set(rows) == {"sobol.zarr", "sobol2.zarr"} and "sobol" in rows["sobol.zarr"].split()


def test_a_design_outside_the_designs_space_is_named():
    with pytest.raises(
        ConfigError, match=r"`sweep.designs.kh1_04\[0\]` must be within sweep.stiffness_ratio"
    ):
        make("sweep=sobol", "sweep.designs.kh1_04=[1e9,0.01]")
    cfg = make("sweep=sobol", "sweep.designs.kh1_04=[1950,0.0075]")
    assert cfg.sweep.designs == {"kh1_04": [1950.0, 0.0075]}


@pytest.mark.parametrize(
    "where, says",
    [
        ("file", "`store` for action=list must be a directory of cubes"),
        ("s3://bucket/results", "`store` for action=list must be a local directory"),
        ("missing", "`store` for action=list must be a directory of cubes"),
    ],
)
def test_action_list_refuses_what_is_not_a_local_directory_in_one_line(where, says, tmp_path):
    (tmp_path / "file").write_text("x")
    target = where if "://" in where else str(tmp_path / where)
    out = _run(tmp_path, "action=list", f"store={target}")
    assert out.returncode == 2, out.stdout + out.stderr
    (line,) = out.stderr.strip().splitlines()
    assert line.startswith("error: ") and says in line


def test_action_list_of_an_empty_directory_says_so(tmp_path):
    (tmp_path / "empty").mkdir()
    out = _run(tmp_path, "action=list", f"store={tmp_path / 'empty'}")
    assert out.returncode == 0 and out.stdout.startswith("no cube in ")
    out = _run(tmp_path, "action=list")  # no results/ here at all: nothing made yet
    assert out.returncode == 0 and "no cube in results/" in out.stdout
