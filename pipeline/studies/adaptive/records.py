"""The adaptive study's records, plain data: a case's answer, as the cube's root attribute
``optimum`` holds it, with the sentences that say it; a round of a case, and a case's
decisions after a round, as the cube stores them.  The procedure (``procedure``) decides
their values; the cube (``cube.AdaptiveCube.write_state``) is handed them."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from ...meta import CubeMeta

# A design entry: a design's indices on the finest lattice and the stage it is sampled in
# (a design in contention at the screening's end is one entry in each stage)
Key = tuple[int, int, int]


@dataclass(frozen=True)
class RoundRecord:
    """One round of one case, as its decisions left it (the cube's ``round_*`` arrays)."""

    round: int
    stage: int  # its index in ``Procedure.stages``
    samples: int  # per design in play
    runs: int  # used so far
    in_play: int  # designs in play after the round
    level: int
    within: float  # the certifiable gap: max UCB(J_i - J_leader) over the rivals, W
    pcs_estimate: float  # a plug-in estimate, kept in the store only (section 7)
    J: float  # the leader's J = E{pi_imp}, W
    J_lo: float  # its 95% interval, W
    J_hi: float
    leader: Key | None  # None: no design declared feasible
    certified: bool


@dataclass(frozen=True)
class CaseState:
    """A case's decisions after a round, as the cube keeps them: the round each design
    entered, its feasibility and the round of it, how and when it left (and the design
    that beat it), the round records and the event log."""

    name: str
    added: Mapping[Key, int]
    feasibility: Mapping[Key, int]
    feasibility_round: Mapping[Key, int]
    left: Mapping[Key, tuple[int, int, Key | None]]
    rounds: tuple[RoundRecord, ...]
    events: tuple[str, ...]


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
    # what the certificate covers: the screened designs of the grid, and the designs of
    # the refinement lattice around those in contention that the selection evaluated
    grid_designs: int = 0
    refined_designs: int = 0
    unrefined_designs: int = 0  # around the contenders, not evaluated: the budget

    def pcs_text(self, target: float) -> str:
        """The verdict, said once: 'certified at 0.95', 'exact', 'not certified: within
        37.9 W at 0.95' (the target printed with the digits it needs)."""
        t = f"{target:g}"
        if self.pcs_kind == "exact":
            return "exact"
        if self.pcs_kind == "certified":
            return f"certified at {t}"
        if self.pcs_kind == "within":
            if self.within is None or not math.isfinite(self.within):
                return "not certified"
            return f"not certified: within {self.within:.1f} W at {t}"
        return "none"

    def covers(self) -> str:
        """The set the certificate is over, as the console and the report say it."""
        refined = (
            f" and the {self.refined_designs} refined ones evaluated"
            if self.refined_designs
            else ""
        )
        left = (
            f" (the {self.unrefined_designs} refined designs around those in contention were "
            "not evaluated: the budget)"
            if self.unrefined_designs
            else ""
        )
        return f"the best of the {self.grid_designs} grid designs{refined}{left}"

    def claim(self, target: float) -> str:
        """The verdict and what it covers, said once: 'certified at 0.95: within 10 W of the
        best of the 260 grid designs and the 24 refined ones evaluated'; 'not certified:
        within 37.9 W at 0.95 of the best of ...'; 'exact: the best of ...'."""
        t = f"{target:g}"
        if self.pcs_kind == "exact":
            return f"exact: {self.covers()}"
        if self.pcs_kind == "certified":
            return f"certified at {t}: within {self.indifference:g} W of {self.covers()}"
        if self.pcs_kind == "within" and self.within is not None and math.isfinite(self.within):
            return f"not certified: within {self.within:.1f} W at {t} of {self.covers()}"
        if self.pcs_kind == "within":
            return "not certified: no bound yet"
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


def answers(meta: CubeMeta) -> dict[str, Answer]:
    """The answers a cube's ``optimum`` attribute holds, per case."""
    return {case: Answer.from_dict(d) for case, d in meta.optimum.items()}
