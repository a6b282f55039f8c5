"""The statistics of the adaptive study: one round's decisions from the samples so far
(docs/ADAPTIVE.md sections 4 and 5).

A pure function of arrays, so that a resumed study, which replays its rounds from the
stored samples, reaches the same decisions bit for bit.  No Dask, no Zarr, no solver.

Every decision is a one-sided Student-t bound on a mean or on a mean of paired
(common-random-number) differences.  Each design carries a level fixed before any run (its
share of alpha = 1 - pcs, docs/ADAPTIVE.md section 4) and a pair the smaller of its two, so
that the feasibility bounds of all designs, and the bounds pairing any one fixed design with
all others, over all rounds, fail with probability at most alpha together (section 7 says
what that guarantees, and what it does not):

- feasibility, per design: declared feasible when the upper bound of E{pi_elec} is below
  c_elec + eps, infeasible when the lower bound is above c_elec - eps (eps the tolerance);
  under the probability constraint the bounds are the binomial (Clopper-Pearson) bounds of
  P(pi_elec > c_elec), held against the risk;
- elimination: design i leaves when a design declared feasible has a lower bound of
  J(l) - J(i) above 0;
- the stop: the leader (the best sample mean among the designs declared feasible) is
  certified when every other design still in play has an upper bound of J(i) - J(leader)
  below the indifference zone delta.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PENDING, FEASIBLE, INFEASIBLE = 0, 1, 2
# how a design left play: beaten by a design declared feasible, declared infeasible, no
# run of it was OK (the solver failed at every sample so far), or (the adaptive study's
# screening) it went on to the selection stage, on fresh samples
IN_PLAY, BEATEN, EXCLUDED, FAILED, ADVANCED = 0, 1, 2, 3, 4


# --- Student's t (SciPy's) ------------------------------------------------------------------


def t_quantiles(p: np.ndarray, dof: np.ndarray) -> np.ndarray:
    """The t with P(T > t) = p for Student's t with ``dof`` degrees of freedom, for
    0 < p < 1/2 (``scipy.stats.t.isf``, which is -stdtrit(dof, p): the special function
    itself, without scipy.stats' import), elementwise."""
    from scipy.special import stdtrit

    p = np.asarray(p, dtype=np.float64)
    if not ((p > 0.0) & (p < 0.5)).all():
        raise ValueError(f"p must be in (0, 1/2); got {p!r}")
    return np.asarray(-stdtrit(np.asarray(dof, dtype=np.float64), p), dtype=np.float64)


def t_quantile(p: float, dof: float) -> float:
    """The t with P(T > t) = p, for 0 < p < 1/2."""
    return float(t_quantiles(np.asarray(p), np.asarray(dof)))


def normal_cdf(x: float) -> float:
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


# --- one round -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Rule:
    """What the decisions need besides the samples."""

    indifference: float  # delta, W
    c_elec: float  # W, the bound on E{pi_elec}, or the level P(pi_elec > c_elec) is of
    elec_tolerance: float  # eps: W (mean), or a probability (probability)
    random: bool  # False: one exact sample per design, every bound is the value itself
    # mean: E{pi_elec} <= c_elec; probability: P(pi_elec > c_elec) <= risk, decided on a
    # binomial (Clopper-Pearson) bound of the runs' exceedances
    constraint: str = "mean"
    risk: float = 0.0

    @property
    def limit(self) -> float:
        """The bound the feasibility is decided against: c_elec (W) or the risk."""
        return self.risk if self.constraint == "probability" else self.c_elec


def binomial_bounds(k: np.ndarray, n: np.ndarray, level: np.ndarray):
    """One-sided Clopper-Pearson bounds (lower, upper) on a probability from ``k``
    exceedances in ``n`` runs, each bound wrong with probability at most ``level``: the
    exact binomial bounds (0 and 1 where k = 0 or k = n, and with no run)."""
    from scipy.special import betainccinv, betaincinv  # scipy.stats.beta's ppf and isf

    k, n, level = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (k, n, level)))
    lo, hi = np.zeros(k.shape), np.ones(k.shape)
    some = (k > 0) & (n > 0)
    lo[some] = betaincinv(k[some], n[some] - k[some] + 1.0, level[some])
    short = (k < n) & (n > 0)
    hi[short] = betainccinv(k[short] + 1.0, n[short] - k[short], level[short])
    return lo, hi


