"""What the adaptive study prints: a line per case and round, how a case ended, and the
answer per case.  None of it decides a value, so the code version leaves it out
(``provenance.DECIDING``): rewording a line keeps every cube resumable.
"""

from __future__ import annotations

import math
from typing import Any

from ...units import design

OUTCOMES = {
    "certified": "certified",
    "budget": "stopped at the budget: not certified within the indifference zone",
    "none feasible": "no design is feasible",
}


def _fmt_key(procedure: Any, key: tuple[int, int, int] | None) -> str:
    if key is None:
        return "none"
    return design(*procedure.lattice.coords(key))


def _span(counts: list[int]) -> str:
    lo, hi = min(counts), max(counts)
    return f"{lo}" if lo == hi else f"{lo} to {hi}"


def gap_text(within: float, target: float, random: bool = True) -> str:
    """The certifiable gap as a person reads it: 'within 37.9 W of the best at 0.95'."""
    if not random:
        return "exact"
    if not math.isfinite(within):
        return f"no bound at {target:g} yet (too few samples)"
    return f"within {within:.1f} W of the best at {target:g}"


def round_line(
    procedure: Any, c: Any, j: int, stage: int, counts: list[int], n_in: int, a: Any
) -> str:
    """A round's line: what the stop rule compares, the certifiable gap against delta."""
    rule = procedure.rules[c.name]
    target = 1.0 - procedure.alpha
    lead = c.history[-1].leader
    line = (
        f"round {j} {c.name}: {procedure.stages[stage].name}, {len(a.survivors)} in play "
        f"({n_in - len(a.survivors)} out), {_span(counts)} samples each, {c.runs} runs; "
        f"leader {_fmt_key(procedure, lead)}"
        + (f" J {a.J:.1f} W" if lead is not None else "")
        + (f"; {gap_text(a.within, target, c.random)}, target {rule.indifference:g} W")
    )
    if c.outcome:
        line += f" -> {outcome_text(c.outcome, a.within, target, c.random)}"
    elif c.stage != stage:
        line += f" -> selection: {c.members - c.refined} in contention and {c.refined} refined" + (
            ", on fresh samples" if c.random else ""
        )
    return line


def outcome_text(outcome: str, within: float | None, target: float, random: bool) -> str:
    """How a case ended, said once: 'certified at 0.95', 'not certified: within 37.9 W at
    0.95', 'exact', ..."""
    if outcome == "certified":
        return f"certified at {target:g}" if random else "exact"
    if outcome == "budget":
        if within is None or not math.isfinite(within):
            return "not certified (stopped at the budget, no bound yet)"
        return f"not certified: within {within:.1f} W at {target:g} (stopped at the budget)"
    return OUTCOMES[outcome]


def print_answer(optimum: dict[str, Any], sweep: Any) -> None:
    """The answer per case (``records.Answer`` each) of the sweep's study."""
    print(
        f"adaptive optimum per case, {sweep.bound}, indifference zone delta "
        f"{sweep.indifference:g} W, probability {sweep.pcs:g}:"
    )
    for case, o in optimum.items():
        if not o.found:
            print(f"  {case}: {OUTCOMES[o.outcome]}; {o.runs} runs")
            continue
        rivals = ", ".join(design(k, g) for k, g in o.survivors) or "none"
        print(
            f"  {case}: {design(o.stiffness_ratio, o.gap)}; J {o.J:.1f} W "
            f"[{o.J_ci[0]:.1f}, {o.J_ci[1]:.1f}], E{{pi_elec}} {o.E_pi_elec:.3f} W "
            f"[{o.E_pi_elec_ci[0]:.3f}, {o.E_pi_elec_ci[1]:.3f}]"
            + (
                ""
                if o.P_elec is None or o.P_elec_ci is None
                else f", P(pi_elec > {sweep.c_elec:g} W) {o.P_elec:.3f} "
                f"[{o.P_elec_ci[0]:.3f}, {o.P_elec_ci[1]:.3f}]"
            )
            + f"; {o.claim(sweep.pcs)}"
            f"; {o.runs:,} runs (the grid study of the same grid takes "
            f"{sweep.grid_runs(case):,}); not separated within the indifference zone: {rivals}"
            + (
                ""
                if o.vs_paper is None
                else f"; J - J(paper's {_fmt_pair(o.paper)}) {o.vs_paper:+.1f} W "
                f"[{o.vs_paper_ci[0]:+.1f}, {o.vs_paper_ci[1]:+.1f}] (paired on the same "
                f"samples; the paper's design took {o.paper_runs:,} run"
                f"{'' if o.paper_runs == 1 else 's'} of its own)"
            )
        )


def _fmt_pair(point: tuple[float, float]) -> str:
    return design(*point)
