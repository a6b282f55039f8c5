"""The data half of a replay bench for the two-stage adaptive study (a screening stage on
the whole grid, then a selection stage on its survivors; docs/ADAPTIVE.md sections 4, 5
and 7): dense unit data of the real model, cached, and how often one-sided bounds of the
kinds a stage could use miss on it.

    python scripts/bench_selection.py [--cases ki_ci,all_01,kh1_04] [--replicates-screen 256]
        [--replicates-select 64] [--boot 2000] [--levels 0.05,0.01] [--only-dense]
        [--workers 2] [--batch 4096] [--export-small tests/data/dense_kh1_04.npz]

1. Dense data (``dense_case``).  For each uncertain case of the main job (the composed
   default configuration: its cases, seed, ``sweep.fixed`` and solver settings, exactly as
   ``python -m pipeline`` runs them), the units of two sets of designs, each unit one
   replicate's mean pi_imp and mean pi_elec over its OK points (status 0), with its count
   of OK points (``sampling.replicate_means``' rule):

   * screen: the 260 designs of the paper's 13 x 20 grid, on replicates of 2-point
     scrambled Sobol nets from the study's own stream (``--replicates-screen``, 256);
   * select: the grid designs whose dense screen J = E{pi_imp} is within ``SURVIVE_W`` (500
     W) of the best design with E{pi_elec} <= c_elec, and their 8 neighbours at half the
     grid's spacing (the midpoints of neighbouring grid values, inside the grid's range), on
     replicates of 16-point nets from ``sampling.SELECT_STREAM`` (``--replicates-select``,
     64): all a selection stage can see.

   Common random numbers: sample s is the same draw at every design (sample s is point
   s % points of replicate s // points).  The runs go through ``solver.simulate_batch`` in
   ``--workers`` processes, in batches of about ``--batch`` runs, and each set is cached in
   ``results/bench_selection/`` under a hash of what determines it (``set_key``), so a
   second run reads it.

2. Miss rates (``miss_rate_table``).  The dense means are the truth: a bound computed on n
   units resampled with replacement from a set's R (the same indices at every design:
   common random numbers), ``--boot`` times, misses when it falls on the wrong side of the
   mean of all R.  That is the nonparametric bootstrap world: its truth is exact, and its
   units have the skewness, the tails and the modes the real units have, as far as R of
   them show them.  For the top ``TOP`` feasible designs by dense J, the paired differences
   J_i - J_best (the upper bound below the truth, the lower bound above it: both
   directions of every pair), and for the ``TOP`` designs of E{pi_elec} nearest c_elec,
   the single-design bounds of E{pi_elec}; at nominal one-sided levels 0.05 and 0.01
   (``--levels``; a level of 0.001 wants ``--boot 100000``), for each kind of bound of
   ``KINDS``.  Printed: the worst and the median miss rate over the pairs (or designs) and
   directions, each with its 95% Wilson half-width over the ``--boot`` replications, and
   the skewness and excess kurtosis of the paired differences of all R units.  The worst
   of 2K shares is biased up by the choice: at a true rate p on every one of 14, it sits
   about 1.7 binomial standard deviations above p (were the 14 independent).

3. ``--export-small PATH``: a compressed extract of the dense units (under 200 kB) for the
   tests (``export_small`` describes its format).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CACHE = ROOT / "results" / "bench_selection"
FORMAT = 1  # of a cached set: a change to what it holds changes every key
SCREEN_POINTS, SELECT_POINTS = 2, 16
SURVIVE_W = 500.0  # W: the screening's survivors, by dense J, behind the best feasible one
TOP = 8  # designs of each table: the best feasible ones by J, the nearest c_elec by E{pi_elec}
SCREEN_NS = (4, 8, 16, 32, 64)  # units per design at which the bounds are judged
SELECT_NS = (4, 6, 9, 14, 21, 32)  # the adaptive study's schedule
LEVELS = (0.05, 0.01)
BOOT_CHUNK = 10_000  # bootstrap replications resampled at once
Z95 = 1.959963984540054


# --- dense data ------------------------------------------------------------------------------


@functools.cache
def config(*overrides: str):
    """The main job's configuration: ``python -m pipeline`` with these overrides (none:
    the main job's own)."""
    from hydra import compose, initialize_config_module

    from pipeline.config import load, register

    register()
    with initialize_config_module(config_module="pipeline.conf", version_base="1.3"):
        return load(compose(config_name="config", overrides=list(overrides)))


def uncertain_cases() -> tuple[str, ...]:
    """The main job's cases that draw something (the deterministic one has no units)."""
    return tuple(n for n, c in config().sweep.selected_cases().items() if c.random)


def half_axis(grid) -> np.ndarray:
    """The values of an axis at half the grid's spacing: index 2i is the grid's value i,
    index 2i + 1 the midpoint of values i and i + 1 (``lattice.Axis.value`` with one
    halving)."""
    g = np.asarray(grid, dtype=np.float64)
    out = np.empty(2 * len(g) - 1)
    out[0::2] = g
    out[1::2] = 0.5 * (g[:-1] + g[1:])
    return out


def axes() -> tuple[np.ndarray, np.ndarray]:
    """The stiffness ratio and gap axes at half the grid's spacing."""
    sweep = config().sweep
    return half_axis(sweep.stiffness_ratio), half_axis(sweep.gap)


