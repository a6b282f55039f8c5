"""The adaptive robust optimisation (docs/ADAPTIVE.md): rounds of runs and decisions in two
stages.

**Screening.**  Every design of the starting grid (the declared design space's grid, the
paper's 13 x 20 by default) enters play in round 1, on small units (replicates of
``screen_points``-point nets), and the designs that are clearly beaten or infeasible leave.
Its error levels are shared among the grid's designs by fixed, equal weights, fixed before
any run, and among its looks.

**Selection.**  Once the screening has narrowed play (at most ``select_at`` designs, or
its looks are spent), the designs still in contention and the refinement lattice around
every one of them go on, on **fresh** samples (an independent stream of draws, replicates
of ``points``-point nets) and fresh statistics.  Conditional on the set the screening
handed over, its data is independent of the screening's, so its error levels may be
shared among that set's designs (docs/ADAPTIVE.md section 7).  It stops when the leader's
certifiable gap, the largest upper bound of J_i - J_leader over the rivals, is below delta.

The cases go round by round together, so that one round's runs fill the workers.

Restart: every run is stored as it is computed, and every decision is a pure function of
the stored runs.  A resumed study replays its rounds from round 1, computing only the
runs the store lacks, so it reaches the same decisions and the same answer bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

import solver

from ...config import ConfigError
from ...plan import sampled_fields
from ...sampling import (
    CONFIRM_STREAM,
    PAPER_VARIABLES,
    RESCREEN_STREAM,
    SELECT_STREAM,
    Sampling,
    Uncertainty,
)
from . import console
from .conf import AdaptiveSweep
from .lattice import Lattice, make_lattice
from .records import Answer, CaseState, Key, RoundRecord
from .selection import ADVANCED, IN_PLAY, PENDING, Assessment, Rule, assess

SCREEN = 0  # the first stage: the grid


@dataclass(frozen=True)
class Stage:
    """One stage of the procedure: how its samples are drawn, its schedule, and its shares
    of alpha for the comparison and the feasibility bounds."""

    name: str  # screen, rescreen, select or confirm
    refine: bool  # the designs handed to it bring the refinement lattice around them
    sampling: Sampling
    stream: int | None  # the draws' stream (None: the study's own, as sweep=robust's)
    schedule: tuple[int, ...]  # samples per design after each step: whole units
    alpha_compare: float
    alpha_feasible: float

    @property
    def looks(self) -> int:
        return len(self.schedule)

    @classmethod
    def sharing(
        cls,
        name: str,
        refine: bool,
        sampling: Sampling,
        stream: int | None,
        schedule: tuple[int, ...],
        alpha: float,
        feasible: float,
    ) -> Stage:
        """A stage whose share of the error budget is ``alpha``, ``feasible`` of it for
        its feasibility bounds and the rest for its comparisons."""
        return cls(
            name, refine, sampling, stream, schedule, alpha * (1 - feasible), alpha * feasible
        )


@dataclass(frozen=True)
class Procedure:
    """What the procedure needs besides the runs: the lattice, the two stages, the budget
    and the rules.  Built from a validated configuration."""

    cases: tuple[tuple[str, Uncertainty], ...]
    lattice: Lattice
    stages: tuple[Stage, ...]  # screen (the grid), then each on the last one's survivors
    alpha: float
    max_runs: int
    select_at: int
    base: solver.Parameters
    seed: int
    rules: dict[str, Rule]
    sampled: tuple[str, ...] = PAPER_VARIABLES  # the sampled inputs, stored beside the runs

    @property
    def grid_size(self) -> int:
        """The screened designs: the starting grid in the box."""
        return len(self.lattice.start())

    def levels(self, stage: int, members: int) -> tuple[float, float]:
        """The one-sided error levels (feasibility, comparison) of each bound of a stage
        whose play holds ``members`` designs at its start, in any of its looks.  Screening:
        alpha's share over the grid's designs (the same weight each, fixed before any run)
        and the looks.  Selection: over the designs handed to it (a bound on a pair holds
        one fixed design against each other one, so ``members`` - 1 of them) and its
        looks; valid because its data is independent of the set (docs/ADAPTIVE.md section
        7)."""
        s = self.stages[stage]
        if stage == SCREEN:  # the grid's designs, weighed alike before any run
            n = self.grid_size
            return s.alpha_feasible / (n * s.looks), s.alpha_compare / (n * s.looks)
        return (
            s.alpha_feasible / (max(members, 1) * s.looks),
            s.alpha_compare / (max(members - 1, 1) * s.looks),
        )


def schedule(n0: int, batch: int, growth: float, max_runs: int, unit: int, looks: int):
    """The samples per design after each step: u_1 = n0, u_{j+1} = u_j + max(batch,
    ceil(growth u_j)) units of ``unit`` samples, while u_j unit <= max_runs, for at most
    ``looks`` steps."""
    out = [n0]
    while len(out) < looks:
        nxt = out[-1] + max(batch, math.ceil(growth * out[-1]))
        if nxt * unit > max_runs:
            break
        out.append(nxt)
    return tuple(u * unit for u in out)


MAX_LATTICE = 10_000_000  # points of the finest lattice in the box
MAX_LOOKS_CHANCE = 30  # the looks a stage may take on to reach the chance constraint's runs
CHANCE_LOOKS_AFTER = 3  # and the looks it takes on after that
SELECT_SIZE = 50  # a selection's designs, as the chance constraint's looks assume them


def make_procedure(sweep: AdaptiveSweep) -> Procedure:
    """The procedure of a validated configuration; ``ConfigError`` if its lattice would be
    absurdly large (checked before anything is allocated)."""
    lattice = make_lattice(sweep.stiffness_ratio, sweep.gap, sweep.refine_levels, sweep.box)
    points = lattice.stiffness.size * lattice.gap.size
    if points > MAX_LATTICE:
        raise ConfigError(
            f"`sweep.refine_levels` must leave at most {MAX_LATTICE:,} designs on the finest "
            f"lattice in the box; got {sweep.refine_levels}, which makes {points:,} (fewer "
            "levels, a smaller box or a coarser starting grid)"
        )
    random = any(c.random for c in sweep.selected_cases().values())
    screen_unit = sweep.screen_sampler.points
    first = len(lattice.start()) * (sweep.screen_n0 * screen_unit if random else 1)
    if sweep.max_runs < first:
        unit = f" x {screen_unit} points" if screen_unit > 1 else ""
        raise ConfigError(
            f"`sweep.max_runs` must be >= the screening's first {first} runs "
            f"({len(lattice.start())} designs of the grid in the box x screen_n0 "
            f"{sweep.screen_n0}{unit}); got {sweep.max_runs}"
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
    alpha = 1.0 - sweep.pcs
    split, f = sweep.alpha_split, sweep.feasible_share
    grid = len(lattice.start())

    def reaching(n0: int, unit: int, looks: int, share: float, members: int) -> tuple[int, ...]:
        """The schedule, with more looks if the chance constraint needs them: a design with
        no exceedance is declared feasible once 1 - L^(1/N) < risk + eps, N of about
        ln(1/L) / (risk + eps) runs, L the stage's level, which the looks divide."""
        out = schedule(n0, sweep.batch, sweep.growth, sweep.max_runs, unit, looks)
        if sweep.constraint != "probability":
            return out
        extra = CHANCE_LOOKS_AFTER  # looks to decide the rest once a design is feasible
        while looks < MAX_LOOKS_CHANCE:
            level = alpha * share * f / (members * len(out))
            if out[-1] >= math.log(1.0 / level) / (sweep.risk + sweep.risk_tolerance):
                if extra == 0:
                    break
                extra -= 1
            looks += 1
            longer = schedule(n0, sweep.batch, sweep.growth, sweep.max_runs, unit, looks)
            if len(longer) == len(out):  # the budget allows no more
                break
            out = longer
        return out

    screen = reaching(sweep.screen_n0, screen_unit, sweep.screen_looks, split["screen"], grid)
    select = reaching(sweep.n0, sweep.unit, sweep.looks, split["select"], SELECT_SIZE)
    after = sweep.refine_after  # the stage whose survivors bring the refinement lattice
    rescreen = split["rescreen"] > 0
    specs = (
        ("screen", False, sweep.screen_sampler, None, screen),
        (
            "rescreen",
            after == "screen",
            sweep.screen_sampler,
            RESCREEN_STREAM,
            screen[: sweep.rescreen_looks],
        ),
        ("select", after == "screen" and not rescreen, sweep.sampler, SELECT_STREAM, select),
        ("confirm", after == "select", sweep.sampler, CONFIRM_STREAM, select),
    )
    stages = tuple(
        Stage.sharing(name, refine, units, stream, sched, alpha * split[name], f)
        for name, refine, units, stream, sched in specs
        if split[name] > 0  # a stage of no share is left out
    )
    return Procedure(
        cases,
        lattice,
        stages,
        alpha,
        sweep.max_runs,
        sweep.select_at,
        sweep.base,
        sweep.seed,
        rules,
        sampled_fields(sweep),
    )


