"""The adaptive procedure replayed on the model's own outputs (docs/ADAPTIVE.md sections 7
and 10): a shipped extract of dense unit data (``tests/data/dense_kh1_04.npz``, written by
``scripts/bench_selection.py --export-small``), a 5 x 6 block of the grid around each
case's optimum on 2-point nets of the study's stream and its half-spacing block on 16-point
nets of the selection's, resampled replicate by replicate (common random numbers).  The
truth of that bootstrap world is each design's dense mean, so the procedure's guarantee is
checked on skewed, heavy-tailed real units, not only on synthetic normal ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers.configs import make

from pipeline.studies.adaptive.procedure import make_procedure
from pipeline.studies.adaptive.replay import DenseStage, replay

pytestmark = pytest.mark.kernel_free  # stored outputs only: no kernel to wait for (conftest)

EXTRACT = Path(__file__).parent / "data" / "dense_kh1_04.npz"


def _world(case: str):
    """The case's procedure on the extract's block (the block its grid, the refinement
    lattice the half-spacing block) and the extract's two stages."""
    with np.load(EXTRACT) as f:
        data = {k: f[k] for k in f.files if k.startswith(f"{case}.")}
    ks, gs = data[f"{case}.screen_stiffness"], data[f"{case}.screen_gap"]
    cfg = make(
        f"sweep.select=[{case}]",
        f"sweep.stiffness_ratio=[{','.join(map(repr, ks.tolist()))}]",
        f"sweep.gap=[{','.join(map(repr, gs.tolist()))}]",
    )
    study = make_procedure(cfg.sweep)

    def stage(net: str, step: int) -> DenseStage:
        imp, elec, ok = (
            data[f"{case}.{net}_{x}"].astype(np.float64) for x in ("imp", "elec", "ok")
        )
        nk, ng, r = imp.shape
        designs = {(step * i, step * j): i * ng + j for i in range(nk) for j in range(ng)}
        return DenseStage(designs, imp.reshape(-1, r), elec.reshape(-1, r), ok.reshape(-1, r) > 0)

    return study, cfg.sweep, (stage("screen", 2), stage("select", 1))


@pytest.mark.parametrize("case", ["kh1_04", "ki_ci"])
def test_the_replayed_procedure_is_within_delta_of_the_dense_best_on_real_outputs(case):
    study, sweep, stages = _world(case)
    screen, select = stages
    # the lattice is the extract's: the grid at even indices, the refinement between
    assert study.lattice.stiffness.size == 9 and study.lattice.gap.size == 11
    assert set(screen.designs) == set(study.lattice.start())
    J, E = select.truth()
    best = max(J[r] for r in select.designs.values() if E[r] <= sweep.c_elec - sweep.elec_tolerance)
    n, good, certified, runs = 40, 0, 0, []
    for seed in range(n):
        out = replay(study, stages, seed, strict=True)  # every design asked is in the extract
        row = select.designs[out.design]
        good += (
            J[row] >= best - sweep.indifference and E[row] <= sweep.c_elec + sweep.elec_tolerance
        )
        certified += out.outcome == "certified"
        runs.append(out.runs)
    assert certified == n
    assert good / n >= 0.95 - 3 * np.sqrt(0.95 * 0.05 / n), good
    assert min(runs) >= 30 * study.stages[0].schedule[0]  # every grid design was screened


def test_the_extract_holds_the_models_heavy_tails():
    """What the replay above is a test on: paired differences of kh1_04's top designs whose
    units are skewed and heavy-tailed (the 2-point screen units most)."""
    from scipy import stats

    _, sweep, (screen, _) = _world("kh1_04")
    J, E = screen.truth()
    rows = sorted(screen.designs.values(), key=lambda r: -J[r])[:6]
    d = screen.imp[rows[1:]] - screen.imp[rows[0]]
    assert np.abs(stats.skew(d, axis=1)).max() > 1.0
    assert stats.kurtosis(d, axis=1).max() > 3.0
