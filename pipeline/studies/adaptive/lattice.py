"""The design lattice of the adaptive study (docs/ADAPTIVE.md section 3).

The starting grid may be irregular (the paper's is).  Level 0, the first round's, takes every
2**coarsen-th value of it (every value by default); level ``coarsen`` is the grid itself,
and each level after that halves every spacing once more: level coarsen + h places 2**h - 1
points evenly between two neighbouring grid values, and beyond the grid's ends (when the
design box is larger than the grid) continues with the end spacing halved as often.  A
design is named by its integer indices on the finest lattice (level ``levels`` = coarsen +
the halvings), so that coordinates are exact and the same on every run and restart; index
0 is the first grid value and index i * 2**halvings the i-th one, and a point belongs to
level l when both indices are multiples of 2**(levels - l).

Pure functions of the configuration: no Dask, no Zarr.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Axis:
    """One design variable's lattice: the starting grid (sorted), the number of halvings
    of its spacing, the box [lo, hi] that no design may leave, and how many times the first
    round's lattice doubles the grid's spacing (``coarsen``)."""

    grid: tuple[float, ...]
    halvings: int
    lo: float
    hi: float
    coarsen: int = 0

    @property
    def levels(self) -> int:
        """The finest level: the first round's is 0, the starting grid's ``coarsen``."""
        return self.coarsen + self.halvings

    @property
    def step(self) -> int:
        """Finest-lattice indices between two neighbouring points of the starting grid."""
        return 2**self.halvings

    def value(self, u: int) -> float:
        """The coordinate of finest-lattice index ``u`` (0 is the first grid value)."""
        g, n = self.grid, len(self.grid)
        if n == 1:
            return g[0]  # a single value: the axis is fixed, it is never refined
        q, m = divmod(u, self.step)
        if q < 0:
            return g[0] + (g[1] - g[0]) * u / self.step
        if q >= n - 1:
            return g[-1] + (g[-1] - g[-2]) * (u - (n - 1) * self.step) / self.step
        return g[q] + (g[q + 1] - g[q]) * m / self.step

    def inside(self, u: int) -> bool:
        """True for the indices of ``indices`` (the one rule for the box's edges)."""
        return self.first <= u <= self.last

    def _beyond(self, spacing: float, room: float) -> int:
        """How many finest-lattice points of ``spacing`` fit in ``room`` beyond an end."""
        if room <= 0.0:
            return 0
        n = int(math.floor(room / (spacing / self.step) * (1.0 + 1e-12)))
        return n

    @cached_property
    def indices(self) -> tuple[int, ...]:
        """Every finest-lattice index inside the box, in increasing order."""
        return tuple(range(self.first, self.last + 1))

    @property
    def first(self) -> int:
        if len(self.grid) == 1:
            return 0
        return -self._beyond(self.grid[1] - self.grid[0], self.grid[0] - self.lo)

    @property
    def last(self) -> int:
        if len(self.grid) == 1:
            return 0
        end = (len(self.grid) - 1) * self.step
        return end + self._beyond(self.grid[-1] - self.grid[-2], self.hi - self.grid[-1])

    @property
    def size(self) -> int:
        return self.last - self.first + 1

    def level_of(self, u: int) -> int:
        """The coarsest level whose lattice holds index ``u``."""
        for level in range(self.levels + 1):
            if u % (2 ** (self.levels - level)) == 0:
                return level
        raise AssertionError("unreachable: level `levels` holds every index")

    def start(self) -> tuple[int, ...]:
        """The indices of level 0 in the box: every 2**coarsen-th value of the starting
        grid, and beyond its ends, when the box is larger, points at that spacing."""
        return tuple(u for u in self.indices if u % (self.step << self.coarsen) == 0)


@dataclass(frozen=True)
class Lattice:
    """The two-dimensional design lattice: stiffness ratio k_h1/m_h by gap g."""

    stiffness: Axis
    gap: Axis

    @property
    def levels(self) -> int:
        return self.stiffness.levels

    def coords(self, design: tuple[int, int]) -> tuple[float, float]:
        return self.stiffness.value(design[0]), self.gap.value(design[1])

    def key_of(self, stiffness_ratio: float, gap: float) -> tuple[int, int] | None:
        """The indices of the lattice point at these coordinates in the box (to a relative
        1e-9), or None if there is none."""
        out = []
        for axis, x in ((self.stiffness, stiffness_ratio), (self.gap, gap)):
            near = [u for u in axis.indices if math.isclose(axis.value(u), x, rel_tol=1e-9)]
            if not near:
                return None
            out.append(near[0])
        return out[0], out[1]

    def level_of(self, design: tuple[int, int]) -> int:
        return max(self.stiffness.level_of(design[0]), self.gap.level_of(design[1]))

    def start(self) -> list[tuple[int, int]]:
        """Level 0 in the box (the starting grid, and beyond it at the end spacing when the
        box is larger), stiffness-major (the order of the grid study's cube)."""
        return [(k, g) for k in self.stiffness.start() for g in self.gap.start()]

    def neighbours(self, design: tuple[int, int], level: int) -> list[tuple[int, int]]:
        """The points of level ``level`` one step away from ``design`` (the 8 around it),
        inside the box.  An axis with a single value is not refined."""
        d = 2 ** (self.levels - level)  # finest-lattice indices per step at this level
        dk = (-d, 0, d) if len(self.stiffness.grid) > 1 else (0,)
        dg = (-d, 0, d) if len(self.gap.grid) > 1 else (0,)
        out = []
        for a in dk:
            for b in dg:
                if a == 0 and b == 0:
                    continue
                p = (design[0] + a, design[1] + b)
                if self.stiffness.inside(p[0]) and self.gap.inside(p[1]):
                    out.append(p)
        return out

    @cached_property
    def level_sizes(self) -> tuple[int, ...]:
        """How many points of the box first appear at each level (level 0: those of the
        lattice's coarsest level, including any beyond the starting grid)."""
        counts = np.zeros(self.levels + 1, dtype=np.int64)
        lk = np.array([self.stiffness.level_of(u) for u in self.stiffness.indices])
        lg = np.array([self.gap.level_of(u) for u in self.gap.indices])
        both = np.maximum.outer(lk, lg)
        for level in range(self.levels + 1):
            counts[level] = int((both == level).sum())
        return tuple(int(c) for c in counts)

    def weight(self, design: tuple[int, int]) -> float:
        """The share of the error budget each design carries (docs/ADAPTIVE.md section 4):
        level l < levels shares 2**-(l+1) among its points, the finest level 2**-levels;
        the weights of all points in the box sum to 1, fixed before any run."""
        level = self.level_of(design)
        share = 2.0 ** -(level + 1) if level < self.levels else 2.0**-self.levels
        return share / self.level_sizes[level]


def make_lattice(
    stiffness_ratio: list[float],
    gap: list[float],
    halvings: int,
    box: dict[str, list[float]] | None = None,
    coarsen: int = 0,
) -> Lattice:
    """The lattice of a starting grid, its spacing halved ``halvings`` times, inside ``box``
    (default: the grid's own range), starting ``coarsen`` levels coarser than the grid.  An
    axis with a single value is fixed: it has neither halvings nor coarsening."""
    box = box or {}
    axes = []
    for name, grid in (("stiffness_ratio", stiffness_ratio), ("gap", gap)):
        g = tuple(sorted(float(x) for x in grid))
        lo, hi = box.get(name, (g[0], g[-1]))
        axes.append(Axis(g, halvings, float(lo), float(hi), coarsen))
    return Lattice(*axes)
