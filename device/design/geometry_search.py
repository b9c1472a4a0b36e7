"""Search for the ground geometry the thesis' missing figures carried (`sec:kinematics`).

The thesis gives the link lengths (`tab:constants_*`, `tab:results_*`) but not the ground
points K and N, the actuator's retracted length, the slider heights or the fixed angles
inside the rigid bodies. This module searches those values so that the linkage meets the
thesis' stated behaviour (`eq:opt`, `sec:optimization`) on the design grid MCP 0..80 x
PIP 0..90 deg for *every* phalanx size the hardware must serve at once.

Search vector (mm, rad; :data:`PARAM_NAMES`): ground pivot K, the vertex angles BKH, KHG,
ABC, BCD, BCI, DEJ, the home configuration at full extension (rocker angle q_K, joint-B
angle q_B, distal angle q_D) and the actuator pivot N. The home configuration replaces
three values that then follow in closed form: h1 and h2 are the heights of pins I and J
above the straight finger, and DEF closes the four-bar D-F-G at home. The actuator's
retracted length makes the stroke zero at full extension. At full extension the phalanx
axes are one line whatever their lengths, so one home configuration serves every size.

Evaluation (:func:`evaluate`) is batched over candidates, sizes and grid poses: the three
closure conditions left once the pose is given (pin I on slider 1, pin J on slider 2,
link G-F) are solved by Newton in the absolute angles of rocker, coupler and distal body,
continued from home along the q2 = 0 column and then along every row, exactly like
:func:`device.kinematics.workspace.solve_grid`. Torques per newton of actuator force are
the gradient of the stroke over the pose (virtual work with tau_B = 0, `eq:static`).

The stored geometries were found with :func:`search` (scipy's differential evolution, fixed
seed, search grid 2 deg) and verified with the project's solvers on the 1-degree grid;
``exohand design search --finger F`` (or ``python -m device.design.geometry_search``) reruns
it (see docs/device-model.md).
"""

from __future__ import annotations

import argparse
import cmath
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from device.geometry import FINGERS, FingerGeometry, load_finger
from device.geometry.anatomy import FINGER_ROM_DEG, FINGER_SIZE_MM
from device.geometry.model import CalibrationStop
from device.kinematics.errors import KinematicsError

F64 = NDArray[np.float64]
C128 = NDArray[np.complex128]

PARAM_NAMES: tuple[str, ...] = (
    "K_x", "K_y", "BKH", "KHG", "ABC", "BCD", "BCI", "DEJ", "q_K0", "q_B0", "q_D0", "N_x", "N_y",
)  # fmt: skip
_ANGLE = frozenset(("BKH", "KHG", "ABC", "BCD", "BCI", "DEJ", "q_K0", "q_B0", "q_D0"))

# Thesis design grid (sec:optimization) and limits (eq:opt) in rad and mm.
DESIGN_MCP_DEG = 80.0
DESIGN_PIP_DEG = 90.0
# Assumed mechanical rules (docs/device-model.md): slider pin heights and the clearance of
# every link from the axes of the hand and the phalanges (finger half-thickness + margin).
H_MIN, H_MAX = 15.0, 30.0
CLEARANCE_MIN = 15.0
# Search safety margins so the 2-degree search grid leaves room on the 1-degree grid.
SEARCH_MARGIN_MM = 0.5
SEARCH_MARGIN_RATIO = 1.04  # multiplicative, on tau1/tau2
# A pose far beyond the natural RoM must lie outside the travel limits (design rule,
# docs/device-model.md): the linkage then offers no reachable pose past its stroke fold.
HYPERFLEXION_DEG = (120.0, 120.0)
HYPERFLEXION_MARGIN_MM = 1.0
_TOL = 1e-10
_MAX_ITER = 12
_MAX_JUMP = 0.35  # rad: a larger Newton correction for one grid step means a branch jump


# tab:constants_ind, tab:constants_mid, tab:constants_ring, tab:constants_lit (all equal), mm.
FIXED_LENGTHS_MM: dict[str, float] = {"KH": 72, "KB": 35, "GH": 86, "AB": 18, "GF": 46}
# tab:results_index, tab:results_middle, tab:results_ring, tab:results_little, mm.
OPTIMISED_LENGTHS_MM: dict[str, dict[str, float]] = {
    "index": {"EJ": 39, "ED": 40, "CI": 16, "EF": 27, "CD": 9, "BC": 43},
    "middle": {"EJ": 39, "ED": 52, "CI": 17, "EF": 21, "CD": 9, "BC": 41},
    "ring": {"EJ": 39, "ED": 38, "CI": 16, "EF": 29, "CD": 10, "BC": 42},
    "little": {"EJ": 42, "ED": 32, "CI": 16, "EF": 23, "CD": 9, "BC": 43},
}
CONSTANTS_LABEL = {"index": "ind", "middle": "mid", "ring": "ring", "little": "lit"}


@dataclass(frozen=True)
class Links:
    """Link lengths of one finger (mm): thesis fixed and optimised lengths."""

    KH: float
    KB: float
    GH: float
    AB: float
    GF: float
    EJ: float
    ED: float
    CI: float
    EF: float
    CD: float
    BC: float

    @classmethod
    def of(cls, geom: FingerGeometry) -> Links:
        return cls(**{k: getattr(geom, "l_" + k) for k in cls.__dataclass_fields__})

    @classmethod
    def thesis(cls, finger: str) -> Links:
        """The thesis' lengths of ``finger`` (`tab:constants_*`, `tab:results_*`)."""
        return cls(**FIXED_LENGTHS_MM, **OPTIMISED_LENGTHS_MM[finger])


@dataclass(frozen=True)
class Candidates:
    """A batch of P candidate ground geometries in closed form (complex mm, rad)."""

    K: C128  # (P,)
    N: C128
    H: C128  # rocker frame (origin K, x toward B)
    G: C128
    A: C128  # coupler frame (origin B, x toward C)
    D: C128
    I: C128
    E: C128  # distal frame (origin D, x toward E)
    J: C128
    F: C128
    h1: F64
    h2: F64
    l_act: F64
    home: F64  # (P, 3) absolute angles of rocker, coupler, distal body at full extension
    closes: NDArray[np.bool_]  # the four-bar D-F-G closes at home
    ang_DEF: F64


def _attach(vertex: complex | C128, previous: complex | C128, length: float, angle: F64) -> C128:
    """Vectorised ``model._attach``: point at ``length`` from ``vertex``, ``angle`` CCW."""
    direction = previous - vertex
    return vertex + length * np.exp(1j * (np.angle(direction) + angle))


