"""Solve the paper's deterministic optimum with both methods and print them side by side.

    python scripts/demo_solver.py [--T 10]

Also runs a design that slides (k_h1/m_h = 3830, g = 0.006), where the paper's scheme
chatters through thousands of micro-impacts and the event method slides.
"""

from __future__ import annotations

import argparse
import time

import solver

CASES = [
    ("paper's deterministic optimum", 1580.0, 0.011),
    ("a sliding design", 3830.0, 0.006),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--T", type=float, default=10.0, help="duration, s (default 10)")
    args = ap.parse_args()
    solver.simulate(T=0.01)  # compile (or load from cache) before timing
    solver.simulate(T=0.01, method="paper_rk4")
    head = (
        f"{'method':<10} {'pi_imp (W)':>12} {'pi_elec (W)':>12} {'impacts':>8} "
        f"{'sliding':>8} {'slide (s)':>9} {'steps':>9} {'wall (ms)':>10}"
    )
    for label, ratio, gap in CASES:
        p = solver.Parameters.from_ratios(stiffness_ratio=ratio, gap=gap)
        print(f"\n{label}: k_h1/m_h = {ratio:g} rad^2/s^2, g = {gap:g} m, T = {args.T:g} s")
        print(head)
        for method in solver.METHODS:
            t0 = time.perf_counter()
            r = solver.simulate(p, method=method, T=args.T)
            ms = 1e3 * (time.perf_counter() - t0)
            print(
                f"{method:<10} {r.pi_imp:12.3f} {r.pi_elec:12.6f} {r.n_imp:8d} "
                f"{r.n_slide:8d} {r.slide_time:9.4f} {r.n_steps:9d} {ms:10.1f}"
            )
            if not r.ok:
                print(f"  status {r.status.name}: {r.message}")


if __name__ == "__main__":
    main()
