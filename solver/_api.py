"""The public facade: validation, defaults and friendly types around the kernels."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Any

import numpy as np

from . import _cache
from . import _layout as L
from ._event import (
    DRIVERS,
    IMEX,
    EventOptions,
    event_tableau,
    integrate_batch,
    integrate_batch_imex,
)
from ._layout import MESSAGES, Status
from ._output import N_PHYS, Recorder, new_recorder
from ._paper import PaperOptions, integrate_paper, integrate_paper_batch
from ._params import FIELDS, Parameters, check_column
from ._stability import paper_unstable, step_problems
from ._tableau import ARK548, DOPRI5, RK4

# The impact-power forms (docs/MODEL.md section 3 item 4): the barrier spring's power
# k_i delta v, eq. (16) as printed k_i (x + h) v, and the whole power the barrier absorbs,
# (k_i delta + c_i v) v.
IMPACT_POWERS = ("penetration", "position", "barrier_force")
# The model's switches (docs/MODEL.md section 3): each selects the corrected form (first)
# or a form the paper prints.  ``rail_friction``: the cart-rail friction of eq. (11),
# +c_ext D^2 s^2 in the bracket (dissipative) or the printed -c_ext D^2 s^2 (a rail that
# injects energy).  ``contact_velocity``: the velocity whose sign decides contact, the
# exact v = h_dot - D alpha_dot sin(alpha) or eq. (13)'s printed h_dot - D alpha_dot
# cos(alpha) (the contact force's damper always acts on v, as eqs. 11-12 print it).
MODEL_SWITCHES: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "rail_friction": ("dissipative", "printed"),
        "contact_velocity": ("exact", "printed"),
    }
)
DEFAULT_MODEL: Mapping[str, str] = MappingProxyType({k: v[0] for k, v in MODEL_SWITCHES.items()})

# Method options and their defaults.  rtol is the event method's relative tolerance; each
# state's error is weighted by rtol * max(scale, |y|) with scales (1 rad, nu/k_e, nu/r,
# Delta, Delta nu/k_e), so it is also the absolute tolerance in those units.
EVENT_OPTIONS: Mapping[str, Any] = MappingProxyType(
    {
        "integrator": "dopri5",  # the step: see _EVENT_TABLEAUS
        "rtol": None,  # None: the integrator's own, DEFAULT_RTOL
        "max_steps": 1_000_000,
        "max_switches": 100_000,
        "max_step": math.inf,
        "audit": False,
    }
)
PAPER_OPTIONS: Mapping[str, Any] = MappingProxyType(
    {
        "dt_free": 1e-4,
        "dt_impact": 1e-5,
        "approach": 1e-3,
        "max_steps": 50_000_000,
    }
)
_PI_CONTROL_BETA = 0.04  # Hairer's DOPRI5 value
# The event method's steps (solver/_tableau.py says which to use when, with the
# measurements): the explicit Dormand-Prince 5(4), the default, whose steps the armature
# circuit's stability bounds to ~2 ms on the paper's motor, and the IMEX ARK5(4)8L[2]SA,
# implicit in the circuit, which no such bound holds.
_EVENT_TABLEAUS: Mapping[str, Any] = MappingProxyType(
    {
        "ark548": event_tableau(ARK548),
        "dopri5": event_tableau(DOPRI5),
    }
)
INTEGRATORS = tuple(_EVENT_TABLEAUS)
# Each integrator's default rtol: the loosest at which the grazing designs of
# tests/test_grazing.py keep exact counts (the study's most demanding accuracy), which puts
# pi_imp and pi_elec within 1.5e-5 of docs/MODEL.md section 9 (scripts/bench_solver.py).
# DOPRI5's stability-bound steps beat its tolerance by far; the IMEX step, free of that
# bound, meets it, so it needs a tighter one.
DEFAULT_RTOL: Mapping[str, float] = MappingProxyType({"dopri5": 1e-5, "ark548": 3e-6})


def _check_event(opts: dict[str, Any]) -> None:
    i = opts["integrator"]
    if not (isinstance(i, str) and i in _EVENT_TABLEAUS):
        raise ValueError(f"`integrator` must be one of {', '.join(INTEGRATORS)}; got {i!r}")
    if opts["rtol"] is None:
        opts["rtol"] = DEFAULT_RTOL[i]
    r = opts["rtol"]
    if not (_is_real(r) and 1e-13 <= r <= 1e-2):
        raise ValueError(f"`rtol` must be a number in [1e-13, 1e-2]; got {r!r}")
    m = opts["max_step"]
    if not (_is_real(m) and m > 0.0):
        raise ValueError(f"`max_step` must be a number > 0 s; got {m!r}")
    if not isinstance(opts["audit"], (bool, np.bool_)):
        raise ValueError(f"`audit` must be True or False; got {opts['audit']!r}")
    opts["audit"] = bool(opts["audit"])


def _check_paper(opts: dict[str, Any]) -> None:
    for name in ("dt_free", "dt_impact"):
        v = opts[name]
        if not (_is_real(v) and math.isfinite(v) and v > 0.0):
            raise ValueError(f"`{name}` must be finite and > 0 s; got {v!r}")
    v = opts["approach"]  # 0 refines only inside the barrier
    if not (_is_real(v) and math.isfinite(v) and v >= 0.0):
        raise ValueError(f"`approach` must be finite and >= 0 m; got {v!r}")


# The kernels' arguments, typed as numba compiled them (a float given as an int would
# compile a second specialisation).
def _velocity_mix(spec: SolverSpec) -> float:
    return 1.0 if spec.switch("contact_velocity") == "printed" else 0.0


def _event_options(spec: SolverSpec) -> EventOptions:
    opts = dict(spec.options)
    return EventOptions(
        float(spec.T),
        float(opts["rtol"]),
        int(opts["max_steps"]),
        int(opts["max_switches"]),
        float(opts["max_step"]),
        _PI_CONTROL_BETA,
        _velocity_mix(spec),
        spec.impact_power == "barrier_force",
    )


def _paper_options(spec: SolverSpec) -> PaperOptions:
    opts = dict(spec.options)
    return PaperOptions(
        float(spec.T),
        float(opts["dt_free"]),
        float(opts["dt_impact"]),
        float(opts["approach"]),
        int(opts["max_steps"]),
        _velocity_mix(spec),
    )


def _run_event(row, spec, rec, out) -> None:
    tab = _EVENT_TABLEAUS[spec.option("integrator")]
    run = DRIVERS[tab.kind == IMEX, bool(spec.option("audit"))]
    run(row, tab, _event_options(spec), rec, out)


def _batch_event(rows, spec, out) -> None:
    tab = _EVENT_TABLEAUS[spec.option("integrator")]
    batch = integrate_batch_imex if tab.kind == IMEX else integrate_batch
    batch(rows, tab, _event_options(spec), out)


def _not_run(rows: np.ndarray, out: np.ndarray, status: int) -> None:
    """Output rows of runs that were not made: no metric, no step, the initial state."""
    out[:] = np.nan
    for slot in (L.O_N_IMP, L.O_N_SLIDE, L.O_N_STEPS, L.O_N_REJECTED, L.O_N_SWITCHES):
        out[:, slot] = 0.0
    out[:, L.O_N_RECORD] = 0.0
    out[:, L.O_SLIDE_TIME] = 0.0
    out[:, L.O_MAX_PEN] = 0.0
    out[:, L.O_T_END] = 0.0
    out[:, L.O_Y0 : L.O_Y4 + 1] = 0.0
    out[:, L.O_Y2] = rows[:, FIELDS.index("nu")] / rows[:, FIELDS.index("r")]  # eq. (14)
    out[:, L.O_STATUS] = status


def _paper_unstable(rows: np.ndarray, spec: SolverSpec) -> np.ndarray:
    return paper_unstable(rows, float(spec.option("dt_free")), float(spec.option("dt_impact")))


def _run_paper(row, spec, rec, out) -> None:
    if _paper_unstable(row, spec)[0]:
        _not_run(np.atleast_2d(row), out.reshape(1, -1), L.ST_UNSTABLE)
        return
    integrate_paper(row, RK4.b, _paper_options(spec), rec, out)


def _batch_paper(rows, spec, out) -> None:
    bad = _paper_unstable(rows, spec)
    if not bad.any():
        integrate_paper_batch(rows, RK4.b, _paper_options(spec), out)
        return
    _not_run(rows[bad], view := out[bad], L.ST_UNSTABLE)
    out[bad] = view
    if (~bad).any():
        good = out[~bad]
        integrate_paper_batch(np.ascontiguousarray(rows[~bad]), RK4.b, _paper_options(spec), good)
        out[~bad] = good


@dataclass(frozen=True)
class _Method:
    """An integration method as the facade sees it: its options with their defaults, the
    checks of its own options (the integer budgets are checked for every method), and its
    kernels, called as run(row, spec, recorder, out) and batch(rows, spec, out) with the
    run's resolved ``SolverSpec``."""

    defaults: Mapping[str, Any]
    check: Callable[[dict[str, Any]], None]
    run: Callable[[np.ndarray, SolverSpec, Recorder, np.ndarray], None]
    batch: Callable[[np.ndarray, SolverSpec, np.ndarray], None]


