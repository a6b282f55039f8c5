"""The report: the answer first (the optimum per case, how sure, beside the paper's), then
the paper's figures redrawn from the cubes, then where the numbers came from.

Two steps: the cubes are loaded into typed records (``Cube``, ``RobustResults``,
``SensitivityResults``), then each section is rendered from them by its own function.
Every parameter of the analysis (c_elec, the seed, the solver settings of the time
history) comes from the configuration recorded in the cube, not from the command that asks
for the report."""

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

from . import store
from .analysis import (
    Optimum,
    comparison_rows,
    paper_sensitivity_text,
    robust_optimum,
    sensitivity_maximum,
)
from .config import Config, ConfigError, load


def default_dir(url: str) -> Path:
    """Beside a local store; in the working directory for a store at a URL."""
    return store.report_dir_for(url)


def _open(url: str) -> xr.Dataset:
    return xr.open_zarr(url, consolidated=None)


def find_companion(url: str, kind: str) -> str | None:
    """A cube of ``kind`` beside ``url`` (same directory) computed with the same solver
    settings, the newest if several: the main job's report then includes the sensitivity
    sweep when it has been run."""
    here = Path(store.normalize(url))
    if "://" in url or not here.parent.is_dir():
        return None
    mine = json.loads(_open(url).attrs["result_config"])["solver"]
    found = []
    for cand in here.parent.glob(f"{'sensitivity' if kind == 'sensitivity' else 'robust'}*.zarr"):
        try:
            attrs = _open(str(cand)).attrs
            rc = json.loads(attrs["result_config"])
            whole = store.done_flags(str(cand)).all()
            store.check_whole(str(cand))  # its chunks as recorded, or it is left out
        except Exception:  # noqa: BLE001 - not a cube, an unfinished or an older one
            continue
        if rc["sweep"]["kind"] == kind and rc["solver"] == mine and whole:
            found.append((cand.stat().st_mtime, str(cand)))
    return max(found)[1] if found else None


def _fmt(x: Any, spec: str = ".1f") -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def _table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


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
        return json.loads(self.ds.attrs["result_config"])

    @property
    def spec(self) -> solver.SolverSpec:
        """The solver settings the cube was computed with (not today's defaults)."""
        return solver.solver_spec(**self.resolved["solver"])

    @property
    def base(self) -> solver.Parameters:
        """The base parameters the cube was computed with (not today's defaults)."""
        return solver.Parameters(**self.resolved["sweep"]["fixed"])


@dataclass(frozen=True)
class RobustResults:
    cube: Cube
    c_elec: float  # W, the bound on E{pi_elec} the cube was made with
    n_boot: int
    optimum: list[Optimum]


@dataclass(frozen=True)
class SensitivityResults:
    cube: Cube
    maximum: dict[str, Any]


def recorded_config(ds: xr.Dataset) -> Config:
    """The configuration a cube records (its ``config`` attribute), as a typed ``Config``."""
    try:
        return load(json.loads(ds.attrs["config"]))
    except (KeyError, ValueError) as exc:  # ConfigError is a ValueError, as is bad JSON
        raise ConfigError(f"the cube's recorded configuration cannot be read: {exc}") from None


def load_cube(url: str) -> Cube:
    ds = _open(url).load()
    return Cube(url, ds, recorded_config(ds))


def load_robust(url: str, n_boot: int) -> RobustResults:
    cube = load_cube(url)
    sweep = cube.config.sweep
    optimum = robust_optimum(cube.ds, sweep.c_elec, n_boot=n_boot, seed=sweep.seed)
    return RobustResults(cube, sweep.c_elec, n_boot, optimum)


def load_sensitivity(url: str) -> SensitivityResults:
    cube = load_cube(url)
    return SensitivityResults(cube, sensitivity_maximum(cube.ds))


