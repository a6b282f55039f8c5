"""Reproduce the paper one cause at a time: its sensitivity sweep and robust study under
each model variant, and every number and claim it publishes beside ours, each difference
explained by a measurement.

    python scripts/reproduce_paper.py                  # everything (about 20 min on 2 cores)
    python scripts/reproduce_paper.py --no-rk4         # the event method only
    python scripts/reproduce_paper.py --analyse-only   # the table from the stores there are
    python scripts/reproduce_paper.py --check          # is the run of record at today's code?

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
import dataclasses
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.studies.grid.reproduction.variants import STUDIES, VARIANTS  # noqa: E402

COMMAND_KEYS = ("cluster",)  # an --override of these is the command's own, not a study's


def check_record(record: Path) -> int:
    """Whether the run of record was computed by today's deciding code: the code version
    its cubes record against the one this checkout would record."""
    import re

    from pipeline.provenance import code_version

    today = code_version()
    found = re.search(r"Code version of the cubes: `([^`]+)`", record.read_text())
    if found is None:
        print(f"error: {record} names no code version of its cubes", file=sys.stderr)
        return 2
    if found[1] == today:
        print(f"the run of record is at today's code version ({today})")
        return 0
    print(
        f"the run of record is at code version {found[1]}; today's is {today}: "
        "rerun python -m pipeline sweep=reproduction and copy its reproduction/ to "
        "docs/reproduction/"
    )
    return 1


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
        help="a pipeline override for every study, e.g. solver.T=5 or cluster=serial (repeatable)",
    )
    for s in STUDIES:
        ap.add_argument(
            f"--{s.field}-override",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help=f"an override for the {s.field} studies only, e.g. a smaller grid (repeatable)",
        )
    ap.add_argument(
        "--check",
        action="store_true",
        help="run nothing: say whether the run of record (docs/reproduction/) is at "
        "today's code version (exit 1 if not)",
    )
    ap.add_argument(
        "--record",
        type=Path,
        default=ROOT / "docs" / "reproduction" / "reproduction.md",
        help="the run of record --check reads (default: docs/reproduction/reproduction.md)",
    )
    args = ap.parse_args(argv)
    if args.check:
        return check_record(args.record)

    from pipeline import cli
    from pipeline.config import ConfigError, compose

    own = [o for o in args.override if o.partition("=")[0].split(".")[0] in COMMAND_KEYS]
    try:
        cfg = compose(["sweep=reproduction", *own], key="--override")
        sweep = dataclasses.replace(
            cfg.sweep,
            variants=[n.strip() for n in args.variants.split(",") if n.strip()],
            rk4=not args.no_rk4,
            results=str(args.results),
            overrides=[o for o in args.override if o not in own],
            study_overrides={s.field: list(getattr(args, f"{s.field}_override")) for s in STUDIES},
        )
        cfg = dataclasses.replace(
            cfg,
            sweep=sweep,
            action="report" if args.analyse_only else "run",
            report_dir=None if args.out is None else str(args.out),
        )
    except ConfigError as exc:
        return cli.exit_code(exc)
    return cli.run(cfg)


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except KeyboardInterrupt:
        print(
            "interrupted: every finished block is kept; the same command resumes", file=sys.stderr
        )
        raise SystemExit(130) from None