# The one registry of methods: a new method is an entry here (and its kernels).
_METHODS: Mapping[str, _Method] = MappingProxyType(
    {
        "event": _Method(EVENT_OPTIONS, _check_event, _run_event, _batch_event),
        "paper_rk4": _Method(PAPER_OPTIONS, _check_paper, _run_paper, _batch_paper),
    }
)
METHODS = tuple(_METHODS)


def method_options(method: str) -> Mapping[str, Any]:
    """A method's options and their defaults (read-only), from the registry."""
    if method not in _METHODS:
        raise ValueError(f"`method` must be one of {', '.join(METHODS)}; got {method!r}")
    return _METHODS[method].defaults


@dataclass(frozen=True)
class Trajectory:
    """A recorded run: one row per accepted step and two per switch (before and after).

    ``mode`` is 0 free, 1 contact, 2 sliding; ``barrier_force`` is F_b (N)."""

    t: np.ndarray
    alpha: np.ndarray
    alpha_dot: np.ndarray
    current: np.ndarray
    h: np.ndarray
    h_dot: np.ndarray
    mode: np.ndarray
    barrier_force: np.ndarray


@dataclass(frozen=True)
class Result:
    """Metrics of one run (docs/MODEL.md section 4); powers are NaN unless ``status`` is OK.

    Counts, times and the penetration cover the run up to ``t_end`` (also for a run that
    stopped early).  A contact or sliding phase still open at T counts as an impact or a
    sliding phase over [t_b, T]."""

    pi_imp: float  # W, sum of the impacts' mean powers in the chosen form
    pi_elec: float  # W, mean electric power
    n_imp: int  # impacts (maximal contact phases)
    n_slide: int  # sliding phases
    slide_time: float  # s
    max_penetration: float  # m, largest -delta
    n_steps: int  # step attempts (accepted + rejected)
    status: Status
    message: str
    impact_power: str
    method: str
    pi_imp_penetration: float
    pi_imp_position: float
    pi_imp_barrier_force: float  # event: NaN unless impact_power="barrier_force"; paper_rk4: always
    n_rejected: int
    n_switches: int
    t_end: float  # s, where the run stopped
    final_state: np.ndarray  # (alpha, alpha_dot, c, h, h_dot) at t_end
    energy: dict[str, float] | None = None  # the audit's integrals (J), with audit=True
    trajectory: Trajectory | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        return self.status == Status.OK


