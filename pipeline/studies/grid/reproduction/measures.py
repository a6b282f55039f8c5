"""The reproduction's measurements: every number and claim the paper publishes, under each
model variant, and for each the variant closest to the paper with the rest of the
difference measured (the study, ``study``, runs the studies and calls this).

Plain xarray and numpy on finished cubes.  The measurements are typed records
(``Reproduction``: per variant a ``VariantMeasures`` of its ``SensitivityMeasures`` and
per case ``CaseMeasures``, and the ``RK4Measures``); ``analyse`` returns one, written as
``reproduction.json`` beside the stores, where the grid report finds it (``find``).
``report`` renders ``reproduction.md``, its figures and the sentences that explain each
difference from it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ....analysis import (
    PAPER_C_ELEC,
    PAPER_OPTIMUM,
    PAPER_SENSITIVITY_MAX,
    bootstrap_argmax,
    open_cube,
    robust_optimum,
    robust_statistics,
    sensitivity_maximum,
)
from ....location import is_local
from ....meta import CubeMeta

SENS_DIMS = ("mass_ratio", "stiffness_ratio", "gap", "eccentricity")
RIDGE = 0.05  # a design is on the optimum's ridge when its J is within 5% of the optimum's
N_BOOT = 1000
JSON_NAME = "reproduction.json"
# the key of the sensitivity maximum's row in ``Reproduction.closest`` (each optimum's row
# is its case's name), as the JSON record holds it
MAXIMUM_ROW = "sensitivity"
NAN = float("nan")


# --- the records ----------------------------------------------------------------------------


@dataclass(frozen=True)
class AtPaper:
    """The sweep at the paper's point: its values, and the rank of its pi_imp."""

    pi_imp: float
    pi_elec: float
    rank: int  # 1: the largest of the sweep
    of: int  # runs that are OK


@dataclass(frozen=True)
class Plane:
    """Fig. 3's plane (m_c/m_h and Delta at the paper's): its top and its local maxima."""

    argmax: tuple[float, float]  # (k_h1/m_h, g)
    pi_imp: float
    n_local_maxima: int
    second_over_first: float | None  # the second-highest local maximum over the highest


@dataclass(frozen=True)
class Trend:
    """How a variable follows Delta along the grid's lines (Spearman's rho per line)."""

    increasing: float  # the share of lines that rise
    lines: int
    median_rho: float


@dataclass(frozen=True)
class SensitivityMeasures:
    max: dict[str, float]  # pi_imp, pi_elec and the four parameters at the sweep's maximum
    offset: dict[str, int]  # the maximum's grid steps from the paper's point, per parameter
    at_paper: AtPaper
    plane: Plane
    spread: dict[str, float]  # median relative spread of pi_imp along each parameter
    delta_trend: dict[str, Trend]  # pi_imp, pi_elec
    n_failed: int


@dataclass(frozen=True)
class CaseMeasures:
    """One case of the robust study beside the paper's optimum (``found``: an admissible
    design exists; the rest is then filled in)."""

    found: bool
    ours: tuple[float, float] | None = None  # (k_h1/m_h, g)
    J: float = NAN
    E_pi_elec: float = NAN
    paper_J: float = NAN  # the paper's design under this model
    paper_E_pi_elec: float = NAN
    paper_admissible: bool = False
    offset: tuple[int, int] = (0, 0)  # grid steps from the paper's design
    diff: float = NAN  # paired J(ours) - J(paper), W
    diff_se: float = 0.0
    n: int = 0  # the pairs
    random: bool = False
    paper_rank: int = 0
    n_admissible: int = 0
    ridge: int = 0  # designs within RIDGE of the optimum's J
    paper_on_ridge: bool = False
    p_ours: float = NAN  # bootstrap probability of being the argmax
    p_paper: float = NAN
    cov_rank_g: tuple[int, int] | None = None  # delta_Pi_imp's rank along its g-cut, of
    cov_rank_k: tuple[int, int] | None = None  # ... and along its k_h1/m_h-cut
    elec_rho_cut: float = NAN  # Spearman's rho of E{pi_elec} along the optimum's g-cut
    elec_increasing_in_g: float = NAN  # the share of g-cuts along which it rises
    elec_lines: int = 0


