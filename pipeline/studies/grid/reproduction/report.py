"""The reproduction's document: ``reproduction.md`` and its figures, and the sentences that
explain each published number's difference from ours (``explanations``, which the grid
report shows beside its answer), every one from the measurements of
``measures``."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ....analysis import PAPER_OPTIMUM, PAPER_SENSITIVITY_MAX
from .measures import (
    JSON_NAME,
    MAXIMUM_ROW,
    PAPER_C_ELEC,
    RIDGE,
    SENS_DIMS,
    CaseMeasures,
    Reproduction,
    RK4Measures,
    most_rows,
)

# --- the sentences: every one from the numbers above ----------------------------------------

SENS_ROW = "sensitivity maximum π_imp, π_elec"
CLAIMS = {
    "fig3_global": "Fig. 3: the maximum is global",
    "mass_ratio": "m_c/m_h has little influence",
    "delta": "the larger Δ, the larger π_imp and π_elec",
    "elec_gap": "E{Π_elec} increases with g (Figs. 10-11)",
    "cov_min": "δ_Πimp near a minimum of its cuts at the optimum (Fig. 12)",
}
# How each claim is decided from the cubes.
CLAIM_RULES = {
    "fig3_global": "one local maximum (against its 8 neighbours) in Fig. 3's 10 × 10 plane "
    "(m_c/m_h = 0.4, Δ = 0.013 m), at the paper's (1580, 0.011); measured: "
    "the local maxima, the top, the second-highest local maximum over the "
    "highest",
    "mass_ratio": "m_c/m_h has the smallest median relative spread (max − min) / max of π_imp "
    "along the grid's lines in it (over every combination of the other three "
    "parameters); measured: that spread per parameter",
    "delta": "most lines of the grid along Δ rise (Spearman ρ > 0), for π_imp and for "
    "π_elec; measured: the share of rising lines",
    "elec_gap": "E{Π_elec} rises along the g-cut through each case's optimum (Spearman ρ > 0 "
    "in every case), as Figs. 10-11 draw it; measured: ρ per case, and in "
    "brackets the share of the g-cuts (one per k_h1/m_h) that rise",
    "cov_min": "at each uncertain case's optimum, δ_Πimp ranks in the lowest quarter of both "
    "its cuts (along g at the optimum's k_h1/m_h, along k_h1/m_h at its g), as "
    "Fig. 12 draws them; measured: the rank from the smallest / the designs with "
    "a finite δ_Πimp, along g then k_h1/m_h",
}
_SHORT = {"mass_ratio": "m_c/m_h", "stiffness_ratio": "k_h1/m_h", "gap": "g", "eccentricity": "Δ"}


def optimum_row(case: str) -> str:
    return f"optimum, {case}"


def _where(m: Mapping[str, Any]) -> str:
    return "(" + ", ".join(f"{m[d]:.4g}" for d in SENS_DIMS) + ")"


def _steps(offset: Mapping[str, int] | Sequence[int]) -> str:
    vals = list(offset.values()) if isinstance(offset, Mapping) else list(offset)
    n = sum(abs(v) for v in vals)
    if n == 0:
        return "on the paper's point"
    if isinstance(offset, Mapping):
        parts = [f"{_SHORT[d]} {v:+d}" for d, v in offset.items() if v]
    else:
        parts = [f"{name} {v:+d}" for name, v in zip(("k_h1/m_h", "g"), vals, strict=True) if v]
    return f"{n} grid step{'s' if n > 1 else ''} from the paper's ({', '.join(parts)})"


def claim_values(found: Reproduction) -> dict[str, dict[str, tuple[bool, str]]]:
    """For each claim and variant: (holds, the measurement in a few words)."""
    out: dict[str, dict[str, tuple[bool, str]]] = {k: {} for k in CLAIMS}
    for n, m in found.measured.items():
        s, r = m.sensitivity, m.robust
        pl = s.plane
        second = pl.second_over_first
        out["fig3_global"][n] = (
            pl.n_local_maxima == 1 and pl.argmax == (1580.0, 0.011),
            f"{pl.n_local_maxima} local max.; top at ({pl.argmax[0]:g}, "
            f"{pl.argmax[1]:g}); 2nd/1st {'—' if second is None else f'{second:.2f}'}",
        )
        sp = s.spread
        out["mass_ratio"][n] = (
            min(sp, key=sp.get) == "mass_ratio",
            ", ".join(f"{_SHORT[d]} {v:.2f}" for d, v in sp.items()),
        )
        tr = s.delta_trend
        out["delta"][n] = (
            tr["pi_imp"].increasing > 0.5 and tr["pi_elec"].increasing > 0.5,
            f"π_imp {tr['pi_imp'].increasing:.0%}, π_elec {tr['pi_elec'].increasing:.0%}",
        )
        fr = {c: (v.elec_rho_cut, v.elec_increasing_in_g) for c, v in r.items() if v.found}
        out["elec_gap"][n] = (
            bool(fr) and all(rho > 0 for rho, _ in fr.values()),
            ", ".join(f"{c} {rho:+.2f} ({share:.0%})" for c, (rho, share) in fr.items()),
        )
        ranks = {c: (v.cov_rank_g, v.cov_rank_k) for c, v in r.items() if v.found and v.cov_rank_g}
        out["cov_min"][n] = (
            bool(ranks)
            and all(
                g[0] <= math.ceil(g[1] / 4) and k[0] <= math.ceil(k[1] / 4)
                for g, k in ranks.values()
            ),
            ", ".join(f"{c} {g[0]}/{g[1]}, {k[0]}/{k[1]}" for c, (g, k) in ranks.items()),
        )
    return out


def explanations(found: Reproduction) -> dict[str, str]:
    """One paragraph per published number and claim, every statement a measured number."""
    labels = found.labels
    meas, near = found.measured, found.closest
    out = {}
    p = PAPER_SENSITIVITY_MAX
    v = near[MAXIMUM_ROW]
    s, c = meas[v].sensitivity, meas["corrected"].sensitivity
    form = {"corrected": "penetration", "position": "position", "barrier_force": "barrier-force"}
    forms = ", ".join(
        f"{form[n]} {meas[n].sensitivity.at_paper.pi_imp:,.0f} W" for n in form if n in meas
    )
    out[SENS_ROW] = (
        f"Closest: {labels[v]}. Its maximum is {s.max['pi_imp']:,.0f} W with π_elec "
        f"{s.max['pi_elec']:.2f} W at {_where(s.max)}, {_steps(s.offset)}. At the "
        f"paper's point it gives {s.at_paper.pi_imp:,.0f} W and "
        f"{s.at_paper.pi_elec:.2f} W (rank {s.at_paper.rank:,} of "
        f"{s.at_paper.of:,} runs); the corrected model gives "
        f"{c.at_paper.pi_imp:,.0f} W and {c.at_paper.pi_elec:.2f} W there (rank "
        f"{c.at_paper.rank:,}), with its own maximum {c.max['pi_imp']:,.0f} W at "
        f"{_where(c.max)}. The paper's {p['pi_imp']:,.0f} W is "
        f"{p['pi_imp'] / s.at_paper.pi_imp:.2f} times the closest variant's value at "
        f"its point and its {p['pi_elec']:g} W is "
        f"{p['pi_elec'] / s.at_paper.pi_elec:.3f} times. The impact-power forms on "
        f"the corrected model at the paper's point: {forms}."
    )
    rk = found.rk4
    if rk:
        at = rk.sensitivity.at_paper
        out[SENS_ROW] += (
            f" The paper's RK4 scheme under {labels[rk.variant]} gives "
            f"{at['rk4']['pi_imp']:,.0f} W and {at['rk4']['pi_elec']:.2f} W at the paper's "
            f"point, against the event method's {at['event']['pi_imp']:,.0f} W and "
            f"{at['event']['pi_elec']:.2f} W."
        )
    for case in PAPER_OPTIMUM:
        v = near[case]
        r = meas[v].robust[case]
        if not r.found:
            out[optimum_row(case)] = f"No variant has an admissible design for {case}."
            continue
        noise = (
            f"J(ours) − J(paper) = {r.diff:,.0f} ± {r.diff_se:,.0f} W (paired, "
            f"{r.n} samples, ± one standard error)"
            if r.random
            else f"J(ours) − J(paper) = {r.diff:,.0f} W, exact (one run per design: no "
            "Monte Carlo noise)"
        )
        adm = (
            f"admissible, rank {r.paper_rank} of {r.n_admissible} admissible designs"
            if r.paper_admissible
            else f"inadmissible (above {PAPER_C_ELEC:g} W), so not ranked"
        )
        text = (
            f"Closest: {labels[v]}, optimum ({r.ours[0]:g}, {r.ours[1]:g}), "
            f"{_steps(r.offset)}. Under it the paper's design has J = "
            f"{r.paper_J:,.0f} W and E{{Π_elec}} = {r.paper_E_pi_elec:.2f} W, {adm}; "
            f"{noise}. "
            f"{r.ridge} designs lie within {RIDGE:.0%} of the optimum's J, the paper's "
            f"{'among them' if r.paper_on_ridge else 'not among them'}."
        )
        if r.random:
            text += (
                f" Monte Carlo noise with {r.n} samples: bootstrap P(argmax) "
                f"{r.p_ours:.2f} for ours, {r.p_paper:.2f} for the paper's."
            )
        if v != "corrected":
            cr = meas["corrected"].robust[case]
            if cr.found:
                pm = f" ± {cr.diff_se:,.0f} W" if cr.random else " W, exact"
                text += (
                    f" Corrected model: optimum ({cr.ours[0]:g}, "
                    f"{cr.ours[1]:g}), J(ours) − J(paper) = {cr.diff:,.0f}{pm}."
                )
        out[optimum_row(case)] = text
    claims = claim_values(found)
    for key, title in CLAIMS.items():
        holds = [labels[n] for n, (ok, _) in claims[key].items() if ok]
        vals = "; ".join(f"{labels[n]}: {txt}" for n, (_, txt) in claims[key].items())
        verdict = f"Holds under {', '.join(holds)}." if holds else "Holds under no variant."
        out[title] = f"{verdict} Rule: {CLAIM_RULES[key]}. {vals}."
    if found.rk4:
        out["rk4"] = _rk4_text(found.rk4, labels)
    return out


def _rk4_text(rk: RK4Measures, labels: Mapping[str, str]) -> str:
    s = rk.sensitivity
    none = CaseMeasures(False)
    rows = []
    for case in PAPER_OPTIMUM:
        e, k = rk.robust.event.get(case, none), rk.robust.rk4.get(case, none)
        if e.found and k.found:
            rows.append(f"{case} ({e.ours[0]:g}, {e.ours[1]:g}) vs ({k.ours[0]:g}, {k.ours[1]:g})")
    em, km = s.event, s.rk4
    return (
        f"Under {labels[rk.variant]}, on the {s.runs:,} runs of the m_c/m_h = 0.4 slice: "
        f"the median relative difference of RK4 from the event method is "
        f"{s.rel_pi_imp:.2%} in π_imp and {s.rel_pi_elec:.2%} in π_elec, and RK4 counts "
        f"{s.imp_count_ratio:.2f} times the impacts (median ratio). The slice's maximum: "
        f"event {em['pi_imp']:,.0f} W at {_where(em)}, RK4 {km['pi_imp']:,.0f} W at "
        f"{_where(km)}. Optima with the same {rk.robust.samples} samples, event vs RK4: "
        + "; ".join(rows)
        + "."
    )


# --- the document ---------------------------------------------------------------------------


def _cell(x: Any) -> str:
    return str(x).replace("|", "/")


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(_cell(c) for c in r) + " |" for r in rows),
    ]


def write(found: Reproduction, out: Path, results: Path) -> Path:
    """reproduction.md and its figures in ``out``; reproduction.json in ``results``."""
    from . import figures

    out.mkdir(parents=True, exist_ok=True)
    (Path(results) / JSON_NAME).write_text(found.to_json())
    names, labels = found.names, found.labels
    meas, near, why = found.measured, found.closest, explanations(found)
    p = PAPER_SENSITIVITY_MAX
    claims = claim_values(found)

    def sens(n: str, key: str) -> str:
        m = meas[n].sensitivity.max
        return {
            "value": f"{m['pi_imp']:,.0f} W",
            "where": _where(m),
            "elec": f"{m['pi_elec']:.2f} W",
        }[key]

    def opt(n: str, case: str) -> str:
        r = meas[n].robust[case]
        return f"({r.ours[0]:g}, {r.ours[1]:g})" if r.found else "none admissible"

    rows = [
        [
            "sensitivity maximum π_imp",
            f"{p['pi_imp']:,.0f} W",
            *(sens(n, "value") for n in names),
            labels[near[MAXIMUM_ROW]],
        ],
        [
            "its location (m_c/m_h, k_h1/m_h, g, Δ)",
            _where(p),
            *(sens(n, "where") for n in names),
            labels[near[MAXIMUM_ROW]],
        ],
        [
            "its π_elec",
            f"{p['pi_elec']:g} W",
            *(sens(n, "elec") for n in names),
            labels[near[MAXIMUM_ROW]],
        ],
    ]
    for case, (k, g) in PAPER_OPTIMUM.items():
        rows.append(
            [
                f"robust optimum, {case}",
                f"({k:g}, {g:g})",
                *(opt(n, case) for n in names),
                labels[near[case]],
            ]
        )
    for key, title in CLAIMS.items():
        holds = [labels[n] for n in names if claims[key][n][0]]
        rows.append(
            [
                title,
                "holds",
                *("holds" if claims[key][n][0] else "does not hold" for n in names),
                ", ".join(holds) or "none",
            ]
        )
    figs = figures.reproduction_figures(found, Path(results), out, most_rows(near, names))
    size = meas["corrected"].sizes
    md = [
        "# Reproducing the paper, one cause at a time",
        "",
        "Every number and claim the paper publishes, under each variant of the model "
        "(docs/MODEL.md section 3), each computed through the pipeline: the "
        f"{size.sensitivity_runs:,}-run sensitivity sweep and the {size.cases}-case "
        f"robust study ({size.samples} samples per design on the {size.grid[0]} × "
        f"{size.grid[1]} grid) with plain Monte Carlo draws, the paper's method "
        "(`sweep.sampling=mc`; the pipeline's default is RQMC).  Written by "
        "`python -m pipeline sweep=reproduction`; the "
        "stores are named in the last section.  Code version of the cubes: "
        f"`{meas['corrected'].code}`.",
        "",
        "## The table",
        "",
        *_table(["published", "paper", *(labels[n] for n in names), "closest"], rows),
        "",
        "## Why each differs: the measurements",
        "",
    ]
    for i, title in enumerate(
        [SENS_ROW, *(optimum_row(c) for c in PAPER_OPTIMUM), *CLAIMS.values()], 1
    ):
        md += [f"{i}. **{title}.** {why[title]}", ""]
    if found.rk4:
        md += ["## The paper's RK4 scheme against the event method", "", why["rk4"], ""]
    md += ["## Figures", ""]
    md += [f"![{f.stem}]({f.name})" for f in figs]
    md += [
        "",
        "## The stores",
        "",
        *_table(
            ["variant", "overrides", "sensitivity", "robust"],
            [
                [
                    labels[v.name],
                    " ".join(v.overrides) or "(defaults)",
                    meas[v.name].stores.sensitivity,
                    meas[v.name].stores.robust,
                ]
                for v in found.variants
            ],
        ),
        "",
    ]
    path = out / "reproduction.md"
    path.write_text("\n".join(md))
    return path
