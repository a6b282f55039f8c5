"""What a cold start costs: the kernels' compile time per method, and their load time once
cached, each in a fresh process with a numba cache of its own.

    python scripts/bench_startup.py [--repeat 1] [--methods main,audit,imex,paper_rk4]
    python scripts/bench_startup.py --dispatchers --job
    python scripts/bench_startup.py --methods= --small-run 5   # a small run's own cost
    python scripts/bench_startup.py --json      # for scripts/compare_revisions.py

For each method, a fresh interpreter with an empty ``NUMBA_CACHE_DIR`` makes the calls
that method's first run makes, and reports their CPU time (user + system, of that process)
and wall time: that is the compile.  A second fresh interpreter on the same, now filled,
cache makes the same calls: that is the load.  The methods:

* ``main``: what the main job calls, ``simulate_batch`` and then ``simulate`` with the
  default event method (DOPRI5);
* ``audit``: ``simulate(audit=True)``, the energy audit;
* ``imex``: ``simulate_batch`` and ``simulate`` with the IMEX ARK5(4) integrator;
* ``paper_rk4``: ``simulate_batch`` and ``simulate`` with the paper's scheme.

``--dispatchers`` also prints where the main job's compile goes: each kernel's own compile
time (wall, in this process, its callees' compiles left out) and specialisations, from
numba's compile events.

``--job`` also times the main job itself, ``python -m pipeline`` into a new store on 2 local
workers, first with an empty numba cache and then with the filled one, from its output
lines as they arrive: the cluster up (the ``dask:`` line), the kernels compiled (the
``kernels:`` line says how long), the first progress line (a ``progress:`` line or a round's
line), the answers printed, the report written, and the process's end.

``--small-run N`` times N small runs on a filled cache (``sweep=smoke``, 4 samples, T = 1 s,
``cluster=serial``, each into a new store): what a process of the pipeline costs beyond its
runs, its imports and its set-up (the test suite starts some two hundred of them).

``--json`` prints one JSON object on its last line, the seconds of each as
``<method>_compile_cpu_s``, ``<method>_compile_wall_s`` and ``<method>_load_cpu_s`` (and with
``--job``, ``job_<cold|warm>_<phase>_s``), through API and output that every revision of the
project has.  The figures are noisy on a shared machine: compare revisions with
``scripts/compare_revisions.py -- scripts/bench_startup.py --json``, which alternates them.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CALLS = {
    "main": [
        "solver.simulate_batch({'gap': [0.01]}, T=1e-3)",
        "solver.simulate(T=1e-3)",
    ],
    "audit": ["solver.simulate(T=1e-3, audit=True)"],
    "imex": [
        "solver.simulate_batch({'gap': [0.01]}, T=1e-3, integrator='ark548')",
        "solver.simulate(T=1e-3, integrator='ark548')",
    ],
    "paper_rk4": [
        "solver.simulate_batch({'gap': [0.01]}, T=1e-3, method='paper_rk4')",
        "solver.simulate(T=1e-3, method='paper_rk4')",
    ],
}

# Run in a fresh interpreter: import the solver, then time only the calls.
PROBE = """
import json, resource, sys, time
import solver
def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime
c0, w0 = cpu(), time.perf_counter()
for call in json.loads(sys.argv[1]):
    eval(call)
print(json.dumps({"cpu": cpu() - c0, "wall": time.perf_counter() - w0}))
"""


def probe(calls: list[str], cache: str) -> dict[str, float]:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    out = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(calls)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(method: str) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
        cold = probe(CALLS[method], cache)
        warm = probe(CALLS[method], cache)
    return {
        f"{method}_compile_cpu_s": cold["cpu"],
        f"{method}_compile_wall_s": cold["wall"],
        f"{method}_load_cpu_s": warm["cpu"],
    }


# Each kernel's own compile, from numba's compile events (nested: a callee's compile is
# inside its caller's, and is left out of the caller's own time).
DISPATCHERS = """
import collections, json, time
import solver
from numba.core import event
rec = event.RecordingListener()
event.register("numba:compile", rec)
solver.simulate_batch({'gap': [0.01]}, T=1e-3)
solver.simulate(T=1e-3)
stack, own, count = [], collections.Counter(), collections.Counter()
for ts, e in rec.buffer:
    d = e.data["dispatcher"]
    name = getattr(getattr(d, "py_func", None), "__qualname__", str(d))
    if e.is_start:
        stack.append([name, ts, 0.0])
        continue
    name, t0, inner = stack.pop()
    own[name] += ts - t0 - inner
    count[name] += 1
    if stack:
        stack[-1][2] += ts - t0