def set_key(case: str, lattice: np.ndarray, points: int, replicates: int, stream) -> dict:
    """Everything a set's runs depend on: the case's laws, the seed, the designs, the nets
    (points, replicates, stream), the sampled fields, the base parameters, the solver's
    settings and the solver's code version (a digest of its computing sources)."""
    import solver
    from pipeline.plan import sampled_fields

    cfg = config()
    sweep = cfg.sweep
    ks, gs = axes()
    return {
        "format": FORMAT,
        "case": case,
        "laws": [[f, law.law, law.cov] for f, law in sweep.selected_cases()[case].laws],
        "seed": int(sweep.seed),
        "designs": [[float(ks[u]), float(gs[v])] for u, v in lattice],
        "points": int(points),
        "replicates": int(replicates),
        "stream": None if stream is None else int(stream),
        "fields": list(sampled_fields(sweep)),
        "base": dataclasses.asdict(sweep.base),
        "spec": cfg.spec.as_dict(),
        "solver": solver.code_version(),
    }


def _solve(task):
    """One batch of runs on a worker: pi_imp, pi_elec and status of each."""
    import solver

    base, spec, columns = task
    res = solver.simulate_batch(columns, base=base, spec=spec)
    return res.pi_imp, res.pi_elec, res.status


def compute_runs(case, lattice, points, replicates, stream, workers, batch, say=print):
    """The runs of every design of ``lattice`` (half-spacing indices, (D, 2)) at the samples
    0 .. points x replicates - 1 of the case's RQMC stream ``stream``: pi_imp, pi_elec and
    status, (D, replicates, points) each; and the wall seconds it took."""
    from pipeline.plan import sampled_columns, sampled_fields
    from pipeline.sampling import Sampling, draws

    cfg = config()
    sweep = cfg.sweep
    ks, gs = axes()
    n = points * replicates
    g = draws(
        Sampling("rqmc", points),
        sweep.seed,
        case,
        sweep.selected_cases()[case],
        np.arange(n),
        fields=sampled_fields(sweep),
        stream=stream,
    )
    per_task = max(1, batch // n)
    tasks = []
    for start in range(0, len(lattice), per_task):
        part = lattice[start : start + per_task]
        cols = [
            sampled_columns(sweep.base, np.full(n, ks[u]), np.full(n, gs[v]), g) for u, v in part
        ]
        flat = {k: np.concatenate([c[k] for c in cols]) for k in cols[0]}
        tasks.append((sweep.base, cfg.spec, flat))
    t0 = time.perf_counter()
    out = []
    last = t0
    done = 0
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        for res in pool.map(_solve, tasks):
            out.append(res)
            done += len(res[0])
            if time.perf_counter() - last > 60.0:
                last = time.perf_counter()
                say(f"  {done:,}/{len(lattice) * n:,} runs, {done / (last - t0):.0f} runs/s")
    seconds = time.perf_counter() - t0
    shape = (len(lattice), replicates, points)
    imp, elec, status = (np.concatenate([r[i] for r in out]).reshape(shape) for i in range(3))
    return imp, elec, status, seconds


def dense_set(case, lattice, points, replicates, stream, workers=2, batch=4096, say=print):
    """A set's runs, from the cache or computed (and cached): ``designs`` (D, 2), the
    half-spacing ``lattice`` indices (D, 2), ``imp``/``elec``/``status`` (D, R, points)."""
    lattice = np.asarray(lattice, dtype=np.int64).reshape(-1, 2)
    key = set_key(case, lattice, points, replicates, stream)
    text = json.dumps(key, sort_keys=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    name = f"{case}-{points}pt-{replicates}r-{len(lattice)}d-{digest}.npz"
    path = CACHE / name
    what = f"{case}: {len(lattice)} designs x {replicates} replicates of {points} points"
    if path.exists():
        with np.load(path) as f:
            data = {k: f[k] for k in ("imp", "elec", "status")}
        say(f"{what}: read from {path.relative_to(ROOT)}")
    else:
        imp, elec, status, seconds = compute_runs(
            case, lattice, points, replicates, stream, workers, batch, say
        )
        runs = imp.size
        say(
            f"{what}: {runs:,} runs in {seconds:.1f} s, {runs / seconds:.0f} runs/s "
            f"({workers} processes); {int((status != 0).sum())} not OK"
        )
        CACHE.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, imp=imp, elec=elec, status=status, key=np.asarray(text))
        tmp.replace(path)
        data = {"imp": imp, "elec": elec, "status": status}
    ks, gs = axes()
    data["lattice"] = lattice
    data["designs"] = np.stack([ks[lattice[:, 0]], gs[lattice[:, 1]]], axis=1)
    data["path"] = path
    return data


def units_of(imp, elec, status):
    """The units of (D, R, points) runs: each replicate's mean pi_imp and pi_elec over its
    OK points (NaN with none) and its count of OK points, (D, R) each."""
    ok = status == 0
    count = ok.sum(axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = [np.where(ok, x, 0.0).sum(axis=2) / count for x in (imp, elec)]
    return mean[0], mean[1], count


def dense_means(imp_u, elec_u, count):
    """Each design's dense J and E{pi_elec}: the mean of its OK units."""
    ok = count > 0
    n = np.maximum(ok.sum(axis=1), 1)
    return (
        np.where(ok, imp_u, 0.0).sum(axis=1) / n,
        np.where(ok, elec_u, 0.0).sum(axis=1) / n,
    )


def select_lattice(screen_lattice, J, E, c_elec) -> np.ndarray:
    """The designs a selection stage can see: the grid designs within ``SURVIVE_W`` of the
    best feasible dense J, and their 8 neighbours at half the spacing, inside the grid's
    range; stiffness-major."""
    ks, gs = axes()
    best = np.max(np.where(E <= c_elec, J, -np.inf))
    keep = screen_lattice[J >= best - SURVIVE_W]
    out = set()
    for u, v in keep:
        for a in (-1, 0, 1):
            for b in (-1, 0, 1):
                if 0 <= u + a < len(ks) and 0 <= v + b < len(gs):
                    out.add((int(u + a), int(v + b)))
    return np.asarray(sorted(out), dtype=np.int64)


def dense_case(
    case_name: str,
    replicates_screen: int = 256,
    replicates_select: int = 64,
    workers: int = 2,
    batch: int = 4096,
    say=print,
) -> dict:
    """The dense data of one case: the screen set (every grid design, 2-point nets, the
    study's stream) and the select set (its survivors and their half-spacing neighbours,
    16-point nets, ``SELECT_STREAM``), each as ``<set>_`` arrays: ``designs`` (D, 2)
    coordinates, ``lattice`` (D, 2) indices at half the grid's spacing (even indices: grid
    values), units ``imp``, ``elec`` (D, R) and ``count`` (D, R, OK points of each unit),
    dense means ``J`` and ``E`` (D,), and the runs ``run_imp``, ``run_elec``,
    ``run_status`` (D, R, points); besides them the case, seed, c_elec, points, streams and
    both half-spacing axes."""
    from pipeline.sampling import SELECT_STREAM

    cfg = config()
    ks, gs = axes()
    screen_lat = np.array([(u, v) for u in range(0, len(ks), 2) for v in range(0, len(gs), 2)])
    out = {
        "case": case_name,
        "seed": int(cfg.sweep.seed),
        "c_elec": float(cfg.sweep.c_elec),
        "stiffness_axis": ks,
        "gap_axis": gs,
        "screen_points": SCREEN_POINTS,
        "select_points": SELECT_POINTS,
        "screen_stream": -1,  # the study's own
        "select_stream": int(SELECT_STREAM),
    }
    lattice = screen_lat
    for name, points, replicates, stream in (
        ("screen", SCREEN_POINTS, replicates_screen, None),
        ("select", SELECT_POINTS, replicates_select, SELECT_STREAM),
    ):
        if name == "select":
            lattice = select_lattice(screen_lat, out["screen_J"], out["screen_E"], out["c_elec"])
        data = dense_set(case_name, lattice, points, replicates, stream, workers, batch, say)
        imp_u, elec_u, count = units_of(data["imp"], data["elec"], data["status"])
        J, E = dense_means(imp_u, elec_u, count)
        out.update(
            {
                f"{name}_designs": data["designs"],
                f"{name}_lattice": data["lattice"],
                f"{name}_imp": imp_u,
                f"{name}_elec": elec_u,
                f"{name}_count": count,
                f"{name}_J": J,
                f"{name}_E": E,
                f"{name}_run_imp": data["imp"],
                f"{name}_run_elec": data["elec"],
                f"{name}_run_status": data["status"],
                f"{name}_cache": str(data["path"].relative_to(ROOT)),
            }
        )
    return out


# --- bounds ----------------------------------------------------------------------------------


def _moments(x, ok):
    """Per row of x (..., n) over its OK entries: count, mean, sd (ddof 1) and the sample
    skewness k3 / s^3 (k3 = n / ((n - 1)(n - 2)) sum (x - mean)^3, the g1 of Zhou and Dinh
    2005 that Hall's transformation takes)."""
    w = ok.astype(np.float64)
    n = w.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (w * np.where(ok, x, 0.0)).sum(axis=-1) / n
        dev = np.where(ok, x - mean[..., None], 0.0)
        m2 = (dev**2).sum(axis=-1)
        sd = np.sqrt(m2 / (n - 1))
        k3 = n / ((n - 1) * (n - 2)) * (dev**3).sum(axis=-1)
        skew = np.where(sd > 0, k3 / sd**3, 0.0)
    return n, mean, sd, np.nan_to_num(skew)


def _hall_inverse(y, gamma, n):
    """W with Hall's (1992) T(W) = sqrt(n) (W + g W^2 / 3 + g^2 W^3 / 27 + g / (6 n)) = y:
    T is monotone in W ((1 + g W / 3)^2 >= 0), so W = (3 / g)(cbrt(1 + g c) - 1) with
    c = y / sqrt(n) - g / (6 n); c itself as g -> 0."""
    c = y / np.sqrt(n) - gamma / (6.0 * n)
    small = np.abs(gamma) < 1e-8
    g = np.where(small, 1.0, gamma)
    return np.where(small, c, 3.0 / g * (np.cbrt(1.0 + g * c) - 1.0))


def bounds(kind: str, n, mean, sd, skew, level: float):
    """One-sided (lower, upper) bounds of the mean at ``level`` each, of a ``kind``:

    * ``t``: Student-t, mean -/+ t(level, n - 1) sd / sqrt(n) (``selection.t_quantiles``),
      the adaptive study's;
    * ``hall``: Hall's (1992) transformation of the studentized mean, whose skewness is
      removed to O(1/n) (Zhou and Dinh 2005's form), the t quantile taken through its
      inverse: [mean - sd W(t), mean - sd W(-t)];
    * ``hall+``: Hall's in the adverse direction only, never narrower than Student-t:
      the correction can only widen a bound (the upper bound of a right-skewed mean, the
      lower of a left-skewed one), so a noisy skewness estimate cannot narrow one;
    * ``t2``: Student-t at level / 5 (no moment beyond the variance, and no estimate of
      one): what a uniform safety factor on the level buys, to set beside the corrections.

    A bootstrap-t bound, the usual remedy for skewness, is left out: at the study's levels
    (1e-5 to 1e-7, docs/ADAPTIVE.md section 4) its quantile needs far more than 1 / level
    resamples per bound and per round, and on n = 4 to 9 units it has few distinct
    resamples to draw from.
    """
    from pipeline.studies.adaptive.selection import t_quantiles

    dof = np.maximum(n - 1.0, 1.0)
    a = level / 5.0 if kind == "t2" else level
    t = t_quantiles(np.full(np.shape(n), a), dof)
    hw = t * sd / np.sqrt(n)
    lo_t, up_t = mean - hw, mean + hw
    if kind in ("t", "t2"):
        return lo_t, up_t
    lo_h = mean - sd * _hall_inverse(t, skew, n)
    up_h = mean - sd * _hall_inverse(-t, skew, n)
    if kind == "hall":
        return lo_h, up_h
    if kind == "hall+":
        return np.minimum(lo_t, lo_h), np.maximum(up_t, up_h)
    raise ValueError(f"kind must be one of {', '.join(KINDS)}; got {kind!r}")


KINDS = ("t", "hall", "hall+", "t2")


def wilson_half_width(k, b: int) -> np.ndarray:
    """The half-width of the 95% Wilson interval of a share k / b."""
    p = np.asarray(k, dtype=np.float64) / b
    z2 = Z95**2
    return Z95 / (1.0 + z2 / b) * np.sqrt(p * (1.0 - p) / b + z2 / (4.0 * b * b))


def wilson_low(k, b: int) -> np.ndarray:
    """The lower end of the 95% Wilson interval of a share k / b."""
    p = np.asarray(k, dtype=np.float64) / b
    z2 = Z95**2
    centre = (p + z2 / (2.0 * b)) / (1.0 + z2 / b)
    return centre - wilson_half_width(k, b)


def top_pairs(dense: dict, net: str, top: int = TOP):
    """The best feasible design by dense J and the ``top`` - 1 next feasible ones (rows of
    the set), and the ``top`` designs of dense E{pi_elec} nearest c_elec."""
    J, E, c = dense[f"{net}_J"], dense[f"{net}_E"], dense["c_elec"]
    feasible = np.flatnonzero(E <= c)
    order = feasible[np.argsort(-J[feasible], kind="stable")][:top]
    elec = np.argsort(np.abs(E - c), kind="stable")[:top]
    return int(order[0]), order[1:], elec


def _series(dense: dict, net: str, top: int = TOP):
    """The bench's series, (K, R) each with OK flags and their dense truths: the paired
    differences x_rival - x_best of the top pairs, and the E{pi_elec} units of the
    designs nearest c_elec."""
    best, rivals, elec = top_pairs(dense, net, top)
    imp, el, ok = dense[f"{net}_imp"], dense[f"{net}_elec"], dense[f"{net}_count"] > 0
    d = imp[rivals] - imp[best][None, :]
    d_ok = ok[rivals] & ok[best][None, :]
    return {
        "pair": (d, d_ok, _moments(d, d_ok)[1], rivals, best),
        "elec": (el[elec], ok[elec], _moments(el[elec], ok[elec])[1], elec, None),
    }


def miss_rate_table(
    dense: dict,
    net: str,
    ns=None,
    boot: int = 2000,
    levels=LEVELS,
    kinds=KINDS,
    top: int = TOP,
    seed: int = 0,
) -> list[dict]:
    """The miss rates of one-sided bounds on ``boot`` bootstrap replications of n of the
    set's units (``net``: ``screen`` or ``select``) for each n of ``ns``: the same resampled
    replicates at every design, and the same replications for every kind and level, so that
    kinds differ by their bounds, not by their samples.  A row per (what, n, kind, level):
    ``what`` ``pair`` (J_rival - J_best: the upper bound below the truth, the lower above
    it) or ``elec`` (E{pi_elec} of a design near c_elec); ``misses`` (K, 2) counts (lower,
    upper) over the K pairs or designs; ``worst`` and ``median`` of the 2K shares, each
    with ``*_hw`` its 95% Wilson half-width and ``*_low`` its lower end."""
    ns = ns or (SELECT_NS if net == "select" else SCREEN_NS)
    series = _series(dense, net, top)
    R = dense[f"{net}_imp"].shape[1]
    rows = []
    for n in ns:
        rng = np.random.default_rng([seed, n])
        misses = {}
        for start in range(0, boot, BOOT_CHUNK):  # in chunks: memory stays ~K x chunk x n
            idx = rng.integers(0, R, size=(min(BOOT_CHUNK, boot - start), n))
            for what, (x, ok, truth, _, _) in series.items():
                stats = _moments(x[:, idx], ok[:, idx])  # (K, chunk) each
                for kind in kinds:
                    for level in levels:
                        lo, up = bounds(kind, *stats, level)
                        miss = np.stack(
                            [(lo > truth[:, None]).sum(axis=1), (up < truth[:, None]).sum(axis=1)],
                            axis=1,
                        )
                        key = (what, kind, level)
                        misses[key] = misses.get(key, 0) + miss
        for (what, kind, level), miss in misses.items():
            flat = miss.ravel()
            worst = int(flat.max())
            median = float(np.median(flat))
            rows.append(
                {
                    "net": net,
                    "what": what,
                    "n": n,
                    "kind": kind,
                    "level": level,
                    "misses": miss,
                    "boot": boot,
                    "worst": worst / boot,
                    "worst_hw": float(wilson_half_width(worst, boot)),
                    "worst_low": float(wilson_low(worst, boot)),
                    "median": median / boot,
                    "median_hw": float(wilson_half_width(median, boot)),
                }
            )
    return rows


def shape_table(dense: dict, net: str, top: int = TOP) -> list[dict]:
    """The skewness and excess kurtosis of every series of the bench over all R units
    (the paired differences of the top pairs, the E{pi_elec} units near c_elec), with its
    truth and the standard deviation of one unit."""
    from scipy.stats import kurtosis, skew

    rows = []
    designs = dense[f"{net}_designs"]
    for what, (x, ok, truth, which, best) in _series(dense, net, top).items():
        for i, row in enumerate(which):
            v = x[i][ok[i]]
            rows.append(
                {
                    "net": net,
                    "what": what,
                    "design": tuple(designs[row]),
                    "best": None if best is None else tuple(designs[best]),
                    "truth": float(truth[i]),
                    "sd": float(np.std(v, ddof=1)),
                    "skew": float(skew(v, bias=False)),
                    "kurtosis": float(kurtosis(v, bias=False)),
                    "units": int(v.size),
                }
            )
    return rows


def print_miss_rates(case: str, rows: list[dict]) -> None:
    """A block per (net, what): a line per (n, kind), the worst and median miss rate (with
    their 95% Wilson half-widths) at each level; ``!`` marks a worst rate whose Wilson
    interval lies above its nominal level."""
    by = {}
    for r in rows:
        by.setdefault((r["net"], r["what"]), []).append(r)
    for (net, what), block in by.items():
        points = SELECT_POINTS if net == "select" else SCREEN_POINTS
        label = "J_rival - J_best" if what == "pair" else "E{pi_elec} near c_elec"
        k = block[0]["misses"].shape[0]
        print(
            f"\n{case}, {net} ({points}-point nets), {label}: {k} "
            f"{'pairs' if what == 'pair' else 'designs'} x 2 directions, "
            f"{block[0]['boot']} replications"
        )
        levels = tuple(dict.fromkeys(r["level"] for r in block))
        head = "".join(f"{f'worst @{a:g}':>17}{f'median @{a:g}':>17}" for a in levels)
        print(f"{'n':>4} {'kind':<6}{head}")
        cells: dict[tuple[int, str], dict[float, dict]] = {}
        for r in block:
            cells.setdefault((r["n"], r["kind"]), {})[r["level"]] = r
        for (n, kind), at in cells.items():
            line = f"{n:>4} {kind:<6}"
            for a in levels:
                r = at[a]
                flag = "!" if r["worst_low"] > a else " "
                line += f"{r['worst']:>9.4f}±{r['worst_hw']:.4f}{flag}"
                line += f"{r['median']:>10.4f}±{r['median_hw']:.4f}"
            print(line)


def print_shapes(case: str, rows: list[dict]) -> None:
    """The skewness table: a line per series."""
    print(f"\n{case}: the shape of the units over all R (skewness, excess kurtosis)")
    print(
        f"{'net':<7}{'what':<6}{'design':>18}{'truth (W)':>12}{'sd unit':>10}"
        f"{'skew':>8}{'ex. kurt':>10}{'units':>7}"
    )
    for r in rows:
        d = f"({r['design'][0]:g}, {r['design'][1]:g})"
        truth = f"{r['truth']:+.3f}" if r["what"] == "pair" else f"{r['truth']:.4f}"
        print(
            f"{r['net']:<7}{r['what']:<6}{d:>18}{truth:>12}{r['sd']:>10.3f}"
            f"{r['skew']:>8.2f}{r['kurtosis']:>10.2f}{r['units']:>7}"
        )


# --- the screening's floor ------------------------------------------------------------------


def screening_floor(dense: dict, alpha: float, delta: float, min_units: int = 2) -> dict:
    """The runs an oracle needs to decide every grid design of the screen set in one look:
    it knows the best feasible design b and each design's true paired standard deviation
    sigma_i (of its units less b's, over all R), and takes the fewest units n_i >= ``min_units``
    with z sigma_i / sqrt(n_i) <= delta + (J_b - J_i), z the normal quantile at ``alpha``
    over the grid's designs (the screening's share, weighed alike, one look, no t factor).
    b takes as many as its most demanding rival.  No procedure that decides each design on
    estimated bounds at that level, in looks, can need fewer; it is the floor of the
    screening alone."""
    from scipy import stats

    imp, ok = dense["screen_imp"], dense["screen_count"] > 0
    J, E = dense["screen_J"], dense["screen_E"]
    best = int(np.argmax(np.where(E <= dense["c_elec"], J, -np.inf)))
    d = np.where(ok & ok[best], imp - imp[best], np.nan)
    sd = np.nanstd(d, axis=1, ddof=1)
    z = float(stats.norm.isf(alpha / len(J)))
    gap = np.maximum(J[best] - J, 0.0)
    n = np.maximum(min_units, np.ceil((z * np.nan_to_num(sd) / (delta + gap)) ** 2))
    n[best] = np.max(np.delete(n, best))
    return {"designs": len(J), "z": z, "units": int(n.sum()), "runs": int(n.sum()) * SCREEN_POINTS}


def print_floors(rows: list[dict]) -> None:
    print(
        "\nthe screening's floor: the runs a one-look oracle that knows the paired standard "
        "deviations needs to decide every grid design at the screening's level (2-point nets)"
    )
    print(f"{'case':8s} {'designs':>8s} {'alpha':>8s} {'z':>6s} {'runs':>8s}")
    for r in rows:
        print(f"{r['case']:8s} {r['designs']:8d} {r['alpha']:8.4f} {r['z']:6.2f} {r['runs']:8d}")


# --- the small extract -----------------------------------------------------------------------


def _block(index: int, size: int, total: int) -> range:
    """``size`` consecutive grid indices around ``index``, inside 0 .. total - 1."""
    start = min(max(index - (size - 1) // 2, 0), total - size)
    return range(start, start + size)


def export_small(path: Path, dense_by_case: dict[str, dict], workers=2, batch=4096) -> int:
    """Write the tests' extract of the dense data, a compressed .npz; return its bytes.

    Per case c (``cases``, in order), around its screen optimum (the best dense J with
    E{pi_elec} <= c_elec among the grid's designs, ``c.optimum`` its (k_h1/m_h, g)):

    * ``c.screen_stiffness`` (5,), ``c.screen_gap`` (6,), float64: a 5 x 6 block of grid
      values (the optimum's, and its neighbours, inside the grid);
    * ``c.screen_imp``, ``c.screen_elec``, float32 (5, 6, R): the units of the 2-point
      nets of the study's stream at those designs, each replicate's mean pi_imp and
      pi_elec (W) over its OK points (NaN with none); ``c.screen_ok``, uint8 (5, 6, R), its
      count of OK points; all R (256) replicates;
    * ``c.select_stiffness`` (9,), ``c.select_gap`` (11,), float64: the block at half the
      grid's spacing (the block's grid values and their midpoints);
    * ``c.select_imp``, ``c.select_elec``, float32, and ``c.select_ok``, uint8, (9, 11, R):
      the units of the 16-point nets of ``SELECT_STREAM`` there, all R (64) replicates;
    * ``c.laws``: the case's laws, as JSON [[field, law, cov], ...].

    And for all: ``cases``, ``seed``, ``c_elec`` (W), ``points`` ([2, 16]: screen,
    select), ``streams`` ([-1, SELECT_STREAM]: -1 is the study's own stream), ``solver``
    (its code version) and ``spec`` (the solver's settings, JSON).  Common random numbers:
    replicate r is the same net at every design of a set, so paired differences are
    formed replicate by replicate."""
    import solver
    from pipeline.sampling import SELECT_STREAM

    cfg = config()
    ks, gs = axes()
    out: dict[str, np.ndarray] = {}
    for case, dense in dense_by_case.items():
        J, E = dense["screen_J"], dense["screen_E"]
        best = int(np.argmax(np.where(E <= dense["c_elec"], J, -np.inf)))
        bu, bv = dense["screen_lattice"][best] // 2
        ku = _block(int(bu), 5, (len(ks) + 1) // 2)
        gv = _block(int(bv), 6, (len(gs) + 1) // 2)
        rows = {tuple(p): i for i, p in enumerate(dense["screen_lattice"])}
        at = np.array([[rows[(2 * u, 2 * v)] for v in gv] for u in ku])
        out[f"{case}.optimum"] = dense["screen_designs"][best]
        out[f"{case}.laws"] = np.asarray(
            json.dumps([[f, w.law, w.cov] for f, w in cfg.sweep.selected_cases()[case].laws])
        )
        out[f"{case}.screen_stiffness"] = ks[2 * np.asarray(ku)]
        out[f"{case}.screen_gap"] = gs[2 * np.asarray(gv)]
        out[f"{case}.screen_imp"] = dense["screen_imp"][at].astype(np.float32)
        out[f"{case}.screen_elec"] = dense["screen_elec"][at].astype(np.float32)
        out[f"{case}.screen_ok"] = dense["screen_count"][at].astype(np.uint8)
        uu = range(2 * ku.start, 2 * (ku.stop - 1) + 1)
        vv = range(2 * gv.start, 2 * (gv.stop - 1) + 1)
        want = [(u, v) for u in uu for v in vv]
        have = {tuple(p): i for i, p in enumerate(dense["select_lattice"])}
        missing = [p for p in want if p not in have]
        imp, elec, count = dense["select_imp"], dense["select_elec"], dense["select_count"]
        if missing:  # designs of the block the selection stage cannot see: their own set
            r = imp.shape[1]
            extra = dense_set(case, missing, SELECT_POINTS, r, SELECT_STREAM, workers, batch)
            e_imp, e_elec, e_count = units_of(extra["imp"], extra["elec"], extra["status"])
            base = len(have)
            have.update({p: base + i for i, p in enumerate(missing)})
            imp, elec = np.concatenate([imp, e_imp]), np.concatenate([elec, e_elec])
            count = np.concatenate([count, e_count])
        at = np.array([[have[(u, v)] for v in vv] for u in uu])
        out[f"{case}.select_stiffness"] = ks[np.asarray(uu)]
        out[f"{case}.select_gap"] = gs[np.asarray(vv)]
        out[f"{case}.select_imp"] = imp[at].astype(np.float32)
        out[f"{case}.select_elec"] = elec[at].astype(np.float32)
        out[f"{case}.select_ok"] = count[at].astype(np.uint8)
    out["cases"] = np.asarray(list(dense_by_case))
    out["seed"] = np.asarray(cfg.sweep.seed)
    out["c_elec"] = np.asarray(cfg.sweep.c_elec)
    out["points"] = np.asarray([SCREEN_POINTS, SELECT_POINTS])
    out["streams"] = np.asarray([-1, SELECT_STREAM], dtype=np.int64)
    out["solver"] = np.asarray(solver.code_version())
    out["spec"] = np.asarray(json.dumps(cfg.spec.as_dict()))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **out)
    return path.stat().st_size


# --- replay ----------------------------------------------------------------------------------


def _stage_of(d: dict, net: str):
    from pipeline.studies.adaptive.replay import DenseStage

    designs = {(int(u), int(v)): i for i, (u, v) in enumerate(d[f"{net}_lattice"])}
    return DenseStage(designs, d[f"{net}_imp"], d[f"{net}_elec"], d[f"{net}_count"] > 0)


def _merge(stage, more, lattice):
    """A stage's dense set with more designs' units."""
    from pipeline.studies.adaptive.replay import DenseStage

    designs = dict(stage.designs)
    for i, (u, v) in enumerate(lattice):
        designs[(int(u), int(v))] = len(stage.imp) + i
    old = (stage.imp, stage.elec, stage.ok)
    cat = [np.concatenate([a, b]) for a, b in zip(old, more, strict=True)]
    return DenseStage(designs, *cat)


def replay_case(
    case: str, d: dict, replays: int, workers: int, batch: int, say=print, overrides=()
) -> dict:
    """The main job's procedure (``procedure.make_procedure`` of the default configuration,
    the case alone) replayed ``replays`` times on resamples of the case's dense units
    (``pipeline.studies.adaptive.replay``): the screening on the screen set, the selection
    on the select set.  A design the selection asks for that the select set lacks is
    computed (16-point nets of the selection's stream, cached like the others) and the
    replays run again, so that every replay is judged.  The truth of each design is its
    dense mean; the answer is within delta when its dense J is at least the best feasible
    dense J less delta."""
    from pipeline.sampling import SELECT_STREAM
    from pipeline.studies.adaptive import procedure as adaptive
    from pipeline.studies.adaptive.replay import NotInDenseSet, replay, truth_table

    cfg = config(f"sweep.select=[{case}]", *overrides)
    study = adaptive.make_procedure(cfg.sweep)
    nets = (cfg.sweep.screen_sampler.points, cfg.sweep.sampler.points, cfg.sweep.seed)
    if nets != (SCREEN_POINTS, SELECT_POINTS, config().sweep.seed):
        raise SystemExit(
            "--set: the dense sets hold 2-point and 16-point nets of the main job's seed; "
            "sweep.screen_points, sweep.points and sweep.seed cannot change"
        )
    names = [st.name for st in study.stages]
    if names != ["screen", "select"] or study.lattice.levels != 1:
        raise SystemExit(f"the replay knows the screen-then-select procedure; got {names}")
    screen, select = _stage_of(d, "screen"), _stage_of(d, "select")
    done: dict[int, object] = {}
    todo = list(range(replays))
    for _ in range(12):  # each pass finds the first design each replay lacked
        missing = set()
        for seed in todo:
            try:
                done[seed] = replay(study, (screen, select), seed, strict=True)
            except NotInDenseSet as exc:
                missing.add(tuple(exc.args[0][:2]))
        todo = [seed for seed in todo if seed not in done]
        if not missing:
            break
        # the design and the lattice around it: what a selection around it will ask for
        around = {
            (u + a, v + b)
            for u, v in missing
            for a in (-1, 0, 1)
            for b in (-1, 0, 1)
            if study.lattice.stiffness.inside(u + a) and study.lattice.gap.inside(v + b)
        }
        lat = np.asarray(sorted(around - set(select.designs)), dtype=np.int64)
        say(f"{case}: {len(lat)} designs the select set lacked: computing them")
        extra = dense_set(
            case, lat, SELECT_POINTS, select.replicates, SELECT_STREAM, workers, batch, say
        )
        imp, elec, count = units_of(extra["imp"], extra["elec"], extra["status"])
        select = _merge(select, (imp, elec, count > 0), lat)
    outcomes = [done[seed] for seed in sorted(done)]
    truth = truth_table((screen, select))  # the selection's units where it has the design
    rule = study.rules[case]
    ok_e = rule.c_elec - rule.elec_tolerance
    best = max(j for j, e in truth.values() if e <= ok_e)
    runs = np.array([o.runs for o in outcomes])
    good = np.array(
        [
            o.design is not None
            and truth[o.design][0] >= best - rule.indifference
            and truth[o.design][1] <= rule.c_elec + rule.elec_tolerance
            for o in outcomes
        ]
    )
    k = int(good.sum())
    return {
        "case": case,
        "replays": len(outcomes),
        "runs_median": float(np.median(runs)),
        "runs_p90": float(np.percentile(runs, 90)),
        "within": k / len(outcomes),
        "within_low": float(wilson_low(k, len(outcomes))),
        "certified": float(np.mean([o.outcome == "certified" for o in outcomes])),
        "missing": len(todo),  # replays still asking for a design the sets lack
    }


def print_replays(rows: list[dict]) -> None:
    print(
        "\nthe procedure replayed on the dense data (median and p90 runs; the share of answers "
        "within delta of the dense best feasible design, with its 95% Wilson lower end)"
    )
    head = ("replays", "median", "p90", "within", "low", "certified")
    print(f"{'case':8s} " + " ".join(f"{h:>9s}" for h in head))
    for r in rows:
        print(
            f"{r['case']:8s} {r['replays']:9d} {r['runs_median']:9.0f} {r['runs_p90']:9.0f} "
            f"{r['within']:9.3f} {r['within_low']:9.3f} {r['certified']:9.3f}"
        )


# --- main ------------------------------------------------------------------------------------


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default=None, help="comma-separated (default: the main job's)")
    ap.add_argument("--replicates-screen", type=int, default=256, help="2-point nets per design")
    ap.add_argument("--replicates-select", type=int, default=64, help="16-point nets per design")
    ap.add_argument("--boot", type=int, default=2000, help="bootstrap replications per n")
    ap.add_argument(
        "--levels", default="0.05,0.01", help="nominal one-sided levels, comma-separated"
    )
    ap.add_argument("--only-dense", action="store_true", help="compute or read the data only")
    ap.add_argument("--replays", type=int, default=200, help="replays of the procedure per case")
    ap.add_argument("--no-bounds", action="store_true", help="the replays only, no miss rates")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an override of the replayed procedure (sweep.looks=5, say); repeatable",
    )
    ap.add_argument("--workers", type=int, default=2, help="processes that run the solver")
    ap.add_argument("--batch", type=int, default=4096, help="runs per task, about")
    ap.add_argument(
        "--export-small",
        type=Path,
        default=None,
        metavar="PATH",
        help="write the tests' extract (kh1_04, and ki_ci if it fits in 200 kB) to PATH",
    )
    args = ap.parse_args()
    cases = tuple(args.cases.split(",")) if args.cases else uncertain_cases()
    levels = tuple(float(a) for a in args.levels.split(","))
    unknown = [c for c in cases if c not in uncertain_cases()]
    if unknown:
        ap.error(f"--cases: {', '.join(unknown)} not among {', '.join(uncertain_cases())}")
    import solver

    cfg = config()
    print(
        f"cases {', '.join(cases)}; seed {cfg.sweep.seed}; solver {cfg.spec.method}, "
        f"T = {cfg.spec.T:g} s, rtol {cfg.spec.option('rtol'):g}; code {solver.code_version()}"
    )
    dense = {}
    for case in cases:
        t0 = time.perf_counter()
        dense[case] = dense_case(
            case, args.replicates_screen, args.replicates_select, args.workers, args.batch
        )
        d = dense[case]
        print(
            f"{case}: dense data in {time.perf_counter() - t0:.1f} s; select set "
            f"{len(d['select_lattice'])} designs; caches {d['screen_cache']}, {d['select_cache']}"
        )
    if not args.only_dense:
        rows = []
        for case in cases:
            t0 = time.perf_counter()
            rows.append(
                replay_case(
                    case, dense[case], args.replays, args.workers, args.batch, overrides=args.set
                )
            )
            print(f"({case}: {args.replays} replays in {time.perf_counter() - t0:.1f} s)")
        print_replays(rows)
        study = config().sweep
        share = (1 - study.pcs) * study.alpha_split["screen"] * (1 - study.feasible_share)
        floors = []
        for case in cases:
            for alpha in (share, 1 - study.pcs):  # the screening's share; all of alpha
                f = screening_floor(dense[case], alpha, study.indifference)
                floors.append({"case": case, "alpha": alpha, **f})
        print_floors(floors)
    if not args.only_dense and not args.no_bounds:
        for case in cases:
            d = dense[case]
            for net in ("screen", "select"):
                best, rivals, _ = top_pairs(d, net)
                designs = d[f"{net}_designs"]
                print(
                    f"\n{case}, {net}: best ({designs[best][0]:g}, {designs[best][1]:g}), "
                    f"J {d[f'{net}_J'][best]:.1f} W, E{{pi_elec}} {d[f'{net}_E'][best]:.3f} W"
                )
            shapes = shape_table(d, "screen") + shape_table(d, "select")
            print_shapes(case, shapes)
            t0 = time.perf_counter()
            rows = [
                r
                for net in ("screen", "select")
                for r in miss_rate_table(d, net, boot=args.boot, levels=levels)
            ]
            print_miss_rates(case, rows)
            print(f"({case}: bounds in {time.perf_counter() - t0:.1f} s)")
    if args.export_small is not None:
        export = {c: dense[c] for c in ("kh1_04", "ki_ci") if c in dense}
        size = export_small(args.export_small, export, args.workers, args.batch)
        if size > 200_000 and len(export) > 1:
            export = {"kh1_04": export["kh1_04"]}
            size = export_small(args.export_small, export, args.workers, args.batch)
        print(f"extract: {args.export_small} ({', '.join(export)}), {size / 1e3:.1f} kB")


if __name__ == "__main__":
    main()
