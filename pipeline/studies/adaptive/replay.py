"""The adaptive procedure replayed on dense unit data (docs/ADAPTIVE.md section 10): the
same ``run_rounds`` and ``assess`` as a study, fed with units drawn from a dense set of the
model's own outputs instead of runs of the solver.

A dense set holds, per stage, the units (replicate means of pi_imp and pi_elec, and
whether each is OK) of many designs at many replicates, computed once with the study's own
sampling and solver (``scripts/bench_selection.py``).  A replay resamples the replicate
indices with replacement, the same indices at every design (common random numbers), and
runs the procedure on them: in that bootstrap world the truth is known exactly, the mean
of each design's dense units, while the units keep the skewness and tails the model gives
them.  So a replay measures what the procedure's guarantee claims: how often its answer
is within delta of the best design, and what it costs.

No Dask, no Zarr, no solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .procedure import CaseRun, Procedure, answer, run_rounds


class NotInDenseSet(KeyError):
    """The procedure asked for a design the dense set does not hold."""


@dataclass(frozen=True)
class DenseStage:
    """One stage's dense units: ``designs`` maps a design's finest-lattice indices to its
    row; ``imp``, ``elec`` (D, R) are unit means and ``ok`` (D, R) whether a unit is OK."""

    designs: dict[tuple[int, int], int]
    imp: np.ndarray
    elec: np.ndarray
    ok: np.ndarray

    @property
    def replicates(self) -> int:
        return self.imp.shape[1]

    def truth(self) -> tuple[np.ndarray, np.ndarray]:
        """Each design's J and E{pi_elec} in the bootstrap world: the mean of its OK units."""
        n = np.maximum(self.ok.sum(axis=1), 1)
        return (
            np.where(self.ok, self.imp, 0.0).sum(axis=1) / n,
            np.where(self.ok, self.elec, 0.0).sum(axis=1) / n,
        )


class DenseRuns:
    """The ``runs`` of ``run_rounds`` from dense units: a design's unit u of a stage is
    the dense unit ``index[stage][u]`` (a resample of the replicates)."""

    def __init__(self, procedure: Procedure, stages: tuple[DenseStage, ...], index):
        self.procedure, self.stages, self.index = procedure, stages, index
        self.asked: set[tuple[int, int, int]] = set()

    def register(self, keys) -> None:
        pass

    def obtain(self, requests) -> int:
        for _, key, n in requests:
            stage = self.stages[key[2]]
            if key[:2] not in stage.designs:
                raise NotInDenseSet(key)
            units = n // self.procedure.stages[key[2]].sampling.points
            if units > len(self.index[key[2]]):
                raise ValueError(f"{units} units asked of a resample of {len(self.index[key[2]])}")
            self.asked.add(key)
        return 0

    def matrices(self, case, keys, counts):
        s = keys[0][2]
        stage, points = self.stages[s], self.procedure.stages[s].sampling.points
        units = [n // points if self.procedure.rules[case].random else 1 for n in counts]
        r = max(units)
        rows = np.array([stage.designs[k[:2]] for k in keys])
        cols = self.index[s][:r]
        imp, elec = stage.imp[np.ix_(rows, cols)], stage.elec[np.ix_(rows, cols)]
        ok = stage.ok[np.ix_(rows, cols)].copy()
        for i, u in enumerate(units):
            ok[i, u:] = False
        return imp, elec, ok

    def exceedances(self, case, keys, counts):
        raise NotImplementedError("a replay decides on the mean's constraint only")


@dataclass(frozen=True)
class Replay:
    """One replay's outcome."""

    runs: int
    outcome: str
    design: tuple[int, int] | None  # finest-lattice indices of the answer
    within: float | None
    covered: bool  # every design the procedure asked for was in the dense set


def replay(
    procedure: Procedure, stages: tuple[DenseStage, ...], seed: int, *, strict: bool = False
) -> Replay:
    """The procedure on one resample of the dense replicates (its only case); a design the
    dense set lacks makes it ``covered=False``, or, ``strict``, raises ``NotInDenseSet``."""
    rng = np.random.default_rng(seed)
    longest = [max(st.schedule) // st.sampling.points for st in procedure.stages]
    index = [rng.integers(0, d.replicates, size=n) for d, n in zip(stages, longest, strict=True)]
    runs = DenseRuns(procedure, stages, index)
    try:
        c: CaseRun = run_rounds(procedure, runs, say=lambda line: None)[0]
    except NotInDenseSet:
        if strict:
            raise
        return Replay(0, "not covered", None, None, False)
    o = answer(procedure, c)
    lead = c.history[-1].leader if o.found else None
    return Replay(c.runs, c.outcome or "", None if lead is None else lead[:2], o.within, True)


def truth_table(
    stages: tuple[DenseStage, DenseStage],
) -> dict[tuple[int, int], tuple[float, float]]:
    """J and E{pi_elec} of every design of the dense set in the bootstrap world: from the
    selection's units where it holds the design (the answer is judged on them), else from
    the screening's."""
    out = {}
    for stage in stages:
        J, E = stage.truth()
        for key, row in stage.designs.items():
            out[key] = (float(J[row]), float(E[row]))
    return out
