"""The model's switches (docs/MODEL.md section 3): each printed form against a right-hand
side written here, independently of the solver, and the energy balance under each."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import IMPACTING, NO_IMPACT, SLIDING
from scipy.integrate import solve_ivp

import solver
from solver._model import N_DERIVED, derive, stored_energy

PRINTED = {"rail_friction": "printed"}


def _free_rhs(p: solver.Parameters, rail_sign: float):
    """The equations of motion with no barrier force, from the Lagrangian as docs/MODEL.md
    section 2 writes them, the 2 x 2 mass matrix solved numerically; ``rail_sign`` +1 is the
    dissipative rail friction, -1 the printed eq. (11).  A sixth state integrates c."""
    big_m = p.m_c + p.m_h
    d = p.eccentricity
    c_int = 2.0 * p.zeta_int * math.sqrt(p.m_h * p.k_h1)
    k_h3 = p.r_h * p.k_h1

    def f(_t, y):
        a, w, c, h, hd, _ = y
        s, k = math.sin(a), math.cos(a)
        susp = c_int * hd + p.k_h1 * h + k_h3 * h**3
        mass = np.array([[p.j_m + big_m * d * d * s * s, -p.m_h * d * s],
                         [-p.m_h * d * s, p.m_h]])  # fmt: skip
        bracket = (p.b_m + big_m * d * d * s * k * w + p.c_pin * d * d * k * k
                   + rail_sign * p.c_ext * d * d * s * s)  # fmt: skip
        rhs = np.array([p.k_e * c - w * bracket, p.m_h * d * k * w * w - susp])
        acc = np.linalg.solve(mass, rhs)
        return [w, acc[0], (p.nu - p.r * c - p.k_e * w) / p.l, hd, acc[1], c]

    return f


@pytest.mark.parametrize("rail, sign", [("dissipative", 1.0), ("printed", -1.0)])
def test_the_rail_friction_switch_against_an_independent_right_hand_side(rail, sign):
    p, T = NO_IMPACT, 0.5
    y0 = [0.0, 0.0, p.nu / p.r, 0.0, 0.0, 0.0]
    ref = solve_ivp(_free_rhs(p, sign), (0.0, T), y0, method="DOP853", rtol=1e-11,
                    atol=1e-13)  # fmt: skip
    run = solver.simulate(p, T=T, rtol=1e-10, model={"rail_friction": rail})
    assert run.ok and run.n_imp == 0
    np.testing.assert_allclose(run.final_state, ref.y[:5, -1], rtol=1e-7, atol=1e-10)
    assert run.pi_elec == pytest.approx(p.nu * ref.y[5, -1] / T, rel=1e-8)
    other = solver.simulate(p, T=T, rtol=1e-10, model={"rail_friction": {
        "dissipative": "printed", "printed": "dissipative"}[rail]})  # fmt: skip
    assert abs(other.final_state[1] - run.final_state[1]) > 1e-3 * abs(run.final_state[1])


def _stored(p: solver.Parameters, y: np.ndarray) -> float:
    q = np.empty(N_DERIVED)
    derive(p.as_row(), q)
    return stored_energy(np.ascontiguousarray(y), q)


@pytest.mark.parametrize("p", [IMPACTING, SLIDING], ids=["impacting", "sliding"])
@pytest.mark.parametrize("rail", ["dissipative", "printed"])
def test_the_energy_balance_closes_under_each_rail_friction(p, rail):
    """int nu c dt = dissipation (the printed rail's term with its sign: energy in) +
    barrier work + Delta E.  Were the audit's rail term of the other sign than the
    right-hand side's, the balance would miss by the rail's work."""
    rtol = 1e-8
    r = solver.simulate(p, T=1.0, rtol=rtol, audit=True, model={"rail_friction": rail})
    e = r.energy
    y0 = np.array([0.0, 0.0, p.nu / p.r, 0.0, 0.0])
    residual = e["input"] - (e["dissipated"] + e["barrier"] + _stored(p, r.final_state)
                             - _stored(p, y0))  # fmt: skip
    assert abs(residual) <= 10 * rtol * e["input"]


def test_the_paper_scheme_honours_the_switch():
    p, T = NO_IMPACT, 0.5
    ev = solver.simulate(p, T=T, rtol=1e-10, model=PRINTED)
    rk = solver.simulate(p, T=T, method="paper_rk4", model=PRINTED)
    rk_d = solver.simulate(p, T=T, method="paper_rk4")
    assert rk.pi_elec == pytest.approx(ev.pi_elec, rel=1e-5)
    assert abs(rk.pi_elec - rk_d.pi_elec) > 100 * abs(rk.pi_elec - ev.pi_elec)
    batch = solver.simulate_batch({"gap": [p.gap]}, base=p, T=T, method="paper_rk4",
                                  model=PRINTED)  # fmt: skip
    assert batch.pi_elec[0] == rk.pi_elec


def test_the_default_model_is_the_corrected_one_and_specs_round_trip():
    spec = solver.solver_spec()
    assert spec.switch("rail_friction") == "dissipative" == solver.DEFAULT_MODEL["rail_friction"]
    printed = solver.solver_spec(model=PRINTED)
    assert printed.as_dict()["model"] == PRINTED
    assert solver.solver_spec(**printed.as_dict()) == printed != spec
    assert solver.simulate(IMPACTING, T=0.2).pi_imp == solver.simulate(
        IMPACTING, T=0.2, model={"rail_friction": "dissipative"}).pi_imp  # fmt: skip


@pytest.mark.parametrize(
    "model, error, message",
    [
        ({"rail_friction": "sticky"}, ValueError,
         "`rail_friction` must be one of dissipative, printed; got 'sticky'"),
        ({"rail": "printed"}, TypeError, "unknown model switch(es) 'rail'; valid: rail_friction"),
        ("printed", TypeError, "`model` must be a mapping of switches; got str"),
    ],
)  # fmt: skip
def test_bad_model_switches_fail_clearly(model, error, message):
    with pytest.raises(error, match=message.replace("(", r"\(").replace(")", r"\)")):
        solver.simulate(T=0.1, model=model)


def test_a_spec_and_a_model_together_are_refused():
    with pytest.raises(TypeError, match="give either `spec` or method"):
        solver.simulate(T=0.1, spec=solver.solver_spec(), model=PRINTED)


def test_the_sensitivity_sweep_runs_from_the_cli_with_the_printed_rail(tmp_path):
    import subprocess
    import sys

    import xarray as xr

    tiny = ["sweep=sensitivity", "sweep.mass_ratio=[0.4]", "sweep.stiffness_ratio=[1580]",
            "sweep.gap=[0.011]", "sweep.eccentricity.num=2", "sweep.chunks.eccentricity=2",
            "solver.T=0.5", "cluster=serial", "report=false", "progress=false"]  # fmt: skip
    cubes = {}
    for rail in ("dissipative", "printed"):
        url = tmp_path / f"{rail}.zarr"
        out = subprocess.run([sys.executable, "-m", "pipeline", *tiny,
                              f"model.rail_friction={rail}", f"store={url}"],
                             capture_output=True, text=True, timeout=300)  # fmt: skip
        assert out.returncode == 0, out.stderr
        cubes[rail] = xr.open_zarr(url).load()
    model = json.loads(cubes["printed"].attrs["result_config"])["solver"]["model"]
    assert model == {"rail_friction": "printed"}
    p = solver.Parameters.from_ratios(stiffness_ratio=1580.0, gap=0.011, mass_ratio=0.4,
                                      m_h=0.5, eccentricity=0.003)  # fmt: skip
    direct = solver.simulate(p, T=0.5, model=PRINTED)
    got = cubes["printed"]["pi_elec"].values.ravel()[0]
    assert got == direct.pi_elec != cubes["dissipative"]["pi_elec"].values.ravel()[0]


def test_a_bad_switch_on_the_cli_names_it(tmp_path):
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "pipeline", "sweep=smoke",
                          "model.rail_friction=sticky", f"store={tmp_path / 'x.zarr'}"],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert out.returncode == 2
    assert "`model.rail_friction` must be one of dissipative, printed; got 'sticky'" in out.stderr
    assert not (tmp_path / "x.zarr").exists()
