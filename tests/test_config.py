"""Every Hydra config group composes and loads into typed objects; bad values fail with
their key, the value and the rule."""

from __future__ import annotations

import itertools
import re

import pytest
from helpers.configs import compose_raw, make
from hydra.errors import ConfigCompositionException
from omegaconf.errors import ValidationError

from pipeline.config import (
    ClusterConf,
    Config,
    ConfigError,
    SolverConf,
    SweepConf,
    load,
    register,
)
from pipeline.provenance import config_hash
from pipeline.sampling import PLAIN, Sampling

pytestmark = pytest.mark.kernel_free  # no kernel to wait for (conftest)

register()

SWEEPS = ["robust", "sensitivity", "smoke", "adaptive"]
SOLVERS = ["event", "paper_rk4"]
CLUSTERS = ["local", "address", "slurm", "serial"]


@pytest.mark.parametrize(
    "sweep, solver_, cluster", list(itertools.product(SWEEPS, SOLVERS, CLUSTERS))
)
def test_every_group_composes_and_loads_typed(sweep, solver_, cluster):
    extra = ["cluster.address=tcp://127.0.0.1:8786"] if cluster == "address" else []
    cfg = make(f"sweep={sweep}", f"solver={solver_}", f"cluster={cluster}", *extra)
    assert isinstance(cfg, Config) and isinstance(cfg.sweep, SweepConf)
    assert isinstance(cfg.solver, SolverConf) and cfg.cluster.kind == cluster
    assert cfg.sweep.name == sweep and cfg.spec.method == solver_


def test_the_main_job_is_the_adaptive_study_with_rqmc_and_the_grid_keeps_the_papers_size():
    cfg = make()
    sw = cfg.sweep
    assert sw.name == "adaptive" and sw.sampling == "rqmc" and sw.points == 16
    assert (sw.screen_points, sw.screen_n0, sw.screen_looks) == (2, 4, 8)
    assert (sw.n0, sw.looks, sw.refine_levels, sw.select_at) == (4, 9, 1, 6)
    assert sum(sw.alpha_split.values()) == pytest.approx(1.0)
    assert cfg.solver.T == 10.0 and cfg.cluster.kind == "local"
    for grid in (make("sweep=robust"), make("sweep=robust", "sweep.sampling=mc")):
        sw = grid.sweep
        assert sw.name == "robust" and sw.samples == 100
        assert len(sw.stiffness_ratio) == 13 and len(sw.gap) == 20
        assert sw.selected == ("deterministic", "ki_ci", "all_01", "kh1_04")
        assert sw.fixed == {"m_c": 0.3, "m_h": 0.5, "eccentricity": 0.01}
    assert make("sweep=robust").sweep.sampler == Sampling("rqmc", 4)
    assert make("sweep=robust", "sweep.sampling=mc").sweep.sampler == PLAIN  # the paper's


def test_the_solver_defaults_live_in_the_solver_alone():
    import solver

    for method in solver.METHODS:
        defaults = solver.method_options(method)
        raw = compose_raw(f"solver={method}")["solver"]
        set_here = {k for k in defaults if raw.get(k) is not None}
        assert set_here == set(), f"conf/solver/{method}.yaml repeats {set_here}"
        # null takes the solver's default (rtol: the integrator's, solver.DEFAULT_RTOL)
        resolved = solver.resolve_options(method, "penetration", 10.0, {})[1]
        assert dict(make(f"solver={method}").spec.options) == resolved
        assert {k: resolved[k] for k in defaults if defaults[k] is not None} == {
            k: v for k, v in defaults.items() if v is not None
        }
        with pytest.raises(TypeError):  # and no caller can change them for everyone
            defaults["max_steps"] = 1


def test_the_spec_is_resolved_once_and_travels_as_it_is():
    import pickle

    cfg = make("sweep=smoke", "solver.rtol=1e-6")
    assert cfg.spec is cfg.spec  # resolved once, not per use
    assert cfg.spec.option("rtol") == 1e-6
    again = pickle.loads(pickle.dumps(cfg))
    assert again.spec == cfg.spec and again == cfg


