"""What a study costs beyond the solver: the scheduler, the store, a resume.  The figures
that docs/SCALING.md quotes and projects, and that size the tasks (pipeline.execute).

    python scripts/bench_scaling.py [--tasks 3000] [--blocks 400] [--resume-samples 100000]

1. Scheduler: no-op tasks through a LocalCluster of 2 single-threaded worker processes,
   (a) submitted all at once (``client.map``), (b) kept two per worker ahead as the
   executor does (submit one as one finishes): tasks per second and seconds per task.
2. Store: one robust block (1 x 1 x 5 x 100 cells, 11 variables) written with
   ``store.write_block`` into a local store, and one flush of the completion record
   (``store.mark_done``) of 1 and of 100 blocks: milliseconds each, and the requests each
   would make on an object store, counted from what they write and read.
3. Resume: a store of the 100,000-sample plan (156,052 blocks) whose every block is
   recorded as done, its chunk files written directly (copies of an encoded chunk, so
   that the listing sees 1.7 million files): the time to read the completion record and
   verify every block (``store.open_existing``), as a resume does before its first block.
4. With --cli: ``python -m pipeline sweep=robust sweep.sampling=mc sweep.samples=100000``
   as a user runs it (2 local
   workers): seconds from the command's start to its first recorded block; then Ctrl-C,
   the same command again, and the seconds until it has re-read its progress (its
   "found N of M blocks done" line).  Only this section runs with --cli.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def config(*overrides: str):
    from hydra import compose, initialize_config_module

    from pipeline.config import load, register

    register()
    with initialize_config_module(config_module="pipeline.conf", version_base="1.3"):
        # the grid study, plain draws: the paper's, and any number of samples
        grid = ["sweep=robust", "sweep.sampling=mc"]
        return load(compose(config_name="config", overrides=[*grid, *overrides]))


def _noop(i: int) -> int:
    return i


def scheduler(n_tasks: int) -> dict[str, float]:
    from distributed import Client, LocalCluster, as_completed

    out = {}
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        client.gather(client.map(_noop, range(50), pure=False))  # warm the connections
        t0 = time.perf_counter()
        client.gather(client.map(_noop, range(n_tasks), pure=False))
        out["bulk"] = (time.perf_counter() - t0) / n_tasks
        t0 = time.perf_counter()
        running = as_completed()
        submitted = 0
        for _ in range(4):
            running.add(client.submit(_noop, submitted, pure=False))
            submitted += 1
        for _f in running:
            if submitted < n_tasks:
                running.add(client.submit(_noop, submitted, pure=False))
                submitted += 1
        out["windowed"] = (time.perf_counter() - t0) / n_tasks
    return out


def store_costs(n_blocks: int, tmp: Path) -> dict[str, float]:
    from pipeline import store
    from pipeline.studies import make_plan
    from pipeline.tasks import solve_block

    cfg = config()
    plan = make_plan(cfg.sweep)
    url = str(tmp / "write.zarr")
    target = store.create(url, plan, cfg)
    blocks = [b for b in plan.blocks if b.n_runs == 500][:n_blocks]
    arrays = solve_block(plan, blocks[0], cfg.spec)  # real values, so real chunk sizes
    store.write_block(target, plan, blocks[0], arrays)  # opens the arrays once
    t0 = time.perf_counter()
    sizes = [store.write_block(target, plan, b, arrays) for b in blocks]
    write = (time.perf_counter() - t0) / len(blocks)
    t0 = time.perf_counter()
    for b, s in zip(blocks[:100], sizes, strict=False):
        store.mark_done(target, [(b.index, s)])
    flush1 = (time.perf_counter() - t0) / min(100, len(blocks))
    t0 = time.perf_counter()
    store.mark_done(target, list(zip([b.index for b in blocks[:100]], sizes, strict=False)))
    flush100 = time.perf_counter() - t0
    return {
        "write": write,
        "flush1": flush1,
        "flush100": flush100,
        "variables": len(store.variables(plan)),
        "chunk_bytes": float(np.mean([sum(s) for s in sizes])),
    }


def resume(samples: int, tmp: Path) -> dict[str, float]:
    from pipeline import store
    from pipeline.studies import make_plan
    from pipeline.tasks import solve_block

    cfg = config(f"sweep.samples={samples}")
    plan = make_plan(cfg.sweep)
    url = str(tmp / "resume.zarr")
    t0 = time.perf_counter()
    target = store.create(url, plan, cfg)
    create = time.perf_counter() - t0
    block = next(b for b in plan.blocks if b.n_runs == 500)
    sizes = store.write_block(target, plan, block, solve_block(plan, block, cfg.spec))
    names = [v.name for v in store.variables(plan)]
    key0 = store.chunk_key(plan, block)
    payload = {n: Path(url, n, key0).read_bytes() for n in names}
    t0 = time.perf_counter()
    for b in plan.blocks:  # every block's chunks, as files (the listing is what is timed)
        key = store.chunk_key(plan, b)
        for n in names:
            p = os.path.join(url, n, key)
            os.makedirs(os.path.dirname(p), exist_ok=True)
            with open(p, "wb") as fh:
                fh.write(payload[n])
    fill = time.perf_counter() - t0
    written = [(b.index, sizes) for b in plan.blocks]
    t0 = time.perf_counter()
    store.mark_done(target, written)
    record = time.perf_counter() - t0
    t0 = time.perf_counter()
    opened = store.open_existing(url, plan, cfg)
    verify = time.perf_counter() - t0
    assert opened is not None and int(opened.done.sum()) == len(plan.blocks), "not all done"
    assert not opened.damage
    return {
        "blocks": len(plan.blocks),
        "files": len(plan.blocks) * len(names),
        "create": create,
        "fill": fill,
        "record": record,
        "verify": verify,
    }


def cli(samples: int, tmp: Path) -> None:
    import signal
    import subprocess

    from pipeline import store

    url = str(tmp / "cli.zarr")
    cmd = [
        sys.executable,
        "-u",
        "-m",
        "pipeline",
        "sweep=robust",
        "sweep.sampling=mc",
        f"sweep.samples={samples}",
        f"store={url}",
        "report=false",
        "cluster.dashboard_address=:0",
    ]
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp
    )
    first = None
    while first is None and proc.poll() is None:
        try:
            if int(store.done_flags(url).sum()) > 0:
                first = time.perf_counter() - t0
        except Exception:  # noqa: BLE001 - no store or record yet
            pass
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out = proc.communicate(timeout=120)[0]
    plan_line = next((ln for ln in out.splitlines() if ln.startswith("plan:")), "")
    print(f"cli: {plan_line}")
    print(
        f"cli: first block recorded {first:.1f} s after the command started; stopped with "
        f"Ctrl-C ({int(store.done_flags(url).sum())} blocks recorded)"
    )
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp
    )
    for line in proc.stdout:
        if line.startswith("found "):
            found = time.perf_counter() - t0
            print(
                f"cli: resume re-read its progress {found:.1f} s after the command "
                f"started: {line.strip()}"
            )
            break
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=3000)
    ap.add_argument("--blocks", type=int, default=400)
    ap.add_argument("--resume-samples", type=int, default=100_000)
    ap.add_argument("--cli", action="store_true", help="only the end-to-end CLI timings")
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}")
    if args.cli:
        with tempfile.TemporaryDirectory() as d:
            cli(args.resume_samples, Path(d))
        return
    s = scheduler(args.tasks)
    print(
        f"scheduler, {args.tasks} no-op tasks on 2 workers: "
        f"bulk {1e3 * s['bulk']:.2f} ms per task ({1 / s['bulk']:.0f} tasks/s); "
        f"windowed {1e3 * s['windowed']:.2f} ms per task ({1 / s['windowed']:.0f} tasks/s)"
    )
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        w = store_costs(args.blocks, tmp)
        nv = int(w["variables"])
        print(
            f"store, local: write_block {1e3 * w['write']:.2f} ms per 500-run block "
            f"({nv} chunks, {w['chunk_bytes']:.0f} bytes in all); completion record flush "
            f"{1e3 * w['flush1']:.2f} ms for 1 block, {1e3 * w['flush100']:.2f} ms for 100"
        )
        print(
            f"store, requests on an object store: per block {nv} PUT (chunks) + {nv} HEAD "
            "(their sizes) + 1 GET (the store id); per flush 2 GET + 2 PUT (record chunks) "
            "+ 1 GET (the store id)"
        )
        shutil.rmtree(tmp / "write.zarr")
        r = resume(args.resume_samples, tmp)
        print(
            f"resume, {args.resume_samples:,}-sample plan: {r['blocks']:,} blocks, "
            f"{r['files']:,} chunk files; template {r['create']:.2f} s; record of every "
            f"block written in {r['record']:.2f} s; record read and every block verified "
            f"in {r['verify']:.1f} s (chunk files written directly in {r['fill']:.0f} s)"
        )


if __name__ == "__main__":
    main()
