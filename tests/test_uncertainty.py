"""The uncertainty model the user writes (pipeline/sampling.py, docs/MODEL.md section 7):
each law's moments, the paper's cases drawing what they drew before laws were a choice,
cases of one's own from the command line, and their clear errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr
from helpers.configs import compose_raw, make
from helpers.runs import QUICK, run_pipeline
from scipy import stats

from pipeline.config import ConfigError, load
from pipeline.plan import block_runs
from pipeline.sampling import LAWS, PLAIN, Law, Sampling, Uncertainty, draws, standard_draws
from pipeline.studies import make_plan

KH1 = Uncertainty.paper(0.1, 0.1, 0.4)


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("cov", [0.05, 0.3])
def test_each_law_has_mean_one_and_its_coefficient_of_variation(law, cov):
    """The standardised multiplier G: mean 1 and sd cov (a normal's truncation at 0 moves
    them by less than 1e-3 at these covs), in closed form and in draws, plain and RQMC."""
    g = Law(law, cov).dist()
    if law == "normal":  # the parent's mean and sd, the truncated law's a little above
        assert 0 <= g.mean() - 1.0 < 1e-3 and g.std() == pytest.approx(cov, rel=3e-3)
    else:
        assert g.mean() == pytest.approx(1.0, abs=1e-12) and g.std() == pytest.approx(cov)
    assert g.ppf(1e-12) > 0  # every law stays positive
    n = 4096
    for sampling in (PLAIN, Sampling("rqmc", 256)):
        x = draws(sampling, 3, "mine", Uncertainty.of(r=Law(law, cov)), np.arange(n))["r"]
        assert abs(x.mean() - 1.0) < 5 * cov / math.sqrt(n), sampling
        assert x.std() == pytest.approx(cov, rel=0.08), sampling
        # the draws follow the law: a Kolmogorov-Smirnov test at 1e-4
        assert stats.kstest(x, g.cdf).pvalue > 1e-4, sampling


def test_a_normal_law_is_truncated_at_zero_and_a_uniform_one_has_its_support():
    normal = Law("normal", 1.0).dist()  # a sixth of the parent's mass below 0 cut away
    assert normal.cdf(0.0) == 0.0 and normal.mean() > 1.0
    lo, hi = Law("uniform", 0.2).dist().support()
    assert (lo, hi) == pytest.approx((1 - 0.2 * math.sqrt(3), 1 + 0.2 * math.sqrt(3)))
    u = draws(PLAIN, 1, "c", Uncertainty.of(k_e=Law("uniform", 0.2)), np.arange(2000))["k_e"]
    assert lo <= u.min() and u.max() <= hi


def test_the_papers_cases_draw_the_samples_they_drew_before_laws_were_a_choice():
    """Printed by the sampling module of the revision before (its cases keyed by their
    printed names kh1_0.4 and all_0.1, which are now aliases)."""
    mc = draws(PLAIN, 20100, "kh1_04", KH1, np.array([0, 7]))
    assert mc["k_i"].tolist() == [0.9537413388272761, 0.9609415918728862]
    assert mc["c_i"].tolist() == [0.8965371957816112, 0.9317670636009726]
    assert mc["k_h1"].tolist() == [0.919599714289697, 1.5612758982460184]
    rq = draws(Sampling("rqmc", 8), 20100, "kh1_04", KH1, np.array([0, 13]))
    np.testing.assert_allclose(rq["k_i"], [1.0257526663704553, 1.1861078332018449], rtol=1e-14)
    np.testing.assert_allclose(rq["c_i"], [1.2692740789516492, 0.8310160862297261], rtol=1e-14)
    np.testing.assert_allclose(rq["k_h1"], [1.0576033791593813, 0.9100334470894386], rtol=1e-14)
    ki_ci = draws(Sampling("rqmc", 8), 20100, "ki_ci", Uncertainty.paper(0.1, 0.1), [3])
    np.testing.assert_allclose(ki_ci["k_i"], [1.0667408211965623], rtol=1e-14)
    assert ki_ci["k_h1"].tolist() == [1.0]


def test_a_new_field_adds_a_coordinate_and_leaves_the_others_own_draws_alone():
    mine = Uncertainty.of(k_i=Law(cov=0.1), r=Law("normal", 0.05))
    assert mine.variables == ("k_i", "c_i", "k_h1", "r")
    g = draws(PLAIN, 5, "mine", mine, np.arange(16))
    # plain draws are keyed per variable: k_i's are those of a case without r
    assert np.array_equal(g["k_i"], standard_draws(5, "mine", "k_i", 0.1, np.arange(16)))
    assert np.all(g["c_i"] == 1.0) and np.all(g["k_h1"] == 1.0)
    assert len(np.unique(g["r"])) == 16


def test_a_case_of_ones_own_from_the_command_line_is_sampled_and_stored(tmp_path):
    cfg = make(
        *QUICK,
        "sweep.cases.mine.r.law=normal",
        "sweep.cases.mine.r.cov=0.05",
        "sweep.select=[mine,kh1_0.4]",
    )  # the paper's name is an alias
    assert cfg.sweep.selected == ("mine", "kh1_04")
    assert cfg.sweep.case_table["mine"].law("r") == Law("normal", 0.05)
    plan = make_plan(cfg.sweep)
    assert plan.sampled == ("k_i", "c_i", "k_h1", "r")
    columns, idx = block_runs(plan, plan.blocks[0])
    assert np.all(columns["r"] != cfg.sweep.base.r) and np.all(columns["k_i"] == 1e6)
    store = tmp_path / "mine.zarr"
    out = run_pipeline(
        *QUICK,
        "cluster=serial",
        f"store={store}",
        "sweep.cases.mine.r.law=normal",
        "sweep.cases.mine.r.cov=0.05",
        "sweep.select=[mine,kh1_0.4]",
    )
    assert out.returncode == 0, out.stderr
    ds = xr.open_zarr(store)
    assert list(ds.case.values) == ["mine", "kh1_04"]
    assert list(ds.law_r.values) == ["normal", "constant"] and ds.cov_r.values.tolist() == [0.05, 0]
    assert ds.r.attrs["units"] == "ohm"
    r = ds.r.sel(case="mine").isel(stiffness_ratio=0, gap=0).values
    assert np.all(np.isfinite(r)) and np.all(r > 0) and abs(r.mean() / 0.307 - 1) < 0.1
    assert np.all(
        ds.r.sel(case="kh1_04").values[np.isfinite(ds.r.sel(case="kh1_04").values)] == 0.307
    )


def test_laws_every_case_shares_and_a_case_of_ones_own_override_them():
    cfg = make("sweep=robust", "sweep.uncertain.k_e.cov=0.02", "sweep.cases.kh1_04.k_e.cov=0")
    assert cfg.sweep.case_table["ki_ci"].law("k_e") == Law("gamma", 0.02)
    assert not cfg.sweep.case_table["kh1_04"].law("k_e").random
    assert cfg.sweep.case_table["deterministic"].random  # the shared laws reach every case
    # a field with a law takes its nominal value from sweep.fixed
    fixed = make("sweep=robust", "+sweep.fixed.k_i=2e6")
    assert fixed.sweep.base.k_i == 2e6


@pytest.mark.parametrize(
    "overrides, message",
    [
        (
            ["sweep.cases.mine.rr.cov=0.1"],
            r"`sweep.cases.mine.rr` must be a solver.Parameters field .*did you mean 'r'",
        ),
        (
            ["sweep.cases.mine.r.law=beta"],
            r"`sweep.cases.mine.r.law` must be one of gamma, lognormal, normal, uniform; "
            r"got 'beta'",
        ),
        (
            ["sweep.cases.mine.r.covv=0.1"],
            r"`sweep.cases.mine.r.covv` must be left out: a law has the keys law and cov; "
            r"did you mean 'cov'",
        ),
        (["sweep.cases.mine.r.cov=-0.1"], r"`sweep.cases.mine.r.cov` must be finite and >= 0"),
        (
            ["sweep.cases.mine.r.law=uniform", "sweep.cases.mine.r.cov=0.7"],
            r"`sweep.cases.mine.r.cov` must be <= 0.577 for a uniform law",
        ),
        (
            ["sweep.cases.mine.gap.cov=0.1"],
            r"`sweep.cases.mine.gap` must be left out: the gap is a design variable",
        ),
        (
            ["sweep.select=[kh1_4]"],
            r"`sweep.select` must be a case of sweep.cases \(deterministic, ki_ci, all_01, "
            r"kh1_04\); did you mean 'kh1_04'",
        ),
        (["sweep.select=[]"], r"`sweep.select` must be a non-empty list of case names"),
        (
            ["+sweep.fixed.c_pin=0", "sweep.uncertain.c_pin.cov=0.1"],
            r"`sweep.uncertain.c_pin.cov` must be 0: the nominal c_pin is 0",
        ),
    ],
)
def test_a_bad_law_or_case_is_named_with_its_rule(overrides, message):
    with pytest.raises(ConfigError, match=message):
        make("sweep=robust", *overrides)


def test_a_case_name_must_be_a_config_key_and_the_printed_names_are_aliases():
    raw = compose_raw("sweep=robust")
    raw["sweep"]["cases"]["kh1_0.4"] = {"k_h1": {"cov": 0.4}}
    with pytest.raises(
        ConfigError, match=r"`sweep.cases` must be a config key: the paper's 'kh1_0.4' is 'kh1_04'"
    ):
        load(raw)
    raw = compose_raw("sweep=robust")
    raw["sweep"]["cases"]["my case"] = {}
    with pytest.raises(ConfigError, match=r"`sweep.cases` must be a case name of up to 64"):
        load(raw)


def test_the_old_list_of_cases_gets_one_line_that_points_to_select():
    from hydra.errors import HydraException

    from pipeline.__main__ import error_line

    with pytest.raises(HydraException) as caught:
        compose_raw("sweep=robust", "sweep.cases=[ki_ci]")
    assert error_line(caught.value) == (
        "`sweep.cases` must be a mapping, not a list (the table of uncertainty cases, "
        "{name: {field: {law, cov}}}; to compute some of them, name them in sweep.select, as "
        "in sweep.select=[ki_ci,kh1_04])"
    )


def test_the_recorded_configuration_keeps_the_order_of_the_cases():
    """A cube records its configuration as canonical JSON, whose keys are sorted: the
    cases computed are named in order, so the recorded plan is the plan that was run."""
    import json

    from pipeline.config import load_recorded
    from pipeline.provenance import canonical

    cfg = make("sweep=robust", "sweep.cases.mine.r.cov=0.05")
    again = load_recorded(json.loads(canonical(cfg.as_dict())))
    assert (
        again.sweep.selected
        == cfg.sweep.selected
        == ("deterministic", "ki_ci", "all_01", "kh1_04", "mine")
    )


def test_the_papers_cases_are_the_configurations():
    table = make("sweep=robust").sweep.case_table
    assert table["kh1_04"] == Uncertainty.paper(0.1, 0.1, 0.4)
    assert table["ki_ci"] == Uncertainty.paper(0.1, 0.1)
    assert table["deterministic"] == Uncertainty() and not table["deterministic"].random


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["sweep.cases.mine.r.law=normal"], r"`sweep.cases.mine.r.cov` must be given with the law"),
        (["sweep.cases.mine.k_i.cov=1e-300"], r"`sweep.cases.mine.k_i.cov` must be 0 or >= 1e-06"),
    ],
)
def test_a_law_without_its_spread_or_with_none_to_speak_of_is_named(overrides, message):
    with pytest.raises(ConfigError, match=message):
        make("sweep=robust", *overrides)


def test_a_draw_at_the_edge_of_the_unit_interval_stays_positive():
    for law in (Law("normal", 0.02), Law("uniform", 1 / math.sqrt(3)), Law("lognormal", 0.3)):
        assert np.all(law.ppf(np.array([0.0, 1e-300])) > 0), law