@dataclass(frozen=True)
class BatchResult:
    """Metrics of N runs as arrays of length N (same meaning as ``Result``)."""

    pi_imp: np.ndarray
    pi_elec: np.ndarray
    n_imp: np.ndarray
    n_slide: np.ndarray
    slide_time: np.ndarray
    max_penetration: np.ndarray
    n_steps: np.ndarray
    status: np.ndarray  # int8 codes of ``Status``
    impact_power: str
    method: str

    def __len__(self) -> int:
        return len(self.status)

    def messages(self) -> list[str]:
        return [MESSAGES[Status(int(s))] for s in self.status]


# The metrics of a run, in the order a cube and an export list them: BatchResult's arrays
METRICS: tuple[str, ...] = tuple(
    f.name for f in fields(BatchResult) if f.name not in ("impact_power", "method")
)


@dataclass(frozen=True)
class SolverSpec:
    """A run's solver settings, validated once and resolved: the method, the impact-power
    form, T (s) and every option of the method (its defaults filled in).

    Built by ``solver_spec``; ``simulate(spec=...)`` and ``simulate_batch(spec=...)`` use it
    as it is.  Hashable and picklable (the options are a sorted tuple of pairs), so it can
    key a cache, travel to a Dask worker and be recorded in a store (``as_dict``)."""

    method: str
    impact_power: str
    T: float
    options: tuple[tuple[str, Any], ...]
    model: tuple[tuple[str, str], ...] = tuple(sorted(DEFAULT_MODEL.items()))  # switches

    def option(self, name: str) -> Any:
        return dict(self.options)[name]

    def switch(self, name: str) -> str:
        """The model switch ``name``'s choice (``MODEL_SWITCHES``)."""
        return dict(self.model)[name]

    def as_dict(self) -> dict[str, Any]:
        """Plain data: ``{"method", "impact_power", "T", "model": {...}, **options}``."""
        return {
            "method": self.method,
            "impact_power": self.impact_power,
            "T": self.T,
            "model": dict(self.model),
            **dict(self.options),
        }


