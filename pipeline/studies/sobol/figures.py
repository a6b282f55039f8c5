"""The Sobol study's figure: each case's first-order and total indices with their
intervals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from ...figures.style import _save, plt, style


def sobol_bars(idx: xr.Dataset, designs: dict[str, tuple[float, float]], outdir: Path) -> Path:
    """Per case (a row, at its design) and output (a column): the first-order and total
    Sobol index of each input the case draws, as bars with their 95% intervals."""
    cases = [str(c) for c in idx["case"].values]
    outputs = [str(o) for o in idx["output"].values]
    with style():
        fig, axes = plt.subplots(
            len(cases),
            len(outputs),
            figsize=(4.2 * len(outputs), 2.9 * len(cases)),
            squeeze=False,
            sharey=True,
            layout="constrained",
        )
        top = max(1.05, float(np.nanmax(idx[["S1_hi", "ST_hi"]].to_array())) + 0.05)
        bottom = min(-0.05, float(np.nanmin(idx[["S1_lo", "ST_lo"]].to_array())) - 0.05)
        names = {"pi_imp": r"$\pi_{imp}$", "pi_elec": r"$\pi_{elec}$"}
        for r, case in enumerate(cases):
            for c, out in enumerate(outputs):
                ax = axes[r, c]
                s = idx.sel(case=case, output=out)
                inputs = [str(f) for f in s["input"].values if bool(s["drawn"].sel(input=f))]
                x = np.arange(len(inputs))
                for j, (key, label, color) in enumerate(
                    (("S1", "first order $S_i$", "C0"), ("ST", "total $S_{Ti}$", "C1"))
                ):
                    v = np.array([float(s[key].sel(input=f)) for f in inputs])
                    lo = np.array([float(s[f"{key}_lo"].sel(input=f)) for f in inputs])
                    hi = np.array([float(s[f"{key}_hi"].sel(input=f)) for f in inputs])
                    ax.bar(
                        x + (j - 0.5) * 0.38,
                        v,
                        0.38,
                        color=color,
                        label=label,
                        yerr=np.vstack([v - lo, hi - v]),
                        capsize=3,
                        ecolor="k",
                    )
                ax.set_xticks(x, inputs)
                ax.axhline(0, color="k", lw=0.6)
                k, g = designs[case]
                cv = float(s["cv"])
                spread = (
                    "its cv undefined (a zero mean)"
                    if not np.isfinite(cv)
                    else f"its cv {cv:.2g}"
                    if cv >= 0.01
                    else f"its cv only {cv:.1e}"
                )
                ax.set(
                    title=f"{names.get(out, out)} of {case} at ({k:g}, {g * 1e3:g} mm)\n"
                    f"mean {float(s['mean']):.4g} W, {spread}",
                    ylim=(bottom, top),
                )
                ax.axhspan(1.0, top, color="0.9", lw=0, zorder=0)  # beyond what a share can be
                if c == 0:
                    ax.set_ylabel("Sobol index")
        handles, labels = axes[0, -1].get_legend_handles_labels()
        handles.append(plt.Rectangle((0, 0), 1, 1, color="0.9"))
        labels.append("above 1: no share can be;\nan estimate there is noise")
        axes[0, -1].legend(
            handles, labels, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=True
        )
        return _save(fig, outdir / "sobol_indices.png")