# --- one case's procedure --------------------------------------------------------------------


@dataclass
class CaseRun:
    """One case's state between rounds.  A design's samples follow its stage's schedule
    from its first round in play: it holds ``schedule[0]`` samples after that round, and
    goes one step further (``step``) in each round after which it is open (its decision
    not yet made) and among the open designs with the fewest samples; the others wait.
    Every count is a step of the schedule, so every design, and every pair, is judged on
    at most one set of data per step (docs/ADAPTIVE.md section 4)."""

    name: str
    case: Uncertainty
    random: bool
    stage: int = SCREEN
    members: int = 0  # designs in play at the stage's start (its levels' share)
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
    refined: int = 0  # designs of the refinement lattice evaluated
    unrefined: int = 0  # designs of it around the contenders left out (the budget)

    @property
    def open(self) -> bool:
        return self.outcome is None

    def state(self) -> CaseState:
        """Its decisions so far, as plain data: what the cube keeps of it."""
        return CaseState(
            name=self.name,
            added=dict(self.added),
            feasibility=dict(self.feas),
            feasibility_round=dict(self.feas_round),
            left=dict(self.left),
            rounds=tuple(self.history),
            events=tuple(self.events),
        )

    def samples(self, procedure: Procedure, key: Key, ahead: int = 0) -> int:
        """The samples ``key`` holds after this round (``ahead`` rounds later)."""
        if not self.random:
            return 1
        return procedure.stages[key[2]].schedule[self.step.get(key, 0) + ahead]