def build_candidates(links: Links, X: F64, branch: float = 1.0) -> Candidates:
    """Closed-form geometry of the candidates ``X`` (P, 13) in :data:`PARAM_NAMES` order."""
    X = np.atleast_2d(np.asarray(X, float))
    p = dict(zip(PARAM_NAMES, X.T, strict=True))
    K = p["K_x"] + 1j * p["K_y"]
    N = p["N_x"] + 1j * p["N_y"]
    H = links.KH * np.exp(1j * p["BKH"])
    G = _attach(H, 0j, links.GH, p["KHG"])
    C = complex(links.BC, 0.0)
    A = links.AB * np.exp(1j * p["ABC"])
    D = _attach(C, 0j, links.CD, p["BCD"])
    I = _attach(C, 0j, links.CI, p["BCI"])  # noqa: E741 - the thesis' point name
    E = np.full(X.shape[0], complex(links.ED, 0.0))
    J = _attach(E, 0j, links.EJ, p["DEJ"])
    aK, aC = p["q_K0"], p["q_K0"] + p["q_B0"]
    aD = aC + p["q_D0"]
    eK, eC, eD = np.exp(1j * aK), np.exp(1j * aC), np.exp(1j * aD)
    B0 = K + links.KB * eK
    G0 = K + eK * G
    D0 = B0 + eC * D
    E0 = D0 + eD * E
    # F0 on circle(E0, EF) and circle(G0, GF); ``branch`` picks the side of E0 -> G0.
    d = np.abs(G0 - E0)
    a = (links.EF**2 - links.GF**2 + d**2) / (2.0 * d)
    h_sq = links.EF**2 - a**2
    closes = h_sq > 0
    w = (G0 - E0) / d
    F0 = E0 + w * (a + 1j * branch * np.sqrt(np.where(closes, h_sq, 0.0)))
    ang_DEF = np.angle((F0 - E0) / (D0 - E0))
    F = _attach(E, 0j, links.EF, ang_DEF)
    I0 = B0 + eC * I
    J0 = D0 + eD * J
    A0 = B0 + eC * A
    return Candidates(
        K=K, N=N, H=H, G=G, A=A, D=D, I=I, E=E, J=J, F=F,
        h1=I0.imag, h2=J0.imag, l_act=np.abs(A0 - N),
        home=np.stack([aK, aC, aD], -1), closes=closes, ang_DEF=ang_DEF,
    )  # fmt: skip


@dataclass(frozen=True)
class GridEval:
    """Per-pose results, shape (P, S, n1, n2) (sizes S, MCP n1, PIP n2); mm, rad, N*mm/N."""

    q1: F64  # (n1,)
    q2: F64  # (n2,)
    ok: NDArray[np.bool_]  # solved on the continuous home branch
    l_x: F64
    c1: F64
    c2: F64
    q_B: F64
    tau1: F64
    tau2: F64
    det_fk: F64  # det of d(l_x, q_B)/d(q1, q2): FK with (l_x, q_B) is regular where != 0
    branch_akn: F64  # sign of triangle A-K-N (analytical FK branch)
    branch_dfg: F64  # sign of four-bar D-F-G
    clearance: F64  # min distance of the links (CLEARANCE_LINKS) from hand and phalanx axes
    beyond: F64  # (P, S): travel exceedance (mm) at HYPERFLEXION_DEG, inf if it cannot assemble


def _expand(v: NDArray[Any], ndim: int) -> NDArray[Any]:
    """Candidate-axis array (P,) shaped to broadcast against (P, ...) with ``ndim`` dims."""
    return v.reshape(v.shape + (1,) * (ndim - 1))


def _points(c: Candidates, links: Links, z: F64) -> dict[str, C128]:
    """Global linkage points for absolute body angles ``z`` (P, ..., 3)."""
    nd = z.ndim - 1
    eK, eC, eD = (np.exp(1j * z[..., k]) for k in range(3))
    K = _expand(c.K, nd)
    B = K + links.KB * eK
    D = B + eC * _expand(c.D, nd)
    return {
        "K": K,
        "B": B,
        "H": K + eK * _expand(c.H, nd),
        "G": K + eK * _expand(c.G, nd),
        "A": B + eC * _expand(c.A, nd),
        "C": B + eC * links.BC,
        "D": D,
        "I": B + eC * _expand(c.I, nd),
        "E": D + eD * links.ED,
        "J": D + eD * _expand(c.J, nd),
        "F": D + eD * _expand(c.F, nd),
    }


Rows = tuple[tuple[F64, F64, F64], tuple[F64, F64, F64], tuple[F64, F64, F64]]


def _closure(
    c: Candidates, links: Links, z: F64, q1: F64, q2: F64, lp: F64
) -> tuple[tuple[F64, F64, F64], Rows, dict[str, C128]]:
    """Residuals (mm) of pin I on slider 1, pin J on slider 2 and |FG| = GF, their
    derivatives by the absolute angles ``z`` (rows of the 3x3 Jacobian) and the points."""
    nd = z.ndim - 1
    P = _points(c, links, z)
    cu1 = np.exp(1j * q1)  # conj(u1)
    cu2 = np.exp(1j * (q1 + q2))
    M = lp / cu1
    K, B, D, G, I, J, F = (P[k] for k in "KBDGIJF")
    fg = F - G
    cfg = np.conj(fg) / links.GF
    r = (
        (I * cu1).imag - _expand(c.h1, nd),
        ((J - M) * cu2).imag - _expand(c.h2, nd),
        (fg.real**2 + fg.imag**2 - links.GF**2) / (2.0 * links.GF),
    )
    bk, db = 1j * (B - K), 1j * (D - B)
    rows = (
        ((bk * cu1).imag, (1j * (I - B) * cu1).imag, np.zeros_like(r[0])),
        ((bk * cu2).imag, (db * cu2).imag, (1j * (J - D) * cu2).imag),
        ((cfg * (bk - 1j * (G - K))).real, (cfg * db).real, (cfg * 1j * (F - D)).real),
    )
    return r, rows, P


def _cramer(A: Rows, b: tuple[F64, F64, F64]) -> tuple[tuple[F64, F64, F64], F64]:
    """Solve batches of 3x3 systems by Cramer's rule; ``(x, det)``, x = 0 where singular."""
    (a11, a12, a13), (a21, a22, a23), (a31, a32, a33) = A
    c11 = a22 * a33 - a23 * a32
    c12 = a23 * a31 - a21 * a33
    c13 = a21 * a32 - a22 * a31
    det = a11 * c11 + a12 * c12 + a13 * c13
    inv = np.where(det == 0.0, 0.0, 1.0 / np.where(det == 0.0, 1.0, det))
    b1, b2, b3 = b
    x1 = (b1 * c11 + b2 * (a13 * a32 - a12 * a33) + b3 * (a12 * a23 - a13 * a22)) * inv
    x2 = (b1 * c12 + b2 * (a11 * a33 - a13 * a31) + b3 * (a13 * a21 - a11 * a23)) * inv
    x3 = (b1 * c13 + b2 * (a12 * a31 - a11 * a32) + b3 * (a11 * a22 - a12 * a21)) * inv
    return (x1, x2, x3), det