def solver_spec(
    method: str = "event",
    impact_power: str = "penetration",
    T: float = 10.0,
    *,
    model: Mapping[str, str] | None = None,
    **options: Any,
) -> SolverSpec:
    """Validate a run's settings as ``simulate`` does and resolve them into a ``SolverSpec``.
    ``model`` picks model switches (``MODEL_SWITCHES``; the others keep ``DEFAULT_MODEL``).

    Raises ``ValueError`` (a bad value) or ``TypeError`` (an option the method does not
    take), naming the setting, the value and the rule."""
    t_end, opts = resolve_options(method, impact_power, T, options)
    return SolverSpec(
        method,
        impact_power,
        t_end,
        tuple(sorted(opts.items())),
        tuple(sorted(resolve_model(model).items())),
    )


def check_steps(spec: SolverSpec, params: Parameters) -> None:
    """Refuse settings no run with ``params`` can meet: a fixed step of the paper's scheme
    above RK4's stability bound, or a duration T that needs more steps than ``max_steps``.
    Raises ``ValueError`` naming the setting, its value and the bound."""
    row = np.array([[float(getattr(params, name)) for name in FIELDS]])
    options = dict(spec.options)
    integrator = options.get("integrator")
    problems = step_problems(row, spec.method, options, float(spec.T), integrator)
    if problems:
        raise ValueError("; ".join(problems))


def resolve_model(model: Mapping[str, str] | None) -> dict[str, str]:
    """The model switches merged over ``DEFAULT_MODEL``, each checked."""
    if model is None:
        return dict(DEFAULT_MODEL)
    if not isinstance(model, Mapping):
        raise TypeError(f"`model` must be a mapping of switches; got {type(model).__name__}")
    unknown = sorted(set(model) - set(MODEL_SWITCHES))
    if unknown:
        raise TypeError(
            f"unknown model switch(es) {', '.join(map(repr, unknown))}; valid: "
            f"{', '.join(MODEL_SWITCHES)}"
        )
    for name, choice in model.items():
        if choice not in MODEL_SWITCHES[name]:
            raise ValueError(
                f"`{name}` must be one of {', '.join(MODEL_SWITCHES[name])}; got {choice!r}"
            )
    return {**DEFAULT_MODEL, **model}


