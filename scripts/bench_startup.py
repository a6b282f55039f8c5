"""What a cold start costs: the kernels' compile time per method, and their load time once
cached, each in a fresh process with a numba cache of its own.

    python scripts/bench_startup.py [--repeat 1]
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

``--json`` prints one JSON object on its last line, the seconds of each as
``<method>_compile_cpu_s``, ``<method>_compile_wall_s`` and ``<method>_load_cpu_s``, through
API that every revision of the project has.  The figures are noisy on a shared machine:
compare revisions with ``scripts/compare_revisions.py -- scripts/bench_startup.py --json``,
which alternates them.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=1, help="fresh caches per method (median)")
    ap.add_argument("--json", action="store_true", help="print only the figures, as JSON")
    args = ap.parse_args()
    figures: dict[str, float] = {}
    for method in CALLS:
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
    if args.json:
        print(json.dumps(figures))


if __name__ == "__main__":
    main()
