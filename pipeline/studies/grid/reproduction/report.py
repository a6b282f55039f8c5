"""The reproduction's document: ``reproduction.md`` and its figures, and the sentences that
explain each published number's difference from ours (``explanations``, which the grid
report shows beside its answer), every one from the measurements of
``measures``."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ....analysis import PAPER_OPTIMUM, PAPER_SENSITIVITY_MAX
from ....units import design as design_text
from ....units import gap_mm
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
LOCATION_ROW = "its location (m_c/m_h, k_h1/m_h, g, Δ)"  # g and Δ in mm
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
    "(m_c/m_h = 0.4, Δ = 13 mm), at the paper's (1580, 11 mm); measured: "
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
    """A point of the sensitivity sweep, its lengths (g, Δ) in mm."""
    return (
        "("
        + ", ".join(
            gap_mm(m[d]) if d in ("gap", "eccentricity") else f"{m[d]:.4g}" for d in SENS_DIMS
        )
        + ")"
    )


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
            f"{pl.n_local_maxima} local max.; top at {design_text(*pl.argmax)}; "
            f"2nd/1st {'—' if second is None else f'{second:.2f}'}",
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
            f"Closest: {labels[v]}, optimum {design_text(*r.ours)}, "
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
                    f" Corrected model: optimum {design_text(*cr.ours)}, "
                    f"J(ours) − J(paper) = {cr.diff:,.0f}{pm}."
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
            rows.append(f"{case} {design_text(*e.ours)} vs {design_text(*k.ours)}")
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


# --- the verdicts: each published number reproduced, different by a measured amount, or not --

VALUE_TOLERANCE = 0.10  # a published value is reproduced within 10% under its closest variant
VALUE_FAR = 0.50  # ... and not reproduced beyond 50%
TOLERANCES = (
    f"A value is reproduced within {VALUE_TOLERANCE:.0%} of the paper's under the variant "
    f"closest to it, differs by the measured amount up to {VALUE_FAR:.0%}, and is not "
    "reproduced beyond.  A location or an optimum is reproduced on the paper's grid point; "
    "it differs by its measured grid steps while the paper's design stays within "
    f"{RIDGE:.0%} of the optimum's J (on its ridge: Monte Carlo noise and the grid can "
    "swap them); it is not reproduced when the paper's design is off that ridge or "
    "inadmissible.  A claim is reproduced when it holds under the variant closest to most "
    "rows, holds only under others otherwise, and is not reproduced when it holds under "
    "none."
)


@dataclass(frozen=True)
class Verdict:
    """One published number's verdict: ``reproduced``, ``differs`` or ``not reproduced``,
    under ``variant``, with what was measured."""

    word: str
    variant: str
    measured: str

    def text(self, labels: Mapping[str, str]) -> str:
        under = labels.get(self.variant, self.variant)
        return f"{self.word}: {self.measured} ({under})" if self.variant else self.word


def _value_verdict(ours: float, paper: float, variant: str) -> Verdict:
    rel = ours / paper - 1.0
    word = (
        "reproduced"
        if abs(rel) <= VALUE_TOLERANCE
        else "differs"
        if abs(rel) <= VALUE_FAR
        else "not reproduced"
    )
    return Verdict(word, variant, f"{rel:+.0%}")


def verdicts(found: Reproduction) -> dict[str, Verdict]:
    """Per row of the table: its verdict under the variant closest to the paper for it."""
    meas, near = found.measured, found.closest
    p = PAPER_SENSITIVITY_MAX
    v = near[MAXIMUM_ROW]
    s = meas[v].sensitivity
    steps = sum(abs(x) for x in s.offset.values())
    out = {
        "sensitivity maximum π_imp": _value_verdict(s.max["pi_imp"], p["pi_imp"], v),
        LOCATION_ROW: Verdict(
            "reproduced" if steps == 0 else "differs",
            v,
            "the paper's point" if steps == 0 else _steps(s.offset),
        ),
        "its π_elec": _value_verdict(s.max["pi_elec"], p["pi_elec"], v),
    }
    for case in PAPER_OPTIMUM:
        v = near[case]
        r = meas[v].robust[case]
        key = f"robust optimum, {case}"
        if not r.found:
            out[key] = Verdict("not reproduced", v, "no admissible design")
            continue
        n = sum(abs(x) for x in r.offset)
        if n == 0:
            out[key] = Verdict("reproduced", v, "the paper's design")
        elif r.paper_admissible and r.paper_on_ridge:
            out[key] = Verdict(
                "differs",
                v,
                f"{n} grid step{'s' if n > 1 else ''}, the paper's design {_pct(r)} below in J",
            )
        else:
            why = "inadmissible" if not r.paper_admissible else f"{_pct(r)} below in J"
            out[key] = Verdict("not reproduced", v, f"{n} grid steps, the paper's design {why}")
    claims = claim_values(found)
    best = most_rows(near, found.names)
    for k, title in CLAIMS.items():
        holds = [n for n in found.names if claims[k][n][0]]
        if best in holds:
            out[title] = Verdict("reproduced", best, "holds")
        elif holds:
            out[title] = Verdict(
                "differs",
                holds[0],
                f"holds under {len(holds)} other variant{'s' if len(holds) > 1 else ''} only",
            )
        else:
            out[title] = Verdict("not reproduced", "", "")
    return out


def _pct(r: CaseMeasures) -> str:
    return f"{r.diff / r.J:.1%}" if r.J else "?"


def bottom_line(found: Reproduction) -> str:
    """One paragraph, every statement counted: the verdicts, the variants that reproduce
    them, and how far the corrected model's optima are from the paper's."""
    labels = found.labels
    vs = verdicts(found)
    words = [w.word for w in vs.values()]
    plural = {"differs": "differ"}
    counts = ", ".join(
        f"{words.count(w)} {w if words.count(w) == 1 else plural.get(w, w)}"
        for w in ("reproduced", "differs", "not reproduced")
        if w in words
    )
    per_variant: dict[str, int] = {}
    for v in vs.values():
        if v.word == "reproduced" and v.variant:
            per_variant[v.variant] = per_variant.get(v.variant, 0) + 1
    lead = ", ".join(
        f"{labels[n]} {c}" for n, c in sorted(per_variant.items(), key=lambda x: -x[1])
    )
    optima = {c: vs[f"robust optimum, {c}"] for c in PAPER_OPTIMUM}
    exact = [c for c, v in optima.items() if v.word == "reproduced"]
    closest = {v.variant for v in optima.values()}
    single = (
        f"one variant, {labels[next(iter(closest))]}, is the closest for all four optima"
        if len(closest) == 1
        else f"no single variant is the closest for all four optima ({len(closest)} are: "
        + ", ".join(labels[n] for n in sorted(closest))
        + ")"
    )
    corrected = found.measured["corrected"].robust
    moved = [
        (sum(abs(x) for x in r.offset), r.diff / r.J)
        for r in corrected.values()
        if r.found and r.J and sum(abs(x) for x in r.offset)
    ]
    same = len(corrected) - len(moved)
    if not moved:
        under = "Under the corrected model every optimum is the paper's design."
    else:
        head = (
            f"{same} of the {len(corrected)} optima {'is' if same == 1 else 'are'} the "
            "paper's design; the others are"
            if same
            else f"none of the {len(corrected)} optima is the paper's design; they are"
        )
        under = (
            f"Under the corrected model (docs/MODEL.md) {head} "
            f"{min(m[0] for m in moved)} to {max(m[0] for m in moved)} grid steps from it, "
            f"with J(ours) − J(paper) {min(m[1] for m in moved):.1%} to "
            f"{max(m[1] for m in moved):.1%} of our J."
        )
    return (
        f"Of the {len(vs)} published numbers and claims, {counts} (the tolerances are "
        f"below).  Reproduced, by variant: {lead or 'none'}.  Among the optima, {single}, "
        f"and {len(exact)} of the four {'is' if len(exact) == 1 else 'are'} reproduced on "
        f"the paper's grid point{' (' + ', '.join(exact) + ')' if exact else ''}.  {under}"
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
        return design_text(*r.ours) if r.found else "none admissible"

    rows = [
        [
            "sensitivity maximum π_imp",
            f"{p['pi_imp']:,.0f} W",
            *(sens(n, "value") for n in names),
            labels[near[MAXIMUM_ROW]],
        ],
        [
            LOCATION_ROW,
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
                design_text(k, g),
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
                "every variant" if len(holds) == len(names) else ", ".join(holds) or "none",
            ]
        )
    verdict = verdicts(found)
    for row in rows:
        row.append(verdict[row[0]].text(labels))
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
        "## The bottom line",
        "",
        bottom_line(found),
        "",
        "## The table",
        "",
        f"Each row's verdict is under the variant closest to the paper for it.  {TOLERANCES}",
        "",
        *_table(["published", "paper", *(labels[n] for n in names), "closest", "verdict"], rows),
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
