"""The reproduction's measurements: every number and claim the paper publishes, under each
model variant, and for each the variant closest to the paper with the rest of the
difference measured (``scripts/reproduce_paper.py`` runs the studies and calls this).

Plain xarray and numpy on finished cubes.  ``analyse`` returns plain data (also written as
``reproduction.json`` beside the stores, where the main report finds it);
``pipeline.report.reproduction`` renders ``reproduction.md``, its figures and the sentences
that explain each difference from it.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from .analysis import (
    PAPER_OPTIMUM,
    PAPER_SENSITIVITY_MAX,
    bootstrap_argmax,
    robust_optimum,
    robust_statistics,
    sensitivity_maximum,
)

SENS_DIMS = ("mass_ratio", "stiffness_ratio", "gap", "eccentricity")
PAPER_C_ELEC = 6.0  # W, section 7's bound
RIDGE = 0.05  # a design is on the optimum's ridge when its J is within 5% of the optimum's
N_BOOT = 1000
JSON_NAME = "reproduction.json"


def cube_hash(ds: xr.Dataset) -> str:
    """The hash of the configuration a cube records (``pipeline.config.config_hash``)."""
    rc = json.loads(ds.attrs["result_config"])
    return hashlib.sha256(json.dumps(rc, sort_keys=True, default=str).encode()).hexdigest()


def _open(url: Path | str) -> xr.Dataset:
    return xr.open_zarr(str(url), consolidated=None)


# --- rank statistics ------------------------------------------------------------------------


def _average_ranks(row: np.ndarray) -> np.ndarray:
    """Ranks from 0, ties given the mean of the ranks they span (as Spearman's rho needs:
    pi_imp is exactly 0 along every stretch without impacts)."""
    order = np.argsort(row, kind="stable")
    ranks = np.empty(len(row))
    sorted_row = row[order]
    start = 0
    for i in range(1, len(row) + 1):
        if i == len(row) or sorted_row[i] != sorted_row[start]:
            ranks[order[start:i]] = 0.5 * (start + i - 1)
            start = i
    return ranks


def _spearman_lines(x: np.ndarray, axis: int) -> np.ndarray:
    """Spearman's rank correlation of each line of ``x`` along ``axis`` with its index;
    NaN for a line with a missing value or no variation."""
    x = np.moveaxis(np.asarray(x, dtype=float), axis, -1)
    n = x.shape[-1]
    flat = x.reshape(-1, n)
    out = np.full(flat.shape[0], np.nan)
    usable = np.isfinite(flat).all(axis=1) & (np.ptp(np.nan_to_num(flat), axis=1) > 0)
    ranks = np.array([_average_ranks(r) for r in flat[usable]]).reshape(-1, n)
    idx = np.arange(n, dtype=float)
    rc = ranks - ranks.mean(axis=1, keepdims=True)
    ic = idx - idx.mean()
    out[usable] = (rc @ ic) / np.sqrt((rc * rc).sum(axis=1) * (ic @ ic))
    return out


def _local_maxima(a: np.ndarray) -> list[tuple[int, int]]:
    """Cells of a 2-D array larger than all their (up to 8) finite neighbours."""
    padded = np.pad(np.where(np.isfinite(a), a, -np.inf), 1, constant_values=-np.inf)
    found = []
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            c = padded[i + 1, j + 1]
            block = padded[i : i + 3, j : j + 3].copy()
            block[1, 1] = -np.inf
            if np.isfinite(c) and c > block.max():
                found.append((i, j))
    return found


def _rank_in(values: np.ndarray, i: int) -> tuple[int, int]:
    """(rank of values[i] from the smallest, 1-based; number of finite values)."""
    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    return int((v[finite] < v[i]).sum()) + 1, int(finite.sum())


# --- sensitivity ----------------------------------------------------------------------------


def sensitivity_measures(ds: xr.Dataset) -> dict[str, Any]:
    """The sweep's maximum, the paper's point under this model, and the claims of section 6:
    the Fig. 3 plane's maxima, the influence of each parameter (median relative spread of
    pi_imp along it over every line of the grid), and how pi_imp and pi_elec follow Delta."""
    ds = ds[["pi_imp", "pi_elec", "status"]].load()
    good = ds["status"] == 0
    imp = ds["pi_imp"].where(good).transpose(*SENS_DIMS)
    elec = ds["pi_elec"].where(good).transpose(*SENS_DIMS)
    m = sensitivity_maximum(ds)
    paper = {d: PAPER_SENSITIVITY_MAX[d] for d in SENS_DIMS}
    ip = {d: int(np.argmin(np.abs(ds[d].values - paper[d]))) for d in SENS_DIMS}
    at_imp = float(imp.isel(ip))
    at_elec = float(elec.isel(ip))
    plane = imp.isel(mass_ratio=ip["mass_ratio"], eccentricity=ip["eccentricity"]).values
    peaks = sorted(_local_maxima(plane), key=lambda c: -plane[c])
    pk = np.unravel_index(int(np.nanargmax(plane)), plane.shape)
    spreads = {}
    for d in SENS_DIMS:
        hi, lo = imp.max(d), imp.min(d)
        spreads[d] = float(((hi - lo) / hi).where(hi > 0).median())
    axis = SENS_DIMS.index("eccentricity")
    trend = {}
    for name, x in (("pi_imp", imp), ("pi_elec", elec)):
        rho = _spearman_lines(x.values, axis)
        trend[name] = {
            "increasing": float(np.mean(rho[np.isfinite(rho)] > 0)),
            "lines": int(np.isfinite(rho).sum()),
            "median_rho": float(np.nanmedian(rho)),
        }
    return {
        "max": {"pi_imp": m["pi_imp"], "pi_elec": m["pi_elec"], **{d: m[d] for d in SENS_DIMS}},
        "offset": {d: m["index"][d] - ip[d] for d in SENS_DIMS},
        "at_paper": {
            "pi_imp": at_imp,
            "pi_elec": at_elec,
            "rank": int((imp > at_imp).sum()) + 1,
            "of": int(good.sum()),
        },
        "plane": {
            "argmax": [float(ds["stiffness_ratio"][pk[0]]), float(ds["gap"][pk[1]])],
            "pi_imp": float(plane[pk]),
            "n_local_maxima": len(peaks),
            "second_over_first": float(plane[peaks[1]] / plane[peaks[0]])
            if len(peaks) > 1
            else None,
        },
        "spread": spreads,
        "delta_trend": trend,
        "n_failed": m["n_failed"],
    }


# --- robust study ---------------------------------------------------------------------------


def _index(values: np.ndarray, x: float) -> int:
    return int(np.argmin(np.abs(np.asarray(values, dtype=float) - x)))


def robust_measures(ds: xr.Dataset, *, samples: int | None = None) -> dict[str, Any]:
    """Per case: the optimum, the paper's design under this model, their paired difference
    in J with its standard error, the ridge of near-optimal designs, the bootstrap
    probability that each is the argmax (the Monte Carlo noise of the sample size), the rank
    of delta_Pi_imp along its cuts at the optimum (Fig. 12), and how E{Pi_elec} follows g
    (Figs. 10-11).  ``samples``: use only the first so many samples."""
    ds = ds[
        ["pi_imp", "pi_elec", "status"]
        + [c for c in ("delta_ki", "delta_ci", "delta_kh1") if c in ds.coords]
    ].load()
    if samples is not None:
        ds = ds.isel(sample=slice(0, samples))
    st = robust_statistics(ds)
    opt = {o.case: o for o in robust_optimum(ds, PAPER_C_ELEC)}
    boot = bootstrap_argmax(ds, PAPER_C_ELEC, n_boot=N_BOOT)
    ks, gs = ds["stiffness_ratio"].values, ds["gap"].values
    out = {}
    for case, o in opt.items():
        s = st.sel(case=case)
        j = s["J"].values
        e = s["E_pi_elec"].values
        admissible = (e <= PAPER_C_ELEC) & (s["n_ok"].values > 0)
        pk, pg = _index(ks, PAPER_OPTIMUM[case][0]), _index(gs, PAPER_OPTIMUM[case][1])
        if not o.found:
            out[case] = {"found": False}
            continue
        ok_, og = _index(ks, o.stiffness_ratio), _index(gs, o.gap)
        sub = ds.sel(case=case)
        a = sub.isel(stiffness_ratio=ok_, gap=og)
        b = sub.isel(stiffness_ratio=pk, gap=pg)
        both = ((a["status"] == 0) & (b["status"] == 0)).values
        diff = (a["pi_imp"].values - b["pi_imp"].values)[both]
        n = len(diff)
        se = float(np.std(diff, ddof=1) / math.sqrt(n)) if n > 1 else 0.0
        ridge = admissible & (j >= (1.0 - RIDGE) * o.J)
        jr = np.where(admissible, j, -np.inf)
        paper_rank = int((jr > jr[pk, pg]).sum()) + 1
        cov = s["cov_pi_imp"].values
        random = n > 1
        rho = _spearman_lines(e, axis=1)
        out[case] = {
            "found": True,
            "ours": [o.stiffness_ratio, o.gap],
            "J": o.J,
            "E_pi_elec": o.E_pi_elec,
            "paper_J": float(j[pk, pg]),
            "paper_E_pi_elec": float(e[pk, pg]),
            "paper_admissible": bool(admissible[pk, pg]),
            "offset": [ok_ - pk, og - pg],
            "diff": float(np.mean(diff)) if n else float("nan"),
            "diff_se": se,
            "n": n,
            "random": random,
            "paper_rank": paper_rank,
            "n_admissible": int(admissible.sum()),
            "ridge": int(ridge.sum()),
            "paper_on_ridge": bool(ridge[pk, pg]),
            "p_ours": float(boot.sel(case=case).values[ok_, og]),
            "p_paper": float(boot.sel(case=case).values[pk, pg]),
            "cov_rank_g": _rank_in(cov[ok_, :], og) if random else None,
            "cov_rank_k": _rank_in(cov[:, og], ok_) if random else None,
            "elec_rho_cut": float(_spearman_lines(e[ok_ : ok_ + 1, :], axis=1)[0]),
            "elec_increasing_in_g": float(np.mean(rho[np.isfinite(rho)] > 0)),
            "elec_lines": int(np.isfinite(rho).sum()),
        }
    return out


# --- the RK4 comparison ---------------------------------------------------------------------


def rk4_measures(
    event_sens: xr.Dataset, rk4_sens: xr.Dataset, event_robust: xr.Dataset, rk4_robust: xr.Dataset
) -> dict[str, Any]:
    """The paper's RK4 scheme against the event method on the same runs: the sensitivity
    slice's maximum and the relative differences of pi_imp, pi_elec and the impact counts,
    and each case's optimum with the same samples."""
    sel = {d: rk4_sens[d].values for d in SENS_DIMS}
    ev = event_sens.sel(sel)[["pi_imp", "pi_elec", "n_imp", "status"]].load()
    rk = rk4_sens[["pi_imp", "pi_elec", "n_imp", "status"]].load()
    both = (ev["status"] == 0) & (rk["status"] == 0)

    def rel(name: str) -> float:
        a, b = ev[name].where(both), rk[name].where(both)
        r = np.abs(b - a) / np.abs(a).where(np.abs(a) > 0)
        return float(r.median())

    samples = rk4_robust.sizes["sample"]
    paper = {d: PAPER_SENSITIVITY_MAX[d] for d in SENS_DIMS}
    at = {
        name: {
            k: float(c[k].where(c["status"] == 0).sel(paper, method="nearest"))
            for k in ("pi_imp", "pi_elec")
        }
        for name, c in (("event", ev), ("rk4", rk))
    }
    return {
        "sensitivity": {
            "at_paper": at,
            "event": sensitivity_maximum(ev),
            "rk4": sensitivity_maximum(rk),
            "rel_pi_imp": rel("pi_imp"),
            "rel_pi_elec": rel("pi_elec"),
            "imp_count_ratio": float(
                (rk["n_imp"].where(both) / ev["n_imp"].where(both & (ev["n_imp"] > 0))).median()
            ),
            "runs": int(both.sum()),
        },
        "robust": {
            "samples": samples,
            "event": robust_measures(event_robust, samples=samples),
            "rk4": robust_measures(rk4_robust),
        },
    }