def _settings(
    spec: SolverSpec | None,
    method: str,
    impact_power: str,
    T: float,
    options: Mapping[str, Any],
    model: Mapping[str, str] | None,
) -> SolverSpec:
    if spec is None:
        return solver_spec(method, impact_power, T, model=model, **options)
    if not isinstance(spec, SolverSpec):
        raise TypeError(f"`spec` must be a solver.SolverSpec; got {type(spec).__name__}")
    if options or model is not None or (method, impact_power, T) != ("event", "penetration", 10.0):
        raise TypeError(
            "give either `spec` or method, impact_power, T, model and options, not both"
        )
    return spec


_I_CEXT = FIELDS.index("c_ext")
_DEFAULT_SWITCHES = tuple(sorted(DEFAULT_MODEL.items()))


def _apply_model(rows: np.ndarray, spec: SolverSpec) -> np.ndarray:
    """The kernel rows of the chosen model.  The printed rail friction is the bracket's
    c_ext with its sign flipped: the kernels' right-hand side and energy audit both use
    c_ext D^2 as given, so the audit's dissipation then carries the injected power with its
    sign and the balance still closes."""
    if spec.model == _DEFAULT_SWITCHES:
        return rows  # the corrected model: the rows as they are
    if spec.switch("rail_friction") == "printed":
        rows = rows.copy()
        rows[..., _I_CEXT] = -rows[..., _I_CEXT]
    return rows


def resolve_options(
    method: str, impact_power: str, T: float, options: Mapping[str, Any]
) -> tuple[float, dict[str, Any]]:
    """Validate a run's method, impact-power form, duration T (s) and method options the way
    ``simulate`` does; return T as a float and the options merged over their defaults."""
    if method not in METHODS:
        raise ValueError(f"`method` must be one of {', '.join(METHODS)}; got {method!r}")
    if impact_power not in IMPACT_POWERS:
        raise ValueError(
            f"`impact_power` must be one of {', '.join(IMPACT_POWERS)}; got {impact_power!r}"
        )
    t_end = float(T) if _is_real(T) else math.nan
    if not (math.isfinite(t_end) and t_end > 0.0):
        raise ValueError(f"`T` must be finite and > 0 s; got {T!r}")
    allowed = _METHODS[method].defaults
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise TypeError(
            f"unknown option(s) {', '.join(map(repr, unknown))} for method {method!r}; "
            f"valid options: {', '.join(allowed)}"
        )
    opts = {**allowed, **options}
    for name in ("max_steps", "max_switches"):
        if name in opts:
            v = opts[name]
            # integral floats are accepted: YAML and Hydra write 1e6 for a million
            if not (_is_real(v) and 0 < v <= INT64_MAX and float(v).is_integer()):
                raise ValueError(f"`{name}` must be an integer > 0 and <= 2**63 - 1; got {v!r}")
            opts[name] = int(v)
    _METHODS[method].check(opts)
    return t_end, opts


INT64_MAX = 2**63 - 1  # the kernels' integers are int64


