"""Link sets of the optimisation (`sec:optimization`): ranges, lattice and derived geometry.

A *link set* is one choice of the six optimised lengths ``(EJ, ED, CI, EF, CD, BC)`` (mm).
When a set replaces the nominal lengths of a :class:`~device.geometry.FingerGeometry`,
the rest of the hardware stays as it is: ground points K and N, the fixed lengths of
`tab:constants_*`, every vertex angle inside the rigid bodies and the slider heights h1, h2.
Two things are re-derived per set (docs/optimization.md):

* the home assembly configuration (q1 = q2 = 0), found by continuation from the nominal
  geometry's home along the straight path in length space, in steps of at most
  :data:`HOMOTOPY_STEP_MM`;
* the actuator's retracted length ``l_act``, chosen so that ``l_x = 0`` at full extension.

This module is the plain (slow) definition used by the reference search and the
sensitivity analysis; :mod:`device.design.fastgrid` implements the same path compiled.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from device.geometry import FINGERS, FingerGeometry
from device.kinematics.numerical import IK_UNKNOWNS, home_state, newton

LINKS: tuple[str, ...] = ("EJ", "ED", "CI", "EF", "CD", "BC")
HOMOTOPY_STEP_MM = 1.0

# tab:ranges_index, tab:ranges_middle, tab:ranges_ring, tab:ranges_little (mm, inclusive),
# one row per finger, columns EJ, ED, CI, EF, CD, BC (the order of LINKS).
_RANGE_ROWS: dict[str, tuple[tuple[int, int], ...]] = {
    "index": ((30, 48), (35, 45), (16, 20), (20, 35), (9, 20), (36, 46)),
    "middle": ((30, 48), (40, 55), (16, 20), (15, 30), (9, 20), (36, 46)),
    "ring": ((30, 48), (35, 45), (16, 20), (20, 35), (9, 20), (36, 46)),
    "little": ((30, 48), (30, 40), (16, 20), (20, 35), (9, 20), (36, 46)),
}
THESIS_RANGES_MM: dict[str, dict[str, tuple[int, int]]] = {
    finger: dict(zip(LINKS, row, strict=True)) for finger, row in _RANGE_ROWS.items()
}

# tab:results_index .. tab:results_little (mm), columns EJ, ED, CI, EF, CD, BC.
_RESULT_ROWS: dict[str, tuple[int, ...]] = {
    "index": (39, 40, 16, 27, 9, 43),
    "middle": (39, 52, 17, 21, 9, 41),
    "ring": (39, 38, 16, 29, 10, 42),
    "little": (42, 32, 16, 23, 9, 43),
}
THESIS_RESULTS_MM: dict[str, dict[str, int]] = {
    finger: dict(zip(LINKS, row, strict=True)) for finger, row in _RESULT_ROWS.items()
}


class LinkSetError(ValueError):
    """A link-set range or lattice request is malformed (names which value and why)."""


@dataclass(frozen=True)
class Lattice:
    """The grid of link sets: for each of :data:`LINKS` the candidate lengths (mm).

    Sets are numbered in C order over ``values`` (BC varies fastest).
    """

    values: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        if len(self.values) != len(LINKS):
            raise LinkSetError(f"a lattice needs {len(LINKS)} value lists, got {len(self.values)}")
        for name, vals in zip(LINKS, self.values, strict=True):
            if not vals:
                raise LinkSetError(f"no candidate lengths for L_{name}")
            if not all(math.isfinite(v) and v > 0 for v in vals):
                raise LinkSetError(f"L_{name} candidates must be positive finite mm, got {vals}")

    @classmethod
    def from_ranges(
        cls, ranges: Mapping[str, tuple[float, float]], step_mm: float = 1.0
    ) -> Lattice:
        """Inclusive ranges ``{name: (lo, hi)}`` sampled every ``step_mm`` (`tab:ranges_*`)."""
        if not step_mm > 0:
            raise LinkSetError(f"step must be positive, got {step_mm} mm")
        missing = [n for n in LINKS if n not in ranges]
        if missing:
            raise LinkSetError(f"ranges lack {', '.join('L_' + n for n in missing)}")
        vals = []
        for name in LINKS:
            lo, hi = ranges[name]
            if not lo <= hi:
                raise LinkSetError(f"range of L_{name} is empty: {lo}..{hi} mm")
            n = int(math.floor((hi - lo) / step_mm + 1e-9)) + 1
            vals.append(tuple(float(lo + k * step_mm) for k in range(n)))
        return cls(tuple(vals))

    @classmethod
    def thesis(cls, finger: str) -> Lattice:
        """The thesis' search lattice of ``finger`` (`tab:ranges_*`, 1 mm steps)."""
        if finger not in FINGERS:
            raise LinkSetError(f"unknown finger {finger!r}; expected one of {', '.join(FINGERS)}")
        return cls.from_ranges(THESIS_RANGES_MM[finger])

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.values)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def lengths(self, index: int | NDArray[np.int64]) -> NDArray[np.float64]:
        """Lengths (..., 6) mm of the set(s) with flat ``index`` (C order)."""
        idx = np.unravel_index(np.asarray(index), self.shape)
        return np.stack([np.asarray(v)[i] for v, i in zip(self.values, idx, strict=True)], -1)

    def index_of(self, lengths: Mapping[str, float]) -> int:
        """Flat index of the set with exactly these lengths; raises if it is not on the lattice."""
        pos = []
        for name, vals in zip(LINKS, self.values, strict=True):
            v = float(lengths[name])
            hits = [k for k, c in enumerate(vals) if abs(c - v) < 1e-9]
            if not hits:
                raise LinkSetError(f"L_{name} = {v} mm is not a lattice value {vals}")
            pos.append(hits[0])
        return int(np.ravel_multi_index(tuple(pos), self.shape))

    def __iter__(self) -> Iterator[dict[str, float]]:
        for i in range(self.size):
            yield as_dict(self.lengths(i))


