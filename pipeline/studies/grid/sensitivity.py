"""The sensitivity sweep (docs/MODEL.md section 6): a deterministic grid over four
parameters; its answer is the largest pi_imp."""

from __future__ import annotations

from pathlib import Path

from ...plan import Plan
from ..base import companion
from ..blocks import GridStudy
from .conf import SensitivitySweep
from .plan import sensitivity_plan


class SensitivityStudy(GridStudy):
    conf = SensitivitySweep

    def plan(self, sweep: SensitivitySweep) -> Plan:
        return sensitivity_plan(sweep)  # what it computes is decided there (the code version)

    def print_answer(self, ds) -> None:
        from ...analysis import paper_sensitivity_text, sensitivity_maximum

        m = sensitivity_maximum(ds)
        if m["index"] is None:
            print("no run of this cube is OK: there is no maximum to report")
            return
        print(
            f"largest pi_imp {m['pi_imp']:.1f} W (pi_elec {m['pi_elec']:.3f} W) at "
            f"m_c/m_h {m['mass_ratio']:g}, k_h1/m_h {m['stiffness_ratio']:g}, "
            f"g {m['gap']:g} m, Delta {m['eccentricity']:.4g} m; the paper: "
            f"{paper_sensitivity_text('')}"
        )

    def report(self, url: str, outdir: Path) -> Path:
        """The sensitivity report, with the robust study's if one is beside it."""
        from . import report as grid

        return grid.write(url, companion(url, "robust"), url, outdir)


SENSITIVITY = SensitivityStudy()