def _is_real(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


def _run_one(row: np.ndarray, spec: SolverSpec, rec_cap: int):
    _cache.enable()
    out = np.zeros(L.N_OUT)
    rec = new_recorder(rec_cap)
    _METHODS[spec.method].run(row, spec, rec, out)
    return out, rec


def _pi_imp(out: np.ndarray, impact_power: str) -> np.ndarray:
    return out[..., _IMPACT_SLOTS[impact_power]]


_IMPACT_SLOTS = {
    "penetration": L.O_PI_IMP_PEN,
    "position": L.O_PI_IMP_POS,
    "barrier_force": L.O_PI_IMP_BAR,
}


def simulate(
    params: Parameters | None = None,
    *,
    spec: SolverSpec | None = None,
    method: str = "event",
    impact_power: str = "penetration",
    T: float = 10.0,
    record: bool = False,
    model: Mapping[str, str] | None = None,
    **method_options: Any,
) -> Result:
    """Simulate one run from paper eq. (14) over [0, T] (s) and return its metrics.

    ``method="event"``: adaptive Dormand-Prince 5(4) with switches located on the dense
    output and the sliding mode (options: rtol, max_steps, max_switches, max_step, audit).
    ``method="paper_rk4"``: the paper's RK4 scheme (options: dt_free, dt_impact, approach,
    max_steps).  ``impact_power`` picks the impact-power form of docs/MODEL.md section 3 item 4.
    ``spec``: settings resolved once by ``solver_spec``, instead of method, impact_power, T
    and the options.  ``record=True`` adds the trajectory (the run is repeated once to size
    the buffers).  ``model``: model switches (``MODEL_SWITCHES``), by default the corrected
    model.
    """
    params = Parameters() if params is None else params
    if not isinstance(params, Parameters):
        raise TypeError(f"`params` must be a solver.Parameters; got {type(params).__name__}")
    spec = _settings(spec, method, impact_power, T, method_options, model)
    method, impact_power, opts = spec.method, spec.impact_power, dict(spec.options)
    row = _apply_model(params.as_row(), spec)
    out, _ = _run_one(row, spec, 0)
    traj = None
    if record:
        cap = int(out[L.O_N_RECORD])
        out, (rt, ry, rm, rf) = _run_one(row, spec, cap)
        traj = Trajectory(rt, ry[:, 0], ry[:, 1], ry[:, 2], ry[:, 3], ry[:, 4], rm, rf)
    status = Status(int(out[L.O_STATUS]))
    pen, pos = out[L.O_PI_IMP_PEN], out[L.O_PI_IMP_POS]
    energy = None
    if opts.get("audit"):
        energy = {
            "input": float(out[L.O_W_IN]),
            "dissipated": float(out[L.O_W_DISS]),
            "barrier": float(out[L.O_W_BARRIER]),
        }
    return Result(
        pi_imp=float(_pi_imp(out, impact_power)),
        pi_elec=float(out[L.O_PI_ELEC]),
        n_imp=int(out[L.O_N_IMP]),
        n_slide=int(out[L.O_N_SLIDE]),
        slide_time=float(out[L.O_SLIDE_TIME]),
        max_penetration=float(out[L.O_MAX_PEN]),
        n_steps=int(out[L.O_N_STEPS]),
        status=status,
        message=MESSAGES[status],
        impact_power=impact_power,
        method=method,
        pi_imp_penetration=float(pen),
        pi_imp_position=float(pos),
        pi_imp_barrier_force=float(out[L.O_PI_IMP_BAR]),
        n_rejected=int(out[L.O_N_REJECTED]),
        n_switches=int(out[L.O_N_SWITCHES]),
        t_end=float(out[L.O_T_END]),
        final_state=out[L.O_Y0 : L.O_Y0 + N_PHYS].copy(),
        energy=energy,
        trajectory=traj,
    )


_RATIOS = {"stiffness_ratio": "k_h1", "mass_ratio": "m_c"}


def parameter_rows(
    columns: Mapping[str, Any] | None = None, base: Parameters | None = None
) -> np.ndarray:
    """Broadcast ``columns`` (Parameters fields, or ``stiffness_ratio`` = k_h1/m_h and
    ``mass_ratio`` = m_c/m_h, scaled by each row's m_h) over ``base`` into an (N, 17)
    float64 array in the kernel layout, validating every value.

    Fields given as columns replace ``base``'s values as they are: an ``m_h`` column keeps
    base's k_h1 and m_c (so their ratios change) unless the ratios are columns too."""
    base = Parameters() if base is None else base
    columns = dict(columns or {})
    unknown = sorted(set(columns) - set(FIELDS) - set(_RATIOS))
    if unknown:
        raise ValueError(
            f"unknown parameter column(s) {', '.join(map(repr, unknown))}; valid: "
            f"{', '.join(FIELDS + tuple(_RATIOS))}"
        )
    for ratio, target in _RATIOS.items():
        if ratio in columns and target in columns:
            raise ValueError(f"give either `{ratio}` or `{target}`, not both")
    arrays = {}
    for k, v in columns.items():
        try:
            given = np.asarray(v)
            if given.dtype.kind not in "iuf":  # booleans, strings, objects: as Parameters
                raise TypeError
            arrays[k] = given.astype(np.float64)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"column `{k}` must hold real numbers; got {v!r}") from None
    for k, v in arrays.items():
        if v.ndim > 1:
            raise ValueError(f"column `{k}` must be a scalar or 1-D; got shape {v.shape}")
    shapes = [v.shape for v in arrays.values()]
    try:
        (n,) = np.broadcast_shapes((1,), *shapes)
    except ValueError:
        raise ValueError(
            f"parameter columns must broadcast to one length; got shapes "
            f"{ {k: v.shape for k, v in arrays.items()} }"
        ) from None
    rows = np.tile(base.as_row(), (n, 1))
    index = {name: i for i, name in enumerate(FIELDS)}
    for k, v in arrays.items():
        if k in index:
            check_column(k, np.broadcast_to(v, (n,)))
            rows[:, index[k]] = v
    for ratio, target in _RATIOS.items():
        if ratio in arrays:
            v = np.broadcast_to(arrays[ratio], (n,))
            check_column(ratio, v, positive=True)
            rows[:, index[target]] = v * rows[:, index["m_h"]]
    return np.ascontiguousarray(rows)


