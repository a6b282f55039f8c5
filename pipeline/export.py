"""``action=export``: any cube as a tidy table, one row per run (docs/API.md).

A row is one run that was computed: its design coordinates, its case and sample where the
cube has them, the sampled value of every uncertain input, every result and its status by
name.  Slots no run filled (a deterministic case's extra samples, an adaptive study's
designs that left play early) are not rows.  Lengths are in mm, as in the figures; every
other quantity in its SI unit, which each column's name ends with (``gap_mm``,
``pi_imp_W``, ``k_h1_N_per_m``).  The table is written one case (or one slice of the
cube's first dimension) at a time, to a file beside it, then moved into place: an export
stopped partway leaves no half-written file.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import xarray as xr

import solver

from .analysis import open_cube  # noqa: F401 - export.open_cube, as the CLI calls it
from .location import is_local

MM = ("gap", "eccentricity", "max_penetration")  # lengths, in mm as in the figures
# coordinates that say how a cube is laid out, not what a run is: left out of the rows
LAYOUT = ("lattice_k", "lattice_g", "n_computed")
RESULTS = solver.METRICS
# the columns that say which run a row is, in this order: its case, its design, its sample
ORDER = (
    "case",
    "design",
    "mass_ratio",
    "stiffness_ratio",
    "gap",
    "eccentricity",
    "level",
    "stage",
    "column",
    "sample",
    "replicate",
    "points_per_replicate",
)
# a run's status as the console and the docs name it (solver.Status): OK, MAX_STEPS, ...
STATUS_NAMES = {int(s): s.name for s in solver.Status}


def _unit_token(units: str) -> str:
    """A unit as the end of a column name: N/m -> N_per_m, rad^2/s^2 -> rad2_per_s2."""
    text = units.replace("^", "").replace(" ", "")
    text = re.sub(r"^1/", "per_", text)
    return text.replace("/", "_per_")


def column_name(name: str, units: str | None) -> str:
    if name in MM:
        return f"{name}_mm"
    if not units or units == "1":
        return name
    return f"{name}_{_unit_token(units)}"


def _run_variables(ds: xr.Dataset) -> list[str]:
    """The variables along the runs' dimensions (the status's): results and sampled
    inputs."""
    dims = ds["status"].dims
    return [str(v) for v in ds.data_vars if ds[v].dims == dims]


def _columns(ds: xr.Dataset) -> list[tuple[str, str]]:
    """(variable or coordinate, column name) for every column, in table order."""
    dims = ds["status"].dims
    coords = [
        str(c)
        for c in ds.coords
        if str(c) not in LAYOUT
        and set(ds[c].dims) <= set(dims)
        # a case's laws and counts describe the cube, not a run (its design, if the cube
        # has one per case, does)
        and not str(c).startswith(("cov_", "law_"))
    ]
    ordered = sorted(coords, key=lambda c: ORDER.index(c) if c in ORDER else len(ORDER))
    runs = _run_variables(ds)
    inputs = [f for f in solver.FIELDS if f in runs]
    results = sorted(
        (v for v in runs if v not in inputs and v != "status"),
        key=lambda v: RESULTS.index(v) if v in RESULTS else len(RESULTS),
    )
    out = [(c, column_name(c, ds[c].attrs.get("units"))) for c in ordered]
    out += [(v, column_name(v, ds[v].attrs.get("units"))) for v in [*inputs, *results, "status"]]
    return out


def with_replicates(ds: xr.Dataset, points: xr.DataArray | None) -> xr.Dataset:
    """The cube with each run's replicate (``sample // points``) and its points per
    replicate as coordinates, from ``points`` (``Study.replicate_points``: the points of
    the independent unit each run's sample belongs to); the cube as it is without."""
    if points is None or "sample" not in ds["status"].dims:
        return ds
    points = points.broadcast_like(ds["status"]).astype(np.int64)
    return ds.assign_coords(
        replicate=ds["sample"] // points,
        points_per_replicate=points,
    )


def frames(ds: xr.Dataset) -> Iterator:
    """The table, as pandas DataFrames of one slice of the cube's first dimension each."""
    import pandas as pd

    columns = _columns(ds)
    status_names = {-1: "NOT_RUN", **STATUS_NAMES}
    first = ds["status"].dims[0]
    for i in range(ds.sizes[first]):
        part = ds.isel({first: slice(i, i + 1)})
        status = np.asarray(part["status"].values)
        keep = status.ravel() >= 0
        if not keep.any():
            continue
        table = {}
        for name, col in columns:
            arr = part[name]
            values = np.asarray(arr.broadcast_like(part["status"]).transpose(*part["status"].dims))
            values = values.ravel()[keep]
            if name in MM:
                values = values * 1e3
            if values.dtype.char in "OUT":  # the case names: a category, in the cube's order
                values = pd.Categorical(values, categories=[str(c) for c in ds[name].values])
            table[col] = values
        table["status"] = pd.Categorical(
            [status_names.get(int(s), str(s)) for s in table["status"]],
            categories=list(status_names.values()),
        )
        yield pd.DataFrame(table)


def table(ds: xr.Dataset):
    """The whole table as one pandas DataFrame (for a cube that fits in memory)."""
    import pandas as pd

    parts = list(frames(ds))
    if not parts:
        return pd.DataFrame({col: [] for _, col in _columns(ds)})
    return pd.concat(parts, ignore_index=True)


def default_path(url: str, fmt: str) -> str:
    """Beside a local store, with the format's suffix; in the working directory for an
    object store's."""
    name = re.sub(r"\.zarr/?$", "", url.rstrip("/"))
    if not is_local(url):
        name = name.rsplit("/", 1)[-1]
    return f"{name.removeprefix('file://')}.{fmt}"


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def _replacing(path: Path) -> Iterator[Path]:
    """A temporary file beside ``path``, moved onto it when the block ends without an
    error, removed otherwise."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())  # a file as the user's others are, not a temporary's 0600
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write(ds: xr.Dataset, path: str | Path, fmt: str) -> tuple[int, int]:
    """Write the table of ``ds`` to ``path`` as ``fmt``; (rows, columns)."""
    path = Path(path)
    rows, ncols = 0, len(_columns(ds))
    with _replacing(path) as tmp:
        if fmt == "csv":
            with open(tmp, "w", newline="") as f:
                for k, df in enumerate(frames(ds)):
                    df.to_csv(f, index=False, header=k == 0)
                    rows += len(df)
                if rows == 0:
                    f.write(",".join(col for _, col in _columns(ds)) + "\n")
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            writer = None
            try:
                for df in frames(ds):
                    t = pa.Table.from_pandas(df, preserve_index=False)
                    if writer is None:
                        writer = pq.ParquetWriter(tmp, t.schema)
                    writer.write_table(t)
                    rows += len(df)
                if writer is None:
                    table(ds).to_parquet(tmp, index=False)
            finally:
                if writer is not None:
                    writer.close()
    return rows, ncols
