"""The grid studies' report: the answer first (the optimum per case, how sure, beside the
paper's), then the paper's figures redrawn from the cubes, then where the numbers came from.

Two steps: the cubes are loaded into typed records (``Cube``, ``RobustResults``,
``SensitivityResults``), then each section is rendered from them by its own function.
Every parameter of the analysis (c_elec, the seed, the solver settings of the time
history) comes from the configuration recorded in the cube, not from the command that asks
for the report."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import solver

from ...analysis import (
    NO_REPRODUCTION,
    Bound,
    Optimum,
    comparison_rows,
    paper_sensitivity_text,
    robust_optimum,
    sensitivity_maximum,
)
from ...report.markdown import (
    Cube,
    cases_table,
    design,
    fmt,
    images,
    load_cube,
    recorded_config,
    render_provenance,
    table,
    written,
)
from ...units import design as design_text


@dataclass(frozen=True)
class RobustResults:
    cube: Cube
    bound: Bound  # the bound on the electric power the cube was made with
    n_boot: int
    optimum: list[Optimum]

    @property
    def c_elec(self) -> float:
        return self.bound.c_elec


@dataclass(frozen=True)
class SensitivityResults:
    cube: Cube
    maximum: dict[str, Any]


def load_robust(url: str, n_boot: int) -> RobustResults:
    cube = load_cube(url)
    sweep = cube.config.sweep
    bound = Bound.of_sweep(sweep)
    optimum = robust_optimum(cube.ds, bound, n_boot=n_boot, seed=sweep.seed)
    return RobustResults(cube, bound, n_boot, optimum)


def load_sensitivity(url: str) -> SensitivityResults:
    cube = load_cube(url)
    return SensitivityResults(cube, sensitivity_maximum(cube.ds))


def write(
    url: str,
    robust_url: str | None,
    sens_url: str | None,
    outdir: Path,
    *,
    n_boot: int = 1000,
) -> Path:
    """Write ``report.md`` and its figures into ``outdir`` for the grid cube at ``url``: the
    robust cube's answer and figures, the sensitivity cube's, or both when one is found
    beside the other; its path."""
    from .reproduction import measures as reproduction
    from .reproduction.report import explanations

    robust = load_robust(robust_url, n_boot) if robust_url else None
    sens = load_sensitivity(sens_url) if sens_url else None
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    found = reproduction.find(url)
    try:
        why = explanations(found) if found else None
    except (KeyError, TypeError, ValueError, IndexError):  # a reproduction of other code
        why = None
    sections = [
        ["# Robust design of the vibro-impact electro-mechanical system", ""],
        render_answer(robust) if robust else [],
        render_comparison(robust, sens, why),
        render_robust_figures(robust, outdir) if robust else [],
        render_time_history(robust, outdir) if robust else [],
        render_sensitivity(sens, outdir) if sens else [],
        render_provenance([r.cube for r in (robust, sens) if r is not None]),
        written(),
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
        f"Maximise J = E{{Π_imp}} subject to {robust.bound.text(md=True)} over the "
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
        "The cases:",
        "",
        cases_table(recorded_config(ds).sweep),
        "",
    ]
    rows = []
    for r in robust.optimum:
        ci = f"{r.J:.0f} [{r.J_lo:.0f}, {r.J_hi:.0f}]" if r.found else r.why_none(robust.bound)
        rows.append(
            [
                r.case,
                design((r.stiffness_ratio, r.gap)),
                ci,
                fmt(r.E_pi_elec, ".3f"),
                fmt(r.cov_pi_imp, ".3f"),
                fmt(r.p_argmax, ".2f"),
                fmt(r.se_over_gap, ".2f"),
                fmt(r.paired_se_over_gap, ".2f"),
                design(r.runner_up),
                design(r.paper),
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
    if robust.bound.chance:  # the bounded share beside the mean
        header.insert(4, f"P(Π_elec > {robust.c_elec:g} W) [95% CI]")
        for r, row in zip(robust.optimum, rows, strict=True):
            p = f"{fmt(r.P_elec, '.3f')} [{fmt(r.P_elec_lo, '.3f')}, {fmt(r.P_elec_hi, '.3f')}]"
            row.insert(4, p if r.found else "–")
    n_failed = sum(r.n_failed for r in robust.optimum)
    return md + [
        table(header, rows),
        "",
        "Does the bound bind?",
        "",
        *(f"- {r.case}: {r.binding_text(robust.bound, md=True)}." for r in robust.optimum),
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
    measurements when one has been run beside the cube (``reproduction.measures.find``)."""
    comp = comparison_rows(
        robust.optimum if robust else [], sens.maximum if sens else None, explained
    )
    if not comp:
        return []
    if not explained:  # one sentence, not the same words in every row
        return [
            "## Beside the paper",
            "",
            f"The differences are {NO_REPRODUCTION}.",
            "",
            table(["", "ours", "paper"], [[c["what"], c["ours"], c["paper"]] for c in comp]),
            "",
        ]
    return [
        "## Beside the paper",
        "",
        "Each difference explained by a measurement of the reproduction "
        "(`python -m pipeline sweep=reproduction`, its reproduction.md beside the stores).",
        "",
        table(
            ["", "ours", "paper", "why they differ"],
            [[c["what"], c["ours"], c["paper"], c["why"]] for c in comp],
        ),
        "",
    ]