def write_report(url: str, report_dir: Path | None = None, *, n_boot: int = 1000) -> Path:
    """Write ``report.md`` and its figures for the cube at ``url`` (and a companion cube of
    the other kind found beside it); return the report's path."""
    kind = json.loads(_open(url).attrs["result_config"])["sweep"]["kind"]
    if kind == "adaptive":
        return write_adaptive_report(url, report_dir)
    robust_url = url if kind == "robust" else find_companion(url, "robust")
    sens_url = url if kind == "sensitivity" else find_companion(url, "sensitivity")
    robust = load_robust(robust_url, n_boot) if robust_url else None
    sens = load_sensitivity(sens_url) if sens_url else None
    outdir = Path(report_dir) if report_dir else default_dir(url)
    outdir.mkdir(parents=True, exist_ok=True)
    from . import reproduction

    found = reproduction.find(url)
    sections = [
        ["# Robust design of the vibro-impact electro-mechanical system", ""],
        render_answer(robust) if robust else [],
        render_comparison(robust, sens, found["explanations"] if found else None),
        render_robust_figures(robust, outdir) if robust else [],
        render_time_history(robust, outdir) if robust else [],
        render_sensitivity(sens, outdir) if sens else [],
        render_provenance([r.cube for r in (robust, sens) if r is not None]),
        [f"_Written {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC by `python -m pipeline`._", ""],
    ]
    path = outdir / "report.md"
    path.write_text("\n".join(line for section in sections for line in section))
    return path


def render_answer(robust: RobustResults) -> list[str]:
    """The optimum per case: J with its interval, E{pi_elec}, how sure, the paper's."""
    ds = robust.cube.ds
    md = [
        "## The answer: the robust optimum per case",
        "",
        f"Maximise J = E{{Π_imp}} subject to E{{Π_elec}} ≤ {robust.c_elec:g} W over the "
        f"{ds.sizes['stiffness_ratio']} × {ds.sizes['gap']} design grid, "
        f"{ds.sizes['sample']} Monte Carlo samples per design (one for a case without "
        "uncertainty).  J ± its 95% Monte Carlo interval; P(opt) is the probability that "
        f"the design is the optimum when the samples are resampled ({robust.n_boot} "
        "bootstrap replicates, all designs resampled together).  SE/gap is J's standard "
        "error over its lead on the runner-up; paired SE/gap uses the standard error of the "
        "per-sample difference instead, which is what counts with common random numbers "
        "(the designs share their samples): well below 1 means the samples were enough "
        "to tell the two apart.",
        "",
    ]
    rows = []
    for r in robust.optimum:
        ci = f"{r.J:.0f} [{r.J_lo:.0f}, {r.J_hi:.0f}]" if r.found else "no admissible design"
        rows.append(
            [
                r.case,
                f"({_fmt(r.stiffness_ratio, 'g')}, {_fmt(r.gap, 'g')})",
                ci,
                _fmt(r.E_pi_elec, ".3f"),
                _fmt(r.cov_pi_imp, ".3f"),
                _fmt(r.p_argmax, ".2f"),
                _fmt(r.se_over_gap, ".2f"),
                _fmt(r.paired_se_over_gap, ".2f"),
                _design(r.runner_up),
                _design(r.paper),
                f"{r.n_failed}",
            ]
        )
    header = [
        "case",
        "optimum (k_h1/m_h, g)",
        "J (W) [95% CI]",
        "E{Π_elec} (W)",
        "δ_Πimp",
        "P(opt)",
        "SE/gap",
        "paired SE/gap",
        "runner-up",
        "paper",
        "failed runs",
    ]
    n_failed = sum(r.n_failed for r in robust.optimum)
    return md + [
        _table(header, rows),
        "",
        f"Runs whose status is not OK are left out of every mean: {n_failed} of "
        f"{int((ds['status'] >= 0).sum())} here.",
        "",
    ]


