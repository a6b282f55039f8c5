"""The adaptive study's figures: its answer on the design map, and its rounds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ...analysis import PAPER_OPTIMUM
from ...figures.style import LABELS, PAPER, _color, _legend_below, _save, _star, plt, style


def adaptive_design_map(
    ds: xr.Dataset, answers: dict[str, tuple[float, float] | None], outdir: Path
) -> Path:
    """Per case, every design evaluated on the (g, k_h1/m_h) plane, coloured by the round in
    which it left play (beaten: filled; infeasible or failed: crosses), the designs still
    in play at the end ringed, the answer ((k_h1/m_h, g) per case, None if none) starred and
    the paper's optimum ringed; under each, the refined designs around the answer, zoomed
    (the refinement's clusters are too dense to read on the whole grid)."""
    cases = [str(c) for c in ds["case"].values]
    n_rounds = max(1, int(ds.sizes.get("round", 1)))
    with style():
        fig, axes = plt.subplots(
            2,
            len(cases),
            figsize=(3.6 * len(cases), 7.0),
            squeeze=False,
            layout="constrained",
            height_ratios=[1.15, 1.0],
        )
        cmap = plt.get_cmap("viridis", n_rounds)
        sc = None
        for col, case in enumerate(cases):
            sub = ds.sel(case=case)
            # a design that went on to the selection is shown by its selection entry
            seen = (sub["added_round"].values >= 0) & (sub["left"].values != 4)
            whole, zoom = axes[0][col], axes[1][col]
            found = answers.get(case)
            for ax in (whole, zoom):
                sc = _designs(ax, ds, sub, seen, cmap, n_rounds) or sc
                if found is not None:
                    _star(ax, found[1], found[0], "answer")
                if case in PAPER_OPTIMUM:
                    pk, pg = PAPER_OPTIMUM[case]
                    ax.plot(pg * 1e3, pk, label="the paper's optimum", zorder=5, **PAPER)
                ax.set_xlabel(LABELS["gap"])
                ax.set_ylabel(LABELS["stiffness_ratio"])
            whole.set_title(case)
            refined = seen & (np.asarray(ds["level"].values) > 0)
            if found is None or not refined.any():
                zoom.set_title("no refinement around the answer", fontsize=9)
                zoom.set_axis_off()
                continue
            # the window: the designs still in play at the end and the answer, or, with the
            # answer alone, the refined designs next to it
            g = ds["gap"].values * 1e3
            k = ds["stiffness_ratio"].values
            near = seen & (sub["left"].values == 0)
            if near.sum() < 3:
                near = refined & (np.abs(g - found[1] * 1e3) <= 3.0)
                near &= np.abs(k / found[0] - 1.0) <= 0.15
            g = np.append(g[near], found[1] * 1e3)
            k = np.append(k[near], found[0])
            pad_g, pad_k = 0.15 * max(np.ptp(g), 2.0), 0.15 * max(np.ptp(k), 200.0)
            zoom.set_xlim(g.min() - pad_g, g.max() + pad_g)
            zoom.set_ylim(k.min() - pad_k, k.max() + pad_k)
            zoom.set_title(f"{case}: the refined designs around the answer", fontsize=9)
        if sc is not None:
            cb = fig.colorbar(sc, ax=axes[0].tolist(), label="round it left play")
            step = max(1, -(-n_rounds // 10))  # whole rounds, at most about ten ticks
            cb.set_ticks(list(range(1, n_rounds + 1, step)))
        _legend_below(axes[0][0], ncol=2)
        return _save(fig, outdir / "adaptive_design_map.png")


def _designs(ax, ds: xr.Dataset, sub: xr.Dataset, seen, cmap, n_rounds: int):
    """One case's designs on ``ax``: beaten (filled, by the round they left), infeasible or
    failed (crosses), in play at the end (ringed); the beaten designs' collection."""
    gap = ds["gap"].values[seen] * 1e3
    k = ds["stiffness_ratio"].values[seen]
    left = sub["left"].values[seen]
    when = sub["left_round"].values[seen]
    colour = {"c": None, "cmap": cmap, "vmin": 0.5, "vmax": n_rounds + 0.5, "s": 14}
    beaten = left == 1
    sc = ax.scatter(gap[beaten], k[beaten], **{**colour, "c": when[beaten]})
    out = (left == 2) | (left == 3)
    ax.scatter(gap[out], k[out], marker="x", **{**colour, "c": when[out]})
    alive = left == 0
    ax.scatter(
        gap[alive], k[alive], facecolors="none", edgecolors="k", s=40, label="in play at the end"
    )
    return sc if beaten.any() else None


def adaptive_rounds(
    ds: xr.Dataset, outdir: Path, indifference: float | None = None, target: float = 0.95
) -> Path:
    """Per case over the rounds, what the stop rule compares: the certifiable gap, the
    largest upper bound of J_i - J_leader over the rivals at the certificate's probability
    ``target``, against the runs used (log axis), with delta (``indifference``) as a line,
    the screening's rounds dashed and the selection's solid, and a change of leader ringed;
    and the half-width of the leader's 95% interval of J."""
    from matplotlib.ticker import LogFormatterSciNotation, LogLocator

    with style():
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.8), layout="constrained")
        changed = False
        for i, case in enumerate(str(c) for c in ds["case"].values):
            sub = ds.sel(case=case)
            runs = sub["round_runs"].values
            use = runs >= 0
            if not use.any():
                continue
            color = _color(case, i)
            within = sub["round_within"].values[use]
            stage = sub["round_stage"].values[use]
            r = runs[use]
            shown = np.isfinite(within) & (within > 0)
            for st, ls in ((0, "--"), (1, "-")):
                at = shown & (stage == st)
                if at.any():
                    a1.plot(
                        r[at],
                        within[at],
                        ls,
                        marker="o",
                        ms=3,
                        color=color,
                        label=case if st == 1 or not (shown & (stage == 1)).any() else None,
                    )
            leader = sub["round_leader"].values[use]
            moved = np.zeros(len(leader), dtype=bool)
            moved[1:] = (leader[1:] != leader[:-1]) & (leader[1:] >= 0) & (stage[1:] == stage[:-1])
            if (moved & shown).any():
                changed = True
                a1.scatter(
                    r[moved & shown],
                    within[moved & shown],
                    s=70,
                    facecolors="none",
                    edgecolors=color,
                    linewidths=1.2,
                )
            half = (sub["round_J_hi"].values - sub["round_J_lo"].values)[use] / 2
            if np.any(np.isfinite(half) & (half > 0)):  # none without Monte Carlo error
                a2.plot(r, half, "o-", ms=3, color=color, label=case)
        if indifference is not None:
            a1.axhline(
                indifference, color="#e6194b", ls=":", lw=1.5, label=f"δ = {indifference:g} W"
            )
        if changed:
            a1.scatter([], [], s=70, facecolors="none", edgecolors="k", label="leader changed")
        a1.plot([], [], "k--", lw=1, label="screening")
        a1.plot([], [], "k-", lw=1, label="selection")
        a1.set_xlabel("runs used")
        a1.set_ylabel(f"certifiable gap at {target:g} (W)")
        a1.set_title("the stop rule: certified once the gap is below δ", fontsize=9)
        if a1.lines:
            a1.set_yscale("log")
        _legend_below(a1, ncol=3)
        a2.set_xlabel("runs used")
        a2.set_ylabel("95% half-width of J at the leader (W)")
        if a2.lines:
            a2.set_yscale("log")
            a2.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
            a2.yaxis.set_major_formatter(LogFormatterSciNotation(labelOnlyBase=False))
            _legend_below(a2, ncol=3)
        return _save(fig, outdir / "adaptive_rounds.png")