@dataclass(frozen=True)
class Assessment:
    """One round's outcome for the m designs in play (arrays of length m, in their order)."""

    feasibility: np.ndarray  # PENDING / FEASIBLE / INFEASIBLE, after this round
    left: np.ndarray  # IN_PLAY / BEATEN / EXCLUDED: how each design leaves this round
    beaten_by: np.ndarray  # position of the design that beat it, -1 if none
    leader: int  # position of the leader among the m, -1 if no design is declared feasible
    certified: bool  # the stop rule holds: every other survivor within delta of the leader
    within: float  # the largest upper bound of J(i) - J(leader) over the other survivors
    # (0 without any; inf while one has too few samples); the stop rule: within < delta
    pcs_estimate: float  # plug-in normal estimate of P(the leader is within delta of the best)
    J: float  # the leader's sample mean of pi_imp and its 95% interval (NaN: no leader)
    J_ci: tuple[float, float]
    E_pi_elec: float
    E_ci: tuple[float, float]
    # the leader's share of runs with pi_elec > c_elec and its two-sided 95% binomial
    # interval (the probability constraint; NaN with the mean's)
    P_elec: float = math.nan
    P_ci: tuple[float, float] = (math.nan, math.nan)
    # per design: the upper bound of J(i) - J(leader) for the other survivors, 0 at the
    # leader, NaN elsewhere; a survivor below delta has its comparison decided
    gap: np.ndarray | None = None
    # per design: beaten by a design whose feasibility is still pending (it waits)
    dominated: np.ndarray | None = None

    @property
    def survivors(self) -> np.ndarray:
        return np.flatnonzero(self.left == IN_PLAY)


