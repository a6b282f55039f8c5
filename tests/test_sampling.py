"""The samples (pipeline/sampling.py, docs/MODEL.md section 7): plain draws as they always
were, and RQMC replicates keyed by (case, replicate) and the point, so that a sample is the
same whatever block computes it; each replicate a scrambled Sobol net."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from helpers.configs import make
from helpers.runs import QUICK, assert_same_cube
from scipy import stats

from pipeline.config import ConfigError
from pipeline.plan import block_runs
from pipeline.provenance import config_hash
from pipeline.sampling import PLAIN, VARIABLES, Sampling, Uncertainty, draws, standard_draws
from pipeline.studies import make_plan

KH1 = Uncertainty.paper(0.1, 0.1, 0.4)


def test_plain_draws_are_the_per_variable_draws_of_before():
    samples = np.arange(7, 40)
    got = draws(PLAIN, 20100, "kh1_04", KH1, samples)
    for v in VARIABLES:
        want = standard_draws(20100, "kh1_04", v, KH1.delta(v), samples)
        assert np.array_equal(got[v], want), v


@pytest.mark.parametrize("design", [None, np.arange(3)[None, :]])
def test_an_rqmc_sample_is_the_same_whatever_else_is_drawn_with_it(design):
    rq = Sampling("rqmc", 16)
    every = draws(rq, 5, "kh1_04", KH1, np.arange(64)[:, None], design)
    some = np.array([50, 3, 17, 16, 63])[:, None]
    part = draws(rq, 5, "kh1_04", KH1, some, design)
    for v in VARIABLES:
        assert np.array_equal(part[v], every[v][some[:, 0]]), v


def test_each_replicate_is_a_scrambled_net_stratified_in_every_variable():
    """A Sobol net of m points has exactly one point in each of the m equal intervals of
    each coordinate; the Gamma CDF maps the draws back to those points."""
    m = 32
    rq = Sampling("rqmc", m)
    g = draws(rq, 11, "kh1_04", KH1, np.arange(4 * m))
    for v in VARIABLES:
        d = KH1.delta(v)
        u = stats.gamma.cdf(g[v], 1.0 / d**2, scale=d**2)
        for r in range(4):
            cells = np.floor(u[r * m : (r + 1) * m] * m).astype(int)
            assert sorted(cells) == list(range(m)), (v, r)
    # independent scrambles: no two replicates share their points
    first = [tuple(g["k_h1"][r * m : r * m + 3]) for r in range(4)]
    assert len(set(first)) == 4


def test_replicate_means_are_unbiased_and_far_less_variable_than_plain_means():
    m, R = 16, 400
    rq = draws(Sampling("rqmc", m), 3, "kh1_04", KH1, np.arange(m * R))
    mc = draws(PLAIN, 3, "kh1_04", KH1, np.arange(m * R))
    for v in VARIABLES:
        means = rq[v].reshape(R, m).mean(axis=1)
        se = means.std(ddof=1) / np.sqrt(R)
        assert abs(means.mean() - 1.0) < 4 * se + 1e-12, v
        plain = mc[v].reshape(R, m).mean(axis=1).std(ddof=1)
        assert means.std(ddof=1) < plain / 4, v  # the mean of the draws: a smooth integrand


def test_a_case_without_uncertainty_draws_ones():
    g = draws(Sampling("rqmc", 8), 0, "deterministic", Uncertainty(), np.arange(16))
    assert all(np.array_equal(g[v], np.ones(16)) for v in VARIABLES)


@pytest.mark.parametrize("chunk", [8, 32])
def test_an_rqmc_grid_plan_computes_the_same_samples_whatever_its_blocks(chunk):
    sweep = make(
        *QUICK,
        "sweep.sampling=rqmc",
        "sweep.points=8",
        "sweep.samples=32",
        f"sweep.chunks.sample={chunk}",
    ).sweep
    plan = make_plan(sweep)
    seen = {}
    for block in plan.blocks:
        columns, idx = block_runs(plan, block)
        cases = plan.coords["case"][block.region[0]][idx[0]]
        samples = idx[3] + block.region[3].start
        for case, s, k_i in zip(cases, samples, columns["k_i"], strict=True):
            seen.setdefault((case, int(s)), set()).add(float(k_i))
    for (case, s), values in seen.items():
        assert len(values) == 1  # common random numbers: the same at every design
        want = draws(plan.sampling, plan.seed, case, plan.case(case), np.array([s]))["k_i"]
        assert values == {float(want[0] * sweep.base.k_i)}


def test_the_sampling_is_part_of_the_configuration_only_when_it_is_rqmc():
    plain = make(*QUICK)
    assert plain.sweep.sampler == PLAIN
    assert config_hash(make(*QUICK, "sweep.sampling=mc", "sweep.points=64")) == config_hash(plain)
    rq = make(*QUICK, "sweep.sampling=rqmc", "sweep.points=4")
    assert rq.sweep.sampler == Sampling("rqmc", 4) and config_hash(rq) != config_hash(plain)
    assert config_hash(make(*QUICK, "sweep.sampling=rqmc", "sweep.points=2")) != config_hash(rq)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["sweep.sampling=sobol"], "`sweep.sampling` must be one of rqmc, mc; got 'sobol'"),
        (
            ["sweep.sampling=rqmc", "sweep.points=12"],
            "`sweep.points` must be a power of 2 (the points of a Sobol net); got 12",
        ),
        (["sweep.sampling=rqmc", "sweep.points=8192"], "`sweep.points` must be <= 4096"),
        (
            ["sweep.sampling=rqmc", "sweep.points=8", "sweep.samples=12"],
            "`sweep.samples` must be a multiple of sweep.points (8) with sweep.sampling=rqmc",
        ),
        (
            ["sweep=adaptive", "sweep.screen_points=16", "sweep.screen_n0=20"],
            "`sweep.max_runs` must be >= the screening's first 83200 runs (13 x 20 designs x "
            "screen_n0 20 x 16 points)",
        ),
        (
            ["sweep=adaptive", "sweep.screen_points=3"],
            "`sweep.screen_points` must be a power of 2 (a Sobol net's points); got 3",
        ),
        (
            ["sweep=adaptive", "sweep.alpha_split.select=0.7"],
            "`sweep.alpha_split` must be shares that sum to 1; they sum to 1.1",
        ),
        (
            ["sweep=adaptive", "sweep.looks=0"],
            "`sweep.looks` must be",
        ),
    ],
)
def test_bad_sampling_settings_name_the_key(overrides, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        make(*QUICK, *overrides)


def _known_mean_cube(
    sampling: Sampling, n: int, replications: int, *, kinked: bool = False
) -> tuple[xr.Dataset, float]:
    """A cube whose J is known in closed form, with ``replications`` independent designs
    (draws keyed by design): pi_imp = 1000 G_kh1 G_ki (mean 1000), or, ``kinked``, the
    skewed 1000 max(G_kh1 - 1, 0)."""
    d = KH1.delta("k_h1")
    a, theta = 1.0 / d**2, d**2
    g = draws(sampling, 7, "kh1_04", KH1, np.arange(n)[None, :], np.arange(replications)[:, None])
    if kinked:
        exact = 1000 * (stats.gamma.sf(1, a + 1, scale=theta) - stats.gamma.sf(1, a, scale=theta))
        imp = 1000 * np.maximum(g["k_h1"] - 1, 0)
    else:
        exact, imp = 1000.0, 1000 * g["k_h1"] * g["k_i"]
    shape = (1, replications, 1, n)
    ds = xr.Dataset(
        {
            "pi_imp": (("case", "stiffness_ratio", "gap", "sample"), imp.reshape(shape)),
            "pi_elec": (("case", "stiffness_ratio", "gap", "sample"), np.ones(shape)),
            "status": (("case", "stiffness_ratio", "gap", "sample"), np.zeros(shape, np.int8)),
        },
        coords={
            "case": ["kh1_04"],
            "stiffness_ratio": np.arange(replications, dtype=float),
            "gap": [0.01],
            "sample": np.arange(n),
            "cov_k_h1": ("case", [d]),
        },
        attrs={"points_per_replicate": sampling.points},
    )
    return ds, exact


@pytest.mark.parametrize("sampling", [PLAIN, Sampling("rqmc", 8)])
def test_the_95_percent_intervals_cover_a_known_mean_95_percent_of_the_time(sampling):
    """64 plain samples, or 8 replicates of 8 points, of a smooth integrand.  (On a skewed,
    kinked one, 8 replicates are too few units for the t approximation: docs/MODEL.md
    section 7.)"""
    from pipeline.analysis import robust_statistics

    reps = 500
    ds, exact = _known_mean_cube(sampling, 64, reps)
    st = robust_statistics(ds)
    covered = ((st["J_lo"] <= exact) & (exact <= st["J_hi"])).values.mean()
    tolerance = 3.5 * np.sqrt(0.95 * 0.05 / reps)
    assert abs(covered - 0.95) < tolerance, covered
    assert int(st["n_units"].values.ravel()[0]) == 64 // sampling.points


def test_rqmc_points_taken_for_units_would_misstate_the_error():
    """The same RQMC cube read as if its points were independent: the intervals are far too
    wide (they cover the mean nearly always), so the unit is what makes them right."""
    from pipeline.analysis import robust_statistics

    ds, exact = _known_mean_cube(Sampling("rqmc", 8), 64, 600, kinked=True)
    wrong = robust_statistics(ds.assign_attrs(points_per_replicate=1))
    right = robust_statistics(ds)
    assert float(wrong["se_J"].mean()) > 2 * float(right["se_J"].mean())
    assert ((wrong["J_lo"] <= exact) & (exact <= wrong["J_hi"])).values.mean() > 0.99


class Stopped(BaseException):
    """Stands for a kill at a chosen block write."""


RQMC = [
    *QUICK,
    "cluster=serial",
    "sweep.sampling=rqmc",
    "sweep.points=4",
    "sweep.samples=8",
    "sweep.chunks.sample=4",
    "progress=false",
]


def test_an_rqmc_cube_resumes_to_the_same_cube_after_a_stop_and_lost_chunks(
    tmp_path, monkeypatch, cli_run
):
    from pipeline import store
    from pipeline.analysis import robust_statistics

    assert cli_run(*RQMC, f"store={tmp_path / 'ref.zarr'}").returncode == 0
    ref = xr.open_zarr(tmp_path / "ref.zarr").load()
    assert ref.attrs["sampling"] == "rqmc" and ref.attrs["points_per_replicate"] == 4
    st = robust_statistics(ref)
    assert set(st["n_units"].sel(case="kh1_04").values.ravel()) == {2}  # 8 samples, 2 nets
    # the stored draws are the sampling's, sample by sample
    want = draws(Sampling("rqmc", 4), 20100, "kh1_04", KH1, np.arange(8))["k_i"]
    np.testing.assert_array_equal(ref["k_i"].sel(case="kh1_04").values[0, 0], want * 1e6)

    original, calls = store.write_block, {"n": 0}

    def stop_at_the_fifth(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 5:
            raise Stopped
        return original(*args, **kwargs)

    url = tmp_path / "a.zarr"
    monkeypatch.setattr(store, "write_block", stop_at_the_fifth)
    with pytest.raises(Stopped):
        cli_run(*RQMC, f"store={url}")
    monkeypatch.undo()
    out = cli_run(*RQMC, f"store={url}")
    assert out.returncode == 0 and "computing" in out.stdout, out.stdout  # the rest
    for lost in sorted((url / "pi_imp" / "c").rglob("*"))[-3:]:
        if lost.is_file():
            lost.unlink()
    out = cli_run(*RQMC, f"store={url}")
    assert out.returncode == 0 and "computing again" in out.stdout, out.stdout
    assert_same_cube(ref, xr.open_zarr(url).load())
