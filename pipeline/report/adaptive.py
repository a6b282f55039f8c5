"""The adaptive study's report: the answer per case beside the grid study's (a robust
cube beside it made with the same solver settings, if any) and the paper's, the design
map, the rounds and the events."""

from __future__ import annotations

import json
from pathlib import Path

from ..adaptive import answers
from ..analysis import PAPER_OPTIMUM, robust_optimum
from .markdown import design, images, load_cube, open_cube, render_provenance, table, written


def write(url: str, grid_url: str | None, outdir: Path) -> Path:
    """``report.md`` and its figures in ``outdir`` for the adaptive cube at ``url``; its
    path."""
    from ..figures import adaptive_design_map, adaptive_rounds

    cube = load_cube(url)
    ds = cube.ds
    optimum = answers(ds.attrs.get("optimum", "{}"))
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    grid = {}
    if grid_url:
        c_elec = cube.resolved["sweep"]["c_elec"]
        grid = {o.case: o for o in robust_optimum(open_cube(grid_url), c_elec)}
    rows = []
    for case, o in optimum.items():
        g = grid.get(case)
        if not o.found:
            ours = f"none ({o.outcome})"
            j_txt = e_txt = "–"
        else:
            ours = f"({o.stiffness_ratio:.6g}, {o.gap:.6g})"
            j_txt = f"{o.J:.1f} [{o.J_ci[0]:.1f}, {o.J_ci[1]:.1f}]"
            e_txt = f"{o.E_pi_elec:.3f} [{o.E_pi_elec_ci[0]:.3f}, {o.E_pi_elec_ci[1]:.3f}]"
        rows.append(
            [
                case,
                ours,
                j_txt,
                e_txt,
                o.pcs_text(cube.config.sweep.pcs),
                f"{o.runs:,}",
                str(len(o.survivors)),
                "–"
                if g is None or not g.found
                else f"({g.stiffness_ratio:g}, {g.gap:g}), J {g.J:.1f}",
                design(PAPER_OPTIMUM.get(case)),
                "–"
                if o.vs_paper is None
                else f"{o.vs_paper:+.1f} [{o.vs_paper_ci[0]:+.1f}, {o.vs_paper_ci[1]:+.1f}]",
            ]
        )
    events = json.loads(ds.attrs.get("events", "{}"))
    sweep = cube.config.sweep
    designs = len(sweep.stiffness_ratio) * len(sweep.gap)
    stars = {c: (o.stiffness_ratio, o.gap) if o.found else None for c, o in optimum.items()}
    md = [
        "# Adaptive robust design of the vibro-impact electro-mechanical system",
        "",
        "The robust optimum per case to a stated probability of correct selection "
        "(docs/ADAPTIVE.md): J = E{π_imp} and E{π_elec} with 95% intervals (W), the "
        "probability of correct selection (certified: the stop rule held; not certified: the "
        "case stopped at its budget, and the answer is within the stated W of the best at "
        "that probability; exact: no Monte Carlo error), the runs used (a grid "
        f"study of the {designs:,} designs of the grid at {sweep.samples} samples takes "
        f"{designs * sweep.samples:,} per uncertain case, {designs:,} for a deterministic one), "
        "the designs left that could not be separated from the answer within δ, the grid "
        "study's and the paper's optima, and the gain over the paper's optimum: J(answer) − "
        "J(paper's), paired on the answer's samples, with its 95% interval.",
        "",
        table(
            [
                "case",
                "design (k_h1/m_h, g)",
                "J (W)",
                "E{π_elec} (W)",
                "PCS",
                "runs",
                "not separated",
                "grid study",
                "paper",
                "J − J(paper's) (W)",
            ],
            rows,
        ),
        "",
        ""
        if grid_url
        else "No grid study (sweep=robust) with the same solver settings was "
        "found beside this cube; run `python -m pipeline sweep=robust` with the same "
        "`solver` options to compare.",
        "",
        "## Design map",
        "",
        *images([adaptive_design_map(ds, stars, outdir)]),
        "## Rounds",
        "",
        *images([adaptive_rounds(ds, outdir)]),
        "## Events",
        "",
        *[f"- {case}: {e}" for case, es in events.items() for e in es],
        "",
        *render_provenance([cube]),
        *written(),
    ]
    path = outdir / "report.md"
    path.write_text("\n".join(md))
    return path