def _begin(procedure: Procedure, name: str, case: Uncertainty) -> CaseRun:
    c = CaseRun(name, case, case.random)
    c.in_play = [(k, g, SCREEN) for k, g in procedure.lattice.start()]
    c.members = len(c.in_play)
    return c


def _decide(procedure: Procedure, c: CaseRun, j: int, a: Assessment) -> None:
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
            c.stage,
            max(c.samples(procedure, k) for k in c.in_play),
            c.runs,
            len(survivors),
            c.level,
            a.within,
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
    schedule = procedure.stages[c.stage].schedule
    # only the designs whose decision is open get more samples: the leader, and each rival
    # whose comparison with it is not yet within delta (docs/ADAPTIVE.md section 3)
    pos = {k: i for i, k in enumerate(c.in_play)}
    gaps = a.gap if a.gap is not None else np.full(len(c.in_play), np.nan)
    rule = procedure.rules[c.name]
    waits = a.dominated if a.dominated is not None else np.zeros(len(c.in_play), bool)
    open_ = [
        k
        for k in survivors
        if k == leader or not (gaps[pos[k]] < rule.indifference or waits[pos[k]])
    ]
    open_ = open_ or survivors
    lowest = min(c.step.get(k, 0) for k in open_)
    advance = [k for k in open_ if c.random and c.step.get(k, 0) == lowest]
    spent = not c.random or (advance and lowest + 1 >= len(schedule))
    if not c.random:  # exact values: the grid, then once the lattice around the best
        if c.stage == SCREEN and procedure.lattice.levels > 0:
            _next_stage(procedure, c, j, survivors, a.certified)
        else:
            c.outcome = "certified"
        return
    has_next = c.stage + 1 < len(procedure.stages)
    refines = has_next and procedure.stages[c.stage + 1].refine and procedure.lattice.levels > 0
    if a.certified and not refines:
        c.outcome = "certified"
        return
    ends = spent or a.certified or (c.stage == SCREEN and len(survivors) <= procedure.select_at)
    if has_next and ends:
        _next_stage(procedure, c, j, survivors, a.certified)
        return
    if spent:
        c.outcome = "budget"
        c.events.append(f"round {j}: the survivors reached the schedule's last step")
        return
    cost = sum(c.samples(procedure, k, 1) - c.samples(procedure, k) for k in advance)
    if c.runs + cost > procedure.max_runs:
        c.outcome = "budget"
        c.events.append(
            f"round {j}: round {j + 1} would take the runs past the budget "
            f"({c.runs} + {cost} > {procedure.max_runs}): stopped"
        )
        return
    for k in advance:
        c.step[k] = c.step.get(k, 0) + 1
    c.in_play = survivors