@dataclass(frozen=True)
class Sizes:
    sensitivity_runs: int
    cases: int
    samples: int
    grid: tuple[int, int]


@dataclass(frozen=True)
class Pair:
    """One value for each of a variant's two studies: its sensitivity sweep's and its robust
    study's (their stores' names or paths, their configurations' hashes)."""

    sensitivity: Any
    robust: Any

    @property
    def both(self) -> tuple[Any, Any]:
        return (self.sensitivity, self.robust)


@dataclass(frozen=True)
class VariantMeasures:
    """One variant's two cubes, measured."""

    sensitivity: SensitivityMeasures
    robust: dict[str, CaseMeasures]
    stores: Pair  # the stores' names
    hashes: Pair  # ... and their configurations' hashes
    code: str
    sizes: Sizes


@dataclass(frozen=True)
class RK4Sensitivity:
    at_paper: dict[str, dict[str, float]]  # event, rk4: pi_imp, pi_elec at the paper's point
    event: dict[str, Any]  # the slice's maximum (analysis.sensitivity_maximum)
    rk4: dict[str, Any]
    rel_pi_imp: float  # median relative difference of RK4 from the event method
    rel_pi_elec: float
    imp_count_ratio: float
    runs: int


@dataclass(frozen=True)
class RK4Robust:
    samples: int
    event: dict[str, CaseMeasures]
    rk4: dict[str, CaseMeasures]


@dataclass(frozen=True)
class RK4Measures:
    """The paper's RK4 scheme against the event method, under one variant."""

    variant: str
    sensitivity: RK4Sensitivity
    robust: RK4Robust


@dataclass(frozen=True)
class VariantInfo:
    name: str
    label: str
    overrides: tuple[str, ...]


@dataclass(frozen=True)
class Reproduction:
    """Every measurement of a reproduction: what ``reproduction.json`` holds."""

    variants: tuple[VariantInfo, ...]
    measured: dict[str, VariantMeasures]
    closest: dict[str, str]  # sensitivity, and each case: the variant closest to the paper
    rk4: RK4Measures | None

    @property
    def names(self) -> list[str]:
        return [v.name for v in self.variants]

    @property
    def labels(self) -> dict[str, str]:
        return {v.name: v.label for v in self.variants}

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=1, default=float)

    @classmethod
    def from_json(cls, text: str) -> Reproduction:
        """A reproduction from its JSON; ``ValueError`` if it is not one."""
        try:
            return _build(cls, json.loads(text))
        except (KeyError, TypeError, IndexError, AttributeError) as exc:
            raise ValueError(f"not a reproduction of this code: {exc!r}") from None


def _build(tp: Any, data: Any) -> Any:
    """A value of the annotated type ``tp`` from JSON data: records, dicts, tuples, an
    optional value, or the data itself."""
    if data is None:
        return None
    if dataclasses.is_dataclass(tp):
        hints = typing.get_type_hints(tp)
        return tp(**{f.name: _build(hints[f.name], data[f.name]) for f in dataclasses.fields(tp)})
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        return _build(next(a for a in args if a is not type(None)), data)
    if origin is dict:
        return {k: _build(args[1], v) for k, v in data.items()}
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_build(args[0], x) for x in data)
        return tuple(_build(a, x) for a, x in zip(args, data, strict=True))
    return data


def cube_hash(ds: xr.Dataset) -> str:
    """The hash of the configuration a cube records (its ``config_hash``)."""
    return CubeMeta.of(ds).config_hash


def _open(url: Path | str) -> xr.Dataset:
    return open_cube(str(url))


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