def _newton(
    c: Candidates, links: Links, z: F64, q1: F64, q2: F64, lp: F64
) -> tuple[F64, NDArray[np.bool_]]:
    """Newton on the three closure conditions from ``z``; returns (z, converged)."""
    z0 = z
    z = z.copy()
    for _ in range(_MAX_ITER):
        r, rows, _ = _closure(c, links, z, q1, q2, lp)
        err = np.maximum(np.maximum(np.abs(r[0]), np.abs(r[1])), np.abs(r[2]))
        if np.all(err < _TOL):
            break
        step, det = _cramer(rows, r)
        move = (np.abs(det) > 1e-12) & (err >= _TOL)
        for k in range(3):
            z[..., k] -= np.where(move, step[k], 0.0)
        z = np.where(np.isfinite(z), z, z0)
    r, _, _ = _closure(c, links, z, q1, q2, lp)
    err = np.maximum(np.maximum(np.abs(r[0]), np.abs(r[1])), np.abs(r[2]))
    ok = (err < 1e-8) & (np.max(np.abs(z - z0), -1) < _MAX_JUMP)
    return z, ok


def _seg_dist(P: C128, A: C128, B: C128) -> F64:
    """Distance from points P to segments A-B (complex mm)."""
    ab = B - A
    t = np.clip(((P - A) * np.conj(ab)).real / (ab.real**2 + ab.imag**2), 0.0, 1.0)
    return np.abs(P - (A + t * ab))


def _cross(u: C128, v: C128) -> F64:
    return u.real * v.imag - u.imag * v.real


def _seg_seg(A: C128, B: C128, C: C128, D: C128) -> F64:
    """Distance between segments A-B and C-D (0 where they cross)."""
    d = np.minimum(
        np.minimum(_seg_dist(A, C, D), _seg_dist(B, C, D)),
        np.minimum(_seg_dist(C, A, B), _seg_dist(D, A, B)),
    )
    crossing = (_cross(B - A, C - A) * _cross(B - A, D - A) < 0) & (
        _cross(D - C, A - C) * _cross(D - C, B - C) < 0
    )
    return np.where(crossing, 0.0, d)


# Physical links checked for clearance from the hand and the phalanges: actuator N-A, the
# rocker's links K-B, K-H, H-G (tab:constants_*), the coupler A-B, B-C, C-D, the distal body
# D-E, E-F and link F-G. The slider arms C-I and E-J end on the pins at h1, h2.
CLEARANCE_LINKS: tuple[str, ...] = ("NA", "KB", "KH", "HG", "AB", "BC", "CD", "DE", "EF", "FG")
HAND_LENGTH_MM = 80.0  # the back of the hand behind the MCP joint, along -x


def _derived(
    c: Candidates, links: Links, z: F64, q1: F64, q2: F64, lp: F64, lm: F64
) -> dict[str, F64]:
    """Slider travel, stroke, torques per newton, FK regularity and clearance at ``z``."""
    nd = z.ndim - 1
    _, rows, P = _closure(c, links, z, q1, q2, lp)
    cu1 = np.exp(1j * q1)
    cu2 = np.exp(1j * (q1 + q2))
    M = lp / cu1
    K, A, B, D, F, G, I, J = (P[k] for k in "KABDFGIJ")
    c1 = (I * cu1).real
    c2 = ((J - M) * cu2).real
    zero = np.zeros_like(c1)
    # d(residual)/dq: slider 1 by q1 is c1; slider 2 by q1 is c2 + l_LM cos q2, by q2 is c2.
    dz1, det = _cramer(rows, (-c1, -(c2 + lp * np.cos(q2)), zero))
    dz2, _ = _cramer(rows, (zero, -c2, zero))
    ok = np.abs(det) > 1e-12
    an = A - _expand(c.N, nd)
    g = np.conj(an) / np.abs(an)
    gK, gC = (g * 1j * (B - K)).real, (g * 1j * (A - B)).real
    tau = (gK * dz1[0] + gC * dz1[1], gK * dz2[0] + gC * dz2[1])
    dqB = (dz1[1] - dz1[0], dz2[1] - dz2[0])
    T = M + lm / cu2
    L = np.zeros_like(M)
    P["N"] = _expand(c.N, nd) + 0 * L
    finger = ((L - HAND_LENGTH_MM, L), (L, M), (M, T))
    clear = np.full(c1.shape, np.inf)
    for link in CLEARANCE_LINKS:
        for f0, f1 in finger:
            clear = np.minimum(clear, _seg_seg(P[link[0]], P[link[1]], f0, f1))
    kn = _expand(c.N - c.K, nd)
    return {
        "l_x": np.abs(an) - _expand(c.l_act, nd),
        "c1": c1,
        "c2": c2,
        "q_B": z[..., 1] - z[..., 0],
        "tau1": tau[0],
        "tau2": tau[1],
        "det_fk": np.where(ok, tau[0] * dqB[1] - tau[1] * dqB[0], 0.0),
        "branch_akn": np.sign(((A - K) * np.conj(kn)).imag),
        "branch_dfg": np.sign(((F - D) * np.conj(G - D)).imag),
        "clearance": clear,
    }


def evaluate(
    links: Links,
    cands: Candidates,
    proximal: F64,
    middle: F64,
    q1_deg: F64,
    q2_deg: F64,
) -> GridEval:
    """Solve every candidate on the grid ``q1_deg x q2_deg`` for every size (mm).

    Continuation from home along the q2 = q2_deg[0] column, then along each row; a pose
    counts as solved only when every pose before it on its path was (one continuous branch).
    """
    q1 = np.radians(np.asarray(q1_deg, float))
    q2 = np.radians(np.asarray(q2_deg, float))
    n_c, n_s, n1, n2 = cands.K.size, len(proximal), q1.size, q2.size
    lp = np.asarray(proximal, float)[None, :, None]
    lm = np.asarray(middle, float)[None, :, None]
    # Column march at q2[0]: shape (P, S, 1, 3).
    z = np.broadcast_to(cands.home[:, None, None, :], (n_c, n_s, 1, 3)).copy()
    col = np.empty((n_c, n_s, n1, 3))
    col_ok = np.empty((n_c, n_s, n1), bool)
    alive = cands.closes[:, None, None] & np.ones((n_c, n_s, 1), bool)
    prev = 0.0
    for i in range(n1):
        n_sub = max(1, int(np.ceil(abs(q1[i] - prev) / np.radians(2.0))))
        for k in range(1, n_sub + 1):
            z, conv = _newton(
                cands, links, z, np.array([prev + (q1[i] - prev) * k / n_sub]), q2[0], lp
            )
            alive &= conv
        prev = q1[i]
        col[:, :, i], col_ok[:, :, i] = z[:, :, 0], alive[:, :, 0]
    fields = [k for k in GridEval.__dataclass_fields__ if k not in ("q1", "q2", "ok", "beyond")]
    out = {k: np.empty((n_c, n_s, n1, n2)) for k in fields}
    out["ok"] = np.empty((n_c, n_s, n1, n2), bool)
    z, alive = col, col_ok.copy()
    for j in range(n2):
        if j:
            z, conv = _newton(cands, links, z, q1, q2[j], lp)
            alive &= conv
        for name, v in _derived(cands, links, z, q1, q2[j], lp, lm).items():
            out[name][..., j] = v
        out["ok"][..., j] = alive
    return GridEval(q1=q1, q2=q2, **out, beyond=_hyperflexion(cands, links, lp))


