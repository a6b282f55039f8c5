"""Benchmark the pipeline against the kernel it farms out, side by side in one run.

    python scripts/bench_pipeline.py [--designs 5] [--full]
    python scripts/bench_pipeline.py --json      # CLI only, for scripts/compare_revisions.py

1. Kernel: ``solver.simulate_batch`` in this process on one core, over the blocks of the
   benchmark sweep, runs per second.  The sweep is the robust study's all_01 case on its
   first --designs stiffness ratios x 20 gaps x 100 samples, in the production chunks
   (500 runs a block): 10,000 runs by default.
2. Pipeline: the same sweep through the Dask executor on a LocalCluster with 1 and then 2
   single-threaded workers (cluster start-up excluded, worker warm-up included), runs per
   second and the efficiency against workers x the kernel's rate.
3. With --full: the paper's whole study through the CLI, as a user runs it
   (``python -m pipeline sweep=sensitivity`` then ``python -m pipeline sweep=robust
   sweep.sampling=mc``: 20,000 + 78,260
   runs), wall time end to end, cluster start included.

``--json`` times only what every revision of the project has, the CLI: the benchmark sweep
through ``python -m pipeline`` with ``cluster=serial`` and with 2 local workers, each the
rate it prints ("computed N runs in S s") and the wall time of the command, as one JSON
object on the last line.  ``scripts/compare_revisions.py`` runs it against two revisions.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ROBUST_RATIOS = [703, 826, 957, 1100, 1250, 1410, 1580, 1760, 1950, 2360, 2810, 3300, 3830]


def config(*overrides: str):
    from hydra import compose, initialize_config_module

    from pipeline.config import load, register

    register()
    with initialize_config_module(config_module="pipeline.conf", version_base="1.3"):
        return load(compose(config_name="config", overrides=list(overrides)))


def kernel_rate(plan, spec) -> tuple[float, int]:
    try:  # this tree's layout
        from pipeline.kernels import warm_kernels
        from pipeline.tasks import solve_block
    except ImportError:  # a revision before the split (scripts/compare_revisions.py)
        from pipeline.execute import solve_block, warm_kernels

    warm_kernels(spec.method)
    t0 = time.perf_counter()
    for b in plan.blocks:
        solve_block(plan, b, spec)
    seconds = time.perf_counter() - t0
    return plan.n_runs / seconds, plan.n_runs


def pipeline_rate(cfg, plan, n_workers: int, tmp: Path) -> tuple[float, float]:
    """(steady runs/s, warm-up s): the executor's run timed apart from the one-off loading
    of the kernels into each worker."""
    from distributed import Client, LocalCluster

    from pipeline import store
    from pipeline.execute import DaskExecutor, run_plan

    url = str(tmp / f"bench-{n_workers}.zarr")
    target = store.create(url, plan, cfg)
    spec = cfg.spec
    with (
        LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        ex = DaskExecutor(client, warm=False)
        t0 = time.perf_counter()
        ex.warm(spec.method)
        t1 = time.perf_counter()
        errors = run_plan(ex, target, plan, plan.blocks, spec, lambda r: None)
        t2 = time.perf_counter()
    assert not errors, errors
    assert int(store.done_flags(url).sum()) == len(plan.blocks)
    return plan.n_runs / (t2 - t1), t1 - t0


def full_study(tmp: Path) -> None:
    total = 0.0
    for args in (["sweep=sensitivity"], ["sweep=robust", "sweep.sampling=mc"]):
        t0 = time.perf_counter()
        out = subprocess.run(
            [sys.executable, "-m", "pipeline", *args, "progress=false"],
            cwd=tmp,
            capture_output=True,
            text=True,
        )
        seconds = time.perf_counter() - t0
        total += seconds
        if out.returncode != 0:
            raise SystemExit(out.stderr)
        lines = [ln for ln in out.stdout.splitlines() if ln.startswith(("computed", "cube:"))]
        print(f"  python -m pipeline {' '.join(args)}: {seconds:.1f} s wall")
        for ln in lines:
            print(f"    {ln}")
    print(f"  the paper's whole study (98,260 runs): {total:.1f} s = {total / 60:.2f} min wall")


def cli_rates(designs: int) -> dict[str, float]:
    """The benchmark sweep through the CLI, serial and on 2 local workers: runs/s as the
    command prints it, and the command's wall time (s)."""
    ratios = ",".join(map(str, ROBUST_RATIOS[:designs]))
    sweep = [
        "sweep=robust",
        "sweep.sampling=mc",
        "sweep.select=[all_01]",
        f"sweep.stiffness_ratio=[{ratios}]",
        "report=false",
        "progress=false",
        "overwrite=true",
    ]
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as d:
        for name, cluster in (
            ("serial", ["cluster=serial"]),
            ("local2", ["cluster=local", "cluster.n_workers=2", "cluster.dashboard_address=:0"]),
        ):
            t0 = time.perf_counter()
            run = subprocess.run(
                [sys.executable, "-m", "pipeline", *sweep, *cluster, f"store={d}/{name}.zarr"],
                capture_output=True,
                text=True,
                cwd=d,
            )
            wall = time.perf_counter() - t0
            if run.returncode != 0:
                raise SystemExit(run.stderr)
            m = re.search(r"computed (\d+) runs in ([\d.]+) s", run.stdout)
            out[f"{name}_runs_per_s"] = int(m.group(1)) / float(m.group(2))
            out[f"{name}_wall_s"] = wall
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=5, help="stiffness ratios (of 13)")
    ap.add_argument("--full", action="store_true", help="also time the whole paper study")
    ap.add_argument("--json", action="store_true", help="the CLI only, one JSON line")
    args = ap.parse_args()
    if args.json:
        print(json.dumps(cli_rates(args.designs)))
        return
    from pipeline.studies import make_plan

    ratios = ROBUST_RATIOS[: args.designs]
    cfg = config("sweep.select=[all_01]", f"sweep.stiffness_ratio=[{','.join(map(str, ratios))}]")
    plan = make_plan(cfg.sweep)
    print(
        f"machine: {os.cpu_count()} cores; sweep: robust all_01, {len(ratios)} x 20 designs "
        f"x 100 samples = {plan.n_runs} runs in {len(plan.blocks)} blocks, "
        f"T = {cfg.solver.T:g} s"
    )
    rate, n = kernel_rate(plan, cfg.spec)
    print(f"kernel, one core, in process: {rate:.0f} runs/s ({1e3 / rate:.2f} ms per run)")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        results = {}
        for w in (1, 2):
            results[w], warm = pipeline_rate(cfg, plan, w, tmp)
            eff = results[w] / (w * rate)
            with_warm = plan.n_runs / (plan.n_runs / results[w] + warm) / (w * rate)
            verdict = "met" if eff >= 0.9 else "NOT met"
            print(
                f"pipeline, {w} worker{'s' if w > 1 else ''}: {results[w]:.0f} runs/s, "
                f"{100 * eff:.1f}% of {w} x kernel (target >= 90%: {verdict}); "
                f"kernel warm-up {warm:.2f} s once, {100 * with_warm:.1f}% with it"
            )
        if args.full:
            print("full study through the CLI:")
            full_study(tmp)


if __name__ == "__main__":
    main()
