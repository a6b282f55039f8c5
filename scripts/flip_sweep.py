"""Flip one bit of every byte of a finished cube's metadata, one byte at a time, and see
what a user would then see: the answer printed by ``action=report``'s summary must be the
undisturbed one, or the command must stop with one ``error:`` line.  A changed answer, a
traceback or more than one error line is a failure.

    python scripts/flip_sweep.py [--kind adaptive|grid|both] [--files root|all]
        [--bit 0] [--every 1] [--workdir results/flip_sweep]

It makes a small cube of each kind (``cluster=serial``, in ``--workdir``), then for each
metadata file (the root ``zarr.json``, or with ``--files all`` every ``zarr.json`` of the
cube) and each ``--every``-th byte of it, XORs bit ``--bit`` of that byte, runs the summary
in this process (the same ``cli.finished_cube`` and ``summarise`` that ``action=report``
runs, without writing the report's figures), compares what it printed with the
undisturbed summary, and puts the byte back.  It prints, per kind and file, how many flips
gave one error line, how many printed the undisturbed answer (a flip that changes nothing
read: white space in a JSON document, say) and how many failed, with the first failures.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SMALL = {
    "adaptive": [
        "sweep=adaptive",
        "sweep.sampling=mc",
        "sweep.select=[deterministic,kh1_04]",
        "sweep.stiffness_ratio=[957,1580,2360]",
        "sweep.gap=[0.006,0.011,0.018]",
        "sweep.n0=8",
        "sweep.screen_n0=8",
        "sweep.batch=8",
        "sweep.growth=1.0",
        "sweep.screen_looks=4",
        "sweep.looks=5",
        "sweep.max_runs=1200",
        "sweep.refine_levels=1",
    ],
    "grid": [
        "sweep=robust",
        "sweep.select=[deterministic,ki_ci]",
        "sweep.stiffness_ratio=[957,1580]",
        "sweep.gap=[0.011,0.018]",
        "sweep.samples=8",
    ],
}
COMMON = ["solver.T=1.0", "report=false", "progress=false", "cluster=serial"]


def compose(*overrides: str):
    """The configuration ``python -m pipeline OVERRIDES`` runs with."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from omegaconf import OmegaConf

    from pipeline.config import load, register

    register()
    with initialize_config_module(config_module="pipeline.conf", version_base="1.3"):
        raw = hydra_compose(config_name="config", overrides=list(overrides))
    return load(OmegaConf.to_container(raw, resolve=True, throw_on_missing=True))


def summary(cfg) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of the summary of the cube at ``cfg``'s store, as the
    report prints it."""
    from pipeline import cli

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            with cli.finished_cube(cfg, "report") as (found, study):
                study.summarise(found)
            code = 0
        except tuple(cli.EXIT_CODES) as exc:
            code = cli.exit_code(exc)
        except Exception as exc:  # noqa: BLE001 - a traceback a user would see
            import traceback

            traceback.print_exception(exc, file=err)
            code = 1
    return code, out.getvalue(), err.getvalue()


def sweep(kind: str, url: Path, files: list[Path], bit: int, every: int) -> bool:
    cfg = compose(f"store={url}", "action=report", *COMMON)
    code, want, err = summary(cfg)
    assert code == 0, err
    ok = True
    for file in files:
        data = bytearray(file.read_bytes())
        counts = {"error line": 0, "same answer": 0, "failed": 0}
        failures: list[str] = []
        t0 = time.perf_counter()
        for k in range(0, len(data), every):
            flipped = bytearray(data)
            flipped[k] ^= 1 << bit
            file.write_bytes(bytes(flipped))
            try:
                code, out, err = summary(cfg)
            finally:
                file.write_bytes(bytes(data))
            errors = [ln for ln in err.splitlines() if ln.startswith("error:")]
            if code == 2 and len(errors) == 1 and "Traceback" not in err:
                counts["error line"] += 1
            elif code == 0 and out == want and not err.strip():
                counts["same answer"] += 1
            else:
                counts["failed"] += 1
                if len(failures) < 5:
                    shown = (err or out).strip().splitlines()[-1:] or [""]
                    failures.append(f"byte {k} ({chr(data[k])!r}): rc {code}: {shown[0][:160]}")
        rel = file.relative_to(url).as_posix()
        took = time.perf_counter() - t0
        print(
            f"{kind} {rel}: {sum(counts.values())} flips of {len(data)} bytes in {took:.0f} s: "
            + ", ".join(f"{v} {k}" for k, v in counts.items())
        )
        for f in failures:
            print(f"  {f}")
        ok = ok and counts["failed"] == 0
    return ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kind", choices=["adaptive", "grid", "both"], default="both")
    ap.add_argument("--files", choices=["root", "all"], default="root")
    ap.add_argument("--bit", type=int, default=0)
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--workdir", default="results/flip_sweep")
    args = ap.parse_args()

    from pipeline import cli

    work = Path(args.workdir).resolve()
    ok = True
    for kind in ["adaptive", "grid"] if args.kind == "both" else [args.kind]:
        url = work / f"{kind}.zarr"
        if url.exists():
            shutil.rmtree(url)
        url.parent.mkdir(parents=True, exist_ok=True)
        with contextlib.redirect_stdout(io.StringIO()):
            assert cli.run(compose(*SMALL[kind], *COMMON, f"store={url}")) == 0
        files = [url / "zarr.json"]
        if args.files == "all":
            files = sorted(url.rglob("zarr.json"))
        ok = sweep(kind, url, files, args.bit, args.every) and ok
    print("every flip gave one error line or the undisturbed answer" if ok else "FAILURES")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