def _hyperflexion(c: Candidates, links: Links, lp: F64) -> F64:
    """Largest travel exceedance (mm) at :data:`HYPERFLEXION_DEG`, reached like
    ``inverse_kinematics`` does: a straight path from home in steps of at most 6 deg.

    Positive: a travel limit of `eq:opt` is exceeded there (the pose is unreachable); +inf
    where the linkage cannot follow the path.
    """
    n_c, n_s = c.K.size, lp.shape[1]
    target = np.radians(np.array(HYPERFLEXION_DEG))
    n = int(np.ceil(np.max(target) / np.radians(6.0)))
    z = np.broadcast_to(c.home[:, None, None, :], (n_c, n_s, 1, 3)).copy()
    alive = np.ones((n_c, n_s, 1), bool)
    for k in range(1, n + 1):
        q = target * k / n
        z, conv = _newton(c, links, z, np.array([q[0]]), q[1], lp)
        alive &= conv
    lm = np.full_like(lp, 1.0)
    d = _derived(c, links, z, np.array([target[0]]), target[1], lp, lm)
    worst = np.max(
        np.stack([d["l_x"] - 50.0, d["c1"] - 50.0, d["c2"] - 40.0, -d["c2"], -d["c1"]]), 0
    )
    return np.where(alive, worst, np.inf)[:, :, 0]


@dataclass(frozen=True)
class SizeSet:
    """Phalanx sizes (mm) the hardware must serve at once; the first is the design hand."""

    proximal: tuple[float, ...]
    middle: tuple[float, ...]


def _core(ev: GridEval) -> tuple[slice, slice]:
    n1 = int(np.sum(ev.q1 <= np.radians(DESIGN_MCP_DEG) + 1e-9))
    n2 = int(np.sum(ev.q2 <= np.radians(DESIGN_PIP_DEG) + 1e-9))
    return slice(0, n1), slice(0, n2)


def _masked(v: F64, ok: NDArray[np.bool_], fill: float) -> F64:
    return np.where(ok, v, fill)