def render_comparison(
    robust: RobustResults | None,
    sens: SensitivityResults | None,
    explained: Mapping[str, str] | None,
) -> list[str]:
    """Our numbers beside the paper's, each row explained by the reproduction's
    measurements when one has been run beside the cube (``pipeline.reproduction.find``)."""
    comp = comparison_rows(
        robust.optimum if robust else [], sens.maximum if sens else None, explained
    )
    if not comp:
        return []
    return [
        "## Beside the paper",
        "",
        "Each difference explained by a measurement of the reproduction "
        "(`scripts/reproduce_paper.py`, its reproduction.md beside the stores)."
        if explained
        else "No reproduction has been run beside these cubes.",
        "",
        _table(
            ["", "ours", "paper", "why they differ"],
            [[c["what"], c["ours"], c["paper"], c["why"]] for c in comp],
        ),
        "",
    ]


def render_robust_figures(robust: RobustResults, outdir: Path) -> list[str]:
    from . import figures

    ds = robust.cube.ds
    figs = figures.fig8_9_cost_maps(ds, robust.c_elec, outdir, robust.optimum)
    figs += figures.fig10to12_optimum_cuts(ds, robust.optimum, outdir)
    return ["## The robust study (paper Figs. 8–12)", "", *_images(figs)]


def render_time_history(robust: RobustResults, outdir: Path) -> list[str]:
    """The first case's optimum design (mean parameters) in time, solved with the cube's
    solver settings."""
    from . import figures

    first = next((r for r in robust.optimum if r.found), None)
    if first is None:
        return []
    base = robust.cube.base
    params = base.replace(k_h1=first.stiffness_ratio * base.m_h, gap=first.gap)
    spec = robust.cube.spec
    run = solver.simulate(params, spec=spec, record=True)
    start = max(0.0, 0.9 * spec.T)
    title = f"{first.case} optimum ({first.stiffness_ratio:g}, {first.gap:g})"
    paths = figures.time_history(run, params, outdir, title=title, window=(start, start + 0.6))
    return [
        "## The optimum design in time",
        "",
        "Impacts shaded red, sliding phases green (mean parameters).",
        "",
        *_images(paths),
    ]


def render_sensitivity(sens: SensitivityResults, outdir: Path) -> list[str]:
    from . import figures

    m = sens.maximum
    ds = sens.cube.ds
    md = ["## The sensitivity sweep (paper Figs. 3–7)", ""]
    if m["index"] is not None:
        md += [
            f"Largest π_imp: **{m['pi_imp']:.0f} W** (π_elec {m['pi_elec']:.3f} W) at "
            f"m_c/m_h = {m['mass_ratio']:g}, k_h1/m_h = {m['stiffness_ratio']:g} "
            f"rad²/s², g = {m['gap']:g} m, Δ = {m['eccentricity']:.4g} m "
            f"({m['n_failed']} runs not OK, left out).  The paper: "
            f"{paper_sensitivity_text()}.",
            "",
        ]
        figs = [figures.fig3_sensitivity_map(ds, outdir)]
        figs += figures.fig4to7_sensitivity_cuts(ds, outdir)
        md += _images(figs)
    else:
        md += [f"No run of this cube is OK ({m['n_failed']} not OK): nothing to draw.", ""]
    return md


