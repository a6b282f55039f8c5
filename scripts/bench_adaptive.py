"""The adaptive study against the grid study, side by side in one run, and an independent
check of its answers with fresh samples.

    python scripts/bench_adaptive.py [--fresh 1000] [--json] [-- OVERRIDE ...]

1. ``python -m pipeline`` (the grid study: 13 x 20 designs x 100 samples per case) and
   ``python -m pipeline sweep=adaptive``, one after the other through the CLI, each into a
   new store, on the same machine and cluster (the OVERRIDEs go to both).
2. Per case: runs used and wall time of each, the probability of correct selection the
   adaptive study reached (and whether certified), the half-width of the 95% interval of
   J at each answer.
3. The independent check: the adaptive answer, its neighbours on the finest lattice, the
   designs it could not separate from it, and the grid study's optimum, each run with
   ``--fresh`` new samples (sample indices from 10**9 on, never used by either study),
   paired.  A design beats the answer by more than delta if the lower 95% bound of
   J(design) - J(answer) exceeds delta; the check reports the largest such difference.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import xarray as xr

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import solver  # noqa: E402
from pipeline.adaptive import make_procedure  # noqa: E402
from pipeline.analysis import Z95, robust_optimum  # noqa: E402
from pipeline.report import recorded_config  # noqa: E402
from pipeline.sampling import VARIABLES, standard_draws  # noqa: E402

FRESH_START = 10**9


def run_cli(*overrides: str) -> float:
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-m", "pipeline", *overrides, "report=false", "progress=false"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    if out.returncode != 0:
        sys.exit(f"python -m pipeline {' '.join(overrides)} failed:\n{out.stdout}\n{out.stderr}")
    return time.perf_counter() - t0


def fresh_check(cfg, case: str, answer: dict, extra: list[tuple[float, float]], n: int):
    """The answer and the designs near it, on n fresh paired samples: the largest mean
    difference J(d) - J(answer), and the largest lower 95% bound of it."""
    study = make_procedure(cfg.sweep)
    lat = study.lattice
    deltas = dict(study.cases)[case]
    key = None
    for u in lat.stiffness.indices:
        if lat.stiffness.value(u) == answer["stiffness_ratio"]:
            for v in lat.gap.indices:
                if lat.gap.value(v) == answer["gap"]:
                    key = (u, v)
    designs = [lat.coords(key)] + [lat.coords(k) for k in lat.neighbours(key, lat.levels)]
    designs += [tuple(s) for s in answer["survivors"]] + extra
    designs = list(dict.fromkeys((float(a), float(b)) for a, b in designs))
    samples = np.arange(FRESH_START, FRESH_START + (n if deltas.random else 1))
    g = {v: standard_draws(cfg.sweep.seed, case, v, deltas.delta(v), samples) for v in VARIABLES}
    base = cfg.sweep.base
    imp = []
    for k, gap in designs:
        cols = {
            "k_h1": k * base.m_h * g["k_h1"],
            "k_i": base.k_i * g["k_i"],
            "c_i": base.c_i * g["c_i"],
            "gap": np.full(len(samples), gap),
        }
        res = solver.simulate_batch(cols, base=base, spec=cfg.spec)
        imp.append(np.where(res.status == 0, res.pi_imp, np.nan))
    imp = np.array(imp)
    diff = imp[1:] - imp[0]
    mean = np.nanmean(diff, axis=1)
    if deltas.random:
        se = np.nanstd(diff, axis=1, ddof=1) / np.sqrt(np.isfinite(diff).sum(axis=1))
    else:
        se = np.zeros_like(mean)
    lower = mean - Z95 * se
    worst = int(np.argmax(lower))
    return {
        "designs_checked": len(designs) - 1,
        "fresh_samples": len(samples),
        "max_mean_gain": float(mean.max()),
        "max_lower_bound_gain": float(lower[worst]),
        "at": designs[1 + worst],
        "beaten_by_more_than_delta": bool(lower.max() > cfg.sweep.indifference),
    }


def _pair(p) -> str:
    return f"({p[0]:g}, {p[1]:g})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fresh", type=int, default=1000, help="fresh samples per design")
    ap.add_argument("--json", action="store_true", help="print the table as JSON only")
    ap.add_argument("overrides", nargs="*", help="overrides for both studies (after --)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-adaptive-") as tmp:
        grid_url, ad_url = str(Path(tmp) / "grid.zarr"), str(Path(tmp) / "adaptive.zarr")
        t_grid = run_cli(f"store={grid_url}", *args.overrides)
        t_ad = run_cli("sweep=adaptive", f"store={ad_url}", *args.overrides)
        grid = xr.open_zarr(grid_url).load()
        ad = xr.open_zarr(ad_url)
        cfg = recorded_config(ad)
        optimum = json.loads(ad.attrs["optimum"])
        grid_opt = {o.case: o for o in robust_optimum(grid, cfg.sweep.c_elec)}
        rows = []
        for case, o in optimum.items():
            go = grid_opt[case]
            runs_grid = int((grid["status"].sel(case=case) >= 0).sum())
            check = fresh_check(cfg, case, o, [(go.stiffness_ratio, go.gap)], args.fresh)
            rows.append(
                {
                    "case": case,
                    "answer": [o["stiffness_ratio"], o["gap"]],
                    "grid_answer": [go.stiffness_ratio, go.gap],
                    "runs": o["runs"],
                    "runs_grid": runs_grid,
                    "pcs": o["pcs"],
                    "pcs_kind": o["pcs_kind"],
                    "outcome": o["outcome"],
                    "J": o["J"],
                    "J_halfwidth": (o["J_ci"][1] - o["J_ci"][0]) / 2,
                    "J_grid": go.J,
                    "J_halfwidth_grid": (go.J_hi - go.J_lo) / 2,
                    "not_separated": len(o["survivors"]),
                    "fresh_check": check,
                }
            )
    result = {
        "wall_seconds_grid": t_grid,
        "wall_seconds_adaptive": t_ad,
        "wall_ratio": t_ad / t_grid,
        "cases": rows,
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(
        f"wall time, whole study through the CLI: grid {t_grid:.1f} s, adaptive {t_ad:.1f} s "
        f"(ratio {t_ad / t_grid:.2f})"
    )
    print(
        f"{'case':<14}{'adaptive answer':>20}{'grid answer':>16}{'runs':>8}{'grid':>8}"
        f"{'PCS':>14}{'J +- (W)':>18}{'grid J +- (W)':>18}{'fresh check: max gain':>30}"
    )
    for r in rows:
        c = r["fresh_check"]
        print(
            f"{r['case']:<14}{_pair(r['answer']):>20}"
            f"{_pair(r['grid_answer']):>16}{r['runs']:>8}{r['runs_grid']:>8}"
            f"{r['pcs']:>8.3f} {r['pcs_kind'][:5]:>5}"
            f"{r['J']:>10.1f} +-{r['J_halfwidth']:>5.1f}{r['J_grid']:>10.1f} +-"
            f"{r['J_halfwidth_grid']:>5.1f}"
            f"{c['max_mean_gain']:>12.1f} (lower {c['max_lower_bound_gain']:.1f}) over "
            f"{c['designs_checked']} designs"
            + ("  BEATEN BY MORE THAN DELTA" if c["beaten_by_more_than_delta"] else "")
        )


if __name__ == "__main__":
    main()
