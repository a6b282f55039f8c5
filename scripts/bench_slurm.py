"""The SLURM path against the LocalCluster, side by side on one machine, in one run.

    python scripts/bench_slurm.py [--rounds 3] [--samples 20]     # as root

Starts the tests' single-node SLURM (tests/helpers/slurm.py: munged, slurmctld and slurmd on
loopback; root, and Debian's packages, installed if missing), then runs the same sweep
through ``python -m pipeline`` with ``cluster=local cluster.n_workers=2`` and with
``cluster=slurm cluster.n_workers=2`` (two one-core jobs), alternating, --rounds times.
The sweep is the robust study's all_01 case on 5 stiffness ratios x 20 gaps x --samples
samples.  For each it prints:

* the seconds from the command's start to its first worker (``dask: ... worker``),
* the compute rate the command prints (``computed N runs in S s``),
* the wall time of the command,

and the ratio SLURM / local of the medians.  A fresh store every time.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

RATIOS = "[703,826,957,1100,1250]"


def run(argv: list[str], env: dict[str, str], cwd: Path) -> dict[str, float]:
    t0 = time.perf_counter()
    first = None
    proc = subprocess.Popen(
        [sys.executable, "-u", "-m", "pipeline", *argv],
        env=env,
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    out = []
    for line in proc.stdout:
        out.append(line)
        if first is None and re.match(r"dask: \d+ workers?", line):
            first = time.perf_counter() - t0
    wall = time.perf_counter() - t0
    if proc.wait() != 0:
        raise SystemExit("".join(out))
    m = re.search(r"computed (\d+) runs in ([\d.]+) s", "".join(out))
    return {
        "first_worker_s": first,
        "runs_per_s": int(m.group(1)) / float(m.group(2)),
        "wall_s": wall,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--samples", type=int, default=20)
    args = ap.parse_args()
    from helpers.slurm import LocalSlurm

    sweep = [
        "sweep=robust",
        "sweep.sampling=mc",
        "sweep.select=[all_01]",
        f"sweep.stiffness_ratio={RATIOS}",
        f"sweep.samples={args.samples}",
        "report=false",
        "progress=false",
    ]
    kinds = {
        "local": ["cluster=local", "cluster.n_workers=2"],
        "slurm": [
            "cluster=slurm",
            "cluster.queue=debug",
            "cluster.n_workers=2",
            "cluster.memory=1GB",
            "cluster.interface=lo",
        ],
    }
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        slurm = LocalSlurm(tmp / "slurm").start()
        try:
            got: dict[str, list[dict[str, float]]] = {k: [] for k in kinds}
            for r in range(args.rounds):
                for kind, cluster in kinds.items():
                    where = tmp / f"{kind}-{r}"
                    where.mkdir()
                    res = run([*sweep, *cluster, f"store={where / 'cube.zarr'}"], slurm.env, where)
                    got[kind].append(res)
                    print(
                        f"round {r + 1} {kind:5s}: first worker {res['first_worker_s']:5.1f} s, "
                        f"{res['runs_per_s']:6.0f} runs/s, wall {res['wall_s']:5.1f} s",
                        flush=True,
                    )
        finally:
            slurm.stop()
    print(f"\n{5 * 20 * args.samples} runs a sweep, medians of {args.rounds} rounds:")
    med = {k: {m: statistics.median(x[m] for x in v) for m in v[0]} for k, v in got.items()}
    for m in ("first_worker_s", "runs_per_s", "wall_s"):
        lo, sl = med["local"][m], med["slurm"][m]
        print(f"  {m:15s} local {lo:7.1f}   slurm {sl:7.1f}   slurm/local {sl / lo:5.2f}")


if __name__ == "__main__":
    main()
