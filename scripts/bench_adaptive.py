"""The adaptive study against the grid study, side by side in one run, over several seeds
and both samplings, and an independent check of its answers with fresh samples.

    python scripts/bench_adaptive.py [--fresh 2000] [--seeds 20100,1,2,3,4]
        [--samplings rqmc,mc] [--json] [-- OVERRIDE ...]

1. ``python -m pipeline sweep=robust`` (the grid study: 13 x 20 designs x 100 samples per
   case), then ``python -m pipeline`` (the adaptive study, RQMC, its defaults) for each
   seed, and the same study with plain Monte Carlo draws and the same schedule in runs
   (``MC_SETTINGS``) for each seed, one after the other through the CLI, each into a new
   store, on the same machine and cluster (the OVERRIDEs go to all).
2. Per case: runs used and wall time of each, the probability of correct selection the
   adaptive study reached (and whether certified), the half-width of the 95% interval of
   J at each answer.
3. The independent check: the adaptive answer, its neighbours on the finest lattice, the
   designs it could not separate from it, and the grid study's optimum, each run with
   ``--fresh`` new plain-Monte-Carlo samples (sample indices from 10**9 on, never used by
   either study), paired.  A design beats the answer by more than delta if the lower 95% bound of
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
from pipeline.analysis import Z95, robust_optimum  # noqa: E402
from pipeline.report import recorded_config  # noqa: E402
from pipeline.sampling import VARIABLES, standard_draws  # noqa: E402
from pipeline.studies.adaptive.procedure import make_procedure  # noqa: E402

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


# The same study with plain draws: each sample a unit, and the same schedule in runs as the
# defaults' replicates of 8 points (4, 6, 9, ... replicates: 32, 48, 72, ... samples).
MC_SETTINGS = ("sweep.sampling=mc", "sweep.screen_n0=8", "sweep.n0=32", "sweep.batch=16")
TARGET_RUNS = 5000  # per uncertain case (issue 22)
GRID_RUNS = 78_260  # the paper's grid study, all four cases


def adaptive_rows(url: str, grid, fresh: int) -> list[dict]:
    ad = xr.open_zarr(url)
    cfg = recorded_config(ad)
    optimum = json.loads(ad.attrs["optimum"])
    grid_opt = {o.case: o for o in robust_optimum(grid, cfg.sweep.c_elec)} if grid else {}
    rows = []
    for case, o in optimum.items():
        go = grid_opt.get(case)
        extra = [] if go is None else [(go.stiffness_ratio, go.gap)]
        rows.append(
            {
                "case": case,
                "answer": [o["stiffness_ratio"], o["gap"]],
                "grid_answer": None if go is None else [go.stiffness_ratio, go.gap],
                "runs": o["runs"] + o.get("paper_runs", 0),
                "pcs": o["pcs"],
                "pcs_kind": o["pcs_kind"],
                "within": o.get("within"),
                "outcome": o["outcome"],
                "J": o["J"],
                "J_halfwidth": (o["J_ci"][1] - o["J_ci"][0]) / 2,
                "J_grid": None if go is None else go.J,
                "J_halfwidth_grid": None if go is None else (go.J_hi - go.J_lo) / 2,
                "vs_paper": o.get("vs_paper"),
                "not_separated": len(o["survivors"]),
                "fresh_check": fresh_check(cfg, case, o, extra, fresh) if fresh else None,
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fresh", type=int, default=2000, help="fresh samples per design (0: none)")
    ap.add_argument("--seeds", default="20100,1,2,3,4", help="seeds of the adaptive study")
    ap.add_argument(
        "--samplings", default="rqmc,mc", help="rqmc (the defaults) and/or mc (plain draws)"
    )
    ap.add_argument("--fresh-mc", action="store_true", help="the fresh check for mc too")
    ap.add_argument("--no-grid", action="store_true", help="skip the grid study")
    ap.add_argument("--json", action="store_true", help="print the table as JSON only")
    ap.add_argument("overrides", nargs="*", help="overrides for every study (after --)")
    args = ap.parse_args()
    seeds = [int(x) for x in args.seeds.split(",")]
    samplings = args.samplings.split(",")
    result: dict = {"studies": []}
    with tempfile.TemporaryDirectory(prefix="bench-adaptive-") as tmp:
        grid = None
        if not args.no_grid:
            grid_url = str(Path(tmp) / "grid.zarr")
            result["wall_seconds_grid"] = run_cli(
                "sweep=robust", f"store={grid_url}", *args.overrides
            )
            grid = xr.open_zarr(grid_url).load()
            result["runs_grid"] = int((grid["status"] >= 0).sum())
        for sampling in samplings:
            settings = MC_SETTINGS if sampling == "mc" else ()
            fresh = args.fresh if sampling == "rqmc" or args.fresh_mc else 0
            for seed in seeds:
                url = str(Path(tmp) / f"adaptive-{sampling}-{seed}.zarr")
                wall = run_cli(
                    "sweep=adaptive",
                    *settings,
                    f"sweep.seed={seed}",
                    f"store={url}",
                    *args.overrides,
                )
                rows = adaptive_rows(url, grid, fresh)
                result["studies"].append(
                    {"sampling": sampling, "seed": seed, "wall_seconds": wall, "cases": rows}
                )
                if not args.json:
                    print_study(result["studies"][-1], flush=True)
    if args.json:
        print(json.dumps(result, indent=2))
        return
    if grid is not None:
        print(
            f"grid study (sweep=robust, its defaults): {result['runs_grid']:,} runs, "
            f"{result['wall_seconds_grid']:.1f} s"
        )
    print_summary(result["studies"])


def print_study(st: dict, flush: bool = False) -> None:
    total = sum(r["runs"] for r in st["cases"])
    print(
        f"\n{st['sampling']} seed {st['seed']}: {total:,} runs in all ({total / GRID_RUNS:.1%} "
        f"of the grid study's {GRID_RUNS:,}), {st['wall_seconds']:.1f} s"
    )
    print(
        f"{'case':<14}{'answer':>20}{'runs':>8}  {'PCS':<28}{'J +- (W)':>18}"
        f"{'- paper (W)':>13}  fresh check: largest gain of a rival (lower 95%)"
    )
    for r in st["cases"]:
        c = r["fresh_check"]
        kind = r["pcs_kind"]
        pcs = (
            f"{r['pcs']:.3f} {kind}" if kind != "within" else f"not certified ({r['within']:.1f} W)"
        )
        print(
            f"{r['case']:<14}{_pair(r['answer']):>20}{r['runs']:>8}  {pcs:<28}"
            f"{r['J']:>10.1f} +-{r['J_halfwidth']:>6.1f}"
            + (f"{r['vs_paper']:>+13.1f}" if r["vs_paper"] is not None else f"{'-':>13}")
            + (
                ""
                if c is None
                else f"  {c['max_mean_gain']:+.1f} ({c['max_lower_bound_gain']:+.1f}) over "
                f"{c['designs_checked']} designs, {c['fresh_samples']} samples"
                + ("  BEATEN BY MORE THAN DELTA" if c["beaten_by_more_than_delta"] else "")
            ),
            flush=flush,
        )


def print_summary(studies: list[dict]) -> None:
    """Per sampling and case over the seeds: the runs, how many certified, how many met
    the target, and whether every fresh check passed."""
    print("\nsummary over the seeds (target: certified in at most 5,000 runs per uncertain case)")
    print(
        f"{'sampling':<10}{'case':<14}{'runs (min-max)':>18}{'certified':>11}{'<= 5,000':>10}"
        f"{'fresh check':>13}"
    )
    for sampling in dict.fromkeys(s["sampling"] for s in studies):
        mine = [s for s in studies if s["sampling"] == sampling]
        for case in [r["case"] for r in mine[0]["cases"]]:
            rows = [r for s in mine for r in s["cases"] if r["case"] == case]
            runs = [r["runs"] for r in rows]
            cert = sum(r["outcome"] == "certified" for r in rows)
            met = sum(r["outcome"] == "certified" and r["runs"] <= TARGET_RUNS for r in rows)
            checks = [r["fresh_check"] for r in rows if r["fresh_check"] is not None]
            passed = (
                "-"
                if not checks
                else f"{sum(not c['beaten_by_more_than_delta'] for c in checks)}/{len(checks)}"
            )
            print(
                f"{sampling:<10}{case:<14}{f'{min(runs):,}-{max(runs):,}':>18}"
                f"{f'{cert}/{len(rows)}':>11}{f'{met}/{len(rows)}':>10}{passed:>13}"
            )
        totals = [sum(r["runs"] for r in s["cases"]) for s in mine]
        print(
            f"{sampling:<10}{'all cases':<14}{f'{min(totals):,}-{max(totals):,}':>18}"
            f"   (a third of the grid study: {GRID_RUNS // 3:,})"
        )


if __name__ == "__main__":
    main()
