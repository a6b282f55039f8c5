"""The paper's time scheme (docs/MODEL.md section 5), kept to reproduce the paper and to show what
it does beside the event-located solution.

Classical RK4 with two step sizes: ``dt_impact`` while the penetration at the step start is
below ``approach`` (approaching or inside the barrier), ``dt_free`` otherwise.  The contact
switch phi of eq. (8) is evaluated inside every stage, so there is no sliding mode: where the
exact solution slides, this scheme chatters through a train of micro-impacts.  An impact is a
run of consecutive steps that end in contact; its mean power is the mean of p over those
steps' ends.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import _layout as L
from ._cache import kernel
from ._model import (
    N_DERIVED,
    PAPER,
    Q_CI,
    Q_D,
    Q_GAP,
    Q_KI,
    Q_NU,
    Q_R,
    Q_VMIX,
    derive,
    rhs_angle,
)
from ._output import N_PHYS, Tally, no_recorder, record, write_metrics


class PaperOptions(NamedTuple):
    """A run's settings as the kernel takes them (the facade validates them)."""

    t_end: float  # s
    dt_free: float  # s
    dt_impact: float  # s
    approach: float  # m
    max_steps: int
    velocity_mix: float  # 0: the exact v decides contact; 1: eq. (13)'s printed velocity


@kernel()
def integrate_paper(p, b, opts, rec, out):
    """RK4 (weights ``b``) from eq. (14) to ``opts.t_end``; recorded into ``rec`` and the
    metrics written into ``out`` as by ``_event.integrate``."""
    t_end, dt_free, dt_impact = opts.t_end, opts.dt_free, opts.dt_impact
    approach, max_steps = opts.approach, opts.max_steps
    q = np.empty(N_DERIVED)
    derive(p, q)
    q[Q_VMIX] = opts.velocity_mix
    f = opts.velocity_mix
    cap = rec.t.shape[0]
    gap = q[Q_GAP]
    ki = q[Q_KI]
    ci = q[Q_CI]
    y = np.zeros(N_PHYS)  # the paper's variables (alpha, alpha_dot, c, h, h_dot)
    yt = np.zeros(N_PHYS)
    k1 = np.zeros(N_PHYS)
    k2 = np.zeros(N_PHYS)
    k3 = np.zeros(N_PHYS)
    k4 = np.zeros(N_PHYS)
    y[2] = q[Q_NU] / q[Q_R]  # eq. (14)
    d = q[Q_D]
    c0 = y[2]
    t = 0.0
    status = L.ST_OK
    n_steps = 0
    fb = rhs_angle(y, PAPER, q, k1)
    n_rec = record(rec, 0, t, y, 0, fb)

    n_imp = 0
    sum_pen = 0.0
    sum_pos = 0.0
    sum_bar = 0.0
    max_pen = 0.0
    in_run = False
    run_pen = 0.0
    run_pos = 0.0
    run_bar = 0.0
    run_time = 0.0
    while t < t_end:
        if n_steps >= max_steps:
            status = L.ST_MAX_STEPS
            break
        dt = dt_impact if d * math.cos(y[0]) + y[3] + gap < approach else dt_free
        if t + dt * (1.0 + 1e-9) >= t_end:
            dt = t_end - t
        rhs_angle(y, PAPER, q, k1)
        for m in range(N_PHYS):
            yt[m] = y[m] + 0.5 * dt * k1[m]
        rhs_angle(yt, PAPER, q, k2)
        for m in range(N_PHYS):
            yt[m] = y[m] + 0.5 * dt * k2[m]
        rhs_angle(yt, PAPER, q, k3)
        for m in range(N_PHYS):
            yt[m] = y[m] + dt * k3[m]
        rhs_angle(yt, PAPER, q, k4)
        finite = True
        for m in range(N_PHYS):
            y[m] += dt * (b[0] * k1[m] + b[1] * k2[m] + b[2] * k3[m] + b[3] * k4[m])
            finite = finite and math.isfinite(y[m])
        t = t + dt if t + dt < t_end else t_end
        n_steps += 1
        if not finite:
            status = L.ST_NONFINITE
            break

        delta = d * math.cos(y[0]) + y[3] + gap
        sa = math.sin(y[0])
        v = y[4] - d * y[1] * sa
        u = y[4] - d * y[1] * (sa + f * (math.cos(y[0]) - sa))  # eq. (13)'s u when f = 1
        if delta < 0.0 and u < 0.0:
            if not in_run:
                in_run = True
                n_imp += 1
                run_pen = 0.0
                run_pos = 0.0
                run_bar = 0.0
                run_time = 0.0
            run_pen += ki * delta * v * dt
            run_pos += ki * (delta - gap) * v * dt
            run_bar += (ki * delta + ci * v) * v * dt
            run_time += dt
            if -delta > max_pen:
                max_pen = -delta
        elif in_run:
            in_run = False
            sum_pen += run_pen / run_time
            sum_pos += run_pos / run_time
            sum_bar += run_bar / run_time
        if cap > 0:
            fb = rhs_angle(y, PAPER, q, yt)
            mode = 1 if fb != 0.0 else 0
            n_rec = record(rec, n_rec, t, y, mode, fb)
        else:
            n_rec += 1
    if in_run:
        sum_pen += run_pen / run_time
        sum_pos += run_pos / run_time
        sum_bar += run_bar / run_time

    tally = Tally(float(n_imp), 0.0, sum_pen, sum_pos, 0.0, max_pen, sum_bar)  # no sliding
    write_metrics(out, q, status, t_end, t, y, c0, N_PHYS, tally, n_steps, 0, 0, n_rec, True)


@kernel()
def integrate_paper_batch(rows, b, opts, out):
    """``integrate_paper`` over each parameter row, unrecorded."""
    rec = no_recorder()
    for i in range(rows.shape[0]):
        integrate_paper(rows[i], b, opts, rec, out[i])
