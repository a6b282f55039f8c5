"""The figures, checked for what can be asserted (each was also looked at): the elements
each must have, colour limits set to the data, and legends off the data."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from helpers.adaptive import grid_cube

import solver
from pipeline import figures
from pipeline.analysis import robust_optimum
from pipeline.figures.style import _place_legends
from pipeline.studies.adaptive import figures as adaptive_figures
from pipeline.studies.grid import figures as grid_figures
from pipeline.studies.grid.reproduction import figures as repro_figures
from pipeline.studies.sobol import figures as sobol_figures


@pytest.fixture
def drawn(monkeypatch):
    """The figures the functions draw, kept open instead of closed after saving."""
    kept = []

    def keep(fig, path):
        _place_legends(fig)  # as _save does
        kept.append(fig)
        return path

    for module in (figures.runs, adaptive_figures, grid_figures, repro_figures, sobol_figures):
        monkeypatch.setattr(module, "_save", keep)
    yield kept
    import matplotlib.pyplot as plt

    try:  # every figure drawn: no text runs into another, no axis hides an offset
        for fig in kept:
            assert _overlapping(fig) == [], _overlapping(fig)
            assert _offsets(fig) == [], _offsets(fig)
    finally:
        plt.close("all")


def _texts(fig) -> list:
    """The texts a reader reads: the title, each axes' titles, axis labels and legend."""
    out = [fig._suptitle] if fig._suptitle is not None else []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        out += [ax.title, ax._left_title, ax._right_title]
        if ax.axison:
            out += [ax.xaxis.label, ax.yaxis.label]
        if ax.get_legend() is not None:
            out.append(ax.get_legend())
    return [t for t in out if t.get_visible() and (not hasattr(t, "get_text") or t.get_text())]


