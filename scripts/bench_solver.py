"""Benchmark the solver on docs/MODEL.md section 9's points, all methods side by side in one run.

    python scripts/bench_solver.py [--repeat 7] [--no-scipy] [--json]
    python scripts/bench_solver.py --work-precision [--out docs/work_precision.png]
    python scripts/bench_solver.py --grazing

For each point: the event method (default rtol, one core), the paper's RK4 scheme (numba),
and SciPy solve_ivp (DOP853, rtol 1e-8) on the same model and switching logic, with the
jitted right-hand side (SciPy at its fastest).  Each method's error is measured against a
tight event run (rtol 1e-10); the event method's also against docs/MODEL.md's table.  Times are
the best of --repeat runs after warm-up; comparisons are ratios taken in this same run.

Then two design checks: the cost of one right-hand side with sin/cos carried as states
against evaluating them from alpha, and the paper's dimensionless form against SI under
SciPy at the same tolerance.

``--work-precision`` draws error against time per run for every method over a range of its
tolerances or step sizes, in the style of SciMLBenchmarks, on two sets of designs: the four
points of docs/MODEL.md section 9, and three designs at the onset of impacting, where every
contact is 1-2 micrometres deep (tests/test_grazing.py).  Methods: the event method with
each integrator (DOPRI5, the default, and the IMEX ARK5(4)), the paper's RK4 scheme at
several dt_impact, and SciPy's DOP853, Radau and LSODA on the same model and switching, with
events.  It prints the table and writes the PNG.

``--grazing`` prints the grazing designs' counts and pi_imp with each integrator at its
default, against a reference whose steps are shorter than any contact (tests/test_grazing.py).

``--json`` prints only one JSON object of timings (ms per 10-s run on the four points: the
event method through ``simulate`` and inside one ``simulate_batch`` call, and paper_rk4
inside one ``simulate_batch`` call), through API that every revision has, so that
``scripts/compare_revisions.py`` can time another revision's solver with this harness.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

# This checkout's packages, unless PYTHONPATH names the tree to import (as
# scripts/compare_revisions.py does, to time another revision with this harness).
if not os.environ.get("PYTHONPATH"):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import solver

# docs/MODEL.md section 9: k_h1/m_h, g, pi_imp (W), pi_elec (W), impacts, sliding phases
REFERENCE = [
    (1485.0, 0.010, 3667.676, 3.383125, 59, 0),
    (1580.0, 0.011, 3595.536, 3.345681, 59, 0),
    (2788.0, 0.008, 3147.669, 3.158372, 60, 60),
    (3830.0, 0.006, 2617.267, 2.888043, 121, 61),
]
TARGET_MS = 2.0
TARGET_RK4 = 30.0
TARGET_SCIPY = 500.0
TARGET_ERR = 1e-4


def best_of(fn, repeat: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba
    import scipy

    return (
        f"{cpu}, {os.cpu_count()} cores; Python {platform.python_version()}, "
        f"numpy {np.__version__}, numba {numba.__version__}, "
        f"scipy {scipy.__version__}"
    )


def timings(repeat: int) -> dict[str, float]:
    """ms per 10-s run on the four points, best of ``repeat`` (paper_rk4: of fewer)."""
    batch = {"stiffness_ratio": [r[0] for r in REFERENCE], "gap": [r[1] for r in REFERENCE]}
    points = [solver.Parameters.from_ratios(stiffness_ratio=r, gap=g) for r, g, *_ in REFERENCE]
    for method in ("event", "paper_rk4"):  # compile, or load from the cache
        solver.simulate(T=0.01, method=method)
        solver.simulate_batch({"gap": [0.01]}, T=0.01, method=method)
    n = len(points)
    t_sim = sum(best_of(lambda p=p: solver.simulate(p, method="event"), repeat)[0] for p in points)
    t_batch, _ = best_of(lambda: solver.simulate_batch(batch, method="event"), repeat)
    t_rk4, _ = best_of(
        lambda: solver.simulate_batch(batch, method="paper_rk4"), max(1, repeat // 3)
    )
    return {
        "event_simulate_ms": 1e3 * t_sim / n,
        "event_batch_ms": 1e3 * t_batch / n,
        "paper_rk4_batch_ms": 1e3 * t_rk4 / n,
    }


def rhs_cost(repeat: int) -> tuple[float, float]:
    # private names, so imported here: --json times only the public API
    from solver._model import N_DERIVED, N_STATE, derive, rhs, rhs_angle

    @njit
    def _rhs_loop(q, n, carried):
        """n right-hand sides along alpha = 1e-3 i.  The carried form gets sin and cos by a
        rotation (four flops), as the integrator gets them from its stages; the other
        evaluates them from alpha inside the right-hand side."""
        y = np.zeros(N_STATE)
        out = np.zeros(N_STATE)
        y[1] = 40.0
        y[2] = 2.0
        y[6] = 1.0
        cd, sd = np.cos(1e-3), np.sin(1e-3)
        acc = 0.0
        for i in range(n):
            y[0] = 1e-3 * i
            y[3] = 1e-4 * (i % 100)
            if carried:
                s, k = y[5], y[6]
                y[5] = s * cd + k * sd
                y[6] = k * cd - s * sd
                acc += rhs(y, 0, q, out)
            else:
                acc += rhs_angle(y, 0, q, out)
            acc += out[1] + out[4]
        return acc

    q = np.empty(N_DERIVED)
    derive(solver.Parameters().as_row(), q)
    n = 2_000_000
    _rhs_loop(q, 10, True)
    _rhs_loop(q, 10, False)
    t_carried, _ = best_of(lambda: _rhs_loop(q, n, True), repeat)
    t_angle, _ = best_of(lambda: _rhs_loop(q, n, False), repeat)
    return t_carried / n * 1e9, t_angle / n * 1e9


# The onset-of-impacting designs of tests/test_grazing.py, and their reference: the event
# method with steps shorter than any of their contacts.
ONSET = [(957.0, 0.0692632), (1580.0, 0.0430094), (1950.0, 0.0338232)]


def _design(ratio: float, gap: float) -> solver.Parameters:
    return solver.Parameters.from_ratios(stiffness_ratio=ratio, gap=gap)


def _wp_methods(scipy: bool):
    """(family, label, run(p) -> (pi_imp, pi_elec, n_imp, n_slide), repeats) for every
    method and setting of the diagram."""
    from solver.reference import simulate_scipy

    def event(integrator, rtol):
        def run(p):
            r = solver.simulate(p, integrator=integrator, rtol=rtol)
            return r.pi_imp, r.pi_elec, r.n_imp, r.n_slide

        return run

    def rk4(dt_impact):
        def run(p):
            r = solver.simulate(p, method="paper_rk4", dt_impact=dt_impact)
            return r.pi_imp, r.pi_elec, r.n_imp, r.n_slide

        return run

    def sp(method, rtol):
        def run(p):
            r = simulate_scipy(p, rtol=rtol, atol=rtol * 1e-2, rhs="numba", method=method)
            return r.pi_imp, r.pi_elec, r.n_imp, r.n_slide

        return run

    out = [
        ("event, DOPRI5", f"rtol {x:g}", event("dopri5", x), 3)
        for x in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
    ]
    out += [
        ("event, IMEX ARK5(4)", f"rtol {x:g}", event("ark548", x), 3)
        for x in (1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 1e-7, 1e-8)
    ]
    out += [("paper RK4", f"dt_impact {x:g}", rk4(x), 1) for x in (1e-5, 3e-6, 1e-6)]
    if scipy:
        for m, tols in (
            ("DOP853", (1e-6, 1e-8, 1e-10)),
            ("Radau", (1e-5, 1e-7)),
            ("LSODA", (1e-6, 1e-8)),
        ):
            out += [(f"SciPy {m}", f"rtol {x:g}", sp(m, x), 1) for x in tols]
    return out


# The designs where the default once missed contacts, then the onset designs.
GRAZING = [(957.0, 0.0692), (1760.0, 0.038), *ONSET]


def grazing() -> None:
    print(f"machine: {machine()}\n")
    runs = [
        ("dopri5, default", {"integrator": "dopri5"}),
        ("ark548, default", {"integrator": "ark548"}),
        ("ark548, rtol 1e-5", {"integrator": "ark548", "rtol": 1e-5}),
    ]
    print(
        "| design (k_h1/m_h, g) | reference (max_step 2e-5) | "
        + " | ".join(name for name, _ in runs)
        + " |"
    )
    print("|---" * (2 + len(runs)) + "|")
    for ratio, gap in GRAZING:
        p = _design(ratio, gap)
        ref = solver.simulate(p, rtol=1e-9, max_step=2e-5)
        cells = [f"{ref.n_imp} impacts, {ref.pi_imp:.5g} W"]
        for _, kw in runs:
            r = solver.simulate(p, **kw)
            cells.append(f"{r.n_imp} impacts, {r.pi_imp:.5g} W ({r.pi_imp / ref.pi_imp - 1:+.1e})")
        print(f"| ({ratio:g}, {gap:g}) | " + " | ".join(cells) + " |", flush=True)


def work_precision(out_png: Path, scipy: bool) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    print(f"machine: {machine()}\n")
    sets = {
        "docs/MODEL.md section 9's four points": [_design(r, g) for r, g, *_ in REFERENCE],
        "three designs at the onset of impacting": [_design(r, g) for r, g in ONSET],
    }
    refs = {
        name: [solver.simulate(p, rtol=1e-10, max_step=2e-5) for p in ps]
        for name, ps in sets.items()
    }
    solver.simulate(T=0.01, method="paper_rk4")
    for integrator in solver.INTEGRATORS:
        solver.simulate(T=0.01, integrator=integrator)
    results = {name: {} for name in sets}
    print(f"{'designs':<8} {'method':<20} {'setting':<17} {'ms/run':>9} {'error':>8} {'counts':>6}")
    for family, label, run, repeats in _wp_methods(scipy):
        for name, points in sets.items():
            t_total, worst, exact = 0.0, 0.0, True
            for p, ref in zip(points, refs[name], strict=True):
                t, (pi_imp, pi_elec, n_imp, n_slide) = best_of(lambda p=p, f=run: f(p), repeats)
                t_total += t
                worst = max(worst, abs(pi_imp / ref.pi_imp - 1), abs(pi_elec / ref.pi_elec - 1))
                exact &= (n_imp, n_slide) == (ref.n_imp, ref.n_slide)
            ms = 1e3 * t_total / len(points)
            results[name].setdefault(family, []).append((ms, worst, exact, label))
            short = "sec. 9" if name.startswith("docs") else "onset"
            print(
                f"{short:<8} {family:<20} {label:<17} {ms:9.2f} {worst:8.1e} "
                f"{'exact' if exact else 'WRONG':>6}",
                flush=True,
            )

    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), constrained_layout=True)
    for ax, (name, fams) in zip(axes, results.items(), strict=True):
        for family, pts in fams.items():
            ms = [x[0] for x in pts]
            err = [max(x[1], 1e-12) for x in pts]
            (line,) = ax.loglog(ms, err, "-", label=family)
            for m, e, ok, label in [(x[0], max(x[1], 1e-12), x[2], x[3]) for x in pts]:
                ax.loglog(
                    m,
                    e,
                    "o",
                    color=line.get_color(),
                    markerfacecolor=line.get_color() if ok else "white",
                )
                ax.annotate(
                    label.split()[-1], (m, e), fontsize=6, xytext=(3, 3), textcoords="offset points"
                )
        ax.axhline(1e-4, color="grey", lw=0.8, ls=":")
        ax.set_xlabel("time per 10-s run (ms, one core)")
        ax.set_ylabel("worst relative error of pi_imp, pi_elec")
        ax.set_title(name, fontsize=10)
        ax.grid(True, which="both", lw=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(
        "Work-precision: filled markers have exact impact and sliding counts, "
        "hollow ones do not; dotted: the 1e-4 target",
        fontsize=10,
    )
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=130)
    print(f"\nwrote {out_png}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--no-scipy", action="store_true", help="skip the SciPy runs (slow)")
    ap.add_argument("--json", action="store_true", help="print only the timings, as JSON")
    ap.add_argument(
        "--work-precision",
        action="store_true",
        help="draw the work-precision diagram (see the docstring)",
    )
    ap.add_argument("--grazing", action="store_true", help="the grazing designs' table")
    ap.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).resolve().parents[1] / "docs" / "work_precision.png",
    )
    args = ap.parse_args()
    if args.json:
        print(json.dumps(timings(args.repeat)))
        return
    if args.work_precision:
        work_precision(args.out, scipy=not args.no_scipy)
        return
    if args.grazing:
        grazing()
        return
    from solver import nondim
    from solver.reference import simulate_scipy

    rtol = solver.DEFAULT_RTOL[solver.EVENT_OPTIONS["integrator"]]
    print(f"machine: {machine()}")
    print(
        f"event method: DOPRI5, rtol {rtol:g}; paper_rk4: dt_free 1e-4, dt_impact 1e-5, "
        f"approach 1e-3 m; SciPy: DOP853 rtol 1e-8, atol 1e-10 (scaled); T = 10 s\n"
    )

    solver.simulate(T=0.01)
    solver.simulate(T=0.01, method="paper_rk4")
    solver.simulate_batch({"gap": [0.01]}, T=0.01)

    rows = []
    head = (
        f"{'k_h1/m_h':>8} {'g':>6} {'method':<9} {'ms/run':>9} {'err pi_imp':>10} "
        f"{'err pi_elec':>11} {'impacts':>7} {'sliding':>7}"
    )
    print(head)
    for ratio, gap, ref_imp, ref_elec, ref_n, ref_s in REFERENCE:
        p = solver.Parameters.from_ratios(stiffness_ratio=ratio, gap=gap)
        truth = solver.simulate(p, rtol=1e-10)
        t_ev, ev = best_of(lambda p=p: solver.simulate(p), args.repeat)
        t_rk, rk = best_of(lambda p=p: solver.simulate(p, method="paper_rk4"), 2)
        results = [
            ("event", t_ev, ev.pi_imp, ev.pi_elec, ev.n_imp, ev.n_slide),
            ("paper_rk4", t_rk, rk.pi_imp, rk.pi_elec, rk.n_imp, rk.n_slide),
        ]
        t_sp = np.nan
        if not args.no_scipy:
            t_sp, sp = best_of(lambda p=p: simulate_scipy(p, rtol=1e-8, atol=1e-10, rhs="numba"), 1)
            results.append(("scipy", t_sp, sp.pi_imp, sp.pi_elec, sp.n_imp, sp.n_slide))
        for name, t, pi_imp, pi_elec, n_imp, n_slide in results:
            e_imp = pi_imp / truth.pi_imp - 1
            e_elec = pi_elec / truth.pi_elec - 1
            print(
                f"{ratio:8g} {gap:6g} {name:<9} {1e3 * t:9.2f} {e_imp:+10.1e} "
                f"{e_elec:+11.1e} {n_imp:7d} {n_slide:7d}"
            )
        rows.append(
            dict(t_ev=t_ev, t_rk=t_rk, t_sp=t_sp, ev=ev, ref=(ref_imp, ref_elec, ref_n, ref_s))
        )

    ratios = np.array([r["t_rk"] / r["t_ev"] for r in rows])
    mean_ms = 1e3 * np.mean([r["t_ev"] for r in rows])
    batch = {"stiffness_ratio": [r[0] for r in REFERENCE], "gap": [r[1] for r in REFERENCE]}
    t_batch, _ = best_of(lambda: solver.simulate_batch(batch), args.repeat)
    print(
        f"\nevent method, mean over the 4 points: {mean_ms:.2f} ms per 10-s run "
        f"(simulate); {1e3 * t_batch / 4:.2f} ms per run inside one simulate_batch call"
    )
    print(f"paper_rk4 / event: {', '.join(f'{x:.1f}x' for x in ratios)} (min {ratios.min():.1f}x)")
    if not args.no_scipy:
        sp_ratios = np.array([r["t_sp"] / r["t_ev"] for r in rows])
        print(
            f"scipy / event: {', '.join(f'{x:.0f}x' for x in sp_ratios)} "
            f"(min {sp_ratios.min():.0f}x)"
        )

    print("\nevent method vs docs/MODEL.md section 9:")
    worst = 0.0
    exact = True
    for (ratio, gap, *_), r in zip(REFERENCE, rows, strict=False):
        ref_imp, ref_elec, ref_n, ref_s = r["ref"]
        ev = r["ev"]
        e1, e2 = ev.pi_imp / ref_imp - 1, ev.pi_elec / ref_elec - 1
        worst = max(worst, abs(e1), abs(e2))
        exact &= (ev.n_imp, ev.n_slide) == (ref_n, ref_s)
        print(
            f"  {ratio:6g} {gap:6g}: pi_imp {ev.pi_imp:10.3f} ({e1:+.1e})  pi_elec "
            f"{ev.pi_elec:.6f} ({e2:+.1e})  impacts {ev.n_imp}/{ref_n}  sliding "
            f"{ev.n_slide}/{ref_s}"
        )

    print("\ndesign checks:")
    ns_carried, ns_angle = rhs_cost(args.repeat)
    print(
        f"  one right-hand side: {ns_carried:.1f} ns with sin/cos carried as states, "
        f"{ns_angle:.1f} ns evaluating them from alpha ({ns_angle / ns_carried:.2f}x)"
    )
    if not args.no_scipy:
        p = solver.Parameters()
        t_si, si = best_of(lambda: simulate_scipy(p, T=1.0, rtol=1e-8, atol=1e-10), 1)
        t_nd, nd = best_of(lambda: nondim.simulate_scaled(p, T=1.0, rtol=1e-8, atol=1e-10), 1)
        print(
            f"  SciPy DOP853, T = 1 s, rtol 1e-8: SI {si.n_rhs} RHS calls {t_si:.2f} s; "
            f"dimensionless {nd.n_rhs} RHS calls {t_nd:.2f} s "
            f"(ratio {si.n_rhs / nd.n_rhs:.2f})"
        )

    print(
        "\nthe circuit's step limit, both integrators at rtol 1e-5 on the paper's point "
        "(1580, 0.011):"
    )
    for label, factor in (("the paper's motor", 1.0), ("a tenth of the inductance", 0.1)):
        base = solver.Parameters.from_ratios(stiffness_ratio=1580.0, gap=0.011)
        p = dataclasses.replace(base, l=base.l * factor)
        cells = []
        for integrator in solver.INTEGRATORS:
            t, r = best_of(
                lambda p=p, i=integrator: solver.simulate(p, integrator=i, rtol=1e-5), args.repeat
            )
            cells.append(f"{integrator} {r.n_steps:,} steps {1e3 * t:.2f} ms")
        print(f"  {label}: " + "; ".join(cells))

    print("\ntargets:")
    verdict = lambda ok: "met" if ok else "NOT met"  # noqa: E731
    batch_ms = 1e3 * t_batch / 4
    print(
        f"  event <= {TARGET_MS} ms per run: simulate() {verdict(mean_ms <= TARGET_MS)} "
        f"({mean_ms:.3f} ms), simulate_batch {verdict(batch_ms <= TARGET_MS)} "
        f"({batch_ms:.3f} ms)"
    )
    print(
        f"  >= {TARGET_RK4:g}x the paper scheme: {verdict(ratios.min() >= TARGET_RK4)} "
        f"(min {ratios.min():.1f}x)"
    )
    if not args.no_scipy:
        print(
            f"  >= {TARGET_SCIPY:g}x SciPy: {verdict(sp_ratios.min() >= TARGET_SCIPY)} "
            f"(min {sp_ratios.min():.0f}x)"
        )
    print(
        f"  within {TARGET_ERR:g} of docs/MODEL.md, counts exact: "
        f"{verdict(worst <= TARGET_ERR and exact)} (worst {worst:.1e})"
    )


if __name__ == "__main__":
    main()