print(json.dumps([[n, s, count[n]] for n, s in own.most_common()]))
"""


def dispatchers(cache: str) -> list[tuple[str, float, int]]:
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    out = subprocess.run(
        [sys.executable, "-c", DISPATCHERS], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


# The main job's phases, by the lines that end them (the first line that matches each).
PHASES = [
    ("cluster", re.compile(r"dask: ")),
    ("first_progress", re.compile(r"(progress: |round 1[ :])")),
    ("answers", re.compile(r"(adaptive )?optimum")),
    ("report", re.compile(r"report: ")),
]
KERNELS = re.compile(r"kernels: compiled for this machine in ([0-9.]+) s")


def job(cache: str, store: str) -> dict[str, float]:
    """The main job's phases (seconds from its start) into a new store, by its lines."""
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    env.setdefault("PYTHONPATH", str(ROOT))
    tree = env["PYTHONPATH"].split(os.pathsep)[0]  # ``-m`` puts the working directory first
    cmd = [sys.executable, "-m", "pipeline", f"store={store}", f"report_dir={store}-report"]
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, env=env, cwd=tree, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    got: dict[str, float] = {}
    assert proc.stdout is not None
    for line in proc.stdout:
        now = time.perf_counter() - t0
        for phase, pattern in PHASES:
            if phase not in got and pattern.match(line):
                got[phase] = now
        if m := KERNELS.match(line):
            got["compile"] = float(m.group(1))
    if proc.wait() != 0:
        raise SystemExit(f"error: the main job exited with {proc.returncode}")
    got["end"] = time.perf_counter() - t0
    return got


SMALL_RUN = (
    "sweep=smoke",
    "sweep.samples=4",
    "solver.T=1.0",
    "cluster=serial",
    "report=false",
    "progress=false",
)


def small_run(cache: str, store: str) -> tuple[float, float]:
    """The CPU (user + system) and wall seconds of one small run on a filled cache, the
    kind of process a user's quick check and most of the test suite start: 153 runs of
    1 s, in this process's serial executor, into a new store."""
    import resource

    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    env.setdefault("PYTHONPATH", str(ROOT))
    tree = env["PYTHONPATH"].split(os.pathsep)[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "pipeline", *SMALL_RUN, f"store={store}"],
        env=env,
        cwd=tree,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def measure_small(repeat: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="bench-small-") as tmp:
        cache = str(Path(tmp) / "numba")
        small_run(cache, str(Path(tmp) / "warm.zarr"))  # fills the cache
        tries = [small_run(cache, str(Path(tmp) / f"{i}.zarr")) for i in range(repeat)]
    return {
        "small_run_cpu_s": statistics.median(t[0] for t in tries),
        "small_run_wall_s": statistics.median(t[1] for t in tries),
    }


def measure_job() -> dict[str, float]:
    figures: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="bench-job-") as tmp:
        cache = str(Path(tmp) / "numba")
        for which in ("cold", "warm"):
            for phase, s in job(cache, str(Path(tmp) / f"{which}.zarr")).items():
                figures[f"job_{which}_{phase}_s"] = s
    return figures


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=1, help="fresh caches per method (median)")
    ap.add_argument("--json", action="store_true", help="print only the figures, as JSON")
    ap.add_argument("--dispatchers", action="store_true", help="where the compile goes")
    ap.add_argument("--job", action="store_true", help="the main job's phases, cold and warm")
    ap.add_argument(
        "--methods", default=",".join(CALLS), help=f"comma-separated, of {', '.join(CALLS)}"
    )
    ap.add_argument(
        "--small-run",
        type=int,
        default=0,
        metavar="N",
        help="also time N small runs (sweep=smoke, 4 samples, T = 1 s, serial; warm cache)",
    )
    args = ap.parse_args()
    figures: dict[str, float] = {}
    if args.dispatchers and not args.json:
        with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
            rows = dispatchers(cache)
        print(f"the main job's compile, kernel by kernel ({sum(r[1] for r in rows):.1f} s wall):")
        for name, seconds, n in rows:
            if seconds >= 0.05:
                print(f"  {name:36s} {seconds:6.2f} s  ({n} specialisation{'s' * (n > 1)})")
    methods = [m for m in args.methods.split(",") if m]
    if unknown := sorted(set(methods) - set(CALLS)):
        raise SystemExit(f"error: --methods: no method {', '.join(unknown)}")
    for method in methods:
        tries = [measure(method) for _ in range(args.repeat)]
        for key in tries[0]:
            figures[key] = statistics.median(t[key] for t in tries)
        if not args.json:
            print(
                f"{method:10s} compile {figures[f'{method}_compile_cpu_s']:6.1f} s CPU "
                f"({figures[f'{method}_compile_wall_s']:5.1f} s wall), "
                f"load {figures[f'{method}_load_cpu_s']:5.2f} s CPU",
                flush=True,
            )
    if args.job:
        tries = [measure_job() for _ in range(args.repeat)]
        for key in tries[0]:
            figures[key] = statistics.median(t[key] for t in tries if key in t)
        if not args.json:
            for which in ("cold", "warm"):
                f = {
                    k.split("_", 2)[2][:-2]: v
                    for k, v in figures.items()
                    if k.startswith(f"job_{which}_")
                }
                compile_ = f"kernels compiled in {f['compile']:.1f} s, " if "compile" in f else ""
                print(
                    f"main job, {which} cache: cluster up at {f['cluster']:.1f} s, {compile_}"
                    f"first progress line at {f['first_progress']:.1f} s, answers at "
                    f"{f['answers']:.1f} s, report {f['report'] - f['answers']:.1f} s, "
                    f"ended at {f['end']:.1f} s",
                    flush=True,
                )
    if args.small_run:
        figures.update(measure_small(args.small_run))
        if not args.json:
            print(
                f"small run (sweep=smoke, 4 samples, T = 1 s, serial), median of "
                f"{args.small_run}: {figures['small_run_cpu_s']:.2f} s CPU, "
                f"{figures['small_run_wall_s']:.2f} s wall",
                flush=True,
            )
    if args.json:
        print(json.dumps(figures))


if __name__ == "__main__":
    main()
