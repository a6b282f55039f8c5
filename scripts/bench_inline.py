"""What numba's IR inlining costs and buys, function by function: the main job's cold compile
(CPU) and the event method's ms per run, for the solver as it is and for copies of it with
``inline="always"`` taken off one function, or off all of them.

    python scripts/bench_inline.py [--rounds 2] [--only NAME,NAME] [--json]
    python scripts/bench_inline.py --keep rk_step,eval_rhs [--keep ...]   # inline only these

Each variant is a copy of ``solver/`` in a temporary directory, the decorator's
``inline="always"`` removed from the named functions (a call of its own instead, which
LLVM may still inline), imported through PYTHONPATH by a fresh interpreter with an empty
``NUMBA_CACHE_DIR``.  That process times the main job's first calls (``simulate_batch``,
then ``simulate``: the compile, as ``scripts/bench_startup.py``), then the best of 5
``simulate_batch`` calls on 64 designs of the grid at T = 10 s (ms per run).  The variants
run in turn, round after round, so that the machine's drift falls on all of them alike;
the medians over the rounds and their ratios to the solver as it is are printed.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
AS_IS, NONE = "as-is", "none"

PROBE = """
import json, resource, time
import numpy as np
import solver
print(solver.__file__)
def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime
c0 = cpu()
solver.simulate_batch({'gap': [0.01]}, T=1e-3)
solver.simulate(T=1e-3)
compile_cpu = cpu() - c0
k, g = np.meshgrid(np.linspace(900.0, 3800.0, 8), np.linspace(0.006, 0.03, 8))
cols = {'stiffness_ratio': k.ravel(), 'gap': g.ravel()}
best = np.inf
for _ in range(5):
    t0 = time.perf_counter()
    res = solver.simulate_batch(cols)
    best = min(best, time.perf_counter() - t0)
print(json.dumps({'compile_cpu': compile_cpu, 'ms_per_run': 1e3 * best / len(cols['gap']),
                  'pi_imp_sum': float(np.nansum(res.pi_imp))}))
"""

INLINE = re.compile(r"""\s*,?\s*inline\s*=\s*["']always["']\s*,?""")


def inlined(src: Path) -> dict[str, Path]:
    """Every function of the solver whose decorator says ``inline="always"``."""
    found = {}
    for path in sorted(src.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and any(
                isinstance(d, ast.Call)
                and any(
                    kw.arg == "inline" and getattr(kw.value, "value", None) == "always"
                    for kw in d.keywords
                )
                for d in node.decorator_list
            ):
                found[node.name] = path
    return found


def _drop_inline(path: Path, names: set[str]) -> None:
    """Take ``inline="always"`` off the decorators of ``names`` in the file at ``path``."""
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    for node in ast.walk(ast.parse(text)):
        if not (isinstance(node, ast.FunctionDef) and node.name in names):
            continue
        for dec in node.decorator_list:
            first, last = dec.lineno - 1, dec.end_lineno
            piece = "".join(lines[first:last])

            def keep_separator(m: re.Match) -> str:
                s = m.group(0)
                return ", " if s.lstrip().startswith(",") and s.rstrip().endswith(",") else ""

            new = INLINE.sub(keep_separator, piece)
            lines[first:last] = [new] + [""] * (last - first - 1)
    path.write_text("".join(lines))


def make_variant(names: set[str], into: Path) -> Path:
    """A copy of ``solver/`` under ``into`` with ``inline="always"`` off ``names``."""
    dest = into / "solver"
    shutil.copytree(ROOT / "solver", dest, ignore=shutil.ignore_patterns("__pycache__"))
    for name, path in inlined(dest).items():
        if name in names:
            _drop_inline(path, {name})
    left = set(inlined(dest)) & names
    if left:
        raise RuntimeError(f"inline='always' still on {sorted(left)}")
    return into


def probe(tree: Path) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="numba-cold-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(tree)}
        # run from the copy: ``python -c`` puts the working directory first on sys.path
        out = subprocess.run(
            [sys.executable, "-c", PROBE],
            env=env,
            cwd=tree,
            capture_output=True,
            text=True,
            check=True,
        )
    if not out.stdout.strip().splitlines()[0].startswith(str(tree)):
        raise RuntimeError(f"the probe imported another solver: {out.stdout.splitlines()[0]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--only", default="", help="comma-separated functions (default: each)")
    ap.add_argument(
        "--keep",
        action="append",
        default=[],
        help="a variant inlining only these (comma-separated); repeatable; with it, "
        "only the solver as it is, none, and these variants run",
    )
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    every = inlined(ROOT / "solver")
    names = [n for n in args.only.split(",") if n] or sorted(every)
    unknown = sorted(set(names) - set(every))
    if unknown:
        raise SystemExit(f"error: not inlined in solver/: {', '.join(unknown)}")
    variants = {AS_IS: set(), NONE: set(every)}
    for keep in args.keep:
        kept = set(keep.split(","))
        if kept - set(every):
            raise SystemExit(
                f"error: not inlined in solver/: {', '.join(sorted(kept - set(every)))}"
            )
        variants[f"only {keep}"] = set(every) - kept
    if not args.keep:
        variants |= {f"-{n}": {n} for n in names}
    with tempfile.TemporaryDirectory(prefix="bench-inline-") as tmp:
        trees = {
            v: make_variant(s, Path(tmp) / str(i)) for i, (v, s) in enumerate(variants.items())
        }
        got: dict[str, list[dict[str, float]]] = {v: [] for v in variants}
        for r in range(args.rounds):
            for v, tree in trees.items():
                got[v].append(probe(tree))
                if not args.json:
                    m = got[v][-1]
                    print(
                        f"round {r + 1} {v:40s} compile {m['compile_cpu']:6.1f} s CPU, "
                        f"{m['ms_per_run']:6.3f} ms/run",
                        flush=True,
                    )
    med = {
        v: {k: statistics.median(m[k] for m in ms) for k in ("compile_cpu", "ms_per_run")}
        for v, ms in got.items()
    }
    same = {
        v: len({m["pi_imp_sum"] for m in ms} | {got[AS_IS][0]["pi_imp_sum"]}) == 1
        for v, ms in got.items()
    }
    if args.json:
        print(json.dumps({"median": med, "same_results": same}))
        return
    base = med[AS_IS]
    print(f"\nmedians over {args.rounds} rounds; ratios to the solver as it is")
    head = f"{'compile CPU (s)':>15} {'ratio':>6} {'ms/run':>8} {'ratio':>6}"
    print(f"{'variant':40s} {head}  results")
    for v, m in med.items():
        print(
            f"{v:40s} {m['compile_cpu']:15.1f} {m['compile_cpu'] / base['compile_cpu']:6.2f} "
            f"{m['ms_per_run']:8.3f} {m['ms_per_run'] / base['ms_per_run']:6.2f}  "
            f"{'same' if same[v] else 'differ'}"
        )


if __name__ == "__main__":
    main()
