"""Runge-Kutta methods as data: a frozen Butcher tableau that checks itself.

The event integrator's step loop is generic over explicit embedded pairs that are FSAL (the
last stage is f(y1), reused as the next step's first) and have a continuous extension:
for those a new method is a new table.  ``_event.event_tableau`` refuses any other (RK4,
the paper's scheme, has its own loop in ``_paper``).

Why Dormand-Prince 5(4) is the default
--------------------------------------
The state has an electrical time constant l/r = 0.61 ms whose coupled eigenvalue (about
-1.55e3 1/s at the section 6 values) bounds any explicit step to ~2 ms on DOPRI5's real
stability interval (~3.3/|lambda|).  The accuracy the study needs (pi_imp to 1e-5 relative)
asks for steps of about that size in free flight anyway, so a higher-order method
(DOP853, real stability interval ~6) cannot stretch its steps by more than about 2x and pays
12 stages per step instead of 6.
Contact phases last ~2 ms and are resolved by ~10 steps whatever the order.  DOPRI5 also
has a free 4th-order continuous extension (Shampine), so locating a switch by root-finding on
the dense output costs no extra right-hand-side evaluations (DOP853's needs three more).
Tsit5 would be the same cost per step with slightly smaller error constants; at a
stability-limited step that buys nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction as Fr

import numpy as np


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit embedded Runge-Kutta pair with a continuous extension.

    ``a`` is (s, s) strictly lower triangular; ``b`` the propagating weights; ``e`` = b - b_hat
    (the error weights); ``dense`` (s, d) maps theta -> weights
    ``b_i(theta) = sum_j dense[i, j] theta**(j+1)``.  ``fsal``: the last stage is f(y1).
    ``order`` is the propagating order, ``error_order`` the embedded one.
    """

    name: str
    order: int
    error_order: int
    c: np.ndarray
    a: np.ndarray
    b: np.ndarray
    e: np.ndarray
    dense: np.ndarray
    fsal: bool

    def __post_init__(self) -> None:
        s = len(self.c)
        if self.a.shape != (s, s) or self.b.shape != (s,) or self.e.shape != (s,):
            raise ValueError(f"{self.name}: tableau arrays have inconsistent shapes")
        if np.any(np.triu(self.a) != 0.0):
            raise ValueError(f"{self.name}: `a` must be strictly lower triangular (explicit)")
        if not np.allclose(self.a.sum(axis=1), self.c, rtol=0, atol=1e-14):
            raise ValueError(f"{self.name}: row sums of `a` must equal `c`")
        if not np.isclose(self.b.sum(), 1.0, rtol=0, atol=1e-14):
            raise ValueError(f"{self.name}: `b` must sum to 1")
        if not np.isclose(self.e.sum(), 0.0, rtol=0, atol=1e-14):
            raise ValueError(f"{self.name}: error weights `e` must sum to 0")
        if not np.allclose(self.dense.sum(axis=1), self.b, rtol=0, atol=1e-14):
            raise ValueError(f"{self.name}: the dense output at theta = 1 must equal `b`")
        if self.fsal and not (np.allclose(self.a[-1], self.b) and self.c[-1] == 1.0):
            raise ValueError(f"{self.name}: FSAL needs the last row of `a` equal to `b`")
        for arr in (self.c, self.a, self.b, self.e, self.dense):
            arr.setflags(write=False)

    @property
    def stages(self) -> int:
        return len(self.c)

    @property
    def controller_exponent(self) -> float:
        """1 / (error_order + 1): the exponent of the elementary step-size controller."""
        return 1.0 / (self.error_order + 1)


def _f(rows: list[list[Fr]], n: int) -> np.ndarray:
    out = np.zeros((len(rows), n))
    for i, row in enumerate(rows):
        out[i, : len(row)] = [float(x) for x in row]
    return out


# Dormand & Prince (1980), with Shampine's (1986) 4th-order continuous extension.
_DP_A = [
    [],
    [Fr(1, 5)],
    [Fr(3, 40), Fr(9, 40)],
    [Fr(44, 45), Fr(-56, 15), Fr(32, 9)],
    [Fr(19372, 6561), Fr(-25360, 2187), Fr(64448, 6561), Fr(-212, 729)],
    [Fr(9017, 3168), Fr(-355, 33), Fr(46732, 5247), Fr(49, 176), Fr(-5103, 18656)],
    [Fr(35, 384), Fr(0), Fr(500, 1113), Fr(125, 192), Fr(-2187, 6784), Fr(11, 84)],
]
_DP_B = [Fr(35, 384), Fr(0), Fr(500, 1113), Fr(125, 192), Fr(-2187, 6784), Fr(11, 84), Fr(0)]
_DP_BHAT = [
    Fr(5179, 57600),
    Fr(0),
    Fr(7571, 16695),
    Fr(393, 640),
    Fr(-92097, 339200),
    Fr(187, 2100),
    Fr(1, 40),
]
_DP_DENSE = [
    [Fr(1), Fr(-8048581381, 2820520608), Fr(8663915743, 2820520608),
     Fr(-12715105075, 11282082432)],
    [Fr(0), Fr(0), Fr(0), Fr(0)],
    [Fr(0), Fr(131558114200, 32700410799), Fr(-68118460800, 10900136933),
     Fr(87487479700, 32700410799)],
    [Fr(0), Fr(-1754552775, 470086768), Fr(14199869525, 1410260304),
     Fr(-10690763975, 1880347072)],
    [Fr(0), Fr(127303824393, 49829197408), Fr(-318862633887, 49829197408),
     Fr(701980252875, 199316789632)],
    [Fr(0), Fr(-282668133, 205662961), Fr(2019193451, 616988883),
     Fr(-1453857185, 822651844)],
    [Fr(0), Fr(40617522, 29380423), Fr(-110615467, 29380423), Fr(69997945, 29380423)],
]  # fmt: skip

DOPRI5 = ButcherTableau(
    name="dopri5",
    order=5,
    error_order=4,
    c=np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0]),
    a=_f(_DP_A, 7),
    b=_f([_DP_B], 7)[0],
    e=_f([[b - bh for b, bh in zip(_DP_B, _DP_BHAT, strict=False)]], 7)[0],
    dense=_f(_DP_DENSE, 4),
    fsal=True,
)

# Classical RK4 (the paper's scheme); no embedded pair, no dense output needed.
RK4 = ButcherTableau(
    name="rk4",
    order=4,
    error_order=0,
    c=np.array([0.0, 0.5, 0.5, 1.0]),
    a=_f([[], [Fr(1, 2)], [Fr(0), Fr(1, 2)], [Fr(0), Fr(0), Fr(1)]], 4),
    b=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
    e=np.zeros(4),
    dense=np.array([[1 / 6], [1 / 3], [1 / 3], [1 / 6]]),
    fsal=False,
)
