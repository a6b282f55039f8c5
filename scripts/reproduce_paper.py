"""Reproduce the paper one cause at a time: its sensitivity sweep and robust study under
each model variant, and every number and claim it publishes beside ours, each difference
explained by a measurement.

    python scripts/reproduce_paper.py                  # everything (about 20 min on 2 cores)
    python scripts/reproduce_paper.py --no-rk4         # the event method only
    python scripts/reproduce_paper.py --analyse-only   # the table from the stores there are

Every study runs through the pipeline's entry point (what ``python -m pipeline`` runs, here in
this one process, so that the kernels are loaded once), into
``RESULTS/<sweep>-<config hash>.zarr``: the store the same command would use, so a finished
store is reused (the corrected model's are the main job's own) and a stopped one resumes.
The variants (docs/MODEL.md section 3):

* corrected: the model of docs/MODEL.md section 2, impact power in the penetration form;
* printed_rail, printed_velocity, both_printed: eq. (11)'s rail friction, eq. (13)'s contact
  velocity, both;
* position, barrier_force: the other impact-power forms, on the corrected model;
* paper_printed: every printed form at once (``model=paper_printed``);
* the paper's RK4 scheme against the event method, under the variant closest to the paper:
  the sensitivity sweep's m_c/m_h = 0.4 slice and the robust study with the first 20
  samples of each case (the same draws as the event cubes' first 20: common random numbers).

It writes OUT/reproduction.md with its figures, and RESULTS/reproduction.json, from which the
main job's report takes its "beside the paper" explanations.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import sys
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.studies.grid.reproduction.variants import (  # noqa: E402
    BY_NAME,
    STUDIES,
    VARIANTS,
    Study,
)


def paper_method(study: Study, overrides: tuple[str, ...]) -> tuple[str, ...]:
    """The overrides of ``python -m pipeline`` for the study, with its paper's method."""
    return (f"sweep={study.sweep}", *study.paper_method, *overrides)


def composed(study: Study, overrides: tuple[str, ...]):
    """The configuration Hydra composes for ``python -m pipeline`` with ``paper_method``'s
    overrides."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module

    from pipeline.config import register

    register()
    with initialize_config_module(config_module="pipeline.conf", version_base="1.3"):
        return hydra_compose("config", overrides=list(paper_method(study, overrides)))


def compose(study: Study, overrides: tuple[str, ...]):
    """The typed configuration the pipeline would build from these overrides."""
    from pipeline.config import load

    return load(composed(study, overrides))


def store_for(results: Path, study: Study, overrides: tuple[str, ...]) -> Path:
    """RESULTS/<sweep>-<hash>.zarr, the pipeline's own default name for this configuration."""
    from pipeline.provenance import config_hash

    cfg = compose(study, overrides)
    return results / f"{cfg.sweep.name}-{config_hash(cfg)[:10]}.zarr"


def run_study(results: Path, study: Study, overrides: tuple[str, ...], log: Path) -> Path:
    """One study through the pipeline's entry point (resuming or reusing its store), its
    output into ``log`` after the command that does the same; its path."""
    from pipeline import cli

    url = store_for(results, study, overrides)
    argv = (*overrides, f"store={url}", "report=false", "progress=false")
    t0 = time.perf_counter()
    with log.open("a") as fh:
        fh.write(f"$ -m pipeline {' '.join(paper_method(study, argv))}\n")
        fh.flush()
        with contextlib.redirect_stdout(fh), contextlib.redirect_stderr(fh):
            try:
                code = cli.main(composed(study, argv))
            except Exception:  # noqa: BLE001 - a bug: its traceback goes to the log
                traceback.print_exc()
                code = 1
    took = time.perf_counter() - t0
    print(
        f"  {study.sweep:<11} {' '.join(overrides) or '(defaults)':<62} {took:6.1f} s  {url.name}",
        flush=True,
    )
    if code == 130:  # Ctrl-C: what is done is kept (the study has said so in the log)
        raise KeyboardInterrupt
    if code != 0:
        raise SystemExit(
            f"error: the study {study.sweep} {' '.join(overrides)} failed (exit "
            f"{code}); its output is in {log}"
        )
    return url


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--results",
        type=Path,
        default=ROOT / "results",
        help="where the stores are (default: results/, the pipeline's own)",
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="where reproduction.md and its figures go (default: RESULTS/reproduction)",
    )
    ap.add_argument(
        "--variants",
        default=",".join(v.name for v in VARIANTS),
        help="comma-separated variants (default: all)",
    )
    ap.add_argument("--no-rk4", action="store_true", help="skip the RK4 comparison")
    ap.add_argument(
        "--analyse-only", action="store_true", help="run nothing: analyse the stores already there"
    )
    ap.add_argument(
        "--override",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a pipeline override for every study, e.g. cluster=serial (repeatable)",
    )
    for s in STUDIES:
        ap.add_argument(
            f"--{s.sweep}-override",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help=f"an override for the {s.sweep} studies only, e.g. a smaller grid (repeatable)",
        )
    args = ap.parse_args(argv)
    names = [n.strip() for n in args.variants.split(",") if n.strip()]
    unknown = sorted(set(names) - set(BY_NAME))
    if unknown:
        ap.error(f"--variants: unknown {', '.join(unknown)}; valid: {', '.join(BY_NAME)}")
    if "corrected" not in names:
        ap.error("--variants must include corrected (every difference is measured against it)")
    results = args.results.resolve()
    out = (args.out or results / "reproduction").resolve()
    results.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    log = results / "reproduction-runs.log"
    extra = {s: (*args.override, *getattr(args, f"{s.sweep}_override")) for s in STUDIES}
    variants = [BY_NAME[n] for n in names]

    from pipeline.studies.grid.reproduction.measures import (
        Pair,
        analyse,
        choose_rk4_variant,
        measure,
    )
    from pipeline.studies.grid.reproduction.report import write

    def study(s: Study, overrides: tuple[str, ...], what: str) -> Path:
        """The store of one study: computed (or resumed, or reused), or with
        --analyse-only found as it is."""
        if not args.analyse_only:
            return run_study(results, s, overrides, log)
        url = store_for(results, s, overrides)
        if not url.exists():
            hint = " or pass --no-rk4" if what == "RK4" else ""
            raise SystemExit(
                f"error: no store for {what} {s.sweep} ({url.name}); run without --analyse-only"
                f"{hint}"
            )
        return url

    def pair(overrides, what: str) -> Pair:
        """Both studies' stores, each run with ``overrides(study)``."""
        return Pair(**{s.field: study(s, overrides(s), what) for s in STUDIES})

    print("the event method, per variant:")
    stores = {v.name: pair(lambda s, v=v: (*v.overrides, *extra[s]), v.name) for v in variants}
    measured = measure(stores, names)
    rk4 = None
    if not args.no_rk4:
        chosen = choose_rk4_variant(measured, names)
        base = (*BY_NAME[chosen].overrides, "solver=paper_rk4")
        print(f"the paper's RK4 scheme, under {chosen} (closest to the paper):")
        rk4 = (chosen, pair(lambda s: (*base, *s.rk4_reduced, *extra[s]), "RK4"))
    found = analyse(measured, stores, variants, rk4)
    md = write(found, out, results)
    digest = hashlib.sha256(md.read_bytes()).hexdigest()[:12]
    print(f"wrote {md} ({digest}) and {results / 'reproduction.json'}")
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except KeyboardInterrupt:
        print(
            "interrupted: every finished block is kept; the same command resumes", file=sys.stderr
        )
        raise SystemExit(130) from None
