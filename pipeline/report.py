"""The report: the answer first (the optimum per case, how sure, beside the paper's), then
the paper's figures redrawn from the cubes, then where the numbers came from."""

from __future__ import annotations

import json
import math
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import xarray as xr

from . import store
from .analysis import (
    comparison_rows,
    paper_sensitivity_text,
    robust_optimum,
    sensitivity_maximum,
)


def default_dir(url: str) -> Path:
    p = Path(url.rstrip("/"))
    return p.parent / f"{p.stem}-report"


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
        except Exception:  # noqa: BLE001 - not a cube, or an unfinished one
            continue
        if (
            rc["sweep"]["kind"] == kind
            and rc["solver"] == mine
            and store.done_flags(str(cand)).all()
        ):
            found.append((cand.stat().st_mtime, str(cand)))
    return max(found)[1] if found else None


def _fmt(x: Any, spec: str = ".1f") -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def _table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def write_report(
    url: str, cfg: dict[str, Any], report_dir: Path | None = None, *, n_boot: int = 1000
) -> Path:
    """Write ``report.md`` and its figures for the cube at ``url``; return the report path."""
    import solver

    from . import figures

    ds = _open(url)
    kind = json.loads(ds.attrs["result_config"])["sweep"]["kind"]
    robust_url = url if kind == "robust" else find_companion(url, "robust")
    sens_url = url if kind == "sensitivity" else find_companion(url, "sensitivity")
    outdir = Path(report_dir) if report_dir else default_dir(url)
    outdir.mkdir(parents=True, exist_ok=True)
    c_elec = float(cfg["sweep"].get("c_elec", 6.0))
    impact_power = ds.attrs.get("impact_power", "penetration")
    md: list[str] = ["# Robust design of the vibro-impact electro-mechanical system", ""]
    optimum: list[dict[str, Any]] = []
    sens = None

    if robust_url:
        rds = _open(robust_url).load()  # once: the statistics and figures reuse it
        seed = int(cfg["sweep"].get("seed", 0))
        optimum = robust_optimum(rds, c_elec, n_boot=n_boot, seed=seed)
        md += [
            "## The answer: the robust optimum per case",
            "",
            f"Maximise J = E{{Π_imp}} subject to E{{Π_elec}} ≤ {c_elec:g} W over the "
            f"{rds.sizes['stiffness_ratio']} × {rds.sizes['gap']} design grid, "
            f"{rds.sizes['sample']} Monte Carlo samples per design (one for a case without "
            "uncertainty).  J ± its 95% Monte Carlo interval; P(opt) is the probability that "
            f"the design is the optimum when the samples are resampled ({n_boot} bootstrap "
            "replicates, all designs resampled together).  SE/gap is J's standard error over "
            "its lead on the runner-up; paired SE/gap uses the standard error of the "
            "per-sample difference instead, which is what counts with common random numbers "
            "(the designs share their samples): well below 1 means the samples were enough "
            "to tell the two apart.",
            "",
        ]
        rows = []
        for r in optimum:
            paper = "–" if r["paper"] is None else f"({r['paper'][0]:g}, {r['paper'][1]:g})"
            ci = (
                f"{r['J']:.0f} [{r.get('J_lo', math.nan):.0f}, {r.get('J_hi', math.nan):.0f}]"
                if math.isfinite(r["J"])
                else "no admissible design"
            )
            rows.append(
                [
                    r["case"],
                    f"({_fmt(r['stiffness_ratio'], 'g')}, {_fmt(r['gap'], 'g')})",
                    ci,
                    _fmt(r.get("E_pi_elec"), ".3f"),
                    _fmt(r.get("cov_pi_imp"), ".3f"),
                    _fmt(r.get("p_argmax"), ".2f"),
                    _fmt(r.get("se_over_gap"), ".2f"),
                    _fmt(r.get("paired_se_over_gap"), ".2f"),
                    "–"
                    if "runner_up" not in r
                    else f"({r['runner_up'][0]:g}, {r['runner_up'][1]:g})",
                    paper,
                    f"{r['n_failed']}",
                ]
            )
        md += [
            _table(
                [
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
                ],
                rows,
            ),
            "",
        ]
        n_failed = sum(r["n_failed"] for r in optimum)
        md += [
            f"Runs whose status is not OK are left out of every mean: {n_failed} of "
            f"{int((rds['status'] >= 0).sum())} here.",
            "",
        ]

    if sens_url:
        sds = _open(sens_url).load()
        sens = sensitivity_maximum(sds)

    comp = comparison_rows(optimum, sens, impact_power)
    if comp:
        md += [
            "## Beside the paper",
            "",
            _table(
                ["", "ours", "paper", "why they differ"],
                [[c["what"], c["ours"], c["paper"], c["why"]] for c in comp],
            ),
            "",
        ]

    if robust_url:
        figs = figures.fig8_9_cost_maps(rds, c_elec, outdir, optimum)
        figs += figures.fig10to12_optimum_cuts(rds, optimum, outdir)
        md += ["## The robust study (paper Figs. 8–12)", ""]
        md += [f"![{p.stem}]({p.name})\n" for p in figs]
        first = next((r for r in optimum if math.isfinite(r["J"])), None)
        if first is not None:
            fixed = json.loads(rds.attrs["result_config"])["sweep"]["fixed"]
            p = solver.Parameters(**fixed).replace(
                k_h1=first["stiffness_ratio"] * fixed.get("m_h", 0.5), gap=first["gap"]
            )
            so = {
                k: v
                for k, v in json.loads(rds.attrs["result_config"])["solver"].items()
                if v is not None
            }  # unset options take the solver's defaults
            T = float(so.pop("T"))
            title = f"{first['case']} optimum ({first['stiffness_ratio']:g}, {first['gap']:g})"
            paths = figures.time_history(
                p,
                outdir,
                title=title,
                T=T,
                window=(max(0.0, 0.9 * T), max(0.0, 0.9 * T) + 0.6),
                solver_options=so,
            )
            md += [
                "## The optimum design in time",
                "",
                "Impacts shaded red, sliding phases green (mean parameters).",
                "",
            ]
            md += [f"![{q.stem}]({q.name})\n" for q in paths]

    if sens_url:
        md += [
            "## The sensitivity sweep (paper Figs. 3–7)",
            "",
            f"Largest π_imp: **{sens['pi_imp']:.0f} W** (π_elec {sens['pi_elec']:.3f} W) at "
            f"m_c/m_h = {sens['mass_ratio']:g}, k_h1/m_h = {sens['stiffness_ratio']:g} "
            f"rad²/s², g = {sens['gap']:g} m, Δ = {sens['eccentricity']:.4g} m "
            f"({sens['n_failed']} runs not OK, left out).  The paper: "
            f"{paper_sensitivity_text()}.",
            "",
        ]
        figs = [figures.fig3_sensitivity_map(sds, outdir)]
        figs += figures.fig4to7_sensitivity_cuts(sds, outdir)
        md += [f"![{p.stem}]({p.name})\n" for p in figs]

    md += ["## Provenance", ""]
    for label, u in (("robust cube", robust_url), ("sensitivity cube", sens_url)):
        if not u:
            continue
        cube = _open(u)
        a = cube.attrs
        st = cube["status"]
        md += [
            f"**{label}**: `{u}`",
            "",
            _table(
                ["", ""],
                [
                    ["config hash", f"`{a.get('config_hash', '?')[:16]}`"],
                    ["package version", a.get("package_version", "?")],
                    ["git commit", f"`{a.get('git_commit', '?')}`"],
                    ["runs (not OK)", f"{int((st >= 0).sum())} ({int((st > 0).sum())})"],
                    ["compute time", f"{_fmt(a.get('compute_seconds'))} s over the workers"],
                    ["last run's wall time", f"{_fmt(a.get('wall_seconds'))} s"],
                    ["impact power", a.get("impact_power", "?")],
                ],
            ),
            "",
            "<details><summary>resolved configuration</summary>",
            "",
            "```json",
            json.dumps(json.loads(a["config"]), indent=2),
            "```",
            "</details>",
            "",
        ]
    md += [
        f"_Written {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC by `python -m pipeline`._",
        "",
    ]
    path = outdir / "report.md"
    path.write_text("\n".join(md))
    return path