def _overlapping(fig) -> list[tuple[str, str]]:
    """The pairs of texts whose boxes overlap, as drawn."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    boxes = [(t, t.get_window_extent(renderer)) for t in _texts(fig)]
    name = lambda t: t.get_text()[:40] if hasattr(t, "get_text") else "legend"  # noqa: E731
    return [
        (name(a), name(b))
        for i, (a, ba) in enumerate(boxes)
        for b, bb in boxes[i + 1 :]
        if ba.overlaps(bb)
    ]


def _offsets(fig) -> list[str]:
    """The axes (colour bars included) that print an offset or a multiplier ("1e6")."""
    fig.canvas.draw()
    return [
        f"{ax.get_label() or ax.get_title()}: {axis.get_offset_text().get_text()}"
        for ax in fig.axes
        for axis in (ax.xaxis, ax.yaxis)
        if axis.get_offset_text().get_text()
    ]


def _cube() -> xr.Dataset:
    """Two cases on a 3 x 4 grid whose J lies in a narrow band far from 0."""
    n = 100
    rng = np.random.default_rng(3)
    imp = 3000.0 + 50.0 * rng.random((2, 3, 4, 1)) + rng.normal(0, 5, (2, 3, 4, n))
    elec = 3.0 + 0.5 * np.arange(4)[None, None, :, None] + rng.normal(0, 0.1, (2, 3, 4, n))
    k, g = [957.0, 1580.0, 2360.0], [0.006, 0.011, 0.018, 0.024]
    return grid_cube(imp, elec, ["ki_ci", "kh1_04"], k, g)


def _inside(ax, bbox) -> bool:
    return bbox.overlaps(ax.get_window_extent())


def test_the_cost_maps_span_their_data_and_keep_markers_and_legend_off_it(drawn, tmp_path):
    ds = _cube()
    optimum = robust_optimum(ds, 4.0)
    grid_figures.fig8_9_cost_maps(ds, 4.0, tmp_path, optimum)
    (fig,) = drawn
    fig.canvas.draw()
    axes = [a for a in fig.axes if a.get_label() != "<colorbar>"][:2]
    for ax, case in zip(axes, ["ki_ci", "kh1_04"], strict=True):
        j = ds.pi_imp.sel(case=case).mean("sample").values
        mesh = ax.collections[0]
        assert mesh.get_clim() == pytest.approx((j.min(), j.max()), rel=1e-6)
        legend = ax.get_legend()
        assert legend is not None and legend.get_frame_on()
        renderer = fig.canvas.get_renderer()
        assert not _inside(ax, legend.get_window_extent(renderer))  # under the map
        star = [line for line in ax.lines if line.get_marker() == "*"]
        assert len(star) == 1 and star[0].get_markerfacecolor() not in ("w", "white")
    labels = [t.get_text() for t in axes[1].get_legend().get_texts()]
    assert labels[1] == "the paper's optimum" and labels[0].startswith("optimum")


def test_the_cuts_mark_the_grid_points_and_fig11_draws_the_bound_and_bands(drawn, tmp_path):
    ds = _cube()
    grid_figures.fig10to12_optimum_cuts(ds, robust_optimum(ds, 4.0), tmp_path, 4.0)
    f10, f11, f12 = drawn
    for fig in (f10, f11, f12):
        for line in fig.axes[0].lines:
            if line.get_label() in ("ki_ci", "kh1_04"):
                assert line.get_marker() == "."  # a marker at every grid point
                assert len(line.get_xdata()) == 4
    bound = [ln for ln in f11.axes[0].lines if ln.get_label().startswith("$c_{elec}$")]
    assert len(bound) == 1 and bound[0].get_ydata()[0] == 4.0
    assert len(f11.axes[0].collections) == 2  # a band per case
    assert len(f10.axes[0].collections) == 2


def test_the_rounds_plot_has_its_target_and_ticks_that_say_the_numbers(drawn, tmp_path):
    n_rounds = 5
    runs = np.array([[-1] * n_rounds, [100, 300, 700, 1500, 3100]])
    lo = np.array([[np.nan] * n_rounds, [3000, 3050, 3080, 3090, 3095.0]])
    ds = xr.Dataset(
        {
            "round_runs": (("case", "round"), runs),
            "round_within": (
                ("case", "round"),
                np.geomspace(400.0, 5.0, n_rounds)[None, :] * np.ones((2, 1)),
            ),
            "round_stage": (
                ("case", "round"),
                (np.arange(n_rounds) >= 3)[None, :] * np.ones((2, 1), int),
            ),
            "round_leader": (
                ("case", "round"),
                np.where(np.arange(n_rounds) < 2, 1, 2)[None, :] * np.ones((2, 1), int),
            ),
            "round_J_lo": (("case", "round"), lo),
            "round_J_hi": (("case", "round"), 6200.0 - lo),
        },
        coords={"case": ["deterministic", "kh1_04"], "round": np.arange(1, n_rounds + 1)},
    )
    adaptive_figures.adaptive_rounds(ds, tmp_path, indifference=10.0, target=0.95)
    (fig,) = drawn
    fig.canvas.draw()
    a1, a2 = fig.axes[:2]
    # the certifiable gap against delta, what the stop rule compares; no plug-in PCS
    assert any(ln.get_label() == "δ = 10 W" and ln.get_ydata()[0] == 10.0 for ln in a1.lines)
    assert a1.get_ylabel() == "certifiable gap at 0.95 (W)" and a1.get_yscale() == "log"
    labels = [t.get_text() for t in a1.get_legend().get_texts()]
    assert "leader changed" in labels and "screening" in labels and "selection" in labels
    assert a2.get_yscale() == "log"
    shown = [t.get_text() for t in a2.get_yticklabels() if t.get_text()]
    assert len(shown) >= 3, shown  # not a single label on the log axis


def test_the_phase_portrait_shows_only_the_modes_that_occur_and_the_contacts(drawn, tmp_path):
    params = solver.Parameters.from_ratios(stiffness_ratio=1580.0, gap=0.011)
    run = solver.simulate(params, T=2.0, record=True, max_step=5e-5)
    assert run.n_slide == 0 and run.n_imp > 0
    figures.phase_portrait(run, params, tmp_path, title="test")
    (fig,) = drawn
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["free", "contact"]  # no sliding phase, no sliding in the legend
    inset = fig.axes[1]
    assert inset.get_visible() and "µm" in inset.get_xlabel()
    lo, hi = inset.get_xlim()
    assert lo < 0 < hi and hi - lo < 1000  # micrometres around the barrier


def test_fig12_says_why_a_line_stops(drawn, tmp_path):
    ds = _cube()
    ds["pi_imp"][:, 0, 3, :] = 0.0  # a design without an impact: J = 0, delta undefined
    grid_figures.fig10to12_optimum_cuts(ds, robust_optimum(ds, 4.0), tmp_path, 4.0)
    assert "no line where J = 0" in drawn[2]._suptitle.get_text()
    assert "no line where J = 0" not in drawn[0]._suptitle.get_text()


def test_the_overlap_check_sees_the_old_fig12s_title_run_into_its_panels():
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))  # the old layout: no layout engine
    for ax, tag in zip(axes, "ab", strict=True):
        ax.set_title(f"({tag}) over g at each case's optimal k")
    fig.suptitle("Fig. 12: delta through the optimum\nno line where J = 0: why", y=1.02)
    try:
        assert _overlapping(fig) != []
    finally:
        plt.close(fig)


def test_a_cost_map_stays_on_its_grid_and_says_when_the_bound_binds_nowhere(drawn, tmp_path):
    ds = _cube()
    grid_figures.fig8_9_cost_maps(ds, 10.0, tmp_path, robust_optimum(ds, 10.0))  # never reached
    grid_figures.fig8_9_cost_maps(ds, 4.0, tmp_path, robust_optimum(ds, 4.0))  # reached
    nowhere, binds = (f._suptitle.get_text() for f in drawn)
    assert "the bound binds nowhere" in nowhere and "hatching" not in nowhere
    assert "white line and hatching" in binds and "nowhere" not in binds
    for fig in drawn:
        for ax in [a for a in fig.axes if a.get_label() != "<colorbar>"]:
            assert ax.get_xlim() == pytest.approx((6.0, 24.0))  # mm: the grid's own extent
            assert ax.get_ylim() == pytest.approx((957.0, 2360.0))
    hatched = [c for c in drawn[0].axes[0].collections if c.get_hatch()]
    assert hatched == []


def _design_map_cube() -> xr.Dataset:
    """One case: three grid designs (beaten, beaten, infeasible) and three refined ones
    around (1580, 0.010), two in play at the end, one beaten in round 4."""
    k = [957.0, 1580.0, 2360.0, 1580.0, 1580.0, 1800.0]
    g = [0.006, 0.011, 0.018, 0.010, 0.012, 0.011]
    per = lambda v: (("case", "design"), np.array([v]))  # noqa: E731
    return xr.Dataset(
        {
            "added_round": per([1, 1, 1, 3, 3, 3]),
            "left": per([1, 1, 2, 0, 0, 1]),
            "left_round": per([1, 2, 3, -1, -1, 4]),
        },
        coords={
            "case": ["kh1_04"],
            "design": np.arange(6),
            "stiffness_ratio": ("design", k),
            "gap": ("design", g),
            "level": ("design", [0, 0, 0, 1, 1, 1]),
            "round": np.arange(1, 5),
        },
    )


def test_the_design_map_ticks_whole_rounds_marks_the_paper_and_zooms_on_the_answer(drawn, tmp_path):
    adaptive_figures.adaptive_design_map(_design_map_cube(), {"kh1_04": (1580.0, 0.010)}, tmp_path)
    (fig,) = drawn
    bar = next(a for a in fig.axes if a.get_label() == "<colorbar>")
    assert list(bar.get_yticks()) == [1, 2, 3, 4]  # whole rounds, each on its colour
    whole, zoom = fig.axes[0], fig.axes[1]
    labels = [t.get_text() for t in whole.get_legend().get_texts()]
    assert "the paper's optimum" in labels and "answer" in labels
    paper = [ln for ln in whole.lines if ln.get_label() == "the paper's optimum"]
    assert paper[0].get_xdata()[0] == pytest.approx(8.0)  # (2360, 0.008), in mm
    lo, hi = zoom.get_xlim()
    assert lo < 10.0 < hi and hi - lo < 6.0  # around the answer, not the whole grid
    assert zoom.get_ylim()[0] < 1580.0 < zoom.get_ylim()[1]


def test_the_time_history_names_its_ticks_and_shades_sliding_in_the_window_only(drawn, tmp_path):
    params = solver.Parameters.from_ratios(stiffness_ratio=1950.0, gap=0.007)
    run = solver.simulate(params, T=2.0, record=True, max_step=5e-5)
    assert run.n_slide > 0 and run.n_imp > 0
    figures.time_history(run, params, tmp_path, title="test", window=(1.4, 2.0))
    history, portrait = drawn
    legends = [
        t.get_text() for a in history.axes if a.get_legend() for t in a.get_legend().get_texts()
    ]
    assert "impact" in legends and "sliding" in legends  # the red ticks and green shading
    whole = history.axes[1]
    assert whole.get_xlim() == (0.0, 2.0) and not [p for p in whole.patches]  # no stripes
    zoom = history.axes[3]
    assert zoom.get_xlim() == (1.4, 2.0) and zoom.patches  # sliding shaded in the window
    sliding = [ln for ln in portrait.axes[0].lines if ln.get_label() == "sliding"]
    assert len(sliding) == 1 and sliding[0].get_marker() == "o"  # drawn, so it can be seen
