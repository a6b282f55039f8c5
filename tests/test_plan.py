"""Planning and sampling are pure: plain asserts, no Dask, no Zarr."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from helpers.configs import make
from scipy import stats

from pipeline.plan import block_runs
from pipeline.sampling import standard_draws
from pipeline.studies import make_plan

pytestmark = pytest.mark.kernel_free  # no kernel to wait for (conftest)


def robust(*overrides):
    """The grid study's configuration (the main job is the adaptive study)."""
    return make("sweep=robust", *overrides)


def plan_for(*overrides):
    return make_plan(robust(*overrides).sweep)


def _covers_exactly_once(plan):
    seen = np.zeros(plan.shape, dtype=int)
    for b in plan.blocks:
        seen[b.region] += 1
        for s, c in zip(b.region, plan.chunks, strict=True):
            assert s.start % c == 0  # chunk-aligned: one task, one chunk
    return np.all(seen == 1)


def test_planning_imports_neither_dask_nor_zarr():
    import pipeline.plan  # noqa: F401

    code = "import sys, pipeline.plan, pipeline.sampling; print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed', 'zarr', 'xarray')))"  # noqa: E501
    import subprocess

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_robust_study_has_the_papers_size():
    plan = plan_for()
    assert plan.shape == (4, 13, 20, 100)
    assert plan.n_runs == 3 * 26_000 + 260  # the deterministic case: one sample per design
    assert _covers_exactly_once(plan)


def test_the_sensitivity_sweep_has_20000_runs():
    plan = plan_for("sweep=sensitivity")
    assert plan.shape == (10, 10, 10, 20)
    assert plan.n_runs == 20_000
    assert _covers_exactly_once(plan)
    np.testing.assert_allclose(plan.coords["eccentricity"][[0, -1]], [0.003, 0.013])


def test_block_runs_match_their_counts_and_positions():
    plan = plan_for("sweep=smoke")
    seen = set()
    for b in plan.blocks:
        cols, idx = block_runs(plan, b)
        assert len(idx[0]) == b.n_runs and all(len(v) == b.n_runs for v in cols.values())
        for axis, i in enumerate(idx):
            assert np.all((0 <= i) & (i < b.shape()[axis]))
        cells = {
            tuple(int(i) + r.start for i, r in zip(p, b.region, strict=True))
            for p in zip(*idx, strict=True)
        }
        assert len(cells) == b.n_runs  # every run its own cell of the cube
        seen |= cells
    assert len(seen) == 9 + 2 * 9 * 8  # deterministic: one sample per design


def _parameters_by_run(plan):
    """(case, k index, g index, sample) -> (k_h1, k_i, c_i, gap) over the whole plan."""
    out = {}
    for b in plan.blocks:
        cols, idx = block_runs(plan, b)
        for j in range(len(idx[0])):
            key = tuple(int(r.start + i[j]) for r, i in zip(b.region, idx, strict=True))
            out[key] = tuple(cols[c][j] for c in ("k_h1", "k_i", "c_i", "gap"))
    return out


def test_samples_do_not_depend_on_the_block_layout():
    a = _parameters_by_run(plan_for("sweep=smoke"))
    b = _parameters_by_run(plan_for("sweep=smoke", "sweep.chunks.gap=1", "sweep.chunks.sample=3"))
    assert a == b


def test_samples_do_not_depend_on_which_cases_are_selected():
    both = _parameters_by_run(plan_for("sweep=smoke", "sweep.select=[ki_ci,kh1_04]"))
    alone = _parameters_by_run(plan_for("sweep=smoke", "sweep.select=[kh1_04]"))
    assert {k[1:]: v for k, v in both.items() if k[0] == 1} == {k[1:]: v for k, v in alone.items()}


def test_common_random_numbers_share_standardised_draws_across_designs():
    plan = plan_for("sweep=smoke")
    runs = _parameters_by_run(plan)
    ratios = plan.coords["stiffness_ratio"]
    case = list(plan.coords["case"]).index("kh1_04")
    for s in range(8):
        at = [(k, runs[(case, k, gi, s)]) for k in range(3) for gi in range(3)]
        g = [r[0] / (ratios[k] * 0.5) for k, r in at]  # K_h1's standardised draw
        assert np.ptp(g) < 1e-12
        assert len({r[1] for _, r in at}) == 1 and len({r[2] for _, r in at}) == 1  # K_i, C_i
    # and different samples differ
    assert len({runs[(case, 0, 0, s)][1] for s in range(8)}) == 8


