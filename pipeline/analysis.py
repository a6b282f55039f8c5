"""Analysis of the cubes with xarray alone (no project import is needed to read them).

Runs whose status is not OK are excluded from every mean and counted, never dropped
silently.  A case without uncertainty (one computed sample per design) has no Monte Carlo
error: its standard error is 0.

The independent units of every statistic are the samples of a plain-Monte-Carlo cube and
the replicate means of an RQMC cube (its root attribute ``points_per_replicate`` says how
many samples a replicate holds; docs/MODEL.md section 7).  Means are means of the units,
standard errors their spread over the square root of their number, intervals Student-t with
one degree of freedom fewer than the units, and bootstraps resample units, jointly at every
design (common random numbers).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr

from .sampling import replicate_means
from .units import design as design_text

# The paper's bound on E{pi_elec} and its optima (docs/MODEL.md section 7), and its
# sensitivity maximum (section 8).
PAPER_C_ELEC = 6.0  # W
PAPER_OPTIMUM = {
    "deterministic": (1580.0, 0.011),
    "ki_ci": (957.0, 0.018),
    "all_01": (1950.0, 0.008),
    "kh1_04": (2360.0, 0.008),
}
PAPER_SENSITIVITY_MAX = {
    "pi_imp": 5690.0,
    "pi_elec": 3.93,
    "mass_ratio": 0.4,
    "stiffness_ratio": 1580.0,
    "gap": 0.011,
    "eccentricity": 0.013,
}
Z95 = 1.959963984540054  # two-sided 95% normal quantile


def paper_sensitivity_text(sep: str = ",") -> str:
    """The paper's sensitivity maximum, for tables and summaries."""
    p = PAPER_SENSITIVITY_MAX
    dims = ("mass_ratio", "stiffness_ratio", "gap", "eccentricity")
    where = ", ".join(f"{p[k]:g}" for k in dims)
    return f"{p['pi_imp']:{sep}.0f} W, {p['pi_elec']:g} W at ({where})"


NAN = float("nan")


@dataclass(frozen=True)
class Bound:
    """The bound on the electric power a design must meet: E{pi_elec} <= c_elec (``mean``)
    or P(pi_elec > c_elec) <= risk (``probability``, a chance constraint)."""

    c_elec: float  # W
    constraint: str = "mean"
    risk: float = 0.05

    @classmethod
    def of(cls, bound: Bound | float) -> Bound:
        """A number is the bound on the mean (W)."""
        return bound if isinstance(bound, Bound) else cls(float(bound))

    @classmethod
    def of_sweep(cls, sweep: Any) -> Bound:
        """The bound a study's configuration sets (its ``c_elec``, ``constraint``, ``risk``)."""
        return cls(sweep.c_elec, sweep.constraint, sweep.risk)

    @property
    def chance(self) -> bool:
        return self.constraint == "probability"

    @property
    def limit(self) -> float:
        """What the bounded statistic is held to: c_elec (W), or the risk."""
        return self.risk if self.chance else self.c_elec

    @property
    def statistic(self) -> str:
        """The bounded statistic's name in ``robust_statistics``."""
        return "P_elec" if self.chance else "E_pi_elec"

    def text(self, md: bool = False) -> str:
        """The bound as the console (or, ``md``, a report) writes it."""
        le = " ≤ " if md else " <= "
        if self.chance:
            return f"{self.quantity(md)}{le}{self.risk:g}"
        return f"{self.quantity(md)}{le}{self.c_elec:g} W"

    def quantity(self, md: bool = False) -> str:
        pi = "Π_elec" if md else "pi_elec"
        return f"P({pi} > {self.c_elec:g} W)" if self.chance else f"E{{{pi}}}"

    def unit(self) -> str:
        return "" if self.chance else " W"


