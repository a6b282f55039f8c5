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

It then prints, from the same estimates, the 95% half-width of J at each optimum with 128
runs per design split into replicates of m points (Student-t over 128 / m replicates); the
cost of the adaptive study's bounds (``selection.assess`` on a first round of 70 designs,
and SciPy's Student-t quantiles within it); and, unless ``--no-adaptive``, the adaptive
study's runs per case under each sampling (``python -m pipeline``, RQMC, and the
same study with plain draws and the same schedule in runs, ``bench_adaptive.MC_SETTINGS``;
``scripts/bench_adaptive.py`` runs them over several seeds).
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
sys.path.insert(0, str(ROOT / "scripts"))  # bench_adaptive

# (case, optimum, rival): the grid study's optima of the main job's cube (100 plain samples
# per design) and their neighbours along g
DESIGNS = (
    ("ki_ci", (957.0, 0.028), (957.0, 0.024)),
    ("all_01", (1760.0, 0.009), (1760.0, 0.008)),
    ("kh1_04", (1950.0, 0.008), (1950.0, 0.007)),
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
    ap.add_argument("--no-adaptive", action="store_true", help="skip the adaptive studies")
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
    half_widths(rows, points, 128)
    bound_cost()
    if not args.no_adaptive:
        adaptive_runs(args.overrides)


def half_widths(rows: list[dict], points: list[int], runs: int) -> None:
    """The 95% half-width of J at each optimum with ``runs`` per design as runs / m
    replicates of m points: t(0.975, R - 1) SE_m / sqrt(R)."""
    from scipy.stats import t

    print(f"\n95% half-width of J with {runs} runs per design, as replicates of m points")
    print(
        f"{'case, design':<26}" + "".join(f"{f'm = {m}':>14}" for m in points) + f"{'plain MC':>12}"
    )
    for r0 in (r for r in rows if r["what"] == "J" and r["points"] == points[0]):
        cells = []
        for m in points:
            r = next(
                x for x in rows if x["case"] == r0["case"] and x["what"] == "J" and x["points"] == m
            )
            n = runs // m
            cells.append(
                f"{t.ppf(0.975, n - 1) * r['se_rqmc'] / np.sqrt(n):>9.1f} ({n:>2})"
                if n >= 2
                else f"{'-':>14}"
            )
        # plain draws: m = 1, the SE of one sample from the SE of a mean over m0 runs
        sd = r0["se_mc"] * np.sqrt(r0["points"])
        plain = t.ppf(0.975, runs - 1) * sd / np.sqrt(runs)
        where = f"{r0['case']}, ({r0['design'][0]:g}, {r0['design'][1]:g})"
        print(f"{where:<26}" + "".join(f"{c:>14}" for c in cells) + f"{plain:>12.1f}")
    print("(in brackets: the replicates, whose count - 1 is the interval's degrees of freedom)")


def bound_cost(repeat: int = 200) -> None:
    """What the adaptive study's bounds cost: ``selection.assess`` on a first round of 70
    designs with 32 units each (its pairs' Student-t quantiles from SciPy included), and
    ``t_quantiles`` alone on that round's distinct levels and counts."""
    from pipeline.studies.adaptive.selection import Rule, assess, t_quantiles

    rng = np.random.default_rng(0)
    m, r = 70, 32
    imp = 3000 + rng.normal(size=(m, r)) * 300 + rng.normal(size=r) * 500
    elec = 3 + rng.normal(size=(m, r)) * 0.1
    ok = np.ones((m, r), bool)
    level = rng.choice([1e-5, 2e-6, 5e-7], size=m)
    rule = Rule(10.0, 6.0, 0.05, True)
    t0 = time.perf_counter()
    for _ in range(repeat):
        assess(imp, elec, ok, np.zeros(m, np.int8), level, rule)
    per_round = (time.perf_counter() - t0) / repeat
    keys = np.unique(np.minimum.outer(level, level))
    t0 = time.perf_counter()
    for _ in range(repeat):
        t_quantiles(keys, np.full(keys.shape, r - 1.0))
    per_t = (time.perf_counter() - t0) / repeat
    print(
        f"\nthe adaptive study's bounds: selection.assess on {m} designs x {r} units "
        f"{per_round * 1e3:.2f} ms per round; SciPy's Student-t quantiles for its "
        f"{keys.size} distinct levels {per_t * 1e3:.3f} ms"
    )


def adaptive_runs(overrides: list[str]) -> None:
    """The adaptive study's runs per case under each sampling, default seed."""
    import tempfile

    import xarray as xr
    from bench_adaptive import MC_SETTINGS, run_cli

    print("\nthe adaptive study, runs per case (default seed; scripts/bench_adaptive.py: seeds)")
    out = {}
    with tempfile.TemporaryDirectory(prefix="bench-sampling-") as tmp:
        for name, settings in (("rqmc", ()), ("mc", MC_SETTINGS)):
            url = str(Path(tmp) / f"{name}.zarr")
            wall = run_cli("sweep=adaptive", *settings, f"store={url}", *overrides)
            optimum = json.loads(xr.open_zarr(url).attrs["optimum"])
            out[name] = (optimum, wall)
    cases = list(out["rqmc"][0])
    print(f"{'sampling':<10}" + "".join(f"{c:>16}" for c in cases) + f"{'all':>10}{'wall':>9}")
    for name, (optimum, wall) in out.items():
        cells = [f"{optimum[c]['runs']:,} {optimum[c]['outcome'][:4]}" for c in cases]
        total = sum(optimum[c]["runs"] for c in cases)
        print(f"{name:<10}" + "".join(f"{x:>16}" for x in cells) + f"{total:>10,}{wall:>8.1f}s")


if __name__ == "__main__":
    main()