def test_without_common_random_numbers_designs_draw_independently():
    runs = _parameters_by_run(plan_for("sweep=smoke", "sweep.common_random_numbers=false"))
    assert len({runs[(1, k, g, 0)][1] for k in range(3) for g in range(3)}) == 9  # K_i
    assert len({runs[(1, k, g, 0)][2] for k in range(3) for g in range(3)}) == 9  # C_i


def test_the_deterministic_case_uses_the_means():
    runs = _parameters_by_run(plan_for("sweep=smoke"))
    det = {k: v for k, v in runs.items() if k[0] == 0}
    assert {k[3] for k in det} == {0}  # one sample
    for (_, k, _, _), (k_h1, k_i, c_i, _) in det.items():
        assert (k_i, c_i) == (1e6, 1e3)
        assert k_h1 == pytest.approx([957.0, 1580.0, 2360.0][k] * 0.5)


@pytest.mark.parametrize("delta", [0.1, 0.4])
def test_standardised_draws_are_gamma_with_mean_one_and_cov_delta(delta):
    g = standard_draws(7, "case", "k_h1", delta, np.arange(4000))
    assert g.mean() == pytest.approx(1.0, abs=4 * delta / np.sqrt(4000))
    assert g.std(ddof=1) == pytest.approx(delta, rel=0.06)
    ks = stats.kstest(g, stats.gamma(a=1 / delta**2, scale=delta**2).cdf)
    assert ks.pvalue > 1e-3
    assert np.all(g > 0)


def test_draws_are_reproducible_and_keyed():
    a = standard_draws(1, "ki_ci", "k_i", 0.1, np.array([3, 5]))
    assert np.array_equal(a, standard_draws(1, "ki_ci", "k_i", 0.1, np.array([3, 5])))
    assert a[0] == standard_draws(1, "ki_ci", "k_i", 0.1, np.array([3]))[0]
    assert a[0] != standard_draws(2, "ki_ci", "k_i", 0.1, np.array([3]))[0]
    assert a[0] != standard_draws(1, "ki_ci", "c_i", 0.1, np.array([3]))[0]
    assert np.all(standard_draws(1, "x", "k_i", 0.0, np.arange(5)) == 1.0)


@pytest.mark.parametrize(
    "overrides",
    [
        ("sweep=smoke",),
        ("sweep=sensitivity",),
        ("sweep=robust",),
        ("sweep=robust", "sweep.sampling=mc", "sweep.samples=7", "sweep.chunks.sample=3"),
        ("sweep=smoke", "sweep.select=[deterministic]", "sweep.chunks.gap=2"),
        ("sweep=sensitivity", "sweep.chunks.eccentricity=7", "sweep.chunks.mass_ratio=3"),
        ("sweep=robust", "sweep.samples=300", "sweep.chunks.case=4"),
        ("sweep=robust", "sweep.samples=300", "sweep.chunks.case=2"),
        ("sweep=robust", "sweep.samples=300", "sweep.chunks.case=3"),
    ],
)
def test_the_plans_size_by_arithmetic_is_the_plans(overrides):
    cfg = make(*overrides)
    plan = make_plan(cfg.sweep)
    runs, blocks, cells = cfg.sweep.size()
    assert (runs, blocks, cells) == (plan.n_runs, len(plan.blocks), int(np.prod(plan.shape)))


def test_a_plan_beyond_the_limits_is_refused_with_its_figures_before_anything_is_allocated():
    from pipeline.config import ConfigError

    with pytest.raises(ConfigError) as e:  # 10^9 samples: 1.56e9 blocks, refused outright
        robust("sweep.samples=1000000000")
    assert "at most 10,000,000 blocks (the plan has 780,000,000,260 runs in 1,560,000,052" in (
        str(e.value)
    )
    # 780 million runs: within the limit on runs; in chunks of 1,000 samples, on blocks too
    assert robust("sweep.samples=1000000", "sweep.chunks.sample=1000").sweep.size()[1] == 156_052
    with pytest.raises(ConfigError) as e:  # in the production chunks, beyond it on blocks
        robust("sweep.samples=1000000")
    assert "780,000,260 runs in 1,560,052 blocks" in str(e.value)
    with pytest.raises(ConfigError) as e:
        robust("sweep.samples=700000")
    msg = str(e.value)
    assert "`sweep` plans 546,000,260 runs in 1,092,052 blocks" in msg
    assert "set sweep.allow_large=true to run it anyway" in msg
    assert robust("sweep.samples=700000", "sweep.allow_large=true").sweep.size()[1] == 1_092_052