def sensitivity_measures(ds: xr.Dataset) -> SensitivityMeasures:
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
        trend[name] = Trend(
            float(np.mean(rho[np.isfinite(rho)] > 0)),
            int(np.isfinite(rho).sum()),
            float(np.nanmedian(rho)),
        )
    return SensitivityMeasures(
        max={"pi_imp": m["pi_imp"], "pi_elec": m["pi_elec"], **{d: m[d] for d in SENS_DIMS}},
        offset={d: m["index"][d] - ip[d] for d in SENS_DIMS},
        at_paper=AtPaper(at_imp, at_elec, int((imp > at_imp).sum()) + 1, int(good.sum())),
        plane=Plane(
            (float(ds["stiffness_ratio"][pk[0]]), float(ds["gap"][pk[1]])),
            float(plane[pk]),
            len(peaks),
            float(plane[peaks[1]] / plane[peaks[0]]) if len(peaks) > 1 else None,
        ),
        spread=spreads,
        delta_trend=trend,
        n_failed=m["n_failed"],
    )


# --- robust study ---------------------------------------------------------------------------


def _index(values: np.ndarray, x: float) -> int:
    return int(np.argmin(np.abs(np.asarray(values, dtype=float) - x)))


def robust_measures(ds: xr.Dataset, *, samples: int | None = None) -> dict[str, CaseMeasures]:
    """Per case: the optimum, the paper's design under this model, their paired difference
    in J with its standard error, the ridge of near-optimal designs, the bootstrap
    probability that each is the argmax (the Monte Carlo noise of the sample size), the rank
    of delta_Pi_imp along its cuts at the optimum (Fig. 12), and how E{Pi_elec} follows g
    (Figs. 10-11).  ``samples``: use only the first so many samples."""
    ds = ds[
        ["pi_imp", "pi_elec", "status"]
        + [c for c in ds.coords if str(c).startswith("cov_") and ds[c].dims == ("case",)]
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
            out[case] = CaseMeasures(False)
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
        out[case] = CaseMeasures(
            found=True,
            ours=(o.stiffness_ratio, o.gap),
            J=o.J,
            E_pi_elec=o.E_pi_elec,
            paper_J=float(j[pk, pg]),
            paper_E_pi_elec=float(e[pk, pg]),
            paper_admissible=bool(admissible[pk, pg]),
            offset=(ok_ - pk, og - pg),
            diff=float(np.mean(diff)) if n else NAN,
            diff_se=se,
            n=n,
            random=random,
            paper_rank=paper_rank,
            n_admissible=int(admissible.sum()),
            ridge=int(ridge.sum()),
            paper_on_ridge=bool(ridge[pk, pg]),
            p_ours=float(boot.sel(case=case).values[ok_, og]),
            p_paper=float(boot.sel(case=case).values[pk, pg]),
            cov_rank_g=_rank_in(cov[ok_, :], og) if random else None,
            cov_rank_k=_rank_in(cov[:, og], ok_) if random else None,
            elec_rho_cut=float(_spearman_lines(e[ok_ : ok_ + 1, :], axis=1)[0]),
            elec_increasing_in_g=float(np.mean(rho[np.isfinite(rho)] > 0)),
            elec_lines=int(np.isfinite(rho).sum()),
        )
    return out


# --- the RK4 comparison ---------------------------------------------------------------------


def rk4_measures(
    variant: str,
    event_sens: xr.Dataset,
    rk4_sens: xr.Dataset,
    event_robust: xr.Dataset,
    rk4_robust: xr.Dataset,
) -> RK4Measures:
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
    return RK4Measures(
        variant,
        RK4Sensitivity(
            at_paper=at,
            event=sensitivity_maximum(ev),
            rk4=sensitivity_maximum(rk),
            rel_pi_imp=rel("pi_imp"),
            rel_pi_elec=rel("pi_elec"),
            imp_count_ratio=float(
                (rk["n_imp"].where(both) / ev["n_imp"].where(both & (ev["n_imp"] > 0))).median()
            ),
            runs=int(both.sum()),
        ),
        RK4Robust(
            samples,
            robust_measures(event_robust, samples=samples),
            robust_measures(rk4_robust),
        ),
    )


# --- the whole reproduction -----------------------------------------------------------------


def _sens_distance(s: SensitivityMeasures) -> tuple[float, float]:
    p = PAPER_SENSITIVITY_MAX
    loc = float(sum(abs(v) for v in s.offset.values()))
    val = abs(math.log(max(s.max["pi_imp"], 1e-300) / p["pi_imp"])) + abs(
        math.log(max(s.max["pi_elec"], 1e-300) / p["pi_elec"])
    )
    return loc, val


def _robust_distance(r: CaseMeasures) -> tuple[float, float, float]:
    if not r.found:
        return (math.inf, math.inf, math.inf)
    dk, dg = r.offset
    return (max(abs(dk), abs(dg)), abs(dk) + abs(dg), abs(r.diff) / max(abs(r.J), 1e-300))


def closest(measured: Mapping[str, VariantMeasures], names: Sequence[str]) -> dict[str, str]:
    """For each published number, the variant closest to the paper: the sensitivity
    maximum by its grid distance (index steps summed over the four parameters), then by
    |log| of its two values' ratios to the paper's; an optimum by its grid distance
    (Chebyshev, then L1, in index steps), then by the paired difference relative to J."""
    out = {MAXIMUM_ROW: min(names, key=lambda n: _sens_distance(measured[n].sensitivity))}
    for case in PAPER_OPTIMUM:
        out[case] = min(names, key=lambda n: _robust_distance(measured[n].robust[case]))
    return out


def most_rows(near: Mapping[str, str], names: Sequence[str]) -> str:
    """The variant closest to the paper in the most rows (ties: the sensitivity row's)."""
    votes = {n: sum(1 for v in near.values() if v == n) for n in names}
    best = max(votes.values())
    first = near[MAXIMUM_ROW]
    return first if votes[first] == best else max(votes, key=votes.get)


def measure(stores: Mapping[str, Pair], names: Sequence[str]) -> dict[str, VariantMeasures]:
    """Every variant's measurements on its two cubes, once: the RK4 variant is chosen from
    them and the reproduction is written from them."""
    measured = {}
    for n in names:
        sens, rob = _open(stores[n].sensitivity), _open(stores[n].robust)
        measured[n] = VariantMeasures(
            sensitivity=sensitivity_measures(sens),
            robust=robust_measures(rob),
            stores=Pair(*(Path(p).name for p in stores[n].both)),
            hashes=Pair(cube_hash(sens), cube_hash(rob)),
            code=CubeMeta.of(rob).code,
            sizes=Sizes(
                int(sens["status"].size),
                int(rob.sizes["case"]),
                int(rob.sizes["sample"]),
                (int(rob.sizes["stiffness_ratio"]), int(rob.sizes["gap"])),
            ),
        )
    return measured


def choose_rk4_variant(measured: Mapping[str, VariantMeasures], names: Sequence[str]) -> str:
    """The variant the RK4 comparison runs under: ``most_rows`` of the event results."""
    return most_rows(closest(measured, names), names)


def analyse(
    measured: Mapping[str, VariantMeasures],
    stores: Mapping[str, Pair],
    variants: Sequence,
    rk4: tuple[str, Pair] | None,
) -> Reproduction:
    """Every measurement (``measure``'s, and the RK4 comparison's: ``rk4`` is the variant it
    ran under and its two stores)."""
    names = [v.name for v in variants]
    comparison = None
    if rk4 is not None:
        v, rk4_stores = rk4
        comparison = rk4_measures(
            v,
            _open(stores[v].sensitivity),
            _open(rk4_stores.sensitivity),
            _open(stores[v].robust),
            _open(rk4_stores.robust),
        )
    return Reproduction(
        tuple(VariantInfo(v.name, v.label, tuple(v.overrides)) for v in variants),
        dict(measured),
        closest(measured, names),
        comparison,
    )


def find(url: str) -> Reproduction | None:
    """The reproduction run beside the cube at ``url`` (``reproduction.json`` in its
    directory, made from this very cube or one of its variants' cubes, by this code), or
    None."""
    here = Path(url.rstrip("/"))
    cand = here.parent / JSON_NAME
    if not is_local(url) or not cand.is_file():
        return None
    try:
        found = Reproduction.from_json(cand.read_text())
        mine = cube_hash(_open(url))
    except (OSError, ValueError, KeyError):
        return None
    for m in found.measured.values():
        if mine in m.hashes.both:
            return found
    return None
