"""The model's reference cases: docs/MODEL.md section 9's rows, and short runs in each
regime."""

from __future__ import annotations

import solver

# docs/MODEL.md section 9: (k_h1/m_h, g, pi_imp W, pi_elec W, impacts, sliding phases, slide s)
REFERENCE_ROWS = [
    (1485.0, 0.010, 3667.676, 3.383125, 59, 0, 0.0),
    (1580.0, 0.011, 3595.536, 3.345681, 59, 0, 0.0),
    (2788.0, 0.008, 3147.669, 3.158372, 60, 60, 1.2770),
    (3830.0, 0.006, 2617.267, 2.888043, 121, 61, 2.0151),
]


# Short-horizon cases (T = 0.5 s) that exercise each regime.
NO_IMPACT = solver.Parameters.from_ratios(stiffness_ratio=703.0, gap=0.038)


IMPACTING = solver.Parameters.from_ratios(stiffness_ratio=1580.0, gap=0.011)


SLIDING = solver.Parameters.from_ratios(stiffness_ratio=3830.0, gap=0.006)