def _moments(x: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row: count, mean and sample standard deviation of the OK entries."""
    n = ok.sum(axis=1)
    xs = np.where(ok, x, 0.0)
    mean = xs.sum(axis=1) / np.maximum(n, 1)
    dev = np.where(ok, x - mean[:, None], 0.0)
    var = (dev * dev).sum(axis=1) / np.maximum(n - 1, 1)
    return n, mean, np.sqrt(var)


def _pairs(x: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every ordered pair (i, l): the count of samples OK at both, and the mean and
    standard deviation of x_l - x_i over them.  Rows are centred first (the differences'
    spread is small beside the values), and the sums use einsum's own loops, not BLAS, so
    that the result is the same bit for bit whatever the thread count."""
    w = ok.astype(np.float64)
    _, centre, _ = _moments(x, ok)
    xc = np.where(ok, x - centre[:, None], 0.0)
    n = np.einsum("is,ls->il", w, w)
    s_own = np.einsum("is,ls->il", xc, w)  # sum of x_i - c_i over the common samples
    q_own = np.einsum("is,ls->il", xc * xc, w)
    cross = np.einsum("is,ls->il", xc, xc)
    diff_sum = s_own.T - s_own  # sum of (x_l - c_l) - (x_i - c_i)
    diff_sq = q_own.T + q_own - 2.0 * cross
    nn = np.maximum(n, 1.0)
    mean = diff_sum / nn + (centre[None, :] - centre[:, None])
    var = np.maximum(diff_sq - diff_sum**2 / nn, 0.0) / np.maximum(n - 1.0, 1.0)
    return n, mean, np.sqrt(var)


def _bound(level: np.ndarray, n: np.ndarray, sd: np.ndarray, random: bool) -> np.ndarray:
    """The one-sided bound's half-width t(level, n-1) sd / sqrt(n); inf with fewer than two
    samples; 0 without randomness."""
    sd = np.asarray(sd, dtype=np.float64)
    if not random:
        return np.zeros(sd.shape)
    n = np.broadcast_to(np.asarray(n, dtype=np.float64), sd.shape)
    level = np.broadcast_to(np.asarray(level, dtype=np.float64), sd.shape)
    out = np.full(sd.shape, np.inf)
    use = n >= 2
    if use.any():
        keys, inverse = np.unique(np.stack([level[use], n[use]]), axis=1, return_inverse=True)
        t = t_quantiles(keys[0], keys[1] - 1.0)
        out[use] = t[inverse.ravel()] * sd[use] / np.sqrt(n[use])
    return out


def _interval(n: int, mean: float, sd: float, random: bool) -> tuple[float, float]:
    """The two-sided 95% Student-t interval of a mean (the mean itself without noise)."""
    if not random:
        return (mean, mean)
    if n < 2:
        return (-math.inf, math.inf)
    h = t_quantile(0.025, n - 1.0) * sd / math.sqrt(n)
    return (mean - h, mean + h)


def assess(
    imp: np.ndarray,
    elec: np.ndarray,
    ok: np.ndarray,
    feasibility: np.ndarray,
    level: np.ndarray,
    rule: Rule,
    exceed: tuple[np.ndarray, np.ndarray] | None = None,
    compare: np.ndarray | None = None,
) -> Assessment:
    """One round's decisions for m designs in play with r samples each.

    ``imp``, ``elec`` and ``ok`` are (m, r): pi_imp, pi_elec and whether the run is OK
    (runs that are not are left out of every statistic, pairwise of both designs).
    ``exceed`` (the probability constraint) is each design's count of OK runs with
    pi_elec > c_elec and its count of OK runs (an RQMC replicate's points counted one by
    one).
    ``feasibility`` is each design's state from the rounds before (decisions are final),
    ``level`` each design's one-sided error level of its feasibility bounds this round, and
    ``compare`` that of its comparison bounds (a pair takes the smaller of its two; default
    ``level``)."""
    m = imp.shape[0]
    level = np.asarray(level, dtype=np.float64)
    compare = level if compare is None else np.asarray(compare, dtype=np.float64)
    feas = np.asarray(feasibility, dtype=np.int8).copy()
    n, y_mean, y_sd = _moments(elec, ok)
    eps, limit = rule.elec_tolerance, rule.limit
    if rule.constraint == "probability":
        if exceed is None:
            raise ValueError("the probability constraint needs each design's exceedances")
        k, runs = (np.asarray(a, dtype=np.float64) for a in exceed)
        p_mean = np.where(runs > 0, k / np.maximum(runs, 1.0), 0.0)
        if rule.random:
            lower, upper = binomial_bounds(k, runs, level)
        else:
            lower = upper = p_mean
        value = p_mean
    else:
        hw = _bound(level, n, y_sd, rule.random)
        lower, upper, value = y_mean - hw, y_mean + hw, y_mean
    pending = feas == PENDING
    yes = pending & (upper < limit + eps)
    no = pending & (lower > limit - eps)
    both = yes & no  # the bound is inside the tolerance both ways: decide by the estimate
    feas[yes & ~no] = FEASIBLE
    feas[no & ~yes] = INFEASIBLE
    feas[both] = np.where(value[both] <= limit, FEASIBLE, INFEASIBLE)
    feas[pending & (n == 0)] = PENDING  # no OK run: nothing is known

    left = np.where(feas == INFEASIBLE, EXCLUDED, IN_PLAY).astype(np.int8)
    left[n == 0] = FAILED
    beaten_by = np.full(m, -1, dtype=np.int64)
    n_p, d_mean, d_sd = _pairs(imp, ok)  # d_mean[i, l] = mean of x_l - x_i
    pair_level = np.minimum(compare[:, None], compare[None, :])
    d_hw = _bound(pair_level, n_p, d_sd, rule.random)
    lower = d_mean - d_hw  # lower bound of J(l) - J(i)
    can_beat = (feas == FEASIBLE)[None, :] & (left == IN_PLAY)[:, None]
    np.fill_diagonal(can_beat, False)
    margin = np.where(can_beat, lower, -np.inf)
    beaten = margin.max(axis=1, initial=-np.inf) > 0.0
    # while no design is declared feasible (a chance constraint needs many runs to declare
    # one), a design beaten by one still pending is not eliminated (that one may prove
    # infeasible) but no longer open: it waits, unsampled, until a design is declared
    may_beat = (feas == PENDING)[None, :] & (left == IN_PLAY)[:, None]
    may_beat &= not (feas == FEASIBLE).any()
    np.fill_diagonal(may_beat, False)
    dominated = (np.where(may_beat, lower, -np.inf).max(axis=1, initial=-np.inf) > 0.0) & ~beaten
    beaten_by[beaten] = np.argmax(margin[beaten], axis=1)
    left[beaten] = BEATEN

    survivors = np.flatnonzero(left == IN_PLAY)
    _, x_mean, x_sd = _moments(imp, ok)
    cand = survivors[feas[survivors] == FEASIBLE]
    nan2 = (math.nan, math.nan)
    if cand.size == 0:
        return Assessment(
            feas,
            left,
            beaten_by,
            -1,
            False,
            math.inf,
            0.0,
            math.nan,
            nan2,
            math.nan,
            nan2,
            dominated=dominated,
        )
    s = int(cand[np.argmax(x_mean[cand])])  # the first of equal means: deterministic
    others = survivors[survivors != s]
    upper = d_mean[s, others] + d_hw[s, others]  # upper bound of J(i) - J(s)
    certified = bool(np.all(upper < rule.indifference))
    gaps = np.full(m, math.nan)
    gaps[others], gaps[s] = upper, 0.0
    within = float(max(0.0, upper.max(initial=0.0)))
    pcs = 1.0
    if rule.random:
        se = d_sd[s, others] / np.sqrt(np.maximum(n_p[s, others], 1.0))
        for dm, e in zip(d_mean[s, others], se, strict=True):
            gap = dm - rule.indifference
            pcs -= normal_cdf(gap / e) if e > 0 else float(gap > 0)
        if rule.constraint == "probability":
            p = float(value[s])
            se_y = math.sqrt(max(p * (1.0 - p), 0.0) / max(float(runs[s]), 1.0))
        else:
            se_y = y_sd[s] / math.sqrt(max(n[s], 1))
        excess = value[s] - limit - eps
        pcs -= normal_cdf(excess / se_y) if se_y > 0 else float(excess > 0)
    chance = {}
    if rule.constraint == "probability":
        half = np.array([0.025])
        lo, hi = (
            binomial_bounds(k[s : s + 1], runs[s : s + 1], half)
            if rule.random
            else (
                value[s : s + 1],
                value[s : s + 1],
            )
        )
        chance = {"P_elec": float(value[s]), "P_ci": (float(lo[0]), float(hi[0]))}
    return Assessment(
        feas,
        left,
        beaten_by,
        s,
        certified,
        within,
        float(min(1.0, max(0.0, pcs))),
        float(x_mean[s]),
        _interval(int(n[s]), float(x_mean[s]), float(x_sd[s]), rule.random),
        float(y_mean[s]),
        _interval(int(n[s]), float(y_mean[s]), float(y_sd[s]), rule.random),
        **chance,
        gap=gaps,
        dominated=dominated,
    )