def render_robust_figures(robust: RobustResults, outdir: Path) -> list[str]:
    from . import figures

    ds = robust.cube.ds
    figs = figures.fig8_9_cost_maps(ds, robust.bound, outdir, robust.optimum)
    figs += figures.fig10to12_optimum_cuts(ds, robust.optimum, outdir, robust.c_elec)
    return ["## The robust study (paper Figs. 8–12)", "", *images(figs)]


def render_time_history(robust: RobustResults, outdir: Path) -> list[str]:
    """Each case's optimum design (mean parameters) in time and in the phase plane, solved
    with the cube's solver settings (the portrait's run recorded with a short max_step,
    so that its curve is drawn through close step ends)."""
    from ... import figures

    found = [r for r in robust.optimum if r.found]
    if not found:
        return []
    base, spec = robust.cube.base, robust.cube.spec
    md = [
        "## The optimum designs in time",
        "",
        "Per case, its optimum design with the mean parameters: the hammer and the barrier "
        "force in a window of two periods, the current and the motor speed over the whole "
        "run and in the same window, each impact a red tick (and a spike of the barrier "
        "force), each sliding phase shaded green in the window; then the phase portrait of "
        "its last second, with the contacts (their penetrations are micrometres) enlarged "
        "beside it.",
        "",
    ]
    seen: dict[tuple[float, float], str] = {}
    for r in found:
        design = (r.stiffness_ratio, r.gap)
        if design in seen:  # the same design as another case's: drawn once
            md += [f"{r.case}: the same design as {seen[design]}.", ""]
            continue
        seen[design] = r.case
        params = base.replace(k_h1=r.stiffness_ratio * base.m_h, gap=r.gap)
        run = solver.simulate(params, spec=spec, record=True)
        dense = run
        if spec.method == "event":
            options = {**dict(spec.options), "max_step": 5e-5}
            options.pop("audit", None)
            close = solver.solver_spec(
                spec.method, spec.impact_power, spec.T, model=dict(spec.model), **options
            )
            dense = solver.simulate(params, spec=close, record=True)
        start = max(0.0, 0.9 * spec.T)
        title = f"{r.case} optimum {design_text(r.stiffness_ratio, r.gap)}"
        paths = figures.time_history(
            run,
            params,
            outdir,
            title=title,
            window=(start, start + 0.6),
            name=f"_{r.case}",
            dense=dense,
        )
        md += [f"### {r.case}", "", *images(paths)]
    return md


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
        md += images(figs)
    else:
        md += [f"No run of this cube is OK ({m['n_failed']} not OK): nothing to draw.", ""]
    return md