@dataclass(frozen=True)
class Optimum:
    """The robust optimum of one case: the admissible argmax of J = E{pi_imp} (W) subject to
    E{pi_elec} <= c_elec, with its Monte Carlo errors and how well it is separated from the
    runner-up.  Without an admissible design, the design and its statistics are NaN."""

    case: str
    n_ok: int  # OK runs of the case
    n_failed: int  # runs whose status is not OK (left out of every mean)
    n_admissible: int  # designs with E{pi_elec} <= c_elec
    paper: tuple[float, float] | None  # the paper's optimum (k_h1/m_h, g)
    stiffness_ratio: float = NAN  # k_h1/m_h, rad^2/s^2
    gap: float = NAN  # m
    J: float = NAN  # W
    J_lo: float = NAN  # W, 95% Monte Carlo interval
    J_hi: float = NAN
    se_J: float = NAN
    E_pi_elec: float = NAN  # W
    se_E_pi_elec: float = NAN
    E_pi_elec_lo: float = NAN  # W, 95% Monte Carlo interval
    E_pi_elec_hi: float = NAN
    cov_pi_imp: float = NAN  # delta_pi_imp (paper Fig. 12)
    runner_up: tuple[float, float] | None = None
    gap_to_runner_up: float = NAN  # W
    se_over_gap: float = NAN
    paired_se_over_gap: float = NAN
    p_argmax: float = NAN  # bootstrap P(this design is the optimum)
    p_argmax_max: float = NAN  # the largest bootstrap P over the designs
    # the chance constraint: the share of the optimum's runs with pi_elec > c_elec, and its
    # 95% binomial (Clopper-Pearson) interval
    P_elec: float = NAN
    P_elec_lo: float = NAN
    P_elec_hi: float = NAN
    # does the bound bind?  The largest bounded statistic (E{pi_elec}, or P(pi_elec >
    # c_elec)) over the designs with OK runs and where, and whether the best J of all
    # designs breaks the bound (then the bound decides the answer)
    largest: float = NAN
    largest_at: tuple[float, float] | None = None
    binds: bool | None = None

    @property
    def found(self) -> bool:
        return bool(np.isfinite(self.J))

    def why_none(self, bound: Bound | float) -> str:
        """Why a case has no answer (empty if it has one)."""
        if self.found:
            return ""
        if self.n_ok == 0:
            return f"no answer: none of its {self.n_failed} runs ended OK"
        return f"no answer: no design has {Bound.of(bound).text()}"

    def margin(self, bound: Bound | float) -> tuple[float, float, float]:
        """The answer's margin to the bound (limit - statistic: >= 0 when met) and its 95%
        interval."""
        b = Bound.of(bound)
        if b.chance:
            value, lo, hi = self.P_elec, self.P_elec_lo, self.P_elec_hi
        else:
            value, lo, hi = self.E_pi_elec, self.E_pi_elec_lo, self.E_pi_elec_hi
        return b.limit - value, b.limit - hi, b.limit - lo

    def binding_text(self, bound: Bound | float, md: bool = False) -> str:
        """Whether the bound binds, in one sentence (``md``: as a report writes it)."""
        b = Bound.of(bound)
        if self.binds is None or self.largest_at is None:
            return f"{b.text(md)}: no design to say"
        k, g = self.largest_at
        largest = (
            f"the largest {b.quantity(md)} over the designs is {self.largest:.3g}{b.unit()} "
            f"at {design_text(k, g)}"
        )
        if self.binds:
            head = f"{b.text(md)} binds: the best J of all designs breaks it; {largest}"
        else:
            head = f"{b.text(md)} does not bind: the best J of all designs meets it; {largest}"
        if not self.found:
            return head
        m, lo, hi = self.margin(b)
        return f"{head}; the answer's margin {m:.3g}{b.unit()} [{lo:.3g}, {hi:.3g}]"


def open_cube(url: str, consolidated: bool | None = None, **kwargs: Any) -> xr.Dataset:
    """The cube at ``url``, the one way every reader opens it: through its consolidated
    metadata where it has them (a finished cube), file by file otherwise (a cube stopped
    partway), without xarray's warning about that fallback; ``consolidated=False`` reads
    file by file always (a cube being written)."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*consolidated metadata.*")
        return xr.open_zarr(url, consolidated=consolidated, **kwargs)


def ok(ds: xr.Dataset) -> xr.DataArray:
    return ds["status"] == 0


def points_per_unit(ds: xr.Dataset) -> int:
    """The samples of one independent unit: an RQMC replicate's points, or 1."""
    return int(ds.attrs.get("points_per_replicate", 1))


