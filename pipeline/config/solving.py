"""How each run is solved: the solver's settings and the model's switches."""

from __future__ import annotations

from dataclasses import dataclass

import solver

from .rules import ConfigError, _fail, _ReadOnly

# The options a SolverConf can set, per method, as the solver defines them (null takes the
# solver's default, which lives only in solver.EVENT_OPTIONS / solver.PAPER_OPTIONS).  The
# energy audit is for single runs only (solver.simulate), never a sweep's.
_METHOD_OPTIONS = {
    method: tuple(k for k in solver.method_options(method) if k != "audit")
    for method in solver.METHODS
}


@dataclass
class SolverConf(_ReadOnly):
    """How each run is solved.  An option left null takes the solver's default."""

    method: str = "event"
    T: float = 10.0  # s
    impact_power: str = "penetration"
    integrator: str | None = None  # event: dopri5 (default) | ark548
    rtol: float | None = None  # event
    max_steps: int | None = None
    max_switches: int | None = None  # event
    max_step: float | None = None  # event, s
    dt_free: float | None = None  # paper_rk4, s
    dt_impact: float | None = None  # paper_rk4, s
    approach: float | None = None  # paper_rk4, m

    def __post_init__(self) -> None:
        if self.method not in solver.METHODS:
            _fail("solver.method", self.method, f"one of {', '.join(solver.METHODS)}")
        own = _METHOD_OPTIONS[self.method]
        for names in _METHOD_OPTIONS.values():
            for k in names:
                if getattr(self, k) is not None and k not in own:
                    takes = ", ".join(own)
                    _fail(
                        f"solver.{k}",
                        getattr(self, k),
                        f"unset for method {self.method!r} (it takes {takes})",
                    )
        self.resolve(None)  # validated here, once
        self._seal()

    def resolve(self, model: dict[str, str] | None) -> solver.SolverSpec:
        """The settings resolved by the solver, defaults filled in, with the model's
        switches: what every run uses (``Config.spec``)."""
        options = {k: getattr(self, k) for k in _METHOD_OPTIONS[self.method]}
        options = {k: v for k, v in options.items() if v is not None}
        try:
            return solver.solver_spec(
                self.method, self.impact_power, self.T, model=model, **options
            )
        except (ValueError, TypeError) as exc:
            raise ConfigError(f"solver: {exc}") from None


@dataclass
class ModelConf(_ReadOnly):
    """Which form of the model: each switch selects the corrected form or one the paper
    prints (docs/MODEL.md section 3; ``solver.MODEL_SWITCHES``)."""

    rail_friction: str = "dissipative"  # dissipative | printed (eq. 11 as printed)
    contact_velocity: str = "exact"  # exact | printed (eq. 13's velocity decides contact)

    def __post_init__(self) -> None:
        for name, choices in solver.MODEL_SWITCHES.items():
            if getattr(self, name) not in choices:
                _fail(f"model.{name}", getattr(self, name), f"one of {', '.join(choices)}")
        self._seal()

    def as_dict(self) -> dict[str, str]:
        return {name: getattr(self, name) for name in solver.MODEL_SWITCHES}
