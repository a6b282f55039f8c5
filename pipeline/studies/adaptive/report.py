"""The adaptive study's report: the answer per case beside the grid study's (a robust
cube beside it made with the same solver settings, if any) and the paper's, the design
map, the rounds and the events."""

from __future__ import annotations

from pathlib import Path

from ...analysis import PAPER_OPTIMUM, Bound, robust_optimum
from ...meta import CubeMeta
from ...report.markdown import (
    cases_table,
    design,
    images,
    load_cube,
    open_cube,
    render_provenance,
    table,
    written,
)
from ...units import design as design_text
from .records import Answer, answers


def write(url: str, grid_url: str | None, outdir: Path) -> Path:
    """``report.md`` and its figures in ``outdir`` for the adaptive cube at ``url``; its
    path."""
    from .figures import adaptive_design_map, adaptive_rounds

    cube = load_cube(url)
    ds = cube.ds
    optimum = answers(CubeMeta.of(ds))
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    sweep = cube.config.sweep
    bound = Bound.of_sweep(sweep)
    grid, checks = {}, []
    if grid_url:
        grid_ds = open_cube(grid_url)
        grid = {o.case: o for o in robust_optimum(grid_ds, bound)}
        checks = [
            f"- {case}: {cross_check(grid_ds, case, o, bound, sweep.indifference)}"
            for case, o in optimum.items()
            if o.found and case in grid
        ]
    rows = []
    for case, o in optimum.items():
        g = grid.get(case)
        if not o.found:
            ours = f"none ({o.outcome})"
            j_txt = e_txt = "–"
        else:
            ours = design_text(o.stiffness_ratio, o.gap)
            j_txt = f"{o.J:.1f} [{o.J_ci[0]:.1f}, {o.J_ci[1]:.1f}]"
            e_txt = f"{o.E_pi_elec:.3f} [{o.E_pi_elec_ci[0]:.3f}, {o.E_pi_elec_ci[1]:.3f}]"
            if o.P_elec is not None and o.P_elec_ci is not None:
                e_txt += (
                    f"; P(> {bound.c_elec:g} W) {o.P_elec:.3f} "
                    f"[{o.P_elec_ci[0]:.3f}, {o.P_elec_ci[1]:.3f}]"
                )
        rows.append(
            [
                case,
                ours,
                j_txt,
                e_txt,
                o.claim(cube.config.sweep.pcs),
                f"{o.runs:,}",
                str(len(o.survivors)),
                "–"
                if g is None or not g.found
                else f"{design_text(g.stiffness_ratio, g.gap)}, J {g.J:.1f}",
                design(PAPER_OPTIMUM.get(case)),
                "–"
                if o.vs_paper is None
                else f"{o.vs_paper:+.1f} [{o.vs_paper_ci[0]:+.1f}, {o.vs_paper_ci[1]:+.1f}]",
            ]
        )
    events = CubeMeta.of(ds).events
    designs = len(sweep.stiffness_ratio) * len(sweep.gap)
    stars = {c: (o.stiffness_ratio, o.gap) if o.found else None for c, o in optimum.items()}
    md = [
        "# Adaptive robust design of the vibro-impact electro-mechanical system",
        "",
        f"The robust optimum per case, subject to {bound.text(md=True)}, to a stated probability "
        "(docs/ADAPTIVE.md): J = E{π_imp} and E{π_elec} with 95% "
        "intervals (W), the certificate and the set it covers (certified: within δ of the "
        "best of every grid design and of the refined designs evaluated, at the stated "
        "probability; not certified: the case stopped at its budget, and the answer is "
        "within the stated W of that best; exact: no Monte Carlo error), the runs "
        f"used (a grid study of the {designs:,} designs of the grid at {sweep.samples} "
        f"samples takes {designs * sweep.samples:,} per uncertain case, {designs:,} for a "
        "deterministic one), "
        "the designs left that could not be separated from the answer within δ, the grid "
        "study's and the paper's optima, and the gain over the paper's optimum: J(answer) − "
        "J(paper's), paired on the answer's samples, with its 95% interval.",
        "",
        "The cases:",
        "",
        cases_table(sweep, samples=False),
        "",
        table(
            [
                "case",
                "design (k_h1/m_h, g)",
                "J (W)",
                "E{π_elec} (W)",
                "certificate",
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
        *(
            [
                "Cross-check against the grid study (paired on its samples where the answer "
                "is a grid design; a design that beats the answer by more than δ is flagged):",
                "",
                *checks,
                "",
            ]
            if checks
            else []
        ),
        "Does the bound bind?",
        "",
        *(f"- {case}: {binding(ds, case, o, bound)}." for case, o in optimum.items()),
        "",
        "## Design map",
        "",
        *images([adaptive_design_map(ds, stars, outdir)]),
        "## Rounds",
        "",
        *images([adaptive_rounds(ds, outdir, sweep.indifference, sweep.pcs)]),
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


def cross_check(grid_ds, case: str, o: Answer, bound: Bound, delta: float) -> str:
    """The answer beside the grid study's designs: the grid's optimum and every admissible
    grid design whose one-sided 95% lower bound of J(design) - J(answer) exceeds delta,
    paired on the grid's units when the answer is a grid design, else against the answer's
    own J and interval."""
    import math

    import numpy as np
    from scipy.special import stdtrit  # the one-sided 95% t quantile

    from ...analysis import robust_statistics, unit_means

    st = robust_statistics(grid_ds, bound.c_elec).sel(case=case)
    admissible = ((st[bound.statistic] <= bound.limit) & (st["n_ok"] > 0)).values
    J = st["J"].values
    if not admissible.any():
        return "the grid study has no admissible design"
    ks, gs = (grid_ds[c].values for c in ("stiffness_ratio", "gap"))
    ik = np.flatnonzero(np.isclose(ks, o.stiffness_ratio, rtol=1e-9))
    ig = np.flatnonzero(np.isclose(gs, o.gap, rtol=1e-9))
    best = np.unravel_index(np.nanargmax(np.where(admissible, J, np.nan)), J.shape)
    head = (
        f"the grid's optimum ({ks[best[0]]:g}, {gs[best[1]]:g}) has J {J[best]:.1f} W on "
        f"the grid's samples"
    )
    if ik.size and ig.size:
        u = unit_means(grid_ds[["pi_imp", "pi_elec", "status"]]).sel(case=case)
        x = u["pi_imp"].values
        good = u["status"].values == 0
        a = x[ik[0], ig[0]]
        both = good & good[ik[0], ig[0]][None, None, :]
        n = both.sum(axis=2)
        d = np.where(both, x - a[None, None, :], 0.0)
        mean = d.sum(axis=2) / np.maximum(n, 1)
        var = (np.where(both, d - mean[..., None], 0.0) ** 2).sum(axis=2) / np.maximum(n - 1, 1)
        t = stdtrit(np.maximum(n - 1, 1).astype(float), 0.95)
        lcb = np.where(n >= 2, mean - t * np.sqrt(var / np.maximum(n, 1)), -np.inf)
        how = "paired"
        gain = mean[best]
    else:
        half = (o.J_ci[1] - o.J_ci[0]) / 2 / 1.96
        se = np.sqrt(st["se_J"].values ** 2 + half**2)
        lcb = J - o.J - 1.645 * se
        how = "unpaired, the answer is off the grid"
        gain = J[best] - o.J
    beats = admissible & (lcb > delta)
    text = f"{head}, {gain:+.1f} W over the answer ({how})"
    if not beats.any():
        return f"{text}; no grid design beats the answer by more than δ = {delta:g} W"
    worst = np.unravel_index(np.argmax(np.where(beats, lcb, -math.inf)), J.shape)
    return (
        f"{text}; **WARNING: {int(beats.sum())} grid design(s) beat the answer by more "
        f"than δ = {delta:g} W at 95%**, the most ({ks[worst[0]]:g}, {gs[worst[1]]:g}) by at "
        f"least {lcb[worst]:.1f} W"
    )


def binding(ds, case: str, o: Answer, bound: Bound) -> str:
    """Whether the bound binds, from the runs of every design the study evaluated: the
    largest estimate of the bounded statistic, whether the design of the best estimated J
    breaks the bound, and the answer's margin with its 95% interval."""
    import numpy as np

    good = np.asarray(ds["status"].sel(case=case).values) == 0
    if not good.any():
        return f"{bound.text(md=True)}: no run to say"
    n = good.sum(axis=1)
    seen = n > 0
    imp = np.where(good, ds["pi_imp"].sel(case=case).values, 0.0).sum(axis=1)
    elec = np.asarray(ds["pi_elec"].sel(case=case).values)
    if bound.chance:
        stat = np.where(good, elec > bound.c_elec, False).sum(axis=1)
    else:
        stat = np.where(good, elec, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        J, value = imp / n, stat / n
    top = int(np.nanargmax(np.where(seen, value, np.nan)))
    best = int(np.nanargmax(np.where(seen, J, np.nan)))
    k, g = (float(ds[c].values[top]) for c in ("stiffness_ratio", "gap"))
    binds = bool(value[best] > bound.limit)
    verb = (
        "binds: the design of the best J breaks it"
        if binds
        else ("does not bind: the design of the best J meets it")
    )
    text = (
        f"{bound.text(md=True)} {verb}; the largest {bound.quantity(md=True)} over the "
        f"{int(seen.sum())} "
        f"designs evaluated is {value[top]:.3g}{bound.unit()} at {design_text(k, g)}"
    )
    if not o.found:
        return text
    if bound.chance and o.P_elec is not None and o.P_elec_ci is not None:
        v, (lo, hi) = o.P_elec, o.P_elec_ci
    else:
        v, (lo, hi) = o.E_pi_elec, o.E_pi_elec_ci
    m = bound.limit
    return f"{text}; the answer's margin {m - v:.3g}{bound.unit()} [{m - hi:.3g}, {m - lo:.3g}]"