def test_overrides_named_by_the_issue():
    cfg = make(
        "sweep=robust",
        "sweep.sampling=mc",
        "sweep.samples=7",
        "sweep.select=[ki_ci,kh1_04]",
        "sweep.seed=3",
        "sweep.c_elec=5.5",
        "store=cubes/x.zarr",
        "solver.T=2.5",
        "cluster.n_workers=2",
        "cluster.address=tcp://127.0.0.1:9999",
        "overwrite=true",
        "sweep.gap=[0.01,0.02]",
    )
    from pipeline.studies import make_plan

    plan = make_plan(cfg.sweep)  # the overrides reach what is computed
    assert plan.shape == (2, 13, 2, 7) and plan.seed == 3
    assert list(plan.coords["case"]) == ["ki_ci", "kh1_04"]
    assert cfg.spec.T == 2.5 and cfg.store_path() == "cubes/x.zarr"
    assert (cfg.sweep.c_elec, cfg.cluster.n_workers, cfg.overwrite) == (5.5, 2, True)


def test_unknown_keys_fail_at_composition():
    with pytest.raises(ConfigCompositionException, match="samplez"):
        make("sweep.samplez=3")


def test_the_schema_refuses_a_key_it_does_not_know_even_when_added_with_plus():
    with pytest.raises((ConfigCompositionException, ConfigError), match="samplez"):
        make("+sweep.samplez=3")


def test_non_numeric_sample_count_fails_at_composition():
    with pytest.raises((ConfigCompositionException, ValidationError), match="samples"):
        make("sweep.samples=many")


def test_unknown_sweep_fails_listing_the_options():
    with pytest.raises(ConfigCompositionException, match="sweep/nonexistent"):
        make("sweep=nonexistent")


@pytest.mark.parametrize(
    "override, message",
    [
        ("sweep.gap=[0.01,-0.002]", r"`sweep.gap\[1\]` must be finite and >= 0 m; got -0.002"),
        ("sweep.stiffness_ratio=[0.0]", r"`sweep.stiffness_ratio\[0\]` must be finite and > 0"),
        ("sweep.samples=0", r"`sweep.samples` must be an integer >= 1 and <= 2\*\*63 - 1; got 0"),
        ("sweep.samples=9223372036854775808", r"`sweep.samples` must be an integer >= 1 and <="),
        ("solver.max_steps=9223372036854775808", r"solver: `max_steps` must be an integer > 0 and"),
        ("solver.max_switches=0", r"solver: `max_switches` must be an integer > 0 and"),
        ("cluster.n_workers=99999999999999999999", r"`cluster.n_workers` must be an integer >= 1"),
        ("cluster.n_workers=1000000", r"`cluster.n_workers` must be at most [0-9]+ for a local"),
        (
            "sweep=adaptive sweep.select=[deterministic] sweep.max_runs=4",
            r"x one run each: no selected case has an uncertain field\); got 4",
        ),
        ("sweep.select=[ki_ci,typo]", r"`sweep.select` must be a case of sweep.cases"),
        ("sweep.c_elec=-1", r"`sweep.c_elec` must be finite and > 0 W"),
        ("sweep.chunks.sample=0", r"`sweep.chunks.sample` must be an integer >= 1"),
        ("+sweep.chunks.bogus=3", r"`sweep.chunks.bogus` must be a chunk size for one of"),
        ("sweep.fixed.m_h=-0.5", r"sweep.fixed.m_h: `m_h` must be finite and > 0 kg"),
        ("+sweep.fixed.k_h1=500", r"`sweep.fixed.k_h1` must be left to the sweep"),
        ("solver.T=-1", r"solver: `T` must be finite and > 0 s"),
        ("solver.rtol=0.5", r"solver: `rtol` must be a number in"),
        ("solver.dt_free=1e-4", r"`solver.dt_free` must be unset for method 'event'"),
        ("cluster.kind=cloud", r"`cluster.kind` must be one of local, address, slurm, serial"),
        ("cluster.n_workers=0", r"`cluster.n_workers` must be an integer >= 1"),
        (
            "solver.integrator=rk45",
            r"solver: `integrator` must be one of ark548, dopri5; "
            r"got 'rk45'",
        ),
        (
            "cluster.worker_timeout=0",
            r"`cluster.worker_timeout` must be a number of seconds "
            r"in \(0, 3600\]; got 0",
        ),
    ],
)
def test_bad_values_name_the_key_the_value_and_the_rule(override, message):
    raw = compose_raw(*override.split())  # Hydra accepts the type; the value rule refuses it
    with pytest.raises(ConfigError, match=message):
        load(raw)


