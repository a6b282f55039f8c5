"""What every renderer of the report package shares: the markdown helpers, a cube loaded
with the configuration it records (``Cube``), and the provenance section."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import xarray as xr

import solver

from ..analysis import open_cube
from ..config import Config, ConfigError, load_recorded
from ..meta import CubeMeta
from ..units import design as design_text


def fmt(x: Any, spec: str = ".1f") -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def cases_table(sweep, *, samples: bool = True) -> str:
    """The cases a study computed and their laws, as a table: each uncertain input's law,
    its coefficient of variation and its mean (the nominal value), and (``samples``) how
    many samples a design takes; a case of one's own reads as the paper's do."""
    import solver

    base = sweep.base
    rows, fields = [], []
    for name in sweep.selected:
        u = sweep.case_table[name]
        fields += [f for f in u.uncertain if f not in fields]
        laws = [
            f"{f}: {u.law(f).law}, cov {u.law(f).cov:g}, {_mean(sweep, base, f)}"
            for f in u.uncertain
        ]
        row = [name, "; ".join(laws) or "none: every input at its nominal value"]
        rows.append(row + ([f"{sweep.samples if u.random else 1:,}"] if samples else []))
    header = ["case", "uncertain inputs (law, coefficient of variation, mean)"]
    units = ", ".join(f"{f} in {solver.UNITS[f]}" for f in fields if f in solver.UNITS)
    text = table(header + (["samples per design"] if samples else []), rows)
    return text + (f"\n\nThe means are the nominal values ({units})." if units else "")


def _mean(sweep, base, field: str) -> str:
    """An uncertain input's mean as the table says it: its nominal value, or the design's
    own for a design variable (k_h1 = (k_h1/m_h) m_h)."""
    if field in getattr(sweep, "LEFT_TO_THE_SWEEP", ()):
        return "mean the design's"
    x = float(getattr(base, field))
    return f"mean {x:,.0f}" if abs(x) >= 1000 and x == round(x) else f"mean {x:g}"


@dataclass(frozen=True)
class Cube:
    """A cube loaded into memory, with the configuration it was made from (as given) and
    what that configuration resolved to when the cube was computed."""

    url: str
    ds: xr.Dataset
    config: Config

    @property
    def kind(self) -> str:
        return self.config.sweep.kind

    @property
    def resolved(self) -> dict[str, Any]:
        """The cube's ``result_config``: every value that decided its results, defaults
        included, as they were when it was computed."""
        return CubeMeta.of(self.ds).result_config

    @property
    def spec(self) -> solver.SolverSpec:
        """The solver settings the cube was computed with (not today's defaults)."""
        return solver.solver_spec(**self.resolved["solver"])

    @property
    def base(self) -> solver.Parameters:
        """The base parameters the cube was computed with (not today's defaults)."""
        return solver.Parameters(**self.resolved["sweep"]["fixed"])


def recorded_config(attrs: Mapping[str, Any]) -> Config:
    """The configuration a cube records (the ``config`` of its root attributes, or of a
    Dataset's ``attrs``), as a typed ``Config``."""
    attrs = getattr(attrs, "attrs", attrs)
    try:
        return load_recorded(CubeMeta.of(attrs).config)
    except (KeyError, ValueError) as exc:  # ConfigError is a ValueError, as is bad JSON
        raise ConfigError(f"the cube's recorded configuration cannot be read: {exc}") from None


def load_cube(url: str) -> Cube:
    # read into memory by zarr itself, not through a dask graph (chunks=None): the main
    # job's cube loaded in 0.3-0.5 s instead of 1.2-2.3 s
    ds = open_cube(url, chunks=None).load()
    return Cube(url, ds, recorded_config(ds))


def render_provenance(cubes: list[Cube]) -> list[str]:
    md = ["## Provenance", ""]
    for cube in cubes:
        a = cube.ds.attrs
        st = cube.ds["status"]
        md += [
            f"**{cube.kind} cube**: `{cube.url}`",
            "",
            table(
                ["", ""],
                [
                    ["config hash", f"`{a.get('config_hash', '?')[:16]}`"],
                    ["code version", f"`{a.get('code_version', '?')}`"],
                    ["package version", a.get("package_version", "?")],
                    ["git commit", f"`{a.get('git_commit', '?')}`"],
                    ["runs (not OK)", f"{int((st >= 0).sum())} ({int((st > 0).sum())})"],
                    ["compute time", f"{fmt(a.get('compute_seconds'))} s over the workers"],
                    ["last run's wall time", f"{fmt(a.get('wall_seconds'))} s"],
                    ["impact power", a.get("impact_power", "?")],
                ],
            ),
            "",
            "<details><summary>resolved configuration (what decided the results)</summary>",
            "",
            "```json",
            json.dumps(cube.resolved, indent=2),
            "```",
            "</details>",
            "",
            "<details><summary>configuration as given</summary>",
            "",
            "```json",
            json.dumps(CubeMeta.of(a).config, indent=2),
            "```",
            "</details>",
            "",
        ]
    return md


def design(point: tuple[float, float] | None) -> str:
    return "–" if point is None else design_text(*point)


def images(paths: list[Path]) -> list[str]:
    return [f"![{p.stem}]({p.name})\n" for p in paths]


def written() -> list[str]:
    """The report's last line."""
    return [
        f"_Written {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC by `python -m pipeline`._",
        "",
    ]
