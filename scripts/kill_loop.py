"""Kill a driver at random moments and resume it: the resumed answer and cube must be the
undisturbed run's, bit for bit.

    python scripts/kill_loop.py [--kind adaptive|grid] [--kills 30] [--parallel 1]
        [--workdir results/kill_loop] [--seed 0]

It runs a small study once, undisturbed (``cluster=serial``, in ``--workdir``), then, for
each of ``--kills`` stores: starts ``python -m pipeline`` on it, SIGKILLs it once the store
holds a random number of records (the adaptive study's stored rounds; the grid study's done
blocks) and a random few milliseconds more, runs the same command again, and compares the
resumed store's answer and arrays with the undisturbed ones.  ``--parallel`` runs that
many kill cycles at once, as a loaded machine would (the kills then land at other
moments).  It prints each cycle's outcome and the counts: resumed to the same answer and
arrays, refused (one ``error:`` line: a failure of this test), or different (a failure).
"""

from __future__ import annotations

import argparse
import json
import random
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from flip_sweep import COMMON, SMALL  # noqa: E402 - the same small studies

# the grid study in blocks of 2 samples (16 blocks), so that a kill lands between them
MORE = {"adaptive": [], "grid": ["sweep.chunks.sample=2"]}


def command(kind: str, url: Path) -> list[str]:
    return [sys.executable, "-m", "pipeline", *SMALL[kind], *MORE[kind], *COMMON, f"store={url}"]


def records(kind: str, url: Path) -> int:
    """How far the driver at ``url`` has got: stored rounds, or done blocks."""
    import zarr

    try:
        root = zarr.open_group(str(url), mode="r", use_consolidated=False)
        if kind == "adaptive":
            return int((root["round_runs"][:] >= 0).sum())
        return int(root["_progress/done"][:].sum())
    except Exception:  # noqa: BLE001 - not made yet
        return 0


def state(url: Path) -> tuple[str, dict]:
    """The store's answer (its root's ``optimum``, or '' for a grid cube) and its arrays."""
    import xarray as xr
    import zarr

    optimum = zarr.open_group(str(url), mode="r", use_consolidated=False).attrs.get("optimum", "")
    ds = xr.open_zarr(str(url), consolidated=False).load()
    return str(optimum), {k: ds[k].values for k in ds.data_vars}


def same(a: dict, b: dict) -> bool:
    import numpy as np

    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)


def cycle(kind: str, work: Path, i: int, reference, rng: random.Random) -> str:
    url = work / f"k{i}.zarr"
    shutil.rmtree(url, ignore_errors=True)
    target = rng.choice([1, 2, 3, 3, 4, 5])
    driver = subprocess.Popen(
        command(kind, url), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT
    )
    t0 = time.monotonic()
    while records(kind, url) < target and driver.poll() is None and time.monotonic() - t0 < 300:
        time.sleep(0.005)
    time.sleep(rng.random() * 0.05)
    driver.send_signal(signal.SIGKILL)
    driver.wait()
    again = subprocess.run(command(kind, url), capture_output=True, text=True, cwd=ROOT)
    if again.returncode != 0:
        last = (again.stderr.strip().splitlines() or [""])[-1]
        return f"refused: {last[:200]}"
    answer, arrays = state(url)
    if answer != reference[0] or not same(arrays, reference[1]):
        return "different"
    shutil.rmtree(url, ignore_errors=True)
    return "same"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kind", choices=["adaptive", "grid"], default="adaptive")
    ap.add_argument("--kills", type=int, default=30)
    ap.add_argument("--parallel", type=int, default=1)
    ap.add_argument("--workdir", default="results/kill_loop")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    work = (ROOT / args.workdir).resolve()
    work.mkdir(parents=True, exist_ok=True)
    ref = work / "reference.zarr"
    shutil.rmtree(ref, ignore_errors=True)
    out = subprocess.run(command(args.kind, ref), capture_output=True, text=True, cwd=ROOT)
    if out.returncode != 0:
        print(out.stderr)
        return 1
    reference = state(ref)
    counts: dict[str, int] = {}
    with ThreadPoolExecutor(args.parallel) as pool:
        rngs = [random.Random(args.seed * 100_003 + i) for i in range(args.kills)]
        futures = [
            pool.submit(cycle, args.kind, work, i, reference, rngs[i]) for i in range(args.kills)
        ]
        for i, f in enumerate(futures):
            outcome = f.result()
            print(f"kill {i}: {outcome}", flush=True)
            key = outcome.split(":")[0]
            counts[key] = counts.get(key, 0) + 1
    print(json.dumps({"kind": args.kind, "kills": args.kills, **counts}))
    return 0 if counts.get("same", 0) == args.kills else 1


if __name__ == "__main__":
    sys.exit(main())
