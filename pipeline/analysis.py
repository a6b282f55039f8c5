"""Analysis of the cubes with xarray alone (no project import needed to read them).

Runs whose status is not OK are excluded from every mean, and counted.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import xarray as xr

# The paper's optima (MODEL.md section 7) and sensitivity maximum (section 8).
PAPER_OPTIMUM = {
    "deterministic": (1580.0, 0.011),
    "ki_ci": (957.0, 0.018),
    "all_0.1": (1950.0, 0.008),
    "kh1_0.4": (2360.0, 0.008),
}
PAPER_SENSITIVITY_MAX = {
    "pi_imp": 5690.0,
    "pi_elec": 3.93,
    "mass_ratio": 0.4,
    "stiffness_ratio": 1580.0,
    "gap": 0.011,
    "eccentricity": 0.013,
}


def ok(ds: xr.Dataset) -> xr.DataArray:
    return ds["status"] == 0


def robust_statistics(ds: xr.Dataset) -> xr.Dataset:
    """Per case and design: J = E{pi_imp}, E{pi_elec}, their standard deviations and the
    counts of OK and failed runs, over the OK samples."""
    ds = ds[["pi_imp", "pi_elec", "status"]].load()
    good = ok(ds)
    imp = ds["pi_imp"].where(good)
    elec = ds["pi_elec"].where(good)
    n_ok = good.sum("sample")
    return xr.Dataset(
        {
            "J": imp.mean("sample"),
            "E_pi_elec": elec.mean("sample"),
            "std_pi_imp": _std(imp, n_ok),
            "std_pi_elec": _std(elec, n_ok),
            "n_ok": n_ok,
            "n_failed": (ds["status"] > 0).sum("sample"),
        }
    )


def _std(x: xr.DataArray, n: xr.DataArray) -> xr.DataArray:
    """Sample standard deviation over ``sample``; NaN where fewer than two samples."""
    dev2 = ((x - x.mean("sample")) ** 2).sum("sample")
    return np.sqrt(dev2 / (n - 1).where(n > 1))


def robust_optimum(ds: xr.Dataset, c_elec: float) -> list[dict[str, Any]]:
    """argmax of J over the admissible designs (E{pi_elec} <= c_elec), per case."""
    st = robust_statistics(ds).compute()
    rows = []
    for case in st["case"].values:
        s = st.sel(case=case)
        admissible = (s["E_pi_elec"] <= c_elec) & (s["n_ok"] > 0)
        j = s["J"].where(admissible)
        row: dict[str, Any] = {"case": str(case), "n_failed": int(s["n_failed"].sum())}
        if not bool(admissible.any()):
            row.update(stiffness_ratio=np.nan, gap=np.nan, J=np.nan, E_pi_elec=np.nan)
        else:
            flat = int(np.nanargmax(j.values))
            ik, ig = np.unravel_index(flat, j.shape)
            row.update(
                stiffness_ratio=float(s["stiffness_ratio"][ik]),
                gap=float(s["gap"][ig]),
                J=float(j.values[ik, ig]),
                E_pi_elec=float(s["E_pi_elec"].values[ik, ig]),
            )
        row["paper"] = PAPER_OPTIMUM.get(str(case))
        rows.append(row)
    return rows


def sensitivity_maximum(ds: xr.Dataset) -> dict[str, Any]:
    """The largest pi_imp of the sensitivity cube and where it is."""
    imp = ds["pi_imp"].where(ok(ds)).compute()
    flat = int(np.nanargmax(imp.values))
    where = dict(zip(imp.dims, np.unravel_index(flat, imp.shape), strict=True))
    point = {d: float(ds[d].values[i]) for d, i in where.items()}
    return {
        **point,
        "pi_imp": float(imp.values.ravel()[flat]),
        "pi_elec": float(ds["pi_elec"].isel(where).values),
    }