def unit_means(ds: xr.Dataset) -> xr.Dataset:
    """pi_imp, pi_elec and status over the independent units (the ``sample`` dimension
    then counts units): plain draws as they are; RQMC replicates as the mean of their OK
    points (``sampling.replicate_means``), with status 0 where a replicate has one, the
    largest status of its points where none is OK (-1: not run)."""
    ds = ds[["pi_imp", "pi_elec", "status"]]
    m = points_per_unit(ds)
    if m == 1:
        return ds
    units = ds.coarsen(sample=m, boundary="trim").max()  # its shape, coordinates, worst status
    dims = ds["pi_imp"].transpose(..., "sample").dims
    imp, elec, any_ok = replicate_means(
        *(ds[v].transpose(*dims).values for v in ("pi_imp", "pi_elec")),
        ok(ds).transpose(*dims).values,
        m,
    )
    for name, mean in (("pi_imp", imp), ("pi_elec", elec)):
        units[name] = xr.DataArray(np.where(any_ok, mean, np.nan), dims=dims).transpose(
            *ds[name].dims
        )
        units[name].attrs = ds[name].attrs
    good = xr.DataArray(any_ok, dims=dims).transpose(*ds["status"].dims)
    units["status"] = xr.where(good, 0, units["status"]).astype(ds["status"].dtype)
    return units