def _next_stage(
    procedure: Procedure, c: CaseRun, j: int, survivors: list[Key], certified: bool
) -> None:
    """A stage's end: its designs in contention go on to the next stage, on fresh samples
    of that stage's own stream, each with the feasibility declared so far.  At the
    screening's end the refinement lattice around every one of them (each finer level's 8
    neighbours, inside the box) goes on with them.  A case without noise needs no fresh
    samples: its designs keep their exact values, and the refined ones are evaluated once.
    With nothing to refine, a screening that certified its leader is the answer."""
    lattice = procedure.lattice
    around = sorted({k[:2] for k in survivors})
    refined: set[tuple[int, int]] = set()
    if not c.random or procedure.stages[c.stage + 1].refine:
        grid = set(lattice.start())
        for level in range(1, lattice.levels + 1):
            for d in around:
                refined.update(n for n in lattice.neighbours(d, level) if n not in grid)
        refined -= set(around)
        if not refined and (certified or not c.random):
            c.outcome = "certified" if certified else "budget"
            return
    stage = c.stage + 1 if c.random else SCREEN
    carried = [(k, g, stage) for k, g in around]
    new = [(k, g, stage) for k, g in sorted(refined)]
    per = procedure.stages[c.stage + 1].schedule[0] if c.random else 1
    cost = per * (len(carried) + len(new)) if c.random else len(new)
    name = procedure.stages[min(c.stage + 1, len(procedure.stages) - 1)].name
    if c.runs + cost > procedure.max_runs:
        # a stage that certified its leader keeps its answer: the designs it would have
        # handed on are named as not evaluated
        c.outcome = "certified" if certified else "budget"
        c.unrefined = len(new)
        c.events.append(
            f"round {j}: the {name}'s {len(carried) + len(new)} designs would take the runs "
            f"past the budget ({c.runs} + {cost} > {procedure.max_runs}): stopped"
            + (f"; the {len(new)} refined designs around them were not evaluated" if new else "")
        )
        return
    if c.random:
        for key in survivors:
            c.left[key] = (j, ADVANCED, None)
        for key, old in zip(carried, sorted(survivors), strict=True):
            c.feas[key] = c.feas.get(old, PENDING)
            if old in c.feas_round:
                c.feas_round[key] = c.feas_round[old]
    if new:
        c.level = lattice.levels
        c.refined = len(new)
    c.stage += 1
    c.members = len(carried) + len(new)
    c.step = {}
    c.in_play = carried + new
    c.events.append(
        f"round {j}: the {procedure.stages[c.stage - 1].name} ended with {len(survivors)} in "
        "contention; "
        f"the {name} takes them"
        + (f" and the {len(new)} designs of the refinement lattice around them" if new else "")
        + (", on fresh samples" if c.random else "")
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


# --- the job ---------------------------------------------------------------------------------


def run_rounds(procedure: Procedure, runs, say=print, on_round=None) -> list[CaseRun]:
    """Every case's rounds until its outcome.  ``runs`` gives the samples: ``register(keys)``
    names new designs, ``obtain([(case, design, n), ...])`` makes each hold its first n
    samples (computing what is missing; returns the runs computed), and ``matrices(case,
    designs, r)`` returns their pi_imp, pi_elec and OK flags, (m, r) each (``Runs`` does
    it with the solver and the store; the tests with a closed form).  ``on_round(cases)``
    is called after each round's decisions."""
    cases = [_begin(procedure, name, case) for name, case in procedure.cases]
    j = 0
    while any(c.open for c in cases):
        j += 1
        active = [c for c in cases if c.open]
        requests = []
        for c in active:
            runs.register(c.in_play)
            for key in c.in_play:
                c.added.setdefault(key, j)
                n = c.samples(procedure, key)
                requests.append((c.name, key, n))
                c.runs += n - c.held.get(key, 0)
                c.held[key] = n
        t0 = time.perf_counter()
        computed = runs.obtain(requests)
        seconds = time.perf_counter() - t0
        for c in active:
            counts = [c.samples(procedure, k) for k in c.in_play]
            imp, elec, ok = runs.matrices(c.name, c.in_play, counts)
            feas_level, compare_level = procedure.levels(c.stage, c.members)
            levels = np.full(len(c.in_play), feas_level)
            compare = np.full(len(c.in_play), compare_level)
            feas = np.array([c.feas.get(k, PENDING) for k in c.in_play], dtype=np.int8)
            rule = procedure.rules[c.name]
            exceed = None
            if rule.constraint == "probability":
                exceed = runs.exceedances(c.name, c.in_play, counts)
            a = assess(imp, elec, ok, feas, levels, rule, exceed, compare)
            n_in = len(c.in_play)
            stage = c.stage
            _decide(procedure, c, j, a)
            say(console.round_line(procedure, c, j, stage, counts, n_in, a))
        if computed:
            say(f"round {j}: computed {computed} runs in {seconds:.1f} s")
        if on_round is not None:
            on_round(cases)
    return cases


def answer(procedure: Procedure, c: CaseRun) -> Answer:
    """The case's answer."""
    a = c.last
    target = 1.0 - procedure.alpha
    base = {
        "runs": c.runs,
        "outcome": c.outcome,
        "indifference": procedure.rules[c.name].indifference,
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
    k, g = procedure.lattice.coords(lead)
    base["grid_designs"] = procedure.grid_size
    base["refined_designs"] = c.refined
    base["unrefined_designs"] = c.unrefined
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
        survivors=tuple(procedure.lattice.coords(s) for s in surv if s != lead),
        within=within,
        **(
            {"P_elec": a.P_elec, "P_elec_ci": (a.P_ci[0], a.P_ci[1])}
            if math.isfinite(a.P_elec)
            else {}
        ),
    )


def answers_beside(
    procedure: Procedure, runs, cases: list[CaseRun], designs: dict[str, tuple[float, float]]
) -> dict[str, Answer]:
    """Each case's answer, with J(answer) - J(``designs[case]``) paired on the answer's
    samples and its two-sided 95% interval over the units.  The design is evaluated at the
    answer's samples, computing only what it lacks (all cases in one go), and the answer
    says what that cost beyond the procedure's own runs.  An answer stays as it is when
    there is none, or the case's design is not a point of the lattice."""
    from .selection import _interval

    out = {c.name: answer(procedure, c) for c in cases}
    pairs = {}
    for c in cases:
        design = designs.get(c.name)
        at = None if design is None else procedure.lattice.key_of(*design)
        if out[c.name].found and at is not None:
            lead = c.history[-1].leader
            pairs[c.name] = (c, lead, (*at, lead[2]))  # on the answer's own samples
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
            paper=procedure.lattice.coords(key),
            vs_paper=mean,
            vs_paper_ci=_interval(int(d.size), mean, sd, c.random),
            paper_runs=max(0, n - c.held.get(key, 0)),
        )
    return out