def as_dict(lengths: NDArray[np.float64] | tuple[float, ...]) -> dict[str, float]:
    """``{EJ: .., ED: .., ...}`` from a length vector in :data:`LINKS` order (mm)."""
    return {n: float(v) for n, v in zip(LINKS, lengths, strict=True)}


def homotopy_steps(delta_mm: float) -> int:
    """Number of continuation steps for a largest length change of ``delta_mm``."""
    return max(1, int(math.ceil(abs(delta_mm) / HOMOTOPY_STEP_MM - 1e-9)))


def _between(a: float, b: float, k: int, n: int) -> float:
    """Point ``k`` of ``n`` on the straight path from ``a`` to ``b`` (exactly ``b`` at the end)."""
    return b if k == n else a + (b - a) * (k / n)


def derive_geometry(base: FingerGeometry, **lengths: float) -> FingerGeometry:
    """``base`` with some link lengths replaced and its home and ``l_act`` re-derived.

    Any length field of :class:`FingerGeometry` may be given without the ``l_`` prefix
    (``EJ=40``, ``KB=36``). The home configuration (q1 = q2 = 0) is continued from the
    base geometry's home along the straight path in length space (steps of at most
    :data:`HOMOTOPY_STEP_MM`), solving `eq:loop1`..`eq:loop4` at each step; then ``l_act``
    is shifted so that ``l_x = 0`` there. Raises the kinematics layer's
    :class:`~device.kinematics.ConvergenceError` or
    :class:`~device.kinematics.SingularConfigurationError` when the branch ends on the way.
    """
    start = {k: getattr(base, "l_" + k) for k in lengths}
    delta = max((abs(float(v) - start[k]) for k, v in lengths.items()), default=0.0)
    n = homotopy_steps(delta)
    z = np.array(home_state(base))
    geom = base
    for k in range(1, n + 1):
        geom = base.with_links(
            **{"l_" + name: _between(start[name], float(v), k, n) for name, v in lengths.items()}
        )
        z = newton(geom, z, IK_UNKNOWNS)
    l_x, c1, c2, q_B, q_D, q_G, q_K, q_N = (float(v) for v in z[:8])
    return replace(
        geom,
        l_act=geom.l_act + l_x,
        home_hint=(0.0, c1, c2, q_B, q_D, q_G, q_K, q_N),
    )