def simulate_batch(
    columns: Mapping[str, Any] | None = None,
    *,
    base: Parameters | None = None,
    spec: SolverSpec | None = None,
    method: str = "event",
    impact_power: str = "penetration",
    T: float = 10.0,
    model: Mapping[str, str] | None = None,
    **method_options: Any,
) -> BatchResult:
    """Simulate N runs in one jitted call, without Python per run.

    ``columns`` maps parameter names (any ``Parameters`` field, or ``stiffness_ratio`` and
    ``mass_ratio``) to scalars or 1-D arrays; they broadcast together to N rows and every
    other field comes from ``base``.  ``spec`` as for ``simulate``.  A run that fails
    numerically gets its status in ``status`` (and NaN powers); the other rows are
    unaffected.
    """
    spec = _settings(spec, method, impact_power, T, method_options, model)
    method, impact_power, opts = spec.method, spec.impact_power, dict(spec.options)
    if opts.get("audit"):
        raise TypeError("option 'audit' is for simulate() only")
    rows = _apply_model(parameter_rows(columns, base), spec)
    _cache.enable()
    out = np.zeros((rows.shape[0], L.N_OUT))
    _METHODS[method].batch(rows, spec, out)
    pi = _pi_imp(out, impact_power)
    return BatchResult(
        pi_imp=pi.copy(),
        pi_elec=out[:, L.O_PI_ELEC].copy(),
        n_imp=out[:, L.O_N_IMP].astype(np.int64),
        n_slide=out[:, L.O_N_SLIDE].astype(np.int64),
        slide_time=out[:, L.O_SLIDE_TIME].copy(),
        max_penetration=out[:, L.O_MAX_PEN].copy(),
        n_steps=out[:, L.O_N_STEPS].astype(np.int64),
        status=out[:, L.O_STATUS].astype(np.int8),
        impact_power=impact_power,
        method=method,
    )
