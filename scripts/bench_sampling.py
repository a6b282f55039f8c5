"""Plain Monte Carlo against randomised quasi-Monte Carlo on the real model, side by side in
one run: the standard error of J = E{pi_imp} at each uncertain case's optimum, and of its
paired difference to the nearest rival, at equal runs.

    python scripts/bench_sampling.py [--replicates 12] [--points 8,16,32,64] [--json]
                                     [-- OVERRIDE ...]

For each case, its pair of designs (``DESIGNS``: the grid study's optimum at 100 plain
samples, and its neighbour along g) and each number of points m:

* RQMC: ``--replicates`` R independently scrambled Sobol nets of m points
  (``pipeline.sampling``, the samples 0 .. R m - 1 of ``Sampling("rqmc", m)``), each net's
  mean one estimate;
* plain Monte Carlo: R groups of m plain draws (samples 0 .. R m - 1, the pipeline's own),
  each group's mean one estimate.

Both with common random numbers: the two designs of a pair see the same draws.  The SE is
the standard deviation of the R estimates, so it is the standard error of a mean over m runs
under each sampling, and their ratio squared is the variance ratio at equal runs.  The SE of
the R estimates is itself uncertain: with R = 12 it is within about +-20% (one sigma).
The OVERRIDEs go to the configuration (``sweep=robust``), e.g. ``solver.T=5``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# (case, optimum, rival): the grid study's optima of the main job's cube (100 plain samples
# per design) and their neighbours along g
DESIGNS = (
    ("ki_ci", (957.0, 0.028), (957.0, 0.024)),
    ("all_0.1", (1760.0, 0.009), (1760.0, 0.008)),
    ("kh1_0.4", (1950.0, 0.008), (1950.0, 0.007)),
)


def compose(overrides: list[str]):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module

    from pipeline.config import load, register

    register()
    with initialize_config_module(config_module="pipeline.conf", version_base="1.3"):
        return load(hydra_compose("config", overrides=["sweep=robust", *overrides]))


def impact_power(cfg, case: str, designs, sampling, n: int) -> np.ndarray:
    """pi_imp of samples 0 .. n - 1 at each design, (designs, n); NaN where a run failed."""
    import solver
    from pipeline.plan import sampled_columns
    from pipeline.sampling import draws

    deltas = cfg.sweep.case_table[case]
    g = draws(sampling, cfg.sweep.seed, case, deltas, np.arange(n))
    out = []
    for ratio, gap in designs:
        cols = sampled_columns(cfg.sweep.base, np.full(n, ratio), np.full(n, gap), g)
        res = solver.simulate_batch(cols, base=cfg.sweep.base, spec=cfg.spec)
        out.append(np.where(res.status == 0, res.pi_imp, np.nan))
    return np.array(out)


def spread(x: np.ndarray, m: int) -> float:
    """The standard deviation of the means of consecutive groups of m."""
    means = np.nanmean(x.reshape(-1, m), axis=1)
    return float(np.std(means, ddof=1))


def main() -> None:
    from pipeline.sampling import Sampling

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--replicates", type=int, default=12, help="estimates per SE (R)")
    ap.add_argument("--points", default="8,16,32,64", help="points per replicate (m), powers of 2")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON only")
    ap.add_argument("overrides", nargs="*", help="configuration overrides (after --)")
    args = ap.parse_args()
    points = [int(p) for p in args.points.split(",")]
    for m in points:
        Sampling("rqmc", m)  # a power of 2, or an error naming it
    cfg = compose(args.overrides)
    R = args.replicates
    rows = []
    t0 = time.perf_counter()
    n_runs = 0
    for case, best, rival in DESIGNS:
        mc = impact_power(cfg, case, (best, rival), Sampling(), R * max(points))
        n_runs += mc.size
        for m in points:
            rq = impact_power(cfg, case, (best, rival), Sampling("rqmc", m), R * m)
            n_runs += rq.size
            for what, plain, quasi in (
                ("J", mc[0, : R * m], rq[0]),
                ("paired difference", mc[0, : R * m] - mc[1, : R * m], rq[0] - rq[1]),
            ):
                se_mc, se_rq = spread(plain, m), spread(quasi, m)
                rows.append(
                    {
                        "case": case,
                        "design": list(best),
                        "rival": list(rival),
                        "what": what,
                        "points": m,
                        "replicates": R,
                        "mean_mc": float(np.nanmean(plain)),
                        "mean_rqmc": float(np.nanmean(quasi)),
                        "se_mc": se_mc,
                        "se_rqmc": se_rq,
                        "variance_ratio": (se_mc / se_rq) ** 2 if se_rq > 0 else float("inf"),
                        "failed_runs": int(np.isnan(plain).sum() + np.isnan(quasi).sum()),
                    }
                )
    seconds = time.perf_counter() - t0
    if args.json:
        print(json.dumps({"runs": n_runs, "seconds": seconds, "rows": rows}, indent=2))
        return
    print(
        f"SE of a mean over m runs, from {R} estimates each, common random numbers "
        f"({n_runs:,} runs in {seconds:.0f} s; solver {cfg.spec.method}, T = {cfg.spec.T:g} s)"
    )
    print(
        f"{'case, design':<26}{'what':<19}{'m':>4}{'mean (W)':>10}{'SE, MC':>10}"
        f"{'SE, RQMC':>10}{'variance ratio':>16}"
    )
    for r in rows:
        where = f"{r['case']}, ({r['design'][0]:g}, {r['design'][1]:g})"
        if r["what"] != "J":
            where = f"  - ({r['rival'][0]:g}, {r['rival'][1]:g})"
        print(
            f"{where:<26}{r['what']:<19}{r['points']:>4}{r['mean_rqmc']:>10.1f}"
            f"{r['se_mc']:>10.1f}{r['se_rqmc']:>10.1f}{r['variance_ratio']:>16.1f}"
            + (f"  ({r['failed_runs']} runs failed)" if r["failed_runs"] else "")
        )


if __name__ == "__main__":
    main()
