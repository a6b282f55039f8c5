"""The adaptive robust optimisation (docs/ADAPTIVE.md): rounds of runs and decisions.

Each round, for every case still open: run the samples the designs in play lack, then
decide (``selection.assess``): feasibility, eliminations, the leader, whether it is
certified; then refine the lattice around the survivors or add samples, within the
budget.  The cases go round by round together, so that one round's runs fill the
workers.

Restart: every run is stored as it is computed, and every decision is a pure function of
the stored runs.  A resumed study replays its rounds from round 1, computing only the
runs the store lacks, so it reaches the same decisions and the same answer bit for bit.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

import solver

from . import store as cubes
from .config import AdaptiveSweep, ConfigError
from .execute import RESULT_NAMES, record, solve_tasks
from .lattice import Lattice, make_lattice
from .plan import sampled_columns, sampled_fields
from .sampling import PAPER_VARIABLES, PLAIN, Sampling, Uncertainty, draws
from .selection import IN_PLAY, PENDING, Assessment, Rule, assess
from .store import AdaptiveCube

TASK_RUNS = 64  # runs per task: enough to keep a worker busy, small enough to share a round
FLUSH_RUNS, FLUSH_SECONDS = 2000, 5.0  # finished runs are stored at least this often
Key = tuple[int, int]  # a design: its indices on the finest lattice
OUTCOMES = {
    "certified": "reached the target: certified",
    "budget": "stopped at the budget: not certified within delta",
    "none feasible": "no design is feasible",
}


class RoundFailed(Exception):
    """A task raised; the runs stored so far are kept for the next run."""


@dataclass(frozen=True)
class Procedure:
    """What the procedure needs besides the runs: the lattice, the rounds' sample counts,
    the error levels and the budget.  Built from a validated configuration."""

    cases: tuple[tuple[str, Uncertainty], ...]
    lattice: Lattice
    schedule: tuple[int, ...]  # samples per design in play after round j (j = 1, 2, ...):
    # whole units (``sampling.points`` samples each)
    alpha: float
    max_runs: int
    refine_at: int
    base: solver.Parameters
    seed: int
    rules: dict[str, Rule]
    sampling: Sampling = PLAIN  # how the samples are drawn (pipeline.sampling)
    around_leader: bool = False  # a refinement adds the leader's neighbours only
    sampled: tuple[str, ...] = PAPER_VARIABLES  # the sampled inputs, stored beside the runs

    def level(self, design: Key) -> float:
        """The one-sided error level of each bound on ``design`` in any round: its share of
        alpha (the lattice's weight), split over the two kinds of bound (comparison,
        feasibility) and over every round the schedule can hold."""
        return self.alpha * self.lattice.weight(design) / (2.0 * len(self.schedule))


def schedule(n0: int, batch: int, growth: float, max_runs: int, unit: int = 1) -> tuple[int, ...]:
    """The samples per design after each round: u_1 = n0, u_{j+1} = u_j + max(batch,
    ceil(growth u_j)) units of ``unit`` samples, while u_j unit <= max_runs;
    ``ConfigError`` if that is more than ``MAX_ROUNDS`` rounds."""
    out = [n0]
    while True:
        nxt = out[-1] + max(batch, math.ceil(growth * out[-1]))
        if nxt * unit > max_runs:
            return tuple(u * unit for u in out)
        if len(out) == MAX_ROUNDS:
            raise ConfigError(
                f"`sweep.batch` and `sweep.growth` must let the samples reach max_runs in at "
                f"most {MAX_ROUNDS:,} rounds; got batch {batch}, growth {growth:g} and "
                f"max_runs {max_runs} (raise batch or growth)"
            )
        out.append(nxt)


MAX_LATTICE = 10_000_000  # points of the finest lattice in the box
MAX_ROUNDS = 10_000  # rounds the schedule may hold


def make_procedure(sweep: AdaptiveSweep) -> Procedure:
    """The procedure of a validated configuration; ``ConfigError`` if its lattice or its
    schedule would be absurdly large (checked before anything is allocated)."""
    lattice = make_lattice(
        sweep.stiffness_ratio, sweep.gap, sweep.refine_levels, sweep.box, sweep.coarsen
    )
    points = lattice.stiffness.size * lattice.gap.size
    if points > MAX_LATTICE:
        raise ConfigError(
            f"`sweep.refine_levels` must leave at most {MAX_LATTICE:,} designs on the finest "
            f"lattice in the box; got {sweep.refine_levels}, which makes {points:,} (fewer "
            "levels, a smaller box or a coarser starting grid)"
        )
    first = len(lattice.start()) * (
        sweep.n0 * sweep.unit if any(c.random for c in sweep.selected_cases().values()) else 1
    )
    if sweep.max_runs < first:
        unit = f" x {sweep.unit} points" if sweep.unit > 1 else ""
        raise ConfigError(
            f"`sweep.max_runs` must be >= the first round's {first} runs ({len(lattice.start())} "
            f"designs of the box at the starting spacing x n0 {sweep.n0}{unit}); got "
            f"{sweep.max_runs}"
        )
    cases = tuple(sweep.selected_cases().items())
    rules = {
        name: Rule(
            sweep.indifference,
            sweep.c_elec,
            sweep.risk_tolerance if sweep.constraint == "probability" else sweep.elec_tolerance,
            case.random,
            sweep.constraint,
            sweep.risk,
        )
        for name, case in cases
    }
    return Procedure(
        cases,
        lattice,
        schedule(sweep.n0, sweep.batch, sweep.growth, sweep.max_runs, sweep.unit),  # may refuse
        1.0 - sweep.pcs,
        sweep.max_runs,
        sweep.refine_at,
        sweep.base,
        sweep.seed,
        rules,
        sweep.sampler,
        sweep.refine_around == "leader",
        sampled_fields(sweep),
    )


# --- one case's procedure --------------------------------------------------------------------


@dataclass(frozen=True)
class RoundRecord:
    """One round of one case, as its decisions left it (the cube's ``round_*`` arrays)."""

    round: int
    samples: int  # per design in play
    runs: int  # used so far
    in_play: int  # designs in play after the round
    level: int
    pcs_estimate: float
    J: float  # the leader's J = E{pi_imp}, W
    J_lo: float  # its 95% interval, W
    J_hi: float
    leader: Key | None  # None: no design declared feasible
    certified: bool


@dataclass
class CaseRun:
    """One case's state between rounds.  A design's samples follow the schedule from its
    first round in play: it holds ``schedule[0]`` samples after that round, and goes one
    step further (``step``) in each round after which it is among the survivors with the
    fewest samples; the others wait for them.  Every count is a step of the schedule, so
    every design, and every pair, is judged on at most one set of data per step
    (docs/ADAPTIVE.md section 4)."""

    name: str
    case: Uncertainty
    random: bool
    in_play: list[Key] = field(default_factory=list)  # the designs sampled this round
    step: dict[Key, int] = field(default_factory=dict)  # schedule steps of each in play
    held: dict[Key, int] = field(default_factory=dict)  # samples counted in ``runs``
    level: int = 0
    runs: int = 0
    outcome: str | None = None
    last: Assessment | None = None
    feas: dict[Key, int] = field(default_factory=dict)
    added: dict[Key, int] = field(default_factory=dict)  # round a design entered
    left: dict[Key, tuple[int, int, Key | None]] = field(default_factory=dict)  # round, how, by
    feas_round: dict[Key, int] = field(default_factory=dict)
    events: list[str] = field(default_factory=list)
    history: list[RoundRecord] = field(default_factory=list)

    @property
    def open(self) -> bool:
        return self.outcome is None

    def samples(self, study: Procedure, key: Key, ahead: int = 0) -> int:
        """The samples ``key`` holds after this round (``ahead`` rounds later)."""
        if not self.random:
            return 1
        return study.schedule[self.step.get(key, 0) + ahead]


def _begin(study: Procedure, name: str, case: Uncertainty) -> CaseRun:
    c = CaseRun(name, case, case.random)
    start = study.lattice.start()
    c.in_play = list(start)
    return c


def _decide(study: Procedure, c: CaseRun, j: int, a: Assessment) -> None:
    """Record round j's decisions and set up round j + 1 (or the case's outcome)."""
    c.last = a
    for pos, key in enumerate(c.in_play):
        if c.feas.get(key, PENDING) == PENDING and a.feasibility[pos] != PENDING:
            c.feas_round[key] = j
        c.feas[key] = int(a.feasibility[pos])
        if a.left[pos] != IN_PLAY:
            by = c.in_play[a.beaten_by[pos]] if a.beaten_by[pos] >= 0 else None
            c.left[key] = (j, int(a.left[pos]), by)
    survivors = [c.in_play[i] for i in a.survivors]
    leader = c.in_play[a.leader] if a.leader >= 0 else None
    c.history.append(
        RoundRecord(
            j,
            max(c.samples(study, k) for k in c.in_play),
            c.runs,
            len(survivors),
            c.level,
            a.pcs_estimate,
            a.J,
            a.J_ci[0],
            a.J_ci[1],
            leader,
            bool(a.certified),
        )
    )
    if not survivors:
        c.outcome = "none feasible"
        return
    lowest = min(c.step.get(k, 0) for k in survivors)
    advance = [k for k in survivors if c.random and c.step.get(k, 0) == lowest]
    if advance and lowest + 1 >= len(study.schedule):
        c.outcome = "certified" if a.certified else "budget"
        c.events.append(f"round {j}: the survivors reached the schedule's last step")
        return
    more = sum(c.samples(study, k, 1) - c.samples(study, k) for k in advance)
    new = _refine(study, c, j, survivors, leader, a.certified, more)
    if a.certified and not new:
        c.outcome = "certified"
        return
    cost = more + len(new) * _first(study, c)
    if c.runs + cost > study.max_runs:
        c.outcome = "budget"
        c.events.append(
            f"round {j}: round {j + 1} would take the runs past the budget "
            f"({c.runs} + {cost} > {study.max_runs}): stopped"
        )
        return
    for k in advance:
        c.step[k] = c.step.get(k, 0) + 1
    c.in_play = survivors + new


def _first(study: Procedure, c: CaseRun) -> int:
    """The samples of a design's first round."""
    return study.schedule[0] if c.random else 1


def _refine(
    study: Procedure,
    c: CaseRun,
    j: int,
    survivors: list[Key],
    leader: Key | None,
    certified: bool,
    more: int,
) -> list[Key]:
    """The designs a refinement adds for round j + 1, if one is due (at most ``refine_at``
    designs in play, or the stop rule holds below the finest level): the next level's
    neighbours of the designs in play, or, if those would break the budget, of the leader
    alone; none if neither fits.  ``more`` is the survivors' own runs of round j + 1.  Sets
    the case's level when it refines."""
    lattice = study.lattice
    if not (len(survivors) <= study.refine_at or certified):
        return []
    level = c.level
    while level < lattice.levels:
        level += 1
        options = [] if study.around_leader else [(survivors, f"the {len(survivors)} in play")]
        if leader is not None and (survivors != [leader] or study.around_leader):
            options.append(([leader], "the leader"))
        found_any = False
        for around, label in options:
            cand = sorted({n for d in around for n in lattice.neighbours(d, level)} - set(c.added))
            if not cand:
                continue
            found_any = True
            cost = more + len(cand) * _first(study, c)
            if c.runs + cost <= study.max_runs:
                c.level = level
                c.events.append(
                    f"round {j}: refined to level {level}: {len(cand)} designs added around {label}"
                )
                return cand
            c.events.append(
                f"round {j}: refinement to level {level} around {label} not "
                f"made: its {len(cand)} designs would take the runs past the "
                "budget"
            )
        if found_any:
            return []  # a finer level would cost more still
    return []


# --- the runs: in memory, in the store ---------------------------------------------------------


class Runs:
    """The runs of every case and design, in memory and in the store.  Every design's
    samples are a prefix 0..n-1 (rounds add samples in order)."""

    def __init__(
        self,
        study: Procedure,
        cube: AdaptiveCube,
        executor,
        spec: solver.SolverSpec,
        progress: Callable[[int], Any] | None = None,
    ):
        self.study = study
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
        self.cube.register(self.study, keys)

    def have(self, case: str, key: Key) -> int:
        arr = self.imp.get((case, key))
        return 0 if arr is None else len(arr)

    def _draw(self, case: str, stop: int) -> dict[str, np.ndarray]:
        """The standardised draws of the case's first ``stop`` samples (the same at every
        design: common random numbers)."""
        fields = self.study.sampled
        have = self.draws.get(case, {v: np.empty(0) for v in fields})
        n = len(have[fields[0]])
        if n < stop:
            uncertainty = dict(self.study.cases)[case]
            more = draws(
                self.study.sampling,
                self.study.seed,
                case,
                uncertainty,
                np.arange(n, stop),
                fields=fields,
            )
            have = {v: np.concatenate([have[v], more[v]]) for v in fields}
            self.draws[case] = have
        return have

    def columns(self, case: str, key: Key, s0: int, s1: int) -> dict[str, np.ndarray]:
        ratio, gap = self.study.lattice.coords(key)
        g = {v: d[s0:s1] for v, d in self._draw(case, s1).items()}
        return sampled_columns(self.study.base, ratio, gap, g)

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
        out.update({k: flat[k] for k in self.study.sampled})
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

        fn = functools.partial(solve_tasks, self.study.base, self.spec)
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
        except Exception as exc:  # noqa: BLE001 - a bug or a store error: reported, kept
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
        of their replicates' means (``unit_means``)."""
        imp, elec, ok = stacked(
            [(self.imp[case, k], self.elec[case, k], self.ok[case, k]) for k in keys], counts
        )
        random = dict(self.study.cases)[case].random  # else one exact sample per design
        return unit_means(imp, elec, ok, self.study.sampling.points if random else 1)

    def exceedances(self, case: str, keys: list[Key], counts: list[int]):
        """Each design's OK runs with pi_elec > c_elec among its first ``counts`` samples,
        and its OK runs (the probability constraint), arrays of length m."""
        return exceedances(
            [(self.elec[case, k], self.ok[case, k]) for k in keys],
            counts,
            self.study.rules[case].c_elec,
        )


def exceedances(rows, counts: list[int], c_elec: float) -> tuple[np.ndarray, np.ndarray]:
    """(k, n) per design from its (pi_elec, ok) runs cut to its count: the OK runs above
    c_elec, and the OK runs."""
    k = np.array(
        [np.count_nonzero(o[:c] & (e[:c] > c_elec)) for (e, o), c in zip(rows, counts, strict=True)]
    )
    n = np.array([np.count_nonzero(o[:c]) for (_, o), c in zip(rows, counts, strict=True)])
    return k, n


def stacked(rows, counts: list[int]):
    """(pi_imp, pi_elec, ok) rows cut to their counts and stacked, (m, max count) each; the
    entries past a row's count are NaN and not OK."""
    r = max(counts)
    imp, elec = np.full((2, len(rows), r), np.nan)
    ok = np.zeros((len(rows), r), dtype=bool)
    for i, ((x, y, o), n) in enumerate(zip(rows, counts, strict=True)):
        imp[i, :n], elec[i, :n], ok[i, :n] = x[:n], y[:n], o[:n]
    return imp, elec, ok


def unit_means(imp: np.ndarray, elec: np.ndarray, ok: np.ndarray, points: int):
    """The independent units of (m, r) runs: plain draws as they are; RQMC replicates of
    ``points`` samples as the means of their OK points, a replicate OK when one of its
    points is (as ``analysis.unit_means`` forms them for a grid cube)."""
    if points == 1:
        return imp, elec, ok
    m, r = imp.shape
    shape = (m, r // points, points)
    okr = ok.reshape(shape)
    count = okr.sum(axis=2)
    mean = [
        np.where(okr, x.reshape(shape), 0.0).sum(axis=2) / np.maximum(count, 1) for x in (imp, elec)
    ]
    return mean[0], mean[1], count > 0


# --- the job ---------------------------------------------------------------------------------


def _fmt_key(study: Procedure, key: Key | None) -> str:
    if key is None:
        return "none"
    k, g = study.lattice.coords(key)
    return f"({k:.6g}, {g:.6g})"


def _span(counts: list[int]) -> str:
    lo, hi = min(counts), max(counts)
    return f"{lo}" if lo == hi else f"{lo} to {hi}"


def run_rounds(study: Procedure, runs, say=print, on_round=None) -> list[CaseRun]:
    """Every case's rounds until its outcome.  ``runs`` gives the samples: ``register(keys)``
    names new designs, ``obtain([(case, design, n), ...])`` makes each hold its first n
    samples (computing what is missing; returns the runs computed), and ``matrices(case,
    designs, r)`` returns their pi_imp, pi_elec and OK flags, (m, r) each (``Runs`` does
    it with the solver and the store; the tests with a closed form).  ``on_round(cases)``
    is called after each round's decisions."""
    cases = [_begin(study, name, case) for name, case in study.cases]
    j = 0
    while any(c.open for c in cases):
        j += 1
        active = [c for c in cases if c.open]
        requests = []
        for c in active:
            runs.register(c.in_play)
            for key in c.in_play:
                c.added.setdefault(key, j)
                n = c.samples(study, key)
                requests.append((c.name, key, n))
                c.runs += n - c.held.get(key, 0)
                c.held[key] = n
        t0 = time.perf_counter()
        computed = runs.obtain(requests)
        seconds = time.perf_counter() - t0
        for c in active:
            counts = [c.samples(study, k) for k in c.in_play]
            imp, elec, ok = runs.matrices(c.name, c.in_play, counts)
            levels = np.array([study.level(k) for k in c.in_play])
            feas = np.array([c.feas.get(k, PENDING) for k in c.in_play], dtype=np.int8)
            rule = study.rules[c.name]
            exceed = None
            if rule.constraint == "probability":
                exceed = runs.exceedances(c.name, c.in_play, counts)
            a = assess(imp, elec, ok, feas, levels, rule, exceed)
            n_in = len(c.in_play)
            _decide(study, c, j, a)
            out = n_in - len(a.survivors)
            lead = c.history[-1].leader
            say(
                f"round {j} {c.name}: level {c.history[-1].level}, {len(a.survivors)} in "
                f"play ({out} out), {_span(counts)} samples each, {c.runs} runs, est. PCS "
                f"{a.pcs_estimate:.3f}, leader {_fmt_key(study, lead)} J {a.J:.1f} W"
                + (f" [{a.J_ci[0]:.1f}, {a.J_ci[1]:.1f}]" if c.random else "")
                + (f" -> {OUTCOMES[c.outcome]}" if c.outcome else "")
            )
        if computed:
            say(f"round {j}: computed {computed} runs in {seconds:.1f} s")
        if on_round is not None:
            on_round(cases)
    return cases


@dataclass(frozen=True)
class Answer:
    """A case's answer, as the cube's root attribute ``optimum`` holds it (per case).  A case
    with no feasible design has no design, J or interval (None)."""

    runs: int
    outcome: str  # certified | budget | none feasible (OUTCOMES)
    indifference: float  # W, delta
    rounds: int
    level: int
    stiffness_ratio: float | None
    gap: float | None
    J: float | None
    J_ci: tuple[float, float] | None
    E_pi_elec: float | None
    E_pi_elec_ci: tuple[float, float] | None
    pcs: float
    pcs_kind: str  # certified | within (stopped at the budget) | exact | none
    survivors: tuple[tuple[float, float], ...]  # designs not separated within delta
    # W: at probability ``pcs``, J(answer) >= J(p*) - within (docs/ADAPTIVE.md section 7);
    # below delta when certified; inf when a survivor has too few samples; None: exact/none
    within: float | None = None
    # the paper's optimum of the case, and J(answer) - J(paper's) paired on the answer's
    # samples with its 95% interval (None: not on the lattice, or no answer)
    paper: tuple[float, float] | None = None
    vs_paper: float | None = None
    vs_paper_ci: tuple[float, float] | None = None
    paper_runs: int = 0  # runs of the paper's design beyond those the procedure made
    # the probability constraint: the answer's share of runs with pi_elec > c_elec and its
    # 95% binomial interval (None under the mean's)
    P_elec: float | None = None
    P_elec_ci: tuple[float, float] | None = None

    def pcs_text(self, target: float) -> str:
        """The probability of correct selection as a report gives it, with the digits the
        target needs (0.9999 is not rounded to 1.000)."""
        digits = max(3, len(f"{target:g}".partition(".")[2]))
        if self.pcs_kind == "exact":
            return "1 (exact)"
        if self.pcs_kind == "certified":
            return f"{self.pcs:.{digits}f} (certified)"
        if self.pcs_kind == "within":
            if self.within is None or not math.isfinite(self.within):
                return "not certified"
            return f"not certified ({self.pcs:.{digits}f} within {self.within:.1f} W)"
        if self.pcs_kind == "estimated":  # a cube of an earlier version
            return f"{self.pcs:.{digits}f} (estimated)"
        return "none"

    @property
    def found(self) -> bool:
        return self.J is not None

    def as_dict(self) -> dict[str, Any]:
        """Plain data, for JSON."""
        out = asdict(self)
        for k in ("J_ci", "E_pi_elec_ci", "paper", "vs_paper_ci", "P_elec_ci"):
            out[k] = None if out[k] is None else list(out[k])
        out["survivors"] = [list(s) for s in self.survivors]
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Answer:
        def pair(x):
            return None if x is None else (float(x[0]), float(x[1]))

        return cls(
            **{
                **d,
                "J_ci": pair(d["J_ci"]),
                "E_pi_elec_ci": pair(d["E_pi_elec_ci"]),
                "paper": pair(d.get("paper")),
                "vs_paper_ci": pair(d.get("vs_paper_ci")),
                "P_elec_ci": pair(d.get("P_elec_ci")),
                "survivors": tuple(pair(x) for x in d["survivors"]),
            }
        )


def answers(text: str) -> dict[str, Answer]:
    """The answers a cube's ``optimum`` attribute holds, per case."""
    import json

    return {case: Answer.from_dict(d) for case, d in json.loads(text).items()}


def answer(study: Procedure, c: CaseRun) -> Answer:
    """The case's answer."""
    a = c.last
    target = 1.0 - study.alpha
    base = {
        "runs": c.runs,
        "outcome": c.outcome,
        "indifference": study.rules[c.name].indifference,
        "rounds": len(c.history),
        "level": c.level,
    }
    if a is None or a.leader < 0:
        return Answer(
            **base,
            stiffness_ratio=None,
            gap=None,
            J=None,
            J_ci=None,
            E_pi_elec=None,
            E_pi_elec_ci=None,
            pcs=0.0,
            pcs_kind="none",
            survivors=(),
        )
    lead, surv = c.history[-1].leader, [c.in_play[i] for i in a.survivors]
    k, g = study.lattice.coords(lead)
    certified = c.outcome == "certified"
    within: float | None = a.within
    if not c.random:  # no Monte Carlo error: the best of the designs evaluated, exactly
        pcs, kind, within = 1.0, "exact", None
    else:  # a stop at the budget guarantees the weaker statement: within ``within`` W
        pcs, kind = target, ("certified" if certified else "within")
    return Answer(
        **base,
        stiffness_ratio=k,
        gap=g,
        J=a.J,
        J_ci=(a.J_ci[0], a.J_ci[1]),
        E_pi_elec=a.E_pi_elec,
        E_pi_elec_ci=(a.E_ci[0], a.E_ci[1]),
        pcs=pcs,
        pcs_kind=kind,
        survivors=tuple(study.lattice.coords(s) for s in surv if s != lead),
        within=within,
        **(
            {"P_elec": a.P_elec, "P_elec_ci": (a.P_ci[0], a.P_ci[1])}
            if math.isfinite(a.P_elec)
            else {}
        ),
    )


def answers_beside(
    study: Procedure, runs, cases: list[CaseRun], designs: dict[str, tuple[float, float]]
) -> dict[str, Answer]:
    """Each case's answer, with J(answer) - J(``designs[case]``) paired on the answer's
    samples and its two-sided 95% interval over the units.  The design is evaluated at the
    answer's samples, computing only what it lacks (all cases in one go), and the answer
    says what that cost beyond the procedure's own runs.  An answer stays as it is when
    there is none, or the case's design is not a point of the lattice."""
    from .selection import _interval

    out = {c.name: answer(study, c) for c in cases}
    pairs = {}
    for c in cases:
        design = designs.get(c.name)
        key = None if design is None else study.lattice.key_of(*design)
        if out[c.name].found and key is not None:
            pairs[c.name] = (c, c.history[-1].leader, key)
    if not pairs:
        return out
    runs.register([key for _, _, key in pairs.values()])
    runs.obtain([(name, key, c.held[lead]) for name, (c, lead, key) in pairs.items()])
    for name, (c, lead, key) in pairs.items():
        n = c.held[lead]
        imp, _, ok = runs.matrices(name, [lead, key], [n, n])
        d = (imp[0] - imp[1])[ok[0] & ok[1]]
        mean = float(d.mean()) if d.size else math.nan
        sd = float(d.std(ddof=1)) if d.size > 1 else math.nan
        out[name] = dataclasses.replace(
            out[name],
            paper=study.lattice.coords(key),
            vs_paper=mean,
            vs_paper_ci=_interval(int(d.size), mean, sd, c.random),
            paper_runs=max(0, n - c.held.get(key, 0)),
        )
    return out


def print_answer(optimum: dict[str, Answer], sweep: AdaptiveSweep) -> None:
    print(
        f"adaptive optimum per case, {sweep.bound}, delta "
        f"{sweep.indifference:g} W, target PCS {sweep.pcs:g}:"
    )
    for case, o in optimum.items():
        if not o.found:
            print(f"  {case}: {OUTCOMES[o.outcome]}; {o.runs} runs")
            continue
        rivals = ", ".join(f"({k:.6g}, {g:.6g})" for k, g in o.survivors) or "none"
        print(
            f"  {case}: ({o.stiffness_ratio:.6g}, {o.gap:.6g}); J {o.J:.1f} W "
            f"[{o.J_ci[0]:.1f}, {o.J_ci[1]:.1f}], E{{pi_elec}} {o.E_pi_elec:.3f} W "
            f"[{o.E_pi_elec_ci[0]:.3f}, {o.E_pi_elec_ci[1]:.3f}]"
            + (
                ""
                if o.P_elec is None or o.P_elec_ci is None
                else f", P(pi_elec > {sweep.c_elec:g} W) {o.P_elec:.3f} "
                f"[{o.P_elec_ci[0]:.3f}, {o.P_elec_ci[1]:.3f}]"
            )
            + f"; PCS {o.pcs_text(sweep.pcs)}"
            f" ({OUTCOMES[o.outcome]}); {o.runs} runs (a grid study "
            f"of the grid: {sweep.grid_runs(case)}); not separated within delta: "
            f"{rivals}"
            + (
                ""
                if o.vs_paper is None
                else f"; J - J(paper's {_fmt_pair(o.paper)}) {o.vs_paper:+.1f} W "
                f"[{o.vs_paper_ci[0]:+.1f}, {o.vs_paper_ci[1]:+.1f}] (paired; "
                f"{o.paper_runs} more runs)"
            )
        )


def _fmt_pair(design: tuple[float, float]) -> str:
    return f"({design[0]:.6g}, {design[1]:.6g})"
