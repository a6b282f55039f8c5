"""The adaptive study's runs, in memory and in its cube: ``Runs`` gives the procedure
(``procedure.run_rounds``) the samples it asks for, computing on the executor the ones the
cube lacks and storing them as they finish."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np

import solver

from ... import store as cubes
from ...execute import record
from ...plan import sampled_columns
from ...sampling import draws, replicate_means
from ...tasks import RESULT_NAMES, solve_tasks
from .cube import AdaptiveCube
from .procedure import Procedure, exceedances, stacked
from .records import Key

TASK_RUNS = 64  # runs per task: enough to keep a worker busy, small enough to share a round
FLUSH_RUNS, FLUSH_SECONDS = 2000, 5.0  # finished runs are stored at least this often


class RoundFailed(Exception):
    """A task raised; the runs stored so far are kept for the next run."""


# --- the runs: in memory, in the store ---------------------------------------------------------


class Runs:
    """The runs of every case and design, in memory and in the store.  Every design's
    samples are a prefix 0..n-1 (rounds add samples in order)."""

    def __init__(
        self,
        procedure: Procedure,
        cube: AdaptiveCube,
        executor,
        spec: solver.SolverSpec,
        progress: Callable[[int], Any] | None = None,
    ):
        self.procedure = procedure
        # progress(total) -> an object whose update(n) is told of n runs done, and close()
        self.progress = progress
        self.cube = cube
        self.executor = executor
        self.spec = spec
        self.imp: dict[tuple[str, Key], np.ndarray] = {}
        self.elec: dict[tuple[str, Key], np.ndarray] = {}
        self.ok: dict[tuple[str, Key], np.ndarray] = {}
        self.draws: dict[str, dict[str, np.ndarray]] = {}
        for (case, key), arrays in cube.stored_runs().items():
            self.imp[case, key], self.elec[case, key], self.ok[case, key] = arrays

    def register(self, keys: list[Key]) -> None:
        self.cube.register(self.procedure, keys)

    def have(self, case: str, key: Key) -> int:
        arr = self.imp.get((case, key))
        return 0 if arr is None else len(arr)

    def _draw(self, case: str, stage: int, stop: int) -> dict[str, np.ndarray]:
        """The standardised draws of the case's first ``stop`` samples of a stage (the same
        at every design: common random numbers; the selection's from its own stream)."""
        fields = self.procedure.sampled
        have = self.draws.get((case, stage), {v: np.empty(0) for v in fields})
        n = len(have[fields[0]])
        if n < stop:
            uncertainty = dict(self.procedure.cases)[case]
            st = self.procedure.stages[stage]
            more = draws(
                st.sampling,
                self.procedure.seed,
                case,
                uncertainty,
                np.arange(n, stop),
                fields=fields,
                stream=st.stream,
            )
            have = {v: np.concatenate([have[v], more[v]]) for v in fields}
            self.draws[case, stage] = have
        return have

    def columns(self, case: str, key: Key, s0: int, s1: int) -> dict[str, np.ndarray]:
        ratio, gap = self.procedure.lattice.coords(key)
        g = {v: d[s0:s1] for v, d in self._draw(case, key[2], s1).items()}
        return sampled_columns(self.procedure.base, ratio, gap, g)

    def obtain(self, requests: list[tuple[str, Key, int]]) -> int:
        """Make every (case, design) of ``requests`` hold its first n samples: compute what
        neither memory nor the store has, keep it.  Finished tasks are stored as they come
        in (every ``FLUSH_RUNS`` runs or ``FLUSH_SECONDS``, and before an error or Ctrl-C
        ends the round: ``execute.record``), so a killed driver loses seconds of work, not
        a round.  Returns the runs computed."""
        jobs = []
        for case, key, n in requests:
            have = self.have(case, key)
            if have < n:
                jobs.append((case, key, have, n))
        if not jobs:
            return 0
        cols = [self.columns(*job) for job in jobs]
        flat = {k: np.concatenate([c[k] for c in cols]) for k in cols[0]}
        total = len(flat["gap"])
        where = tuple(
            np.concatenate(parts)
            for parts in zip(
                *(
                    (
                        np.full(s1 - s0, self.cube.names.index(case)),
                        np.full(s1 - s0, self.cube.index[key]),
                        np.arange(s0, s1),
                    )
                    for case, key, s0, s1 in jobs
                ),
                strict=True,
            )
        )
        self.cube.grow_samples(max(job[3] for job in jobs))
        n_tasks = max(1, math.ceil(total / TASK_RUNS))
        edges = np.linspace(0, total, n_tasks + 1).round().astype(int)
        tasks = [
            (i, {k: v[a:b] for k, v in flat.items()})
            for i, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True))
        ]
        out = {v.name: np.full(total, v.fill, dtype=v.dtype) for v in cubes.RESULTS}
        out.update({k: flat[k] for k in self.procedure.sampled})
        unstored: list[int] = []
        accepted: set[int] = set()

        def flush() -> None:
            if unstored:
                idx = np.concatenate([np.arange(edges[i], edges[i + 1]) for i in unstored])
                self.cube.write_points(
                    tuple(w[idx] for w in where), {k: v[idx] for k, v in out.items()}
                )
                unstored.clear()

        def accept(task: tuple[int, Any], res: dict[str, np.ndarray] | BaseException) -> None:
            if isinstance(res, BaseException):
                raise res
            i = task[0]
            accepted.add(i)
            for name in RESULT_NAMES:
                out[name][edges[i] : edges[i + 1]] = res[name]
            unstored.append(i)
            if tick is not None:
                tick.update(int(edges[i + 1] - edges[i]))
            if sum(edges[j + 1] - edges[j] for j in unstored) >= FLUSH_RUNS:
                flush()

        fn = functools.partial(solve_tasks, self.procedure.base, self.spec)
        tick = self.progress(total) if self.progress is not None else None
        finished = self.executor.map(fn, tasks, method=self.spec.method)
        try:
            record(finished, accept, flush, FLUSH_SECONDS)
            if len(accepted) < len(tasks):  # never so with our executors: a bug, told
                raise RuntimeError(
                    f"the executor returned {len(accepted)} of {len(tasks)} tasks' results"
                )
        except cubes.StoreError:  # a lost lease: its own line
            raise
        except OSError as exc:  # the store's write (a full disk, ...)
            raise cubes.StoreWriteError(f"{type(exc).__name__}: {exc}") from exc
        except Exception as exc:  # a bug or a store error: reported, kept
            raise RoundFailed(f"a task or the store raised {type(exc).__name__}: {exc}") from exc
        finally:
            if tick is not None:
                tick.close()
            close = getattr(finished, "close", None)
            if close is not None:  # a round stopped early leaves no task running
                close()
        start = 0
        for case, key, s0, s1 in jobs:
            part = {k: out[k][start : start + s1 - s0] for k in ("pi_imp", "pi_elec", "status")}
            start += s1 - s0
            for mem, name in ((self.imp, "pi_imp"), (self.elec, "pi_elec")):
                mem[case, key] = np.concatenate([mem.get((case, key), np.empty(0)), part[name]])
            ok = part["status"] == 0
            self.ok[case, key] = np.concatenate([self.ok.get((case, key), np.empty(0, bool)), ok])
        return total

    def matrices(self, case: str, keys: list[Key], counts: list[int]):
        """pi_imp, pi_elec and the OK flags of each design's first ``counts`` samples, (m,
        r) each with r the largest count (a design's later entries are not OK); with RQMC,
        of their replicates' means (``sampling.replicate_means``)."""
        imp, elec, ok = stacked(
            [(self.imp[case, k], self.elec[case, k], self.ok[case, k]) for k in keys], counts
        )
        random = dict(self.procedure.cases)[case].random  # else one exact sample per design
        stages = {k[2] for k in keys}
        if len(stages) != 1:
            raise ValueError(f"designs of one stage only; got stages {sorted(stages)}")
        points = self.procedure.stages[stages.pop()].sampling.points
        return replicate_means(imp, elec, ok, points if random else 1)

    def exceedances(self, case: str, keys: list[Key], counts: list[int]):
        """Each design's OK runs with pi_elec > c_elec among its first ``counts`` samples,
        and its OK runs (the probability constraint), arrays of length m."""
        return exceedances(
            [(self.elec[case, k], self.ok[case, k]) for k in keys],
            counts,
            self.procedure.rules[case].c_elec,
        )
