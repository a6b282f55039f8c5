"""What both integrators write: a trajectory into a ``Recorder``, and a run's metrics, kept
in a ``Tally`` while it runs, into one output row (``_layout``).

Shared by ``_event`` and ``_paper`` so that neither imports the other's helpers.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import _layout as L
from ._cache import kernel
from ._model import N_STATE, Q_KE, Q_L, Q_NU, Q_R

N_PHYS = 5  # alpha, alpha_dot, c, h, h_dot: what is recorded and returned


class Recorder(NamedTuple):
    """Trajectory buffers of one capacity, filled row by row; rows beyond the capacity are
    only counted (so a first pass with capacity 0 sizes the buffers of a second)."""

    t: np.ndarray  # (cap,) s
    y: np.ndarray  # (cap, N_PHYS) alpha, alpha_dot, c, h, h_dot
    mode: np.ndarray  # (cap,) int8: 0 free, 1 contact, 2 sliding
    barrier_force: np.ndarray  # (cap,) N


class Tally(NamedTuple):
    """A run's metrics so far.  All float64, so numba types it as one homogeneous tuple: a
    value, kept in registers (a tally array in memory timed ~2% slower in simulate_batch,
    ``scripts/compare_revisions.py``)."""

    n_imp: float  # impacts (maximal contact phases)
    n_slide: float  # sliding phases
    sum_pen: float  # W, the impacts' mean penetration-form powers, summed
    sum_pos: float  # W, the same in the position form
    slide_time: float  # s
    max_pen: float  # m, the largest penetration -delta
    sum_bar: float  # W, the same in the barrier-force form (when it is integrated)


@kernel()
def deeper(tally, depth):
    """``tally`` with the largest penetration raised to ``depth`` (m) if that is deeper."""
    if depth > tally.max_pen:
        return Tally(
            tally.n_imp,
            tally.n_slide,
            tally.sum_pen,
            tally.sum_pos,
            tally.slide_time,
            depth,
            tally.sum_bar,
        )
    return tally


def new_recorder(cap: int) -> Recorder:
    return Recorder(
        np.zeros(cap), np.zeros((cap, N_PHYS)), np.zeros(cap, dtype=np.int8), np.zeros(cap)
    )


@kernel()
def no_recorder():
    """A recorder of capacity 0, for the batch kernels (the same types as ``new_recorder``)."""
    return Recorder(np.empty(0), np.empty((0, N_PHYS)), np.empty(0, dtype=np.int8), np.empty(0))


@kernel(fastmath={"contract"})
def record(rec, idx, t, y, mode, fb):
    """Write row ``idx`` if it fits; return the next row's index."""
    if idx < rec.t.shape[0]:
        rec.t[idx] = t
        for m in range(N_PHYS):
            rec.y[idx, m] = y[m]
        rec.mode[idx] = mode
        rec.barrier_force[idx] = fb
    return idx + 1


@kernel(fastmath={"contract"})
def write_metrics(out, q, status, t_end, t, y, c0, n, tally, n_steps, n_rej, n_sw, n_rec, with_bar):
    """Fill one output row (``_layout``); powers are NaN unless the run reached t_end, and
    the barrier-force form is NaN unless ``with_bar`` (it was integrated).

    pi_elec = (nu/T) int c dt, and integrating l c' = nu - r c - k_e alpha' over [0, t]
    gives int c dt = (nu t - k_e (alpha(t) - alpha(0)) - l (c(t) - c(0))) / r, alpha(0) = 0.
    """
    ok = status == L.ST_OK
    int_c = (q[Q_NU] * t - q[Q_KE] * y[0] - q[Q_L] * (y[2] - c0)) / q[Q_R]
    out[L.O_PI_IMP_PEN] = tally.sum_pen if ok else np.nan
    out[L.O_PI_IMP_POS] = tally.sum_pos if ok else np.nan
    out[L.O_PI_IMP_BAR] = tally.sum_bar if ok and with_bar else np.nan
    out[L.O_PI_ELEC] = q[Q_NU] * int_c / t_end if ok else np.nan
    out[L.O_N_IMP] = tally.n_imp
    out[L.O_N_SLIDE] = tally.n_slide
    out[L.O_SLIDE_TIME] = tally.slide_time
    out[L.O_MAX_PEN] = tally.max_pen
    out[L.O_N_STEPS] = n_steps
    out[L.O_N_REJECTED] = n_rej
    out[L.O_N_SWITCHES] = n_sw
    out[L.O_STATUS] = status
    out[L.O_T_END] = t
    for m in range(N_PHYS):
        out[L.O_Y0 + m] = y[m]
    if n > N_STATE:  # the energy audit's quadratures follow the integrated states
        out[L.O_W_IN] = y[N_STATE]
        out[L.O_W_DISS] = y[N_STATE + 1]
        out[L.O_W_BARRIER] = y[N_STATE + 2]
    else:
        out[L.O_W_IN] = np.nan
        out[L.O_W_DISS] = np.nan
        out[L.O_W_BARRIER] = np.nan
    out[L.O_N_RECORD] = n_rec