def test_a_mapping_of_designs_or_box_sides_takes_integers():
    """OmegaConf's typed lists refused the 1580 of {kh1_04: [1580, 0.01]} ("Value 1580
    (int) is incompatible with type hint 'float'"); the values are numbers of one type."""
    sobol = make("sweep=sobol", "sweep.designs={kh1_04:[1580,0.011]}")
    assert sobol.sweep.designs == {"kh1_04": [1580.0, 0.011]}
    assert make("sweep=sobol", "sweep.designs={kh1_04:[1580.0,0.011]}") == sobol
    adaptive = make("sweep=adaptive", "+sweep.box.gap=[0,0.05]")
    assert adaptive.sweep.box == {"gap": [0.0, 0.05]}


def test_sensitivity_rules():
    with pytest.raises(ConfigError, match=r"`sweep.eccentricity.stop` must be > start"):
        make("sweep=sensitivity", "sweep.eccentricity.stop=0.001")
    with pytest.raises(ConfigError, match=r"`sweep.mass_ratio\[0\]` must be finite and > 0"):
        make("sweep=sensitivity", "sweep.mass_ratio=[-1.0]")


def test_a_mapping_with_a_wrong_type_or_an_unknown_key_is_a_config_error():
    raw = compose_raw("sweep=smoke")
    raw["sweep"]["samples"] = "many"
    with pytest.raises(ConfigError, match="samples"):
        load(raw)
    raw = compose_raw("sweep=smoke")
    raw["sweep"]["samplez"] = 3
    with pytest.raises(ConfigError, match="samplez"):
        load(raw)


def test_the_hash_ignores_what_does_not_change_results():
    a = make("sweep=smoke")
    b = make(
        "sweep=smoke",
        "cluster=serial",
        "store=/elsewhere.zarr",
        "progress=false",
        "sweep.c_elec=4.0",
    )
    assert config_hash(a) == config_hash(b)
    assert config_hash(a) != config_hash(make("sweep=smoke", "solver.T=5.0"))


def test_the_hash_resolves_defaults_and_drops_what_does_not_decide_values():
    base = config_hash(make("sweep=smoke"))
    assert config_hash(make("sweep=smoke", "solver.rtol=1e-5")) == base  # = the default
    assert config_hash(make("sweep=smoke", "solver.rtol=1e-6")) != base
    raw = compose_raw("sweep=smoke")
    raw["sweep"]["cases"]["all_01"]["k_i"]["cov"] = 0.3  # a case smoke does not select
    assert config_hash(load(raw)) == base
    assert config_hash(make("sweep=smoke", "+sweep.fixed.k_e=0.0533")) == base  # = default
    assert config_hash(make("sweep=smoke", "+sweep.fixed.k_e=0.06")) != base


@pytest.mark.parametrize(
    "sweep, name, text, value",
    [
        ("smoke", "mass_ratio", "[1.0]", [1.0]),
        ("sensitivity", "samples", "3", 3),
        ("robust", "pcs", "0.9", 0.9),
    ],
)
def test_each_kind_of_study_has_only_its_own_keys(sweep, name, text, value):
    """Each kind is its own configuration class: a key of another kind is refused by
    Hydra's composition and by ``load`` alike."""
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException, match=name):
        make(f"sweep={sweep}", f"sweep.{name}={text}")
    raw = compose_raw(f"sweep={sweep}")
    raw["sweep"][name] = value
    with pytest.raises(ConfigError, match=name):
        load(raw)


def test_the_hash_follows_the_solver_code(monkeypatch):
    import solver

    base = config_hash(make("sweep=smoke"))
    monkeypatch.setattr(solver, "code_version", lambda: "0.1.0+changed")
    assert config_hash(make("sweep=smoke")) != base