# --- the whole reproduction -----------------------------------------------------------------


def _sens_distance(s: Mapping[str, Any]) -> tuple[float, float]:
    p = PAPER_SENSITIVITY_MAX
    loc = float(sum(abs(v) for v in s["offset"].values()))
    val = abs(math.log(max(s["max"]["pi_imp"], 1e-300) / p["pi_imp"])) + abs(
        math.log(max(s["max"]["pi_elec"], 1e-300) / p["pi_elec"])
    )
    return loc, val


def _robust_distance(r: Mapping[str, Any]) -> tuple[float, float, float]:
    if not r.get("found"):
        return (math.inf, math.inf, math.inf)
    dk, dg = r["offset"]
    return (max(abs(dk), abs(dg)), abs(dk) + abs(dg), abs(r["diff"]) / max(abs(r["J"]), 1e-300))


def closest(measured: Mapping[str, Any], names: Sequence[str]) -> dict[str, str]:
    """For each published number, the variant closest to the paper: the sensitivity
    maximum by its grid distance (index steps summed over the four parameters), then by
    |log| of its two values' ratios to the paper's; an optimum by its grid distance
    (Chebyshev, then L1, in index steps), then by the paired difference relative to J."""
    out = {"sensitivity": min(names, key=lambda n: _sens_distance(measured[n]["sensitivity"]))}
    for case in PAPER_OPTIMUM:
        out[case] = min(names, key=lambda n: _robust_distance(measured[n]["robust"][case]))
    return out


