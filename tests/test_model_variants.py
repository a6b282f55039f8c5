"""The model's switches (docs/MODEL.md section 3): each printed form against a right-hand
side written here, independently of the solver, and the energy balance under each."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from helpers.cases import IMPACTING, NO_IMPACT, SLIDING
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
        mass = np.array([[p.j_m + big_m * d * d * s * s, -p.m_h * d * s], [-p.m_h * d * s, p.m_h]])
        bracket = (
            p.b_m
            + big_m * d * d * s * k * w
            + p.c_pin * d * d * k * k
            + rail_sign * p.c_ext * d * d * s * s
        )
        rhs = np.array([p.k_e * c - w * bracket, p.m_h * d * k * w * w - susp])
        acc = np.linalg.solve(mass, rhs)
        return [w, acc[0], (p.nu - p.r * c - p.k_e * w) / p.l, hd, acc[1], c]

    return f


@pytest.mark.parametrize("rail, sign", [("dissipative", 1.0), ("printed", -1.0)])
def test_the_rail_friction_switch_against_an_independent_right_hand_side(rail, sign):
    p, T = NO_IMPACT, 0.5
    y0 = [0.0, 0.0, p.nu / p.r, 0.0, 0.0, 0.0]
    ref = solve_ivp(_free_rhs(p, sign), (0.0, T), y0, method="DOP853", rtol=1e-11, atol=1e-13)
    run = solver.simulate(p, T=T, rtol=1e-10, model={"rail_friction": rail})
    assert run.ok and run.n_imp == 0
    np.testing.assert_allclose(run.final_state, ref.y[:5, -1], rtol=1e-7, atol=1e-10)
    assert run.pi_elec == pytest.approx(p.nu * ref.y[5, -1] / T, rel=1e-8)
    other = solver.simulate(
        p,
        T=T,
        rtol=1e-10,
        model={"rail_friction": {"dissipative": "printed", "printed": "dissipative"}[rail]},
    )
    assert abs(other.final_state[1] - run.final_state[1]) > 1e-3 * abs(run.final_state[1])


def _stored(p: solver.Parameters, y: np.ndarray) -> float:
    q = np.empty(N_DERIVED)
    derive(p.as_row(), q)
    return stored_energy(np.ascontiguousarray(y), q)


@pytest.mark.parametrize("p", [IMPACTING, SLIDING], ids=["impacting", "sliding"])
@pytest.mark.parametrize("rail", ["dissipative", "printed"])
@pytest.mark.parametrize("velocity", ["exact", "printed"])
def test_the_energy_balance_closes_under_each_variant(p, rail, velocity):
    """int nu c dt = dissipation (the printed rail's term with its sign: energy in) +
    barrier work + Delta E, under each combination of the switches.  Were the audit's rail
    term of the other sign than the right-hand side's, the balance would miss by the rail's
    work.  (The barrier's work is -F_b v with the F_b the field uses, so the balance alone
    cannot check the sliding force: the next test does.)"""
    rtol = 1e-8
    r = solver.simulate(
        p, T=1.0, rtol=rtol, audit=True, model={"rail_friction": rail, "contact_velocity": velocity}
    )
    e = r.energy
    y0 = np.array([0.0, 0.0, p.nu / p.r, 0.0, 0.0])
    residual = e["input"] - (
        e["dissipated"] + e["barrier"] + _stored(p, r.final_state) - _stored(p, y0)
    )
    assert abs(residual) <= 10 * rtol * e["input"]


def _hybrid_reference(
    p: solver.Parameters, T: float, printed_velocity: bool, max_step: float = 2e-5
):
    """The contact law of docs/MODEL.md section 2 written here: free flight and contact
    (eq. 8, phi = 1 iff delta < 0 and u < 0) as two smooth fields, solve_ivp (DOP853) on
    each, and the switches as events of max(delta, u) (free) and min(-delta, -u) (contact).
    u is v = h_dot - D alpha_dot sin(alpha), or eq. (13)'s h_dot - D alpha_dot cos(alpha).
    ``max_step`` keeps a free step shorter than the shortest contact, so that no contact
    begins and ends between two step ends unseen.  No sliding mode: the caller picks a
    design whose switches are all transversal, which this checks at every switch (it
    raises otherwise).  Quadrature states integrate
    nu c, k_i delta v and c_i v^2 so the impact powers are independent of the solver's
    closed forms.  Returns (n_imp, pi_pen, pi_pos, pi_bar, pi_elec, final 5 states)."""
    big_m, d = p.m_c + p.m_h, p.eccentricity
    c_int = 2.0 * p.zeta_int * math.sqrt(p.m_h * p.k_h1)
    k_h3 = p.r_h * p.k_h1
    w_ref = p.nu / p.k_e

    def kin(y):
        a, w, _, h, hd = y[:5]
        s, k = math.sin(a), math.cos(a)
        delta = d * k + h + p.gap
        v = hd - d * w * s
        u = hd - d * w * k if printed_velocity else v
        return s, k, delta, v, u

    def field(contact):
        def f(_t, y):
            a, w, c, h, hd = y[:5]
            s, k, delta, v, _ = kin(y)
            fb = -(p.k_i * delta + p.c_i * v) if contact else 0.0
            susp = c_int * hd + p.k_h1 * h + k_h3 * h**3
            # the mass matrix [[m11, m12], [m12, m22]], solved by Cramer's rule
            m11, m12, m22 = p.j_m + big_m * d * d * s * s, -p.m_h * d * s, p.m_h
            bracket = (
                p.b_m
                + big_m * d * d * s * k * w
                + p.c_pin * d * d * k * k
                + p.c_ext * d * d * s * s
            )
            r1 = p.k_e * c - w * bracket - fb * d * s
            r2 = p.m_h * d * k * w * w - susp + fb
            det = m11 * m22 - m12 * m12
            on = 1.0 if contact else 0.0
            return [
                w,
                (r1 * m22 - m12 * r2) / det,
                (p.nu - p.r * c - p.k_e * w) / p.l,
                hd,
                (m11 * r2 - m12 * r1) / det,
                p.nu * c,
                on * p.k_i * delta * v,
                on * p.c_i * v * v,
            ]

        return f

    def u_rate(y, contact):
        eps = 1e-7  # a forward difference of u along the field: only its sign is used
        return (kin(y + eps * np.asarray(field(contact)(0.0, y)))[4] - kin(y)[4]) / eps

    def leave_free(_t, y):
        _, _, delta, _, u = kin(y)
        return max(delta / d, u / w_ref)

    def leave_contact(_t, y):
        _, _, delta, _, u = kin(y)
        return min(-delta / d, -u / w_ref)

    for g in (leave_free, leave_contact):
        g.terminal, g.direction = True, -1

    y = np.array([0.0, 0.0, p.nu / p.r, 0.0, 0.0, 0.0, 0.0, 0.0])
    t, contact, n_imp, sums, start = 0.0, False, 0, np.zeros(3), None
    while t < T:
        sol = solve_ivp(
            field(contact),
            (t, T),
            y,
            method="DOP853",
            rtol=1e-11,
            atol=1e-13,
            max_step=max_step,
            events=leave_contact if contact else leave_free,
        )
        t, y = sol.t[-1], sol.y[:, -1]
        if contact:  # close the impact: its mean powers
            dur = t - start[0]
            pen, bar = (y[6] - start[1]) / dur, (y[6] - start[1] + y[7] - start[2]) / dur
            delta_b, delta_e = kin(start[3])[2], kin(y)[2]
            pos = p.k_i * ((delta_e - p.gap) ** 2 - (delta_b - p.gap) ** 2) / (2 * dur)
            sums += (pen, pos, bar)
        if sol.status != 1:
            break
        _, _, delta, _, u = kin(y)
        if abs(u) < 1e-9 * w_ref and delta < 0.0:  # a switch at u = 0: transversal?
            if (u_rate(y, False) < 0.0) != (u_rate(y, True) < 0.0):
                raise AssertionError(f"the reference would slide at t = {t}")
        contact = not contact
        if contact:
            n_imp += 1
            start = (t, y[6], y[7], y.copy())
    return n_imp, *sums, y[5] / T, y[:5]


@pytest.mark.parametrize(
    "velocity, p", [("exact", IMPACTING), ("printed", SLIDING)], ids=["exact", "printed"]
)
def test_the_contact_velocity_switch_against_an_independent_hybrid_reference(velocity, p):
    """Impact counts, the three impact-power forms, pi_elec and the final state against the
    reference above; the printed case is a design that impacts without sliding under it
    (it slides under the exact law, so the switch changes the dynamics)."""
    T = 1.0
    n_imp, pen, pos, bar, elec, y_end = _hybrid_reference(p, T, velocity == "printed")
    model = {"contact_velocity": velocity}
    run = {
        ip: solver.simulate(p, T=T, rtol=1e-10, model=model, impact_power=ip)
        for ip in solver.IMPACT_POWERS
    }
    r = run["penetration"]
    assert r.ok and r.n_slide == 0 and r.n_imp == n_imp >= 5
    assert r.pi_imp == pytest.approx(pen, rel=1e-6)
    assert run["position"].pi_imp == pytest.approx(pos, rel=1e-6)
    assert run["barrier_force"].pi_imp == pytest.approx(bar, rel=1e-6)
    assert bar > 1.5 * pen  # the damper's part is not negligible: a real check
    assert r.pi_elec == pytest.approx(elec, rel=1e-8)
    np.testing.assert_allclose(r.final_state, y_end, rtol=1e-6, atol=1e-9)
    other = solver.simulate(
        p,
        T=T,
        rtol=1e-10,
        model={"contact_velocity": {"exact": "printed", "printed": "exact"}[velocity]},
    )
    assert (other.n_imp, other.n_slide) != (r.n_imp, r.n_slide)


@pytest.mark.parametrize("velocity", ["exact", "printed"])
def test_the_sliding_force_holds_the_deciding_velocity_still(velocity):
    """The kernel's sliding field, at random states: its rate of u (the deciding velocity,
    differentiated here by hand from the field's own rates) is zero, and the free field's
    rate of u is -F*/m_h, so F* is exactly the force that cancels it."""
    from solver._model import FREE, N_STATE, Q_VMIX, SLIDING, rhs

    p = IMPACTING
    q = np.empty(N_DERIVED)
    derive(p.as_row(), q)
    q[Q_VMIX] = 1.0 if velocity == "printed" else 0.0
    rng = np.random.default_rng(7)
    d = p.eccentricity
    for _ in range(5):
        a = rng.uniform(0, 2 * math.pi)
        y = np.array(
            [
                a,
                rng.uniform(10, 60),
                rng.uniform(0, 8),
                rng.uniform(-3e-3, 3e-3),
                0.0,
                math.sin(a),
                math.cos(a),
            ]
        )
        mix = math.cos(a) if velocity == "printed" else math.sin(a)
        y[4] = d * y[1] * mix  # on u = 0
        rates = {}
        for mode in (FREE, SLIDING):
            out = np.empty(N_STATE)
            fb = rhs(y, mode, q, out)
            dmix = -y[1] * math.sin(a) if velocity == "printed" else y[1] * math.cos(a)
            rates[mode] = (out[4] - d * (out[1] * mix + y[1] * dmix), fb)
        scale = abs(rates[FREE][0]) + 1.0
        assert abs(rates[SLIDING][0]) < 1e-12 * scale
        assert rates[FREE][0] == pytest.approx(-rates[SLIDING][1] / p.m_h, rel=1e-10)


def test_sliding_under_the_printed_velocity_holds_it_at_zero_inside_the_band():
    """Filippov sliding on u = 0 (u the printed velocity): the recorded sliding rows keep
    |u| at rounding level while F_b stays between 0 and the contact force."""
    p = IMPACTING
    r = solver.simulate(p, T=1.0, record=True, model={"contact_velocity": "printed"})
    tr = r.trajectory
    assert r.ok and r.n_slide >= 1
    on = tr.mode == 2
    d = p.eccentricity
    u = tr.h_dot[on] - d * tr.alpha_dot[on] * np.cos(tr.alpha[on])
    v = tr.h_dot[on] - d * tr.alpha_dot[on] * np.sin(tr.alpha[on])
    delta = d * np.cos(tr.alpha[on]) + tr.h[on] + p.gap
    f_contact = -(p.k_i * delta + p.c_i * v)
    assert on.sum() >= 4
    assert np.max(np.abs(u)) < 1e-6 * p.nu / p.k_e * d
    assert np.all(tr.barrier_force[on] >= -1e-9)
    assert np.all(tr.barrier_force[on] <= f_contact + 1e-6)
    assert np.max(np.abs(v)) > 1e-3  # the hammer moves while it slides on u = 0


def test_the_paper_scheme_honours_the_switch():
    p, T = NO_IMPACT, 0.5
    ev = solver.simulate(p, T=T, rtol=1e-10, model=PRINTED)
    rk = solver.simulate(p, T=T, method="paper_rk4", model=PRINTED)
    rk_d = solver.simulate(p, T=T, method="paper_rk4")
    assert rk.pi_elec == pytest.approx(ev.pi_elec, rel=1e-5)
    assert abs(rk.pi_elec - rk_d.pi_elec) > 100 * abs(rk.pi_elec - ev.pi_elec)
    batch = solver.simulate_batch({"gap": [p.gap]}, base=p, T=T, method="paper_rk4", model=PRINTED)
    assert batch.pi_elec[0] == rk.pi_elec


@pytest.mark.parametrize("impact_power", solver.IMPACT_POWERS)
def test_the_paper_scheme_honours_the_contact_velocity_and_every_impact_power(impact_power):
    """At a design that impacts without sliding under the printed velocity, the paper's RK4
    scheme and the event method agree on the impacts under it, and not under the other."""
    p, T, model = SLIDING, 1.0, {"contact_velocity": "printed"}
    ev = solver.simulate(p, T=T, rtol=1e-10, model=model, impact_power=impact_power)
    rk = solver.simulate(p, T=T, method="paper_rk4", model=model, impact_power=impact_power)
    assert rk.n_imp == ev.n_imp == 7
    assert rk.pi_imp == pytest.approx(ev.pi_imp, rel=2e-2)
    rk_exact = solver.simulate(p, T=T, method="paper_rk4", impact_power=impact_power)
    assert rk_exact.n_imp > 2 * rk.n_imp  # the exact law chatters here: a real difference


def test_the_default_model_is_the_corrected_one_and_specs_round_trip():
    spec = solver.solver_spec()
    assert spec.switch("rail_friction") == "dissipative" == solver.DEFAULT_MODEL["rail_friction"]
    assert spec.switch("contact_velocity") == "exact" == solver.DEFAULT_MODEL["contact_velocity"]
    printed = solver.solver_spec(model=PRINTED)
    assert printed.as_dict()["model"] == {**solver.DEFAULT_MODEL, **PRINTED}
    assert solver.solver_spec(**printed.as_dict()) == printed != spec
    assert (
        solver.simulate(IMPACTING, T=0.2).pi_imp
        == solver.simulate(IMPACTING, T=0.2, model={"rail_friction": "dissipative"}).pi_imp
    )


@pytest.mark.parametrize(
    "model, error, message",
    [
        (
            {"rail_friction": "sticky"},
            ValueError,
            "`rail_friction` must be one of dissipative, printed; got 'sticky'",
        ),
        (
            {"rail": "printed"},
            TypeError,
            "unknown model switch(es) 'rail'; valid: rail_friction, contact_velocity",
        ),
        ("printed", TypeError, "`model` must be a mapping of switches; got str"),
    ],
)
def test_bad_model_switches_fail_clearly(model, error, message):
    with pytest.raises(error, match=message.replace("(", r"\(").replace(")", r"\)")):
        solver.simulate(T=0.1, model=model)


def test_a_spec_and_a_model_together_are_refused():
    with pytest.raises(TypeError, match="give either `spec` or method"):
        solver.simulate(T=0.1, spec=solver.solver_spec(), model=PRINTED)


# Each switch on the command line, the model it must resolve to, and the impact power.
CLI_VARIANTS = {
    "corrected": ([], {}, "penetration"),
    "printed_rail": (["model.rail_friction=printed"], PRINTED, "penetration"),
    "printed_velocity": (
        ["model.contact_velocity=printed"],
        {"contact_velocity": "printed"},
        "penetration",
    ),
    "barrier_force": (["solver.impact_power=barrier_force"], {}, "barrier_force"),
    "paper_printed": (
        ["model=paper_printed"],
        {"rail_friction": "printed", "contact_velocity": "printed"},
        "position",
    ),
}


def test_the_sensitivity_sweep_runs_from_the_cli_with_every_switch(tmp_path, cli_run):
    """One tiny sensitivity sweep per switch (and the preset), each cube against the solver
    called directly with the same choices, and each different from the corrected one."""
    import xarray as xr

    tiny = [
        "sweep=sensitivity",
        "sweep.mass_ratio=[0.4]",
        "sweep.stiffness_ratio=[1580]",
        "sweep.gap=[0.011]",
        "sweep.eccentricity.num=2",
        "sweep.chunks.eccentricity=2",
        "solver.T=0.5",
        "cluster=serial",
        "report=false",
        "progress=false",
    ]
    p = solver.Parameters.from_ratios(
        stiffness_ratio=1580.0, gap=0.011, mass_ratio=0.4, m_h=0.5, eccentricity=0.003
    )
    got = {}
    for name, (args, model, impact_power) in CLI_VARIANTS.items():
        url = tmp_path / f"{name}.zarr"
        out = cli_run(*tiny, *args, f"store={url}")
        assert out.returncode == 0, out.stderr
        cube = xr.open_zarr(url).load()
        recorded = json.loads(cube.attrs["result_config"])["solver"]
        assert recorded["model"] == {**solver.DEFAULT_MODEL, **model}, name
        assert recorded["impact_power"] == impact_power, name
        direct = solver.simulate(p, T=0.5, model=model, impact_power=impact_power)
        got[name] = (cube["pi_imp"].values.ravel()[0], cube["pi_elec"].values.ravel()[0])
        assert got[name] == (direct.pi_imp, direct.pi_elec), name
    assert len(set(got.values())) == len(got)  # every switch changes the result


def test_a_bad_switch_on_the_cli_names_it(tmp_path):
    import subprocess
    import sys

    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline",
            "sweep=smoke",
            "model.rail_friction=sticky",
            f"store={tmp_path / 'x.zarr'}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2
    assert "`model.rail_friction` must be one of dissipative, printed; got 'sticky'" in out.stderr
    assert not (tmp_path / "x.zarr").exists()
