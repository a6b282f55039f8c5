"""The Sobol-index study's report: which uncertainty matters, per case at its design, as
a table and a bar chart."""

from __future__ import annotations

from pathlib import Path

from ...analysis import Bound, sobol_indices
from ...report.markdown import (
    cases_table,
    images,
    load_cube,
    recorded_config,
    render_provenance,
    table,
    written,
)
from ...units import design as design_text


def remark(s) -> str:
    """What an estimate outside 0 <= S1 <= ST <= 1 is: noise its interval covers, or not."""
    out = []
    if float(s.S1) > 1.0:
        covered = float(s.S1_lo) <= 1.0
        out.append(f"S1 > 1: {'noise (its interval reaches 1)' if covered else 'outside [0, 1]'}")
    if float(s.ST) > 1.0:
        covered = float(s.ST_lo) <= 1.0
        out.append(f"ST > 1: {'noise (its interval reaches 1)' if covered else 'outside [0, 1]'}")
    if float(s.ST) < float(s.S1):
        covered = float(s.ST_hi) >= float(s.S1_lo)
        out.append(f"ST < S1: {'noise (the intervals overlap)' if covered else 'not noise'}")
    return "; ".join(out)


def source_line(sweep) -> str:
    """Where the designs came from: the cube whose answers they are, or the configuration."""
    if not sweep.optimum_from:
        return "The designs are as given in `sweep.designs`."
    return (
        f"The designs are the robust optima (the answers) recorded in `{sweep.optimum_from}`, "
        "unless `sweep.designs` gave one.  That cube answers the same question: the bound "
        f"{Bound.of_sweep(sweep).text(md=True)}, the same laws of each case, solver settings, "
        "model and fixed parameters (`python -m pipeline action=list` lists every cube)."
    )


def write(url: str, outdir: Path) -> Path:
    """``report.md`` and its figure in ``outdir`` for the Sobol-index cube at ``url``."""
    from .figures import sobol_bars

    cube = load_cube(url)
    ds = cube.ds
    idx = sobol_indices(ds)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    designs = {
        str(c): (float(ds["stiffness_ratio"].sel(case=c)), float(ds["gap"].sel(case=c)))
        for c in ds["case"].values
    }
    rows = []
    for case in idx["case"].values:
        for out in idx["output"].values:
            for f in idx["input"].values:
                s = idx.sel(case=case, output=out, input=f)
                if not bool(s["drawn"]):
                    continue
                rows.append(
                    [
                        str(case),
                        design_text(*designs[str(case)]),
                        str(out),
                        f"{float(s['mean']):.4g} W, {float(s['cv']):.2g}",
                        str(f),
                        f"{float(s.S1):.3f} [{float(s.S1_lo):.3f}, {float(s.S1_hi):.3f}]",
                        f"{float(s.ST):.3f} [{float(s.ST_lo):.3f}, {float(s.ST_hi):.3f}]",
                        remark(s),
                    ]
                )
    m = int(ds.attrs.get("points_per_replicate", 1))
    md = [
        "# Which uncertainty matters: Sobol indices",
        "",
        "Per case, at its design (k_h1/m_h, g): the first-order index S1 (the share of the "
        "variance of the output that the input explains alone) and the total index ST (with "
        "its interactions) of each uncertain input, for π_imp and π_elec.  Each is the mean "
        f"of {int(idx['n_replicates'].max())} replicates, each a scrambled Sobol net of {m} "
        "points in Saltelli's radial design (S1 by Saltelli et al. 2010, ST by Jansen 1999), "
        "with its two-sided 95% Student-t interval over the replicates (docs/MODEL.md "
        "section 7).  ST − S1 is what the input does only together with others; a sum of "
        "S1 well below 1 says that the interactions matter.",
        "",
        source_line(recorded_config(ds).sweep),
        "",
        "The cases:",
        "",
        cases_table(recorded_config(ds).sweep, samples=False),
        "",
        "An index is a share of the output's variance: where the output hardly varies (its "
        "coefficient of variation, cv, in the table) a large index says little about the "
        "output itself.  The estimators are unbiased but not bounded: an S1 above 1, or an "
        "ST below S1, is the estimators' noise when the intervals reach the admissible "
        "range (0 ≤ S1 ≤ ST ≤ 1), and the remark column says so; one that does not is "
        "flagged as outside it.",
        "",
        table(
            [
                "case",
                "design",
                "output",
                "its mean, cv",
                "input",
                "S1 [95% CI]",
                "ST [95% CI]",
                "remark",
            ],
            rows,
        ),
        "",
        *images([sobol_bars(idx, designs, outdir)]),
        *render_provenance([cube]),
        *written(),
    ]
    path = outdir / "report.md"
    path.write_text("\n".join(md))
    return path