def render_provenance(cubes: list[Cube]) -> list[str]:
    md = ["## Provenance", ""]
    for cube in cubes:
        a = cube.ds.attrs
        st = cube.ds["status"]
        md += [
            f"**{cube.kind} cube**: `{cube.url}`",
            "",
            _table(
                ["", ""],
                [
                    ["config hash", f"`{a.get('config_hash', '?')[:16]}`"],
                    ["code version", f"`{a.get('code_version', '?')}`"],
                    ["package version", a.get("package_version", "?")],
                    ["git commit", f"`{a.get('git_commit', '?')}`"],
                    ["runs (not OK)", f"{int((st >= 0).sum())} ({int((st > 0).sum())})"],
                    ["compute time", f"{_fmt(a.get('compute_seconds'))} s over the workers"],
                    ["last run's wall time", f"{_fmt(a.get('wall_seconds'))} s"],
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
            json.dumps(json.loads(a["config"]), indent=2),
            "```",
            "</details>",
            "",
        ]
    return md


def _design(point: tuple[float, float] | None) -> str:
    return "–" if point is None else f"({point[0]:g}, {point[1]:g})"


def _images(paths: list[Path]) -> list[str]:
    return [f"![{p.stem}]({p.name})\n" for p in paths]


# --- the adaptive study ----------------------------------------------------------------------


def write_adaptive_report(url: str, report_dir: Path | None = None) -> Path:
    """``report.md`` for an adaptive cube: the answer per case beside the grid study's (a
    robust cube beside it made with the same solver settings, if any) and the paper's, the
    design map and the rounds."""
    from .analysis import PAPER_OPTIMUM
    from .figures import adaptive_design_map, adaptive_rounds

    cube = load_cube(url)
    ds = cube.ds
    optimum = json.loads(ds.attrs.get("optimum", "{}"))
    outdir = Path(report_dir) if report_dir else default_dir(url)
    outdir.mkdir(parents=True, exist_ok=True)
    grid_url = find_companion(url, "robust")
    grid = {}
    if grid_url:
        c_elec = cube.resolved["sweep"]["c_elec"]
        grid = {o.case: o for o in robust_optimum(_open(grid_url), c_elec)}
    rows = []
    for case, o in optimum.items():
        g = grid.get(case)
        paper = PAPER_OPTIMUM.get(case)
        if o["J"] is None:
            ours = f"none ({o['outcome']})"
            j_txt = e_txt = "–"
        else:
            ours = f"({o['stiffness_ratio']:.6g}, {o['gap']:.6g})"
            j_txt = f"{o['J']:.1f} [{o['J_ci'][0]:.1f}, {o['J_ci'][1]:.1f}]"
            e_txt = f"{o['E_pi_elec']:.3f} [{o['E_pi_elec_ci'][0]:.3f}, {o['E_pi_elec_ci'][1]:.3f}]"
        rows.append(
            [
                case,
                ours,
                j_txt,
                e_txt,
                f"{o['pcs']:.3f} ({o['pcs_kind']})",
                f"{o['runs']:,}",
                str(len(o["survivors"])),
                "–"
                if g is None or not g.found
                else f"({g.stiffness_ratio:g}, {g.gap:g}), J {g.J:.1f}",
                _design(paper),
            ]
        )
    events = json.loads(ds.attrs.get("events", "{}"))
    sweep = recorded_config(ds).sweep
    designs = len(sweep.stiffness_ratio) * len(sweep.gap)
    md = [
        "# Adaptive robust design of the vibro-impact electro-mechanical system",
        "",
        "The robust optimum per case to a stated probability of correct selection "
        "(docs/ADAPTIVE.md): J = E{π_imp} and E{π_elec} with 95% intervals (W), the "
        "probability of correct selection (certified: the stop rule held; estimated: the "
        "case stopped at its budget; exact: no Monte Carlo error), the runs used (a grid "
        f"study of the {designs:,} starting designs at {sweep.samples} samples takes "
        f"{designs * sweep.samples:,} per uncertain case, {designs:,} for a deterministic one), "
        "the designs left that could not be separated from the answer within δ, and the grid "
        "study's and the paper's optima.",
        "",
        _table(
            [
                "case",
                "design (k_h1/m_h, g)",
                "J (W)",
                "E{π_elec} (W)",
                "PCS",
                "runs",
                "not separated",
                "grid study",
                "paper",
            ],
            rows,
        ),
        "",
        ""
        if grid_url
        else "No grid study (sweep=robust) with the same solver settings was "
        "found beside this cube; run `python -m pipeline` with the same `solver` options to "
        "compare.",
        "",
        "## Design map",
        "",
        *_images([adaptive_design_map(ds, optimum, outdir)]),
        "## Rounds",
        "",
        *_images([adaptive_rounds(ds, outdir)]),
        "## Events",
        "",
        *[f"- {case}: {e}" for case, es in events.items() for e in es],
        "",
        *render_provenance([cube]),
        f"_Written {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC by `python -m pipeline`._",
        "",
    ]
    path = outdir / "report.md"
    path.write_text("\n".join(md))
    return path
