"""Time a benchmark against a base revision and this tree, side by side, in alternation.

    python scripts/compare_revisions.py [--base main] [--rounds 5] [-- COMMAND ...]

COMMAND (default: ``scripts/bench_solver.py --json``) must print, as its last line, one
JSON object of timings ``{"metric": value, ...}``.  A first word ending in ``.py`` is a
script of *this* tree, so both revisions are timed by the same harness; ``-m module`` runs
the module found in each tree.  The harness must use only API that both revisions have.

The base revision (a branch, a commit, ``HEAD~3``...) is checked out into a temporary
``git worktree`` that is removed afterwards.  Each round runs COMMAND once in each tree,
in a fresh process of this interpreter (this tree's .venv) with PYTHONPATH set to that tree
(so each imports its own ``solver`` and ``pipeline``), in a scratch working directory, and
with a numba cache of its own (NUMBA_CACHE_DIR); the order alternates between rounds, so a
drift of the machine's speed falls on both alike.  One untimed run per tree first fills
both caches.  Printed: each metric's median over the rounds for base and current, and the
ratio current / base (< 1: current is faster).

For ``pipeline.conf`` (``conf/``, mapped into the package by pyproject.toml), the base
worktree gets a link ``pipeline/conf -> ../conf``; the current tree has its editable install.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_COMMAND = ["scripts/bench_solver.py", "--json"]


def git(*args: str, cwd: Path = ROOT) -> str:
    return subprocess.run(
        ["git", *args], cwd=cwd, check=True, capture_output=True, text=True
    ).stdout.strip()


def command_line(command: list[str]) -> list[str]:
    """The argv to run: this interpreter, and a script resolved in this tree."""
    first, *rest = command
    if first.endswith(".py"):
        script = Path(first) if Path(first).is_absolute() else ROOT / first
        if not script.is_file():
            raise SystemExit(f"error: no script {first!r} in {ROOT}")
        return [sys.executable, str(script), *rest]
    return [sys.executable, *command]


def run_once(argv: list[str], tree: Path, numba_cache: Path, scratch: Path) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(numba_cache))
    out = subprocess.run(argv, cwd=scratch, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"error: {' '.join(argv)} failed in {tree}:\n{out.stderr}")
    lines = out.stdout.strip().splitlines()
    try:
        timings = json.loads(lines[-1])
    except (IndexError, json.JSONDecodeError):
        raise SystemExit(f"error: the last line of output is not JSON:\n{out.stdout}") from None
    return {k: float(v) for k, v in timings.items()}


def compare(base: str, rounds: int, command: list[str]) -> None:
    sha = git("rev-parse", "--verify", f"{base}^{{commit}}")
    current = git("rev-parse", "--short", "HEAD")
    dirty = " + uncommitted changes" if git("status", "--porcelain", "--untracked-files=no") else ""
    argv = command_line(command)
    with tempfile.TemporaryDirectory(prefix="compare-revisions-") as tmp:
        tmp_path = Path(tmp)
        base_tree = tmp_path / "base"
        git("worktree", "add", "--detach", str(base_tree), sha)
        try:
            if (base_tree / "conf").is_dir() and not (base_tree / "pipeline" / "conf").exists():
                (base_tree / "pipeline" / "conf").symlink_to("../conf")
            trees = {"base": base_tree, "current": ROOT}
            for name in trees:
                (tmp_path / f"numba-{name}").mkdir()
                (tmp_path / f"run-{name}").mkdir()

            def run(name: str) -> dict[str, float]:
                return run_once(
                    argv, trees[name], tmp_path / f"numba-{name}", tmp_path / f"run-{name}"
                )

            print(f"command: {' '.join(command)}  (harness from this tree)")
            print(f"base:    {base} = {sha[:10]}")
            print(f"current: {ROOT.name} at {current}{dirty}")
            print(f"{rounds} rounds, alternating, after one warm-up run each", flush=True)
            for name in trees:
                run(name)  # compile into each tree's own cache
            samples: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
            for r in range(rounds):
                for name in ("base", "current") if r % 2 == 0 else ("current", "base"):
                    samples[name].append(run(name))
        finally:
            git("worktree", "remove", "--force", str(base_tree))
            shutil.rmtree(base_tree, ignore_errors=True)
    report(samples)


def report(samples: dict[str, list[dict[str, float]]]) -> None:
    metrics = [m for m in samples["current"][0] if m in samples["base"][0]]
    width = max(len(m) for m in metrics)
    print(
        f"\n{'metric':<{width}} {'base':>10} {'current':>10} {'current/base':>13}"
        f"   (medians; range over rounds)"
    )
    for m in metrics:
        b = [s[m] for s in samples["base"]]
        c = [s[m] for s in samples["current"]]
        mb, mc = statistics.median(b), statistics.median(c)
        print(
            f"{m:<{width}} {mb:10.3f} {mc:10.3f} {mc / mb:13.3f}   "
            f"base {min(b):.3f}-{max(b):.3f}, current {min(c):.3f}-{max(c):.3f}"
        )
    only = sorted(set(samples["base"][0]) ^ set(samples["current"][0]))
    if only:
        print(f"(metrics in one revision only, not compared: {', '.join(only)})")


def main() -> None:
    usage = "%(prog)s [--base REV] [--rounds N] [-- COMMAND ...]"
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], usage=usage)
    ap.add_argument("--base", default="main", help="base revision (default: main)")
    ap.add_argument("--rounds", type=int, default=5, help="timed runs per tree (default: 5)")
    argv = sys.argv[1:]
    cut = argv.index("--") if "--" in argv else len(argv)
    args = ap.parse_args(argv[:cut])
    if args.rounds < 1:
        raise SystemExit(f"error: `--rounds` must be >= 1; got {args.rounds}")
    compare(args.base, args.rounds, argv[cut + 1 :] or DEFAULT_COMMAND)


if __name__ == "__main__":
    main()