def t95(dof: xr.DataArray | np.ndarray | float):
    """The two-sided 95% Student-t quantile with ``dof`` degrees of freedom (NaN below 1)."""
    from scipy.special import stdtrit  # scipy.stats.t.ppf's own, without its 0.6 s import

    dof = np.asarray(dof, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.where(dof >= 1, stdtrit(np.maximum(dof, 1), 0.975), np.nan)


def exceedance(ds: xr.Dataset, c_elec: float) -> xr.Dataset:
    """Per case and design: P_elec, the share of OK runs with pi_elec > c_elec, and its
    two-sided 95% binomial (Clopper-Pearson) interval P_elec_lo, P_elec_hi (the value itself
    for a case without uncertainty).  With RQMC the runs of a replicate are not independent
    draws; their count is held to the binomial all the same (docs/MODEL.md section 8)."""
    from scipy.special import betainccinv, betaincinv  # scipy.stats.beta's ppf and isf

    good = ok(ds)
    n = good.sum("sample")
    k = ((ds["pi_elec"] > c_elec) & good).sum("sample")
    p = (k / n.where(n > 0)).astype(float)
    kv, nv = k.values.astype(float), n.values.astype(float)
    with np.errstate(invalid="ignore"):
        lo = np.where(kv > 0, betaincinv(kv, nv - kv + 1, 0.025), 0.0)
        hi = np.where(kv < nv, betainccinv(kv + 1, nv - kv, 0.025), 1.0)
    random = _is_random(ds)
    lo = xr.DataArray(lo, dims=k.dims, coords=k.coords).where(random, p).where(n > 0)
    hi = xr.DataArray(hi, dims=k.dims, coords=k.coords).where(random, p).where(n > 0)
    return xr.Dataset({"P_elec": p, "P_elec_lo": lo, "P_elec_hi": hi})


def robust_statistics(ds: xr.Dataset, c_elec: float | None = None) -> xr.Dataset:
    """Per case and design, over the OK samples: J = E{pi_imp}, E{pi_elec}, standard
    deviations, the coefficient of variation delta_pi_imp (paper Fig. 12), the Monte Carlo
    standard error and 95% interval of each mean, and the counts of OK and failed runs;
    with ``c_elec`` (W), P(pi_elec > c_elec) too (``exceedance``)."""
    ds = ds[["pi_imp", "pi_elec", "status"]].load()
    units = unit_means(ds)
    good, unit_ok = ok(ds), ok(units)
    n_ok, n_units = good.sum("sample"), unit_ok.sum("sample")
    random = _is_random(ds)
    out = {"n_ok": n_ok, "n_failed": (ds["status"] > 0).sum("sample"), "n_units": n_units}
    half = xr.DataArray(t95(n_units - 1), dims=n_units.dims, coords=n_units.coords)
    for name, key in (("pi_imp", "J"), ("pi_elec", "E_pi_elec")):
        x = units[name].where(unit_ok)
        mean = x.mean("sample")
        se = (_std(x, n_units) / np.sqrt(n_units)).where(random, 0.0)
        out[key] = mean
        out[f"std_{name}"] = _std(ds[name].where(good), n_ok).where(random, 0.0)
        out[f"se_{key}"] = se
        out[f"{key}_lo"] = mean - (half * se).where(se > 0, 0.0)
        out[f"{key}_hi"] = mean + (half * se).where(se > 0, 0.0)
    out["cov_pi_imp"] = out["std_pi_imp"] / out["J"]
    if c_elec is not None:
        out.update(exceedance(ds, c_elec).data_vars)
    return xr.Dataset(out)


def _is_random(ds: xr.Dataset) -> xr.DataArray:
    """True for cases with uncertainty: from their coefficients of variation when the cube
    has them, else from the number of samples computed."""
    covs = [ds[k] for k in ds.coords if str(k).startswith("cov_") and ds[k].dims == ("case",)]
    if covs:
        return sum(d > 0 for d in covs) > 0
    if "n_computed" in ds.coords:
        return ds["n_computed"] > 1
    return xr.DataArray(np.full(ds.sizes["case"], ds.sizes["sample"] > 1), dims="case")


def _std(x: xr.DataArray, n: xr.DataArray) -> xr.DataArray:
    """Sample standard deviation over ``sample``; NaN where fewer than two samples."""
    dev2 = ((x - x.mean("sample")) ** 2).sum("sample")
    return np.sqrt(dev2 / (n - 1).where(n > 1))


def _argmax2(j: np.ndarray) -> tuple[int, int] | None:
    if not np.isfinite(j).any():
        return None
    return tuple(int(i) for i in np.unravel_index(int(np.nanargmax(j)), j.shape))


def robust_optimum(
    ds: xr.Dataset, c_elec: Bound | float, *, n_boot: int = 1000, seed: int = 0
) -> list[Optimum]:
    """Per case: the argmax of J over the admissible designs (E{pi_elec} <= c_elec, or
    P(pi_elec > c_elec) <= risk: ``c_elec`` a number in W or a ``Bound``), its 95%
    interval, the runner-up, the standard error of J at the optimum relative to the gap to
    the runner-up, whether the bound binds, and the bootstrap probability that it is the
    argmax over ``n_boot`` resamples of the units (0: not computed, NaN)."""
    bound = Bound.of(c_elec)
    st = robust_statistics(ds, bound.c_elec)
    units = unit_means(ds)  # the paired differences' units, once for every case
    rows = []
    boot = bootstrap_argmax(ds, bound, n_boot=n_boot, seed=seed) if n_boot else None
    for case in st["case"].values:
        s = st.sel(case=case)
        bounded = s[bound.statistic]
        admissible = (bounded <= bound.limit) & (s["n_ok"] > 0)
        j = s["J"].where(admissible).values
        row: dict[str, Any] = {
            "case": str(case),
            "n_ok": int(s["n_ok"].sum()),
            "n_failed": int(s["n_failed"].sum()),
            "n_admissible": int(admissible.sum()),
            "paper": PAPER_OPTIMUM.get(str(case)),
        }
        every = _argmax2(s["J"].where(s["n_ok"] > 0).values)
        top = _argmax2(bounded.where(s["n_ok"] > 0).values)
        if every is not None and top is not None:
            row.update(
                largest=float(bounded.values[top]),
                largest_at=(float(s["stiffness_ratio"][top[0]]), float(s["gap"][top[1]])),
                binds=not bool(admissible.values[every]),
            )
        best = _argmax2(j)
        if best is None:
            rows.append(Optimum(**row))
            continue
        ik, ig = best
        pick = {"stiffness_ratio": ik, "gap": ig}
        at = s.isel(pick)
        row.update(
            stiffness_ratio=float(s["stiffness_ratio"][ik]),
            gap=float(s["gap"][ig]),
            **{
                k: float(at[k])
                for k in (
                    "J",
                    "J_lo",
                    "J_hi",
                    "se_J",
                    "E_pi_elec",
                    "se_E_pi_elec",
                    "E_pi_elec_lo",
                    "E_pi_elec_hi",
                    "cov_pi_imp",
                    "P_elec",
                    "P_elec_lo",
                    "P_elec_hi",
                )
            },
        )
        rest = j.copy()
        rest[ik, ig] = np.nan
        second = _argmax2(rest)
        if second is not None:
            gap_j = row["J"] - float(rest[second])
            paired = _paired_se(units, str(case), (ik, ig), second)
            row.update(
                runner_up=(float(s["stiffness_ratio"][second[0]]), float(s["gap"][second[1]])),
                gap_to_runner_up=gap_j,
                se_over_gap=row["se_J"] / gap_j if gap_j > 0 else np.inf,
                paired_se_over_gap=paired / gap_j if gap_j > 0 else np.inf,
            )
        if boot is not None:
            p = boot.sel(case=case)
            row.update(p_argmax=float(p.isel(pick)), p_argmax_max=float(p.max()))
        rows.append(Optimum(**row))
    return rows


def _paired_se(ds: xr.Dataset, case: str, a: tuple[int, int], b: tuple[int, int]) -> float:
    """Standard error of J(a) - J(b) from the per-unit differences.  With common random
    numbers the two designs share their samples, so this is what decides whether the
    samples tell them apart (the SE of J alone counts noise the two have in common)."""
    sub = ds.sel(case=case)
    pa = sub.isel(stiffness_ratio=a[0], gap=a[1])
    pb = sub.isel(stiffness_ratio=b[0], gap=b[1])
    both = ((pa["status"] == 0) & (pb["status"] == 0)).values
    diff = (pa["pi_imp"].values - pb["pi_imp"].values)[both]
    if len(diff) < 2:
        return 0.0
    return float(np.std(diff, ddof=1) / np.sqrt(len(diff)))


def bootstrap_argmax(
    ds: xr.Dataset, c_elec: Bound | float, *, n_boot: int = 1000, seed: int = 0
) -> xr.DataArray:
    """P(design is the admissible argmax of J) under resampling the units (samples, or
    RQMC replicates) with replacement, per case.  Unit s is resampled jointly at every
    design, which keeps the common-random-number coupling between designs.  Reproducible
    for a given seed."""
    import zlib

    bound = Bound.of(c_elec)
    ds = ds[["pi_imp", "pi_elec", "status"]].load()
    if bound.chance:  # the bounded mean is that of the exceedances
        ds = ds.assign(pi_elec=(ds["pi_elec"] > bound.c_elec).astype(float).where(ok(ds)))
    c_elec = bound.limit
    ds = unit_means(ds)
    good = ok(ds).values
    imp = np.where(good, ds["pi_imp"].values, 0.0)
    elec = np.where(good, ds["pi_elec"].values, 0.0)
    n_case, n_k, n_g, n_s = imp.shape
    prob = np.zeros((n_case, n_k, n_g))
    for c in range(n_case):
        # one stream per case, keyed by its name: a case's P(opt) does not depend on
        # which other cases the cube holds
        key = (zlib.crc32(str(ds["case"].values[c]).encode()),)
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
        computed = np.flatnonzero(good[c].any(axis=(0, 1)))
        if len(computed) == 0:
            continue
        # multinomial counts: weights of each computed sample in each replicate
        w = np.zeros((n_boot, n_s))
        picks = rng.integers(0, len(computed), size=(n_boot, len(computed)))
        for b in range(n_boot):
            np.add.at(w[b], computed[picks[b]], 1.0)
        cnt = good[c].reshape(-1, n_s).astype(float) @ w.T  # (designs, B)
        with np.errstate(invalid="ignore", divide="ignore"):
            j = imp[c].reshape(-1, n_s) @ w.T / cnt
            e = elec[c].reshape(-1, n_s) @ w.T / cnt
        j = np.where((e <= c_elec) & (cnt > 0), j, -np.inf)
        valid = np.isfinite(j).any(axis=0)
        winners = np.argmax(j, axis=0)[valid]
        counts = np.bincount(winners, minlength=n_k * n_g)
        prob[c] = (counts / max(1, valid.sum())).reshape(n_k, n_g)
    return xr.DataArray(
        prob,
        dims=("case", "stiffness_ratio", "gap"),
        coords={d: ds[d] for d in ("case", "stiffness_ratio", "gap")},
        name="p_argmax",
        attrs={"long_name": "bootstrap probability of being the optimum", "n_boot": n_boot},
    )


def sensitivity_maximum(ds: xr.Dataset) -> dict[str, Any]:
    """The largest pi_imp of the sensitivity cube, where it is, and the failure count."""
    imp = ds["pi_imp"].where(ok(ds)).compute()
    if not np.isfinite(imp.values).any():
        nan = {d: float("nan") for d in imp.dims}
        return {
            **nan,
            "index": None,
            "pi_imp": float("nan"),
            "pi_elec": float("nan"),
            "n_failed": int((ds["status"] > 0).sum()),
        }
    flat = int(np.nanargmax(imp.values))
    where = dict(zip(imp.dims, np.unravel_index(flat, imp.shape), strict=True))
    point = {d: float(ds[d].values[i]) for d, i in where.items()}
    return {
        **point,
        "index": {d: int(i) for d, i in where.items()},
        "pi_imp": float(imp.values.ravel()[flat]),
        "pi_elec": float(ds["pi_elec"].isel(where).values),
        "n_failed": int((ds["status"] > 0).sum()),
    }


def sensitivity_cuts(ds: xr.Dataset) -> dict[str, xr.Dataset]:
    """1-D cuts of pi_imp and pi_elec through the sensitivity maximum (paper Figs. 4-7):
    for each dimension, the other three held at the maximum."""
    m = sensitivity_maximum(ds)
    good = ds[["pi_imp", "pi_elec"]].where(ok(ds))
    return {
        d: good.isel({o: i for o, i in m["index"].items() if o != d}).compute()
        for d in ds["pi_imp"].dims
    }


NO_REPRODUCTION = (
    "not measured: no reproduction has been run beside this cube; "
    "`python -m pipeline sweep=reproduction` runs one (each model variant, each cause measured)"
)


def comparison_rows(
    optimum: list[Optimum],
    sens: dict[str, Any] | None,
    explained: Mapping[str, str] | None = None,
) -> list[dict[str, str]]:
    """Our results beside the paper's; each row's reason is the reproduction's measured
    explanation (``pipeline.studies.grid.reproduction``) when one was run beside the cube."""

    def why(what: str) -> str:
        return explained.get(what, NO_REPRODUCTION) if explained else NO_REPRODUCTION

    rows = []
    for r in optimum:
        if r.paper is None:
            continue
        what = f"optimum, {r.case}"
        rows.append(
            {
                "what": what,
                "ours": design_text(r.stiffness_ratio, r.gap),
                "paper": design_text(*r.paper),
                "why": why(what),
            }
        )
    if sens is not None:
        what = "sensitivity maximum π_imp, π_elec"
        rows.append(
            {
                "what": what,
                "ours": f"{sens['pi_imp']:.0f} W, {sens['pi_elec']:.2f} W at "
                f"({sens['mass_ratio']:g}, {sens['stiffness_ratio']:g}, {sens['gap']:g}, "
                f"{sens['eccentricity']:.4g})",
                "paper": paper_sensitivity_text(),
                "why": why(what),
            }
        )
    return rows


def sobol_estimates(fa: np.ndarray, fb: np.ndarray, fab: np.ndarray):
    """First-order and total Sobol indices of d inputs from one replicate's runs: ``fa`` and
    ``fb`` (N,) the outputs at the matrices A and B, ``fab`` (d, N) at A with column i from
    B.  First order by Saltelli et al. (2010), S_i = mean(f_B (f_ABi - f_A)) / V, total by
    Jansen (1999), ST_i = mean((f_A - f_ABi)^2) / (2 V), V the variance of f over A and B
    together, every f centred on its mean over A and B first; NaN where V is 0."""
    fa, fb, fab = (np.asarray(x, dtype=np.float64) for x in (fa, fb, fab))
    # centred on the mean over A and B: the estimators are unchanged in expectation, but an
    # output whose spread is small beside its mean (pi_elec) no longer drowns in it
    centre = np.mean(np.concatenate([fa, fb]))
    fa, fb, fab = fa - centre, fb - centre, fab - centre
    v = np.var(np.concatenate([fa, fb]), ddof=1)  # unbiased: at 32 points ddof=0 is 1.6% low
    with np.errstate(invalid="ignore", divide="ignore"):
        first = np.mean(fb * (fab - fa), axis=1) / v
        total = np.mean((fa - fab) ** 2, axis=1) / (2.0 * v)
    if not v > 0:
        first[:] = total[:] = np.nan
    return first, total


def sobol_indices(ds: xr.Dataset) -> xr.Dataset:
    """First-order and total Sobol indices of pi_imp and pi_elec for each input a case
    draws, from a Sobol-index cube (dims case, column, sample): per replicate of the nets
    (``sobol_estimates``), then their mean and two-sided 95% Student-t interval over the
    replicates.  A replicate with a run that is not OK is left out."""
    ds = ds[["pi_imp", "pi_elec", "status"]].load()
    m = points_per_unit(ds)
    columns = [str(c) for c in ds["column"].values]
    inputs = [c[3:] for c in columns if c.startswith("AB:")]
    outputs = ("pi_imp", "pi_elec")
    n_rep = ds.sizes["sample"] // m
    shape = (ds.sizes["case"], len(outputs), len(inputs))
    out = {k: np.full(shape, np.nan) for k in ("S1", "S1_lo", "S1_hi", "ST", "ST_lo", "ST_hi")}
    used = np.zeros(shape[0], dtype=np.int64)
    drawn = np.zeros(shape, dtype=bool)
    # each output's mean and coefficient of variation over the OK runs of A and B: an
    # index is a share of that variance, which may itself be tiny
    moments = {k: np.full(shape[:2], np.nan) for k in ("mean", "cv")}
    for c, case in enumerate(ds["case"].values):
        mine = [i for i, f in enumerate(inputs) if float(ds[f"cov_{f}"].sel(case=case)) > 0]
        drawn[c][:, mine] = True
        status = ds["status"].sel(case=case).values
        for o, name in enumerate(outputs):
            x = ds[name].sel(case=case).values  # (column, sample)
            base = [columns.index("A"), columns.index("B")]
            ok = status[base] == 0
            if ok.sum() > 1:
                vals = x[base][ok]
                moments["mean"][c, o] = vals.mean()
                moments["cv"][c, o] = vals.std(ddof=1) / abs(vals.mean()) if vals.mean() else np.nan
            first, total = [], []
            for r in range(n_rep):
                sl = slice(r * m, (r + 1) * m)
                rows = [columns.index(f"AB:{inputs[i]}") for i in mine]
                a, b = columns.index("A"), columns.index("B")
                if (status[[a, b, *rows], sl] != 0).any():
                    continue
                s1, st = sobol_estimates(x[a, sl], x[b, sl], x[rows, sl])
                first.append(s1)
                total.append(st)
            used[c] = len(first)
            if len(first) < 2:
                continue
            h = float(t95(len(first) - 1))
            for key, est in (("S1", np.array(first)), ("ST", np.array(total))):
                mean = est.mean(axis=0)
                half = h * est.std(axis=0, ddof=1) / np.sqrt(len(est))
                out[key][c, o, mine] = mean
                out[f"{key}_lo"][c, o, mine] = mean - half
                out[f"{key}_hi"][c, o, mine] = mean + half
    dims = ("case", "output", "input")
    coords = {"case": ds["case"].values, "output": list(outputs), "input": inputs}
    data = {k: (dims, v) for k, v in out.items()}
    data["drawn"] = (dims, drawn)
    data.update({k: (("case", "output"), v) for k, v in moments.items()})
    data["n_replicates"] = ("case", used)
    return xr.Dataset(data, coords=coords)
