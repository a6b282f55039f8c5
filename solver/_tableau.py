"""Runge-Kutta methods as data: frozen tables that check themselves.

The event integrator's step loop takes two kinds of method (``_event.event_tableau``):
explicit embedded pairs that are FSAL (the last stage is f(y1), reused as the next step's
first) and have a continuous extension (``ButcherTableau``), and additive IMEX pairs whose
implicit table is ESDIRK and stiffly accurate (``AdditiveTableau``, stepped by ``_ark``).
For either a new method is a new table.  RK4, the paper's scheme, has its own loop in
``_paper``.

Which integrator, when (measurements: ``scripts/bench_solver.py --work-precision``)
---------------------------------------------------------------------------------
The state has an electrical time constant l/r = 0.61 ms whose coupled eigenvalue (about
-1.55e3 1/s at the section 6 values; the other one of the (alpha_dot, c) block is about
-80 1/s) bounds any explicit step to ~2 ms on DOPRI5's real stability interval
(~3.3/|lambda|): a 10-s run takes ~5,500 step attempts whatever the tolerance.

Candidates for an integrator free of that bound, measured rather than assumed:

* Integrating-factor (Lawson) Runge-Kutta on the linear electrical block: its quadrature of
  the circuit's forcing carries weights exp(lambda (1 - c_i) h), which at lambda h ~ -6 (the
  steps we want) make the current's local error of order one in lambda h; with J(alpha)
  varying by 25% over a turn the transformed coupling grows like exp(1470 h).  Not built.
* A Rosenbrock method (Rodas5P): eight stages and a Jacobian and an LU per step cost about
  twice a DOPRI5 step; it would need steps five times longer to be faster.  Not built.
* IMEX additive Runge-Kutta (Kennedy and Carpenter): built, as ``ARK548`` (ARK5(4)8L[2]SA)
  and ``ARK436`` (ARK4(3)6L[2]SA), implicit only in the armature circuit's row (``_ark``).

The IMEX step is free of the bound: at the same rtol 1e-5 it takes 3,000-3,900 steps at
docs/MODEL.md section 9's points (DOPRI5 5,500-5,800), and with a tenth of the inductance
5,900-7,700 where DOPRI5 takes 49,000.  But its ESDIRK stages have stage order 2, so the
current's error in the stiff regime has a lower order than the pair (order reduction), the
embedded estimate underrates it, and its error per unit time at the same rtol is larger
than DOPRI5's.  DOPRI5's stability-bound steps beat its tolerance by far; at the onset of
impacting, where contacts are 1-2 micrometres deep and the counts hinge on 1e-8 m, that
margin is what keeps the counts exact.  The IMEX step needs rtol 3e-6 for the same, and
there it is no faster than DOPRI5 at 1e-5 on the paper's motor.

So DOPRI5 stays the default: on the paper's motor it is the fastest method at the accuracy
the study needs.  ``integrator="ark548"`` is the choice for a stiffer circuit (smaller l/r,
where DOPRI5's cap falls with it: 4.8x faster at l/10) or a looser tolerance (rtol 1e-4:
1,300-2,000 steps, pi within 3e-4).  ARK4(3) is kept and tested (``tests/test_imex.py``)
but not offered: in development runs it needed more steps than ARK5(4) for the same
error, and its velocities' continuous extension has order 3.

DOPRI5 over other explicit pairs: a higher-order pair (DOP853, real stability interval
~6) cannot stretch its steps by more than about 2x against the same bound and pays 12
stages per step; contact phases last ~2 ms and take ~10 steps whatever the order.  DOPRI5
has a free 4th-order continuous extension (Shampine), so locating a switch costs no extra
right-hand sides (DOP853's needs three more).  Tsit5 would cost the same per step with
slightly smaller error constants; at a stability-bound step that buys nothing.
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


@dataclass(frozen=True)
class AdditiveTableau:
    """An additive (IMEX) Runge-Kutta pair: an explicit table ``a`` for the non-stiff part
    and an ESDIRK table ``ai`` (explicit first stage, constant diagonal ``gamma``, last row
    equal to ``b``: stiffly accurate) for the stiff part, sharing ``c``, ``b`` and the error
    weights ``e`` = b - b_hat.  No continuous extension of its own: the event driver uses a
    Hermite one (``_ark.hermite_dense``)."""

    name: str
    order: int
    error_order: int
    c: np.ndarray
    a: np.ndarray
    ai: np.ndarray
    b: np.ndarray
    e: np.ndarray

    def __post_init__(self) -> None:
        s = len(self.c)
        shapes = (self.a.shape, self.ai.shape, self.b.shape, self.e.shape)
        if shapes != ((s, s), (s, s), (s,), (s,)):
            raise ValueError(f"{self.name}: tableau arrays have inconsistent shapes")
        if np.any(np.triu(self.a) != 0.0):
            raise ValueError(f"{self.name}: `a` must be strictly lower triangular (explicit)")
        if np.any(np.triu(self.ai, 1) != 0.0):
            raise ValueError(f"{self.name}: `ai` must be lower triangular (diagonally implicit)")
        diag = np.diag(self.ai)
        if diag[0] != 0.0 or not np.all(diag[1:] == diag[1]) or not diag[1] > 0.0:
            raise ValueError(f"{self.name}: `ai` must be ESDIRK (diagonal 0, gamma, ..., gamma)")
        for name, arr in (("a", self.a), ("ai", self.ai)):
            if not np.allclose(arr.sum(axis=1), self.c, rtol=0, atol=1e-14):
                raise ValueError(f"{self.name}: row sums of `{name}` must equal `c`")
        if not np.isclose(self.b.sum(), 1.0, rtol=0, atol=1e-14):
            raise ValueError(f"{self.name}: `b` must sum to 1")
        if not np.isclose(self.e.sum(), 0.0, rtol=0, atol=1e-14):
            raise ValueError(f"{self.name}: error weights `e` must sum to 0")
        if not np.allclose(self.ai[-1], self.b, rtol=0, atol=1e-15):
            raise ValueError(f"{self.name}: the last row of `ai` must equal `b` (stiffly accurate)")
        for arr in (self.c, self.a, self.ai, self.b, self.e):
            arr.setflags(write=False)

    @property
    def stages(self) -> int:
        return len(self.c)

    @property
    def gamma(self) -> float:
        return float(self.ai[1, 1])

    @property
    def controller_exponent(self) -> float:
        return 1.0 / (self.error_order + 1)


def _additive(name, order, c, a, ai, b, b_hat) -> AdditiveTableau:
    s = len(c)
    return AdditiveTableau(
        name=name, order=order, error_order=order - 1,
        c=np.array([float(x) for x in c]), a=_f(a, s), ai=_f(ai, s),
        b=np.array([float(x) for x in b]),
        e=np.array([float(x - y) for x, y in zip(b, b_hat, strict=True)]),
    )  # fmt: skip


# Kennedy & Carpenter (2003), "Additive Runge-Kutta schemes for convection-diffusion-reaction
# equations", Appl. Numer. Math. 44: ARK4(3)6L[2]SA and ARK5(4)8L[2]SA, explicit (ERK) and
# implicit (ESDIRK) tables.  ``tests/test_imex.py`` checks every order condition of both
# pairs, the coupling conditions included.
_G4 = Fr(1, 4)
_ARK4_B = [Fr(82889, 524892), Fr(0), Fr(15625, 83664), Fr(69875, 102672), Fr(-2260, 8211),
           _G4]  # fmt: skip
ARK436 = _additive(
    "ark436", 4,
    c=[Fr(0), Fr(1, 2), Fr(83, 250), Fr(31, 50), Fr(17, 20), Fr(1)],
    a=[
        [],
        [Fr(1, 2)],
        [Fr(13861, 62500), Fr(6889, 62500)],
        [Fr(-116923316275, 2393684061468), Fr(-2731218467317, 15368042101831),
         Fr(9408046702089, 11113171139209)],
        [Fr(-451086348788, 2902428689909), Fr(-2682348792572, 7519795681897),
         Fr(12662868775082, 11960479115383), Fr(3355817975965, 11060851509271)],
        [Fr(647845179188, 3216320057751), Fr(73281519250, 8382639484533),
         Fr(552539513391, 3454668386233), Fr(3354512671639, 8306763924573),
         Fr(4040, 17871)],
    ],
    ai=[
        [],
        [_G4, _G4],
        [Fr(8611, 62500), Fr(-1743, 31250), _G4],
        [Fr(5012029, 34652500), Fr(-654441, 2922500), Fr(174375, 388108), _G4],
        [Fr(15267082809, 155376265600), Fr(-71443401, 120774400),
         Fr(730878875, 902184768), Fr(2285395, 8070912), _G4],
        _ARK4_B,
    ],
    b=_ARK4_B,
    b_hat=[Fr(4586570599, 29645900160), Fr(0), Fr(178811875, 945068544),
           Fr(814220225, 1159782912), Fr(-3700637, 11593932), Fr(61727, 225920)],
)  # fmt: skip

_G5 = Fr(41, 200)
_ARK5_B = [Fr(-872700587467, 9133579230613), Fr(0), Fr(0), Fr(22348218063261, 9555858737531),
           Fr(-1143369518992, 8141816002931), Fr(-39379526789629, 19018526304540),
           Fr(32727382324388, 42900044865799), _G5]  # fmt: skip
ARK548 = _additive(
    "ark548", 5,
    c=[Fr(0), Fr(41, 100), Fr(2935347310677, 11292855782101),
       Fr(1426016391358, 7196633302097), Fr(92, 100), Fr(24, 100), Fr(3, 5), Fr(1)],
    a=[
        [],
        [Fr(41, 100)],
        [Fr(367902744464, 2072280473677), Fr(677623207551, 8224143866563)],
        [Fr(1268023523408, 10340822734521), Fr(0), Fr(1029933939417, 13636558850479)],
        [Fr(14463281900351, 6315353703477), Fr(0), Fr(66114435211212, 5879490589093),
         Fr(-54053170152839, 4284798021562)],
        [Fr(14090043504691, 34967701212078), Fr(0), Fr(15191511035443, 11219624916014),
         Fr(-18461159152457, 12425892160975), Fr(-281667163811, 9011619295870)],
        [Fr(19230459214898, 13134317526959), Fr(0), Fr(21275331358303, 2942455364971),
         Fr(-38145345988419, 4862620318723), Fr(-1, 8), Fr(-1, 8)],
        [Fr(-19977161125411, 11928030595625), Fr(0), Fr(-40795976796054, 6384907823539),
         Fr(177454434618887, 12078138498510), Fr(782672205425, 8267701900261),
         Fr(-69563011059811, 9646580694205), Fr(7356628210526, 4942186776405)],
    ],
    ai=[
        [],
        [_G5, _G5],
        [Fr(41, 400), Fr(-567603406766, 11931857230679), _G5],
        [Fr(683785636431, 9252920307686), Fr(0), Fr(-110385047103, 1367015193373), _G5],
        [Fr(3016520224154, 10081342136671), Fr(0), Fr(30586259806659, 12414158314087),
         Fr(-22760509404356, 11113319521817), _G5],
        [Fr(218866479029, 1489978393911), Fr(0), Fr(638256894668, 5436446318841),
         Fr(-1179710474555, 5321154724896), Fr(-60928119172, 8023461067671), _G5],
        [Fr(1020004230633, 5715676835656), Fr(0), Fr(25762820946817, 25263940353407),
         Fr(-2161375909145, 9755907335909), Fr(-211217309593, 5846859502534),
         Fr(-4269925059573, 7827059040749), _G5],
        _ARK5_B,
    ],
    b=_ARK5_B,
    b_hat=[Fr(-975461918565, 9796059967033), Fr(0), Fr(0), Fr(78070527104295, 32432590147079),
           Fr(-548382580838, 3424219808633), Fr(-33438840321285, 15594753105479),
           Fr(3629800801594, 4656183773603), Fr(4035322873751, 18575991585200)],
)  # fmt: skip