def most_rows(near: Mapping[str, str], names: Sequence[str]) -> str:
    """The variant closest to the paper in the most rows (ties: the sensitivity row's)."""
    votes = {n: sum(1 for v in near.values() if v == n) for n in names}
    best = max(votes.values())
    return near["sensitivity"] if votes[near["sensitivity"]] == best else max(votes, key=votes.get)


def measure(stores: Mapping[str, Mapping[str, Path]], names: Sequence[str]) -> dict[str, Any]:
    """Every variant's measurements on its two cubes, once: the RK4 variant is chosen from
    them and the reproduction is written from them."""
    measured = {}
    for n in names:
        sens, rob = _open(stores[n]["sensitivity"]), _open(stores[n]["robust"])
        measured[n] = {
            "sensitivity": sensitivity_measures(sens),
            "robust": robust_measures(rob),
            "stores": {
                "sensitivity": Path(stores[n]["sensitivity"]).name,
                "robust": Path(stores[n]["robust"]).name,
            },
            "hashes": {"sensitivity": cube_hash(sens), "robust": cube_hash(rob)},
            "code": json.loads(rob.attrs["result_config"]).get("code", "?"),
            "sizes": {
                "sensitivity_runs": int(sens["status"].size),
                "cases": int(rob.sizes["case"]),
                "samples": int(rob.sizes["sample"]),
                "grid": [int(rob.sizes["stiffness_ratio"]), int(rob.sizes["gap"])],
            },
        }
    return measured