def test_a_coefficient_of_variation_above_one_is_refused():
    with pytest.raises(ConfigError, match=r"`sweep.cases.ki_ci.k_i.cov` must be <= 1"):
        make("sweep.cases.ki_ci.k_i.cov=30")


def test_an_unknown_method_is_named_first():
    with pytest.raises(ConfigError, match=r"`solver.method` must be one of event, paper_rk4"):
        make("solver.method=bogus")


def test_the_config_options_are_the_solvers():
    import dataclasses

    import solver
    from pipeline.config import _METHOD_OPTIONS

    assert set(_METHOD_OPTIONS) == set(solver.METHODS)
    fields = {f.name for f in dataclasses.fields(SolverConf)}
    assert solver.method_options("event") is solver.EVENT_OPTIONS
    assert solver.method_options("paper_rk4") is solver.PAPER_OPTIONS
    for method in solver.METHODS:
        defaults = solver.method_options(method)
        settable = set(defaults) - {"audit"}  # the energy audit is for single runs only
        assert set(_METHOD_OPTIONS[method]) == settable and settable <= fields


def test_a_loaded_configuration_is_read_only():
    import dataclasses

    cfg = make("sweep=smoke")
    for obj, name, value in (
        (cfg.solver, "T", 2.0),
        (cfg.sweep, "samples", 3),
        (cfg.cluster, "kind", "serial"),
        (cfg, "store", "x.zarr"),
        (cfg.sweep.case_table["ki_ci"], "laws", ()),
    ):
        with pytest.raises(dataclasses.FrozenInstanceError, match=name):
            setattr(obj, name, value)
    changed = dataclasses.replace(cfg, solver=dataclasses.replace(cfg.solver, T=2.0))
    assert changed.spec.T == 2.0 and cfg.spec.T == 10.0  # a changed copy, checked, resolved
    with pytest.raises(ConfigError, match="`T` must be finite and > 0 s"):
        dataclasses.replace(cfg.solver, T=-1.0)


@pytest.mark.parametrize("address", ["notaurl", "foo://x:1", "tcp://host", "tcp://h:1:2"])
def test_a_malformed_scheduler_address_is_refused(address):
    with pytest.raises(ConfigError, match=r"`cluster.address` must be SCHEME://HOST:PORT"):
        make(f"cluster.address={address}")


@pytest.mark.parametrize(
    "address",
    ["tcp://127.0.0.1:8786", "tls://sched.example:8786", "10.0.0.5:8786", "ucx://node-3:8786"],
)
def test_well_formed_scheduler_addresses_load(address):
    assert make(f"cluster.address={address}").cluster.address == address


@pytest.mark.parametrize(
    ("walltime", "lifetime", "expected"),
    [
        ("01:00:00", None, (3240, 90)),  # a margin of a tenth: 6 min, staggered by 90 s
        ("1-00:00:00", None, (85800, 150)),  # at most 10 min
        ("00:01:00", None, (40, 5)),  # at least 20 s
        ("0:20", None, (10, 2)),  # at most half the walltime
        ("60", "45", (2700, 225)),  # MM: an hour; an explicit lifetime of 45 min
        ("01:00:00", "0", None),  # stays until the job ends
    ],
)
def test_a_worker_leaves_its_job_before_the_walltime(walltime, lifetime, expected):
    conf = ClusterConf(kind="slurm", walltime=walltime, lifetime=lifetime)
    assert conf.worker_lifetime() == expected


@pytest.mark.parametrize(
    ("key", "value", "rule"),
    [
        ("walltime", "1h", "must be a SLURM time: MM, MM:SS, HH:MM:SS"),
        ("walltime", "0", "above 0"),
        ("lifetime", "02:00:00", "below `cluster.walltime` '01:00:00'"),
        ("lifetime", "soon", "must be null, 0 or a SLURM time"),
        ("memory", "lots", "must be a size such as 4GB"),
    ],
)
def test_bad_slurm_times_are_named(key, value, rule):
    with pytest.raises(ConfigError, match=re.escape(f"`cluster.{key}` ")) as err:
        ClusterConf(kind="slurm", **{key: value})
    assert rule in str(err.value) and repr(value) in str(err.value)
