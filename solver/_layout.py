"""Statuses and the layout of the kernels' flat output row.

Kernels write their metrics into one float64 row per run (so a batch is one 2-D array and a
failure is a value, never an exception); the facade turns rows into ``Result`` objects.
"""

from __future__ import annotations

from enum import IntEnum


class Status(IntEnum):
    """How a run ended.  Anything but OK leaves pi_imp and pi_elec as NaN."""

    OK = 0
    MAX_STEPS = 1  # the step budget ran out before T
    NONFINITE = 2  # the state or the error estimate became NaN/inf
    ZENO = 3  # more mode switches than the budget allows (an accumulation of switches)
    STEP_TOO_SMALL = 4  # the error controller asked for a step below the floor
    UNSTABLE = 5  # a fixed step above its scheme's stability bound: the run is not made


MESSAGES = {
    Status.OK: "completed",
    Status.MAX_STEPS: (
        "step budget exhausted before T; raise `max_steps`, loosen `rtol`, or check the "
        "parameters for an unphysically stiff barrier"
    ),
    Status.NONFINITE: (
        "the state became non-finite; the parameters likely make the model blow up "
        "(check k_i, c_i and k_h1 against their units)"
    ),
    Status.ZENO: (
        "more mode switches than `max_switches`; the contact chatters without end "
        "(a Zeno accumulation) or `max_switches` is too small for T"
    ),
    Status.STEP_TOO_SMALL: (
        "the error controller needed a step below the floor; loosen `rtol` or check the "
        "parameters for extreme stiffness"
    ),
    Status.UNSTABLE: (
        "not run: `dt_free` or `dt_impact` is above RK4's stability bound for this run's "
        "armature circuit (2.785 l/r) or barrier contact (k_i, c_i on m_h), where any "
        "result would be the scheme's blow-up; shorten the step"
    ),
}

# The same codes as plain ints, for the kernels (numba types IntEnum members awkwardly).
ST_OK, ST_MAX_STEPS, ST_NONFINITE, ST_ZENO, ST_STEP_TOO_SMALL, ST_UNSTABLE = (
    int(s) for s in Status
)

# Output row slots.
(
    O_PI_IMP_PEN,
    O_PI_IMP_POS,
    O_PI_ELEC,
    O_N_IMP,
    O_N_SLIDE,
    O_SLIDE_TIME,
    O_MAX_PEN,
    O_N_STEPS,
    O_N_REJECTED,
    O_N_SWITCHES,
    O_STATUS,
    O_T_END,
    O_Y0,
    O_Y1,
    O_Y2,
    O_Y3,
    O_Y4,
    O_W_IN,
    O_W_DISS,
    O_W_BARRIER,
    O_N_RECORD,
    O_PI_IMP_BAR,
) = range(22)
N_OUT = 22