def choose_rk4_variant(measured: Mapping[str, Any], names: Sequence[str]) -> str:
    """The variant the RK4 comparison runs under: ``most_rows`` of the event results."""
    return most_rows(closest(measured, names), names)


def analyse(
    measured: Mapping[str, Any],
    stores: Mapping[str, Mapping[str, Path]],
    variants: Sequence,
    rk4: Mapping[str, Any] | None,
) -> dict[str, Any]:
    """Every measurement (``measure``'s, and the RK4 comparison's), as plain data."""
    names = [v.name for v in variants]
    found = {
        "variants": [
            {"name": v.name, "label": v.label, "overrides": list(v.overrides)} for v in variants
        ],
        "measured": measured,
        "closest": closest(measured, names),
        "rk4": None,
    }
    if rk4 is not None:
        v = rk4["variant"]
        found["rk4"] = {
            "variant": v,
            **rk4_measures(
                _open(stores[v]["sensitivity"]),
                _open(rk4["sensitivity"]),
                _open(stores[v]["robust"]),
                _open(rk4["robust"]),
            ),
        }
    return found


def find(url: str) -> dict[str, Any] | None:
    """The reproduction run beside the cube at ``url`` (``reproduction.json`` in its
    directory, made from this very cube or one of its variants' cubes), or None."""
    here = Path(url.rstrip("/"))
    cand = here.parent / JSON_NAME
    if "://" in url or not cand.is_file():
        return None
    try:
        found = json.loads(cand.read_text())
        mine = cube_hash(_open(url))
    except (OSError, ValueError, KeyError):
        return None
    for m in found.get("measured", {}).values():
        if mine in m.get("hashes", {}).values():
            return found
    return None
