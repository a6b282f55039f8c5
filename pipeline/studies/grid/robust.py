"""The robust study (docs/MODEL.md section 8): every design of the grid at ``samples``
samples per uncertainty case; its decision is the optimum per case."""

from __future__ import annotations

from pathlib import Path

from ...plan import Plan
from ...units import MM
from ...units import design as design_text
from ..base import companion
from ..blocks import GridStudy
from .conf import RobustSweep
from .plan import robust_plan


class RobustStudy(GridStudy):
    conf = RobustSweep

    def plan(self, sweep: RobustSweep) -> Plan:
        return robust_plan(sweep)  # what it computes is decided there (the code version)

    def print_answer(self, ds) -> None:
        from ...analysis import Bound, robust_optimum
        from ...report import recorded_config

        sweep = recorded_config(ds).sweep
        bound = Bound.of_sweep(sweep)
        print(f"optimum per case, {bound.text()}:")
        chance = f" {'P(>c_elec)':>10}" if bound.chance else ""
        print(
            f"  {'case':<14} {'k_h1/m_h':>9} {'g (mm)':>7} {'J = E{pi_imp} (W)':>18} "
            f"{'E{pi_elec} (W)':>14}{chance} {'paper':>15}"
        )
        optimum = robust_optimum(ds, bound)
        for r in optimum:
            if not r.found:
                print(f"  {r.case:<14} {r.why_none(bound)}{commonest_failure(ds, r.case)}")
                continue
            paper = "" if r.paper is None else design_text(*r.paper)
            p = f" {r.P_elec:10.3f}" if bound.chance else ""
            print(
                f"  {r.case:<14} {r.stiffness_ratio:9g} {r.gap * MM:7g} {r.J:18.1f} "
                f"{r.E_pi_elec:14.3f}{p} {paper:>15}"
            )
        for r in optimum:
            print(f"  {r.case}: {r.binding_text(bound)}")

    def report(self, url: str, outdir: Path) -> Path:
        """The robust report, with the sensitivity sweep's if one is beside it."""
        from . import report as grid

        return grid.write(url, url, companion(url, "sensitivity"), outdir)


def commonest_failure(ds, case: str) -> str:
    """The commonest status of a case's runs that did not end OK, and what it means."""
    import numpy as np

    import solver

    status = np.asarray(ds["status"].sel(case=case).values)
    failed = status[status > 0]
    if not failed.size:
        return ""
    codes, counts = np.unique(failed, return_counts=True)
    top = solver.Status(int(codes[np.argmax(counts)]))
    return f"; the commonest status, {top.name} ({counts.max()} runs): {solver.MESSAGES[top]}"


ROBUST = RobustStudy()