def violations(ev: GridEval, cands: Candidates, *, margin: bool = True) -> dict[str, F64]:
    """Constraint violations per candidate (P,), worst over sizes; 0 where met (`eq:opt`).

    Lengths in mm, the torque ratio in log units, shares of poses as fractions. With
    ``margin`` the search margins (:data:`SEARCH_MARGIN_MM`, :data:`SEARCH_MARGIN_RATIO`)
    are added so that a 2-degree search grid leaves room on the 1-degree grid.
    """
    m = SEARCH_MARGIN_MM if margin else 0.0
    rm = SEARCH_MARGIN_RATIO if margin else 1.0
    i1, i2 = _core(ev)
    ok = ev.ok[:, :, i1, i2]

    def core(v: F64) -> F64:
        return v[:, :, i1, i2]

    def hi(v: F64, lim: float) -> F64:
        return np.maximum(0.0, np.max(_masked(core(v), ok, -np.inf), (2, 3)) - lim)

    def lo(v: F64, lim: float) -> F64:
        return np.maximum(0.0, lim - np.min(_masked(core(v), ok, np.inf), (2, 3)))

    t1, t2 = core(ev.tau1), core(ev.tau2)
    pos = ok & (t1 > 0) & (t2 > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_r = np.where(pos, np.log(np.abs(t1 / t2)), 0.0)
    home_fk = np.sign(ev.det_fk[:, :, :1, :1])
    home_akn = ev.branch_akn[:, :, :1, :1]
    home_dfg = ev.branch_dfg[:, :, :1, :1]
    out = {
        "unsolved": 1.0 - np.mean(ok, (2, 3)),
        "l_x_max": hi(ev.l_x, 50.0 - m),
        "l_x_min": lo(ev.l_x, -1e-9),
        "c1_max": hi(ev.c1, 50.0 - m),
        "c1_min": lo(ev.c1, m),
        "c2_max": hi(ev.c2, 40.0 - m),
        "c2_min": lo(ev.c2, m),
        "torque_sign": np.mean(ok & ~((t1 > 0) & (t2 > 0)), (2, 3)),
        "ratio_min": np.maximum(0.0, math.log(0.25 * rm) - np.min(_masked(log_r, pos, 9), (2, 3))),
        "ratio_max": np.maximum(0.0, np.max(_masked(log_r, pos, -9), (2, 3)) - math.log(7.5 / rm)),
        "fk_singular": np.mean(ok & (np.sign(core(ev.det_fk)) != home_fk), (2, 3))
        + np.mean(ok & (core(ev.branch_akn) != home_akn), (2, 3))
        + np.mean(ok & (core(ev.branch_dfg) != home_dfg), (2, 3)),
        "clearance": lo(ev.clearance, CLEARANCE_MIN),
    }
    out["hyperflexion"] = np.maximum(0.0, (HYPERFLEXION_MARGIN_MM if margin else 0.0) - ev.beyond)
    worst = {k: np.max(v, 1) for k, v in out.items()}
    worst["home_closes"] = (~cands.closes).astype(float)
    worst["h1"] = np.maximum(0.0, H_MIN - cands.h1) + np.maximum(0.0, cands.h1 - H_MAX)
    worst["h2"] = np.maximum(0.0, H_MIN - cands.h2) + np.maximum(0.0, cands.h2 - H_MAX)
    return worst


def reachable(ev: GridEval) -> NDArray[np.bool_]:
    """Poses solved on the branch, inside `eq:opt`'s travel and with a stable grasp."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = ev.tau1 / ev.tau2
    return (
        ev.ok
        & (ev.l_x >= -1e-6) & (ev.l_x <= 50.0 + 1e-6)
        & (ev.c1 >= -1e-6) & (ev.c1 <= 50.0 + 1e-6)
        & (ev.c2 >= -1e-6) & (ev.c2 <= 40.0 + 1e-6)
        & (ev.tau1 > 0) & (ev.tau2 > 0) & (r >= 0.25) & (r <= 7.5)
    )  # fmt: skip


def coverage(ev: GridEval, finger: str) -> F64:
    """Share (P, S) of the natural MCP x PIP rectangle (`tab:fingerrom` means) reachable."""
    rom = FINGER_ROM_DEG[finger]
    m1 = ev.q1 <= np.radians(rom["MCP_mean"]) + 1e-9
    m2 = ev.q2 <= np.radians(rom["PIP_mean"]) + 1e-9
    return np.mean(reachable(ev)[:, :, m1][:, :, :, m2], (2, 3))


WEIGHTS: dict[str, float] = {
    "unsolved": 200.0, "l_x_max": 1.0, "l_x_min": 1.0, "c1_max": 1.0, "c1_min": 1.0,
    "c2_max": 1.0, "c2_min": 1.0, "torque_sign": 200.0, "ratio_min": 20.0, "ratio_max": 20.0,
    "fk_singular": 200.0, "clearance": 1.0, "home_closes": 1000.0, "h1": 1.0, "h2": 1.0,
    "hyperflexion": 1.0,
}  # fmt: skip


# tab:properties: the index device's maximum torques at the actuator's 40 N, N*mm.
THESIS_MAX_TORQUE_NMM: dict[str, tuple[float, float]] = {"index": (1485.0, 434.0)}
ACTUATOR_FORCE_N = 40.0


def score(ev: GridEval, cands: Candidates, finger: str) -> F64:
    """Search objective (P,), lower is better.

    10 + weighted violations (:data:`WEIGHTS`) when a constraint fails; else
    ``-(coverage + 0.25 * torque)``: coverage is the worst size's share of the natural RoM,
    torque is, for the index, ``1 -`` the mean relative deviation of the design hand's
    maximum torques at 40 N from `tab:properties` (1485 / 434 N*mm), and for the other
    fingers (no thesis figure) the mean of ``sqrt(tau1^2 + tau2^2)`` per newton over the
    design grid and sizes divided by 30 N*mm (the thesis' performance index, `sec:optimization`).
    """
    v = violations(ev, cands)
    total = sum(WEIGHTS[k] * v[k] for k in WEIGHTS)
    i1, i2 = _core(ev)
    ok = ev.ok[:, :, i1, i2]
    if finger in THESIS_MAX_TORQUE_NMM:
        t1, t2 = THESIS_MAX_TORQUE_NMM[finger]
        m1 = np.max(np.where(ok[:, 0], ev.tau1[:, 0, i1, i2], 0.0), (1, 2)) * ACTUATOR_FORCE_N
        m2 = np.max(np.where(ok[:, 0], ev.tau2[:, 0, i1, i2], 0.0), (1, 2)) * ACTUATOR_FORCE_N
        torque = 1.0 - 0.5 * (np.abs(m1 / t1 - 1.0) + np.abs(m2 / t2 - 1.0))
    else:
        p = np.hypot(ev.tau1, ev.tau2)[:, :, i1, i2]
        torque = np.mean(np.where(ok, p, 0.0), (1, 2, 3)) / 30.0
    goal = np.min(coverage(ev, finger), 1) + 0.25 * torque
    return np.where(total > 0, 10.0 + total, -goal)


HALF_WIDTH: dict[str, float] = {
    "K_x": 20.0, "K_y": 12.0, "BKH": math.radians(45), "KHG": math.radians(45),
    "ABC": math.radians(60), "BCD": math.radians(45), "BCI": math.radians(45),
    "DEJ": math.radians(45), "q_K0": math.radians(35), "q_B0": math.radians(35),
    "q_D0": math.radians(35), "N_x": 35.0, "N_y": 20.0,
}  # fmt: skip


def vector_of(geom: FingerGeometry) -> F64:
    """Search vector (:data:`PARAM_NAMES`, mm and rad) of a stored geometry."""
    from device.kinematics.numerical import home_state

    h = home_state(geom)
    values = {
        "K_x": geom.K.real, "K_y": geom.K.imag, "BKH": geom.ang_BKH, "KHG": geom.ang_KHG,
        "ABC": geom.ang_ABC, "BCD": geom.ang_BCD, "BCI": geom.ang_BCI, "DEJ": geom.ang_DEJ,
        "q_K0": h[6], "q_B0": h[3], "q_D0": h[4], "N_x": geom.N.real, "N_y": geom.N.imag,
    }  # fmt: skip
    return np.array([values[k] for k in PARAM_NAMES])


def search_grid(finger: str, step_deg: float) -> tuple[F64, F64]:
    """Pose grid (deg) of the search: the design grid, extended to the natural RoM."""
    rom = FINGER_ROM_DEG[finger]
    mcp = max(DESIGN_MCP_DEG, math.floor(rom["MCP_mean"]))
    pip = max(DESIGN_PIP_DEG, math.floor(rom["PIP_mean"]))
    marks = (DESIGN_MCP_DEG, rom["MCP_mean"]), (DESIGN_PIP_DEG, rom["PIP_mean"])

    def axis(end: float, keep: tuple[float, float]) -> F64:
        # Regular steps plus the design-grid corner and the natural RoM end.
        pts = np.arange(0.0, end + 1e-9, step_deg)
        return np.unique(np.concatenate([pts, [math.floor(v) for v in keep if v <= end + 1]]))

    return axis(mcp, marks[0]), axis(pip, marks[1])


@dataclass(frozen=True)
class SearchResult:
    """Best search vector and its objective; ``feasible`` when every constraint held."""

    x: F64
    objective: float
    feasible: bool
    evaluations: int


def search(
    finger: str,
    sizes: SizeSet,
    x0: F64,
    *,
    seed: int = 0,
    maxiter: int = 120,
    popsize: int = 8,
    step_deg: float = 2.0,
    branch: float = 1.0,
    width: float = 1.0,
    progress: bool = True,
) -> SearchResult:
    """Differential evolution over the ground geometry around ``x0`` (deterministic by seed).

    Every candidate is evaluated for every size of ``sizes`` at once on the search grid.
    The box is ``x0 +/- width * HALF_WIDTH``.
    """
    links = Links.thesis(finger)
    q1, q2 = search_grid(finger, step_deg)
    lp, lm = np.array(sizes.proximal), np.array(sizes.middle)
    half = width * np.array([HALF_WIDTH[k] for k in PARAM_NAMES])
    bounds = list(zip(x0 - half, x0 + half, strict=True))
    calls = [0]

    def objective(X: F64) -> F64:
        X = np.atleast_2d(X.T)
        calls[0] += X.shape[0]
        cands = build_candidates(links, X, branch)
        return score(evaluate(links, cands, lp, lm, q1, q2), cands, finger)

    def report(intermediate_result: optimize.OptimizeResult) -> None:
        if progress:
            print(
                f"  {finger}: {calls[0]} candidates, best objective {intermediate_result.fun:.5f}",
                file=sys.stderr,
                flush=True,
            )

    res = optimize.differential_evolution(
        objective,
        bounds,
        x0=x0,
        seed=seed,
        maxiter=maxiter,
        popsize=popsize,
        tol=1e-6,
        mutation=(0.5, 1.0),
        recombination=0.8,
        polish=False,
        vectorized=True,
        updating="deferred",
        init="sobol",
        callback=report,
    )
    return SearchResult(
        x=np.asarray(res.x), objective=float(res.fun), feasible=bool(res.fun < 10.0),
        evaluations=calls[0],
    )  # fmt: skip


def geometry_data(finger: str, x: F64, branch: float, proximal: float, middle: float) -> dict:
    """The ``assumed`` and ``home_hint`` blocks of a data file for search vector ``x``."""
    links = Links.thesis(finger)
    c = build_candidates(links, x[None], branch)
    p = dict(zip(PARAM_NAMES, x, strict=True))
    z = c.home[0]
    P = _points(c, links, z[None])
    A0, I0, J0 = P["A"][0], P["I"][0], P["J"][0]
    F0, G0 = P["F"][0], P["G"][0]
    deg = math.degrees
    return {
        "assumed": {
            "K_mm": [float(p["K_x"]), float(p["K_y"])],
            "N_mm": [float(p["N_x"]), float(p["N_y"])],
            "l_act_mm": float(c.l_act[0]),
            "BKH_deg": deg(p["BKH"]),
            "KHG_deg": deg(p["KHG"]),
            "ABC_deg": deg(p["ABC"]),
            "BCD_deg": deg(p["BCD"]),
            "BCI_deg": deg(p["BCI"]),
            "DEJ_deg": deg(p["DEJ"]),
            "DEF_deg": deg(float(c.ang_DEF[0])),
            "h1_mm": float(c.h1[0]),
            "h2_mm": float(c.h2[0]),
        },
        "design_hand_mm": {"proximal": proximal, "middle": middle},
        "home_hint": {
            "l_x_mm": 0.0,
            "c1_mm": float(I0.real),
            "c2_mm": float(J0.real - proximal),
            "q_B_deg": deg(z[1] - z[0]),
            "q_D_deg": deg(z[2] - z[1]),
            "q_G_deg": deg(cmath.phase(F0 - G0) - z[0]),
            "q_K_deg": deg(z[0]),
            "q_N_deg": deg(cmath.phase(A0 - c.N[0])),
        },
    }


def design_hand(finger: str) -> tuple[float, float]:
    """Proximal and middle phalanx (mm) of the hand a finger's geometry is designed for.

    Index: the thesis' mid-size hand, 50 / 30 mm (`sec:optimization`, text after
    `tab:index_rom_exo`). Other fingers: the population mean of `tab:fingersize`, with the
    model proximal phalanx = web height + proximal bone (`sec:anatomy`).
    """
    if finger == "index":
        return 50.0, 30.0
    s = FINGER_SIZE_MM[finger]
    return round(s["web_height"] + s["proximal_mean"], 2), s["middle_mean"]


def default_sizes(finger: str, sds: float = 2.0) -> SizeSet:
    """Sizes searched at once: design hand first, then the extremes of the served range.

    Index: the thesis' small (45/27) and large (55/34) hands. Other fingers: the design hand
    -/+ ``sds`` standard deviations of `tab:fingersize` on both phalanges.
    """
    lp, lm = design_hand(finger)
    if finger == "index":
        return SizeSet((lp, 45.0, 55.0), (lm, 27.0, 34.0))
    s = FINGER_SIZE_MM[finger]
    dp, dm = sds * s["proximal_sd"], sds * s["middle_sd"]
    return SizeSet(
        (lp, round(lp - dp, 2), round(lp + dp, 2)), (lm, round(lm - dm, 2), round(lm + dm, 2))
    )


DATA_DIR = Path(__file__).resolve().parents[1] / "geometry" / "data"


def finger_data(
    finger: str, x: F64, branch: float, sizes: SizeSet, provenance: dict[str, Any]
) -> dict[str, Any]:
    """A complete data file for ``finger``; keeps a stored ``calibration`` block if any."""
    lp, lm = sizes.proximal[0], sizes.middle[0]
    path = DATA_DIR / f"{finger}.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    data: dict[str, Any] = {
        "finger": finger,
        "source": (
            f"Thesis lengths tab:constants_{CONSTANTS_LABEL[finger]}, tab:results_{finger}; "
            "assumed values by device/design/geometry_search.py (docs/device-model.md)"
        ),
        "fixed_lengths_mm": dict(FIXED_LENGTHS_MM),
        "optimised_lengths_mm": dict(OPTIMISED_LENGTHS_MM[finger]),
        **geometry_data(finger, x, branch, lp, lm),
        "search": provenance,
    }
    if provenance.get("start") == finger and "search" in old:
        # A search continued from this finger's stored result: keep the earlier stages.
        data["search"] = {**provenance, "continued_from": old["search"]}
    if "calibration" in old:
        data["calibration"] = old["calibration"]
    for key in ("served_mm", "sensors"):
        if key in old:
            data[key] = old[key]
    return data


def geometry_of(finger: str, x: F64, branch: float = 1.0) -> FingerGeometry:
    """The :class:`FingerGeometry` of search vector ``x`` at the finger's design hand."""
    lp, lm = design_hand(finger)
    data = finger_data(finger, x, branch, SizeSet((lp,), (lm,)), {})
    return FingerGeometry.from_dict(data)


def write_data(finger: str, data: dict[str, Any]) -> Path:
    """Write ``data`` as ``device/geometry/data/<finger>.json`` (indented JSON)."""
    path = DATA_DIR / f"{finger}.json"
    path.write_text(json.dumps(data, indent=2) + "\n")
    return path


@dataclass(frozen=True)
class CalibrationPlan:
    """Locked stroke and pin positions of slider 2's calibration stop for a size range."""

    stroke_mm: float
    stops: tuple[CalibrationStop, ...]
    worst_relative_error: float  # worst-case 12-bit quantisation error / proximal length


def _stop_errors(geom: FingerGeometry, sol: Any, stroke: float, stops: F64) -> F64:
    """Relative worst-case quantisation error per pin position; inf where it is not usable."""
    from device.design import fit
    from device.kinematics import calibrate_proximal

    out = np.full(stops.size, np.inf)
    motion = fit.locked_stroke_motion(geom, sol, stroke)
    if motion is None:
        return out
    h = 1e-6

    def est(a: F64, b: F64) -> F64:
        # Along the motion's own c2 (a derivative, not a reading): no travel check.
        return calibrate_proximal(geom, a, b, motion.c2, check_range=False)[0]

    lx, qb = motion.l_x, motion.q_B
    err = fit.quantisation_error(
        (est(lx, qb + h) - est(lx, qb - h)) / (2 * h), (est(lx + h, qb) - est(lx - h, qb)) / (2 * h)
    )
    for b, c2 in enumerate(stops):
        k = fit.first_crossing(motion, float(c2))
        if k is not None:
            out[b] = float(max(err[k], err[k + 1])) / geom.l_proximal
    return out


def _runs(usable: NDArray[np.bool_]) -> tuple[NDArray[np.int_], NDArray[np.int_]]:
    """First and last row of the run of True containing each entry, per column."""
    n = usable.shape[0]
    lo = np.zeros(usable.shape, int)
    hi = np.zeros(usable.shape, int)
    lo[0] = 0
    for i in range(1, n):
        lo[i] = np.where(usable[i] & usable[i - 1], lo[i - 1], i)
    hi[n - 1] = n - 1
    for i in range(n - 2, -1, -1):
        hi[i] = np.where(usable[i] & usable[i + 1], hi[i + 1], i)
    return lo, hi


def _cover(
    usable: NDArray[np.bool_], err: F64, sizes: F64, overlap: float
) -> list[tuple[int, int, int]]:
    """Greedy cover of ``sizes`` by options (columns of ``usable``, shape (sizes, options)).

    From the smallest size, take the option serving it whose run of sizes reaches farthest
    (ties: smallest worst error); the next option must serve the size ``overlap`` below the
    end of the run. Returns ``(option, first, last)`` per pin, or ``[]`` if sizes stay open.
    """
    lo, hi = _runs(usable)
    chosen: list[tuple[int, int, int]] = []
    start = 0
    while True:
        cols = np.flatnonzero(usable[start])
        if cols.size == 0:
            return []
        reach = hi[start, cols]
        far = cols[reach == reach.max()]
        worst = [float(np.max(err[lo[start, b] : hi[start, b] + 1, b])) for b in far]
        b = int(far[int(np.argmin(worst))])
        chosen.append((b, int(lo[start, b]), int(hi[start, b])))
        if hi[start, b] == sizes.size - 1:
            return chosen
        nxt = int(np.searchsorted(sizes, sizes[hi[start, b]] - overlap - 1e-9))
        start = max(nxt, start + 1)


def plan_calibration(
    finger: str,
    served: tuple[float, float],
    *,
    size_step: float = 0.1,
    overlap: float = 2.0,
    strokes_mm: F64 | None = None,
    stops_mm: F64 | None = None,
) -> CalibrationPlan:
    """Choose the locked stroke and the fewest pin positions that calibrate ``served`` (mm).

    For a stroke, a pin position serves the proximal lengths (sampled every ``size_step``)
    whose locked-stroke motion, followed from its MCP-flexed end, first reaches the pin
    inside the design grid at least ``fit.CALIBRATION_EDGE_DEG`` from its edges. Pins are
    chosen greedily from the smallest length (:func:`_cover`) so that neighbouring ranges
    overlap by ``overlap`` mm: a rough tape measurement within ``overlap / 2`` picks a pin
    that serves the finger (``fit.stop_for``). The stroke with the fewest pins wins, then
    the smallest worst-case relative error from half an ADC step on both sensors.
    """
    from device.design import fit

    strokes = np.arange(4.0, 46.5, 2.0) if strokes_mm is None else strokes_mm
    stops = np.arange(1.0, 39.01, 0.25) if stops_mm is None else stops_mm
    sizes = np.round(np.append(np.arange(served[0], served[1] - 1e-6, size_step), served[1]), 6)
    base = load_finger(finger)
    geoms = [base.with_phalanges(float(p), base.l_middle) for p in sizes]
    sols = [fit.solve_design_grid(g)[0] for g in geoms]
    best: CalibrationPlan | None = None
    for stroke in strokes:
        err = np.array(
            [_stop_errors(g, s, float(stroke), stops) for g, s in zip(geoms, sols, strict=True)]
        )
        cover = _cover(np.isfinite(err), err, sizes, overlap)
        if not cover:
            continue
        plan = CalibrationPlan(
            stroke_mm=float(stroke),
            stops=tuple(
                CalibrationStop(float(stops[b]), float(sizes[lo]), float(sizes[hi]))
                for b, lo, hi in cover
            ),
            worst_relative_error=max(float(np.max(err[lo : hi + 1, b])) for b, lo, hi in cover),
        )
        key = (len(plan.stops), plan.worst_relative_error)
        if best is None or key < (len(best.stops), best.worst_relative_error):
            best = plan
    if best is None:
        raise ValueError(f"no locked stroke and pin positions calibrate {served} mm")
    return best


def is_served(geom: FingerGeometry) -> bool:
    """True when every constraint holds on the 1-degree design grid (``fit.grid_reasons``)."""
    from device.design import fit

    return not fit.grid_reasons(geom, fit.solve_design_grid(geom)[0])


def served_range(finger: str, span_mm: float = 25.0, tol_mm: float = 0.05) -> tuple[float, float]:
    """The contiguous proximal-length range (mm) around the design hand that is served.

    Walks outward from the design hand in 1 mm steps to the first unserved length, then
    bisects each end to ``tol_mm``; the returned ends are served lengths.
    """
    base = load_finger(finger)
    design = base.l_proximal

    def ok(p: float) -> bool:
        return is_served(base.with_phalanges(p, base.l_middle))

    if not ok(design):
        raise ValueError(f"the {finger} geometry does not serve its own design hand")
    ends = []
    for sign in (-1.0, 1.0):
        good, step = design, 1.0
        while abs(good + sign * step - design) <= span_mm and ok(good + sign * step):
            good += sign * step
        bad = good + sign * step
        while abs(bad - good) > tol_mm:
            mid = 0.5 * (good + bad)
            good, bad = (mid, bad) if ok(mid) else (good, mid)
        ends.append(good)
    return math.ceil(ends[0] * 10) / 10, math.floor(ends[1] * 10) / 10


def pot_zero_deg(finger: str, served: tuple[float, float]) -> tuple[float, float, float]:
    """Joint-B potentiometer zero (deg) centring the served q_B range in its 0-330 deg span.

    Returns ``(zero, q_B min, q_B max)`` in degrees over the design grid of the served ends
    and the design hand.
    """
    from device.design import fit

    base = load_finger(finger)
    lo, hi = np.inf, -np.inf
    for p in (served[0], base.l_proximal, served[1]):
        sol = fit.solve_design_grid(base.with_phalanges(p, base.l_middle))[0]
        lo = min(lo, float(sol.state.q_B.min()))
        hi = max(hi, float(sol.state.q_B.max()))
    centre = math.degrees(0.5 * (lo + hi))
    return round(2.0 * (centre - 165.0)) / 2.0, math.degrees(lo), math.degrees(hi)


def finalise(finger: str) -> dict[str, Any]:
    """Verify the stored geometry and store its served range, calibration plan and pot zero."""
    path = DATA_DIR / f"{finger}.json"
    data = json.loads(path.read_text())
    # Re-derive l_act and the home hint from the stored values, so that the stroke is zero
    # at full extension to machine precision whatever rounding the file went through.
    from device.kinematics.loops import body_points
    from device.kinematics.numerical import home_state

    geom = FingerGeometry.from_dict(data)
    h = home_state(geom)
    A = complex(np.asarray(body_points(geom, h[6], h[3], h[4])["A"]).item())
    data["assumed"]["l_act_mm"] = abs(A - geom.N)
    hint = dict(zip(("l_x_mm", "c1_mm", "c2_mm"), (0.0, h[1], h[2]), strict=True))
    hint.update(
        {
            k + "_deg": math.degrees(h[i])
            for i, k in ((3, "q_B"), (4, "q_D"), (5, "q_G"), (6, "q_K"), (7, "q_N"))
        }
    )
    data["home_hint"] = hint
    write_data(finger, data)
    served = served_range(finger)
    data["served_mm"] = {
        "proximal": list(served),
        "criterion": "every thesis constraint on the 1-degree design grid (device.design.fit)",
    }
    zero, lo, hi = pot_zero_deg(finger, served)
    data["sensors"] = {
        "joint_B_pot_zero_deg": zero,
        "_note": f"q_B {lo:.1f}..{hi:.1f} deg over the served sizes sits at "
        f"{lo - zero:.0f}..{hi - zero:.0f} deg of the 0-330 deg pot span",
    }
    write_data(finger, data)
    plan = plan_calibration(finger, served)
    design = load_finger(finger).l_proximal
    home = max(plan.stops, key=lambda p: min(design - p.proximal_min, p.proximal_max - design))
    data["calibration"] = {
        "stroke_mm": plan.stroke_mm,
        "c2_stop_mm": home.c2,
        "stops": [
            {"c2_stop_mm": p.c2, "proximal_mm": [p.proximal_min, p.proximal_max]}
            for p in plan.stops
        ],
        "worst_quantisation_error_rel": plan.worst_relative_error,
        "procedure": "lock the stroke; finger to the MCP-flexed end of its free motion; "
        "insert the pin for the patient's size; move toward PIP flexion until slider 2 rests "
        "on it",
    }
    write_data(finger, data)
    return data


def report_sizes(finger: str) -> list[tuple[float, float]]:
    """Sizes (proximal, middle mm) reported per finger: the searched set and served ends."""
    base = load_finger(finger)
    sizes = default_sizes(finger)
    out = set(zip(sizes.proximal, sizes.middle, strict=True))
    if finger == "index":
        out.add((48.32, 29.0))  # the thesis' calibration user ("Calibration for finger sizes")
    if base.served_proximal is not None:
        lo, hi = base.served_proximal
        p0, p1 = min(sizes.proximal), max(sizes.proximal)
        m0, m1 = min(sizes.middle), max(sizes.middle)
        for p in (lo, hi):
            out.add((p, round(m0 + (m1 - m0) * (p - p0) / (p1 - p0), 2)))
    return sorted(out)


def markdown_report(finger: str) -> str:
    """Markdown table of the achieved ranges per size (docs/device-model.md)."""
    from device.design import fit

    base = load_finger(finger)
    head = (
        "| proximal / middle mm | served | l_x mm | c1 mm | c2 mm | tau1/tau2 | "
        "max tau at 40 N (MCP / PIP) N*mm | coverage | calibration pin c2 at stroke, pose MCP/PIP, "
        "error bound |\n|---|---|---|---|---|---|---|---|---|"
    )
    rows = [head]
    for p, m in report_sizes(finger):
        r = fit.fit_finger(finger, p, m)
        g = r.ranges
        cal = "-"
        if any(s.proximal_min <= p <= s.proximal_max for s in base.calibration_stops):
            gp = base.with_phalanges(p, m)
            pin = fit.stop_for(base, p)
            try:
                pose = fit.calibration_pose(
                    gp, fit.solve_design_grid(gp)[0], base.calibration_stroke, pin.c2
                )
                cal = (
                    f"{pin.c2:g} mm at {base.calibration_stroke:g} mm, "
                    f"{math.degrees(pose.q1):.0f}/{math.degrees(pose.q2):.0f} deg, "
                    f"{pose.quantisation_mm:.3f} mm"
                )
            except KinematicsError as exc:
                cal = f"fails: {exc}"
        rows.append(
            f"| {p:g} / {m:g} | {'yes' if r.served else 'no'} | "
            f"{g['l_x'].min:.2f}..{g['l_x'].max:.2f} | {g['c1'].min:.2f}..{g['c1'].max:.2f} | "
            f"{g['c2'].min:.2f}..{g['c2'].max:.2f} | {g['ratio'].min:.2f}..{g['ratio'].max:.2f} | "
            f"{r.max_torque_nmm[0]:.0f} / {r.max_torque_nmm[1]:.0f} | {100 * r.coverage:.1f} % | "
            f"{cal} |"
        )
        if not r.served:
            rows.append(f"| | reasons: {'; '.join(r.reasons)} | | | | | | | |")
    return "\n".join(rows)


def _parse_sizes(text: str) -> SizeSet:
    pairs = [tuple(float(v) for v in item.split("/")) for item in text.split(",")]
    return SizeSet(tuple(p for p, _ in pairs), tuple(m for _, m in pairs))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the ground-geometry search (``--finger`` is added by the caller)."""
    parser.add_argument(
        "--sizes",
        type=_parse_sizes,
        help="proximal/middle mm pairs searched at once, design hand first, e.g. "
        "50/30,45/27,55/34 (default: index 45..55, others mean -/+ 2 SD of tab:fingersize)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--maxiter", type=int, default=120, help="generations")
    parser.add_argument("--popsize", type=int, default=8, help="population per parameter")
    parser.add_argument("--step-deg", type=float, default=2.0, help="search grid step")
    parser.add_argument(
        "--width", type=float, default=1.0, help="search box half-widths, times HALF_WIDTH"
    )
    parser.add_argument(
        "--start", choices=FINGERS, help="start from this finger's stored vector (default: own)"
    )
    parser.add_argument("--write", action="store_true", help="store the result in the data file")
    parser.add_argument("--report", action="store_true", help="print the per-size table")
    parser.add_argument(
        "--finalise",
        action="store_true",
        help="skip the search: verify the stored geometry, store served range, calibration "
        "plan and potentiometer zero",
    )


def run(args: argparse.Namespace) -> int:
    """Run the search for ``args.finger``; print the result; optionally write the data file."""
    finger = args.finger
    if args.report:
        print(markdown_report(finger))
        return 0
    if args.finalise:
        data = finalise(finger)
        print(json.dumps({k: data[k] for k in ("served_mm", "sensors", "calibration")}, indent=2))
        return 0
    sizes = args.sizes or default_sizes(finger)
    start = args.start or (finger if (DATA_DIR / f"{finger}.json").exists() else "index")
    x0 = vector_of(load_finger(start))
    res = search(
        finger, sizes, x0, seed=args.seed, maxiter=args.maxiter, popsize=args.popsize,
        step_deg=args.step_deg, width=args.width,
    )  # fmt: skip
    print(
        f"{finger}: objective {res.objective:.5f}, feasible {res.feasible}, "
        f"{res.evaluations} candidates"
    )
    for name, value in zip(PARAM_NAMES, res.x, strict=True):
        print(f"  {name:5s} {math.degrees(value) if name in _ANGLE else value:10.4f}")
    links = Links.thesis(finger)
    cands = build_candidates(links, res.x[None])
    ev = evaluate(
        links, cands, np.array(sizes.proximal), np.array(sizes.middle),
        *search_grid(finger, args.step_deg),
    )  # fmt: skip
    for name, v in violations(ev, cands).items():
        if v[0] > 0:
            print(f"  violated: {name} by {v[0]:.4g}")
    if args.write:
        provenance = {
            "method": "scipy differential_evolution (device/design/geometry_search.py)",
            "start": start, "seed": args.seed, "maxiter": args.maxiter,
            "popsize": args.popsize, "step_deg": args.step_deg, "width": args.width,
            "sizes_mm": [list(p) for p in zip(sizes.proximal, sizes.middle, strict=True)],
            "objective": res.objective,
        }  # fmt: skip
        print(f"wrote {write_data(finger, finger_data(finger, res.x, 1.0, sizes, provenance))}")
    return 0 if res.feasible else 1


def main(argv: list[str] | None = None) -> int:
    """``python -m device.design.geometry_search --finger F [--write]``."""
    parser = argparse.ArgumentParser(prog="geometry_search", description=__doc__)
    parser.add_argument("--finger", choices=FINGERS, default="index")
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
