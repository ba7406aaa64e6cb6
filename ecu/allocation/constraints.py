"""Per-wheel tire-force constraint sets, in the scaled variables u = f / (mu Fz_hat).

Each set is one class with one job: given the cycle's inputs, describe the allowed region of
each wheel's (u_x, u_y) as K half-planes n . u <= h (fixed K per set, so the QP keeps its
dimensions and piqp's ``update`` applies). Sets that are not polygons (the friction circle)
refine their half-planes iteratively (``iterative = True``). A new constraint set is one new
subclass of :class:`ConstraintSet`.

Scaled coordinates make the friction circle the unit circle for every wheel.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from ._qp_kernel import halfplane_violation, scale_vertices


def _zeros4() -> np.ndarray:
    return np.zeros(4)


@dataclass
class ConstraintInputs:
    """What the constraint sets may use from the current cycle (SI units, wheels FL FR RL RR).

    torque_nm: actual wheel torque now (motor + brake), for the rate window of eqs. (27)-(29).
    steer_rad: actuator road-wheel angle now, for the rate window of eqs. (32)-(34).
    wheel_speed_rad_s: wheel spin now, the initial condition of eq. (4).
    vx_mps, vy_mps, yaw_rate_rad_s: body motion, for eq. (30) and eq. (35).
    fx_prev_n: estimate of the current longitudinal tire force (e.g. the last allocation),
        the tire term of the wheel dynamics eq. (4).
    fz_hat: estimated wheel loads (N); mu: road adhesion estimate; period_s: control period.
    """

    torque_nm: np.ndarray = field(default_factory=_zeros4)
    steer_rad: np.ndarray = field(default_factory=_zeros4)
    wheel_speed_rad_s: np.ndarray = field(default_factory=_zeros4)
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    yaw_rate_rad_s: float = 0.0
    fx_prev_n: np.ndarray = field(default_factory=_zeros4)
    fz_hat: np.ndarray = field(default_factory=_zeros4)
    mu: float = 1.0
    period_s: float = 0.010


class ConstraintSet(ABC):
    """K half-planes per wheel in scaled coordinates, plus an interior point for fallbacks."""

    name: str = ""
    rows_per_wheel: int = 0
    iterative: bool = False
    accept_tol: float = 0.0  # violation accepted from a solved iterate (beyond alloc_feas_tol)

    def __init__(self) -> None:
        k = self.rows_per_wheel
        self.normals = np.zeros((4, k, 2))
        self.offsets = np.ones((4, k))
        self.interior = np.zeros((4, 2))

    @abstractmethod
    def prepare(self, fz_hat: np.ndarray, mu: float, inputs: ConstraintInputs | None) -> None:
        """Compute this cycle's half-planes (``normals``, ``offsets``) and ``interior``."""

    def refine(self, u: np.ndarray) -> bool:
        """Iterative sets: add cuts against the iterate u (8,); True if the QP must be re-solved."""
        del u
        return False

    def finalize(self, u: np.ndarray) -> np.ndarray:
        """Map an accepted iterate into the exact set (identity for polygons)."""
        return u

    def polygons(self) -> np.ndarray | None:
        """(4, K, 2) polygon vertices in scaled coordinates for plots, or None."""
        return None

    def scaled_polygons(self, scale: np.ndarray) -> np.ndarray | None:
        """``polygons()`` in newtons: wheel w's vertices times scale[2 w] (a new array)."""
        p = self.polygons()
        return None if p is None else p * scale[0::2, None, None]

    def violation(self, u: np.ndarray) -> float:
        """Largest constraint violation of the scaled iterate u (8,), <= 0 when feasible."""
        return float(halfplane_violation(self.normals, self.offsets,
                                         np.ascontiguousarray(u, dtype=np.float64).reshape(8)))

    def violation_reference(self, u: np.ndarray) -> float:
        """``violation`` in numpy (readable; the compiled kernel's oracle)."""
        uv = u.reshape(4, 2)
        n = self.normals
        r = n[..., 0] * uv[:, 0:1]
        r += n[..., 1] * uv[:, 1:2]
        r -= self.offsets
        return float(r.max())

    def project(self, u: np.ndarray) -> np.ndarray:
        """Radially scale each wheel's u towards its interior point until every row holds."""
        uv = u.reshape(4, 2)
        d = uv - self.interior
        nd = np.einsum("wkj,wj->wk", self.normals, d)
        slack = self.offsets - np.einsum("wkj,wj->wk", self.normals, self.interior)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(nd > 1e-15, np.maximum(slack, 0.0) / nd, np.inf)
        t = np.minimum(1.0, np.min(ratio, axis=1))
        return (self.interior + t[:, None] * d).reshape(8)


def _regular_halfplanes(n: int, phase_rad: float, offset: float) -> tuple[np.ndarray, np.ndarray]:
    ang = phase_rad + 2.0 * math.pi * np.arange(n) / n
    return np.stack([np.cos(ang), np.sin(ang)], axis=1), np.full(n, offset)


class BoxConstraint(ConstraintSet):
    """Extremum constraints, eq. (26): |fx| <= mu Fz and |fy| <= mu Fz, separately."""

    name = "box"
    rows_per_wheel = 4

    def __init__(self) -> None:
        super().__init__()
        n = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
        self.normals[:] = n
        self.offsets[:] = 1.0
        self._vertices = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
        self._wheel_vertices = self.polygons()

    def prepare(self, fz_hat: np.ndarray, mu: float, inputs: ConstraintInputs | None) -> None:
        """Fixed in scaled coordinates: nothing to do per cycle."""

    def polygons(self) -> np.ndarray:
        return np.broadcast_to(self._vertices, (4, 4, 2)).copy()

    def scaled_polygons(self, scale: np.ndarray) -> np.ndarray:
        return scale_vertices(self._wheel_vertices, scale)


class OctagonConstraint(ConstraintSet):
    """Linear octagon INSCRIBED in the friction circle (every allocation is within mu Fz).

    Vertices on the circle at 0, 45, ..., 315 deg, so pure longitudinal and pure lateral
    forces reach the full mu Fz; edge normals at 22.5 + k 45 deg with offset cos(22.5 deg).
    The octagon covers 2 sqrt(2) / pi = 90.0 % of the circle's area; the largest radial
    shortfall is 1 - cos(22.5 deg) = 7.6 % (mid-edge, at 22.5 + k 45 deg).
    """

    name = "octagon"
    rows_per_wheel = 8

    def __init__(self) -> None:
        super().__init__()
        n, h = _regular_halfplanes(8, math.pi / 8.0, math.cos(math.pi / 8.0))
        self.normals[:] = n
        self.offsets[:] = h
        ang = 2.0 * math.pi * np.arange(8) / 8
        self._vertices = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        self._wheel_vertices = self.polygons()

    def prepare(self, fz_hat: np.ndarray, mu: float, inputs: ConstraintInputs | None) -> None:
        """Fixed in scaled coordinates: nothing to do per cycle."""

    def polygons(self) -> np.ndarray:
        return np.broadcast_to(self._vertices, (4, 8, 2)).copy()

    def scaled_polygons(self, scale: np.ndarray) -> np.ndarray:
        return scale_vertices(self._wheel_vertices, scale)


class CircleConstraint(ConstraintSet):
    """Friction circle, eq. (25), solved as the QCQP by cutting planes (Kelley's method).

    Starts each cycle from ``n_initial`` tangent cuts (a circumscribed polygon, an outer
    approximation, so the QP optimum bounds the QCQP optimum from below); after each solve,
    every wheel whose iterate lies outside the circle by more than ``refine_tol`` gets a
    tangent cut at its direction, into one of ``max_cuts`` spare rows (fixed dimensions).
    Refinement goes on while the budget lasts and a wheel is outside by more than
    ``refine_tol`` (default tol / 100); the iterate is accepted when every wheel is within
    1 + ``tol`` and then scaled radially onto the circle (``finalize``). The number of
    re-solves is bounded by ``max_cuts``.

    Why refine past ``tol``: the objective is nearly flat along the circle (the adhesion
    weight is small), so a wheel whose circle is only weakly active (a small multiplier) is
    very sensitive to the other wheels' excess. Stopping as soon as every wheel was within
    1 + 0.002 left such a wheel up to 2 % inside the circle where the exact QCQP optimum
    (Clarabel's SOCP) has it on the circle (requirement: "the answer within 0.5 % of the
    circle"); cutting on to 2e-5 brought it back (worst 0.9991 over 1500 random problems).
    """

    name = "circle"
    iterative = True

    def __init__(self, n_initial: int = 16, max_cuts: int = 8, tol: float = 0.002,
                 refine_tol: float | None = None) -> None:
        self.rows_per_wheel = n_initial + max_cuts
        super().__init__()
        self.n_initial = n_initial
        self.max_cuts = max_cuts
        self.tol = tol
        self.refine_tol = tol / 100.0 if refine_tol is None else min(refine_tol, tol)
        self.accept_tol = tol
        self._initial = _regular_halfplanes(n_initial, 0.0, 1.0)[0]
        self._used = 0

    def prepare(self, fz_hat: np.ndarray, mu: float, inputs: ConstraintInputs | None) -> None:
        """Reset to the initial tangent polygon; spare rows repeat cut 0 (redundant)."""
        self.normals[:, : self.n_initial] = self._initial
        self.normals[:, self.n_initial :] = self._initial[0]
        self.offsets[:] = 1.0
        self._used = 0

    def refine(self, u: np.ndarray) -> bool:
        uv = u.reshape(4, 2)
        r = np.hypot(uv[:, 0], uv[:, 1])
        out = r > 1.0 + self.refine_tol
        if not out.any() or self._used >= self.max_cuts:
            return False
        row = self.n_initial + self._used
        for w in np.flatnonzero(out):
            self.normals[w, row] = uv[w] / r[w]
        self._used += 1
        return True

    def finalize(self, u: np.ndarray) -> np.ndarray:
        uv = u.reshape(4, 2)
        r = np.hypot(uv[:, 0], uv[:, 1])
        k = np.where(r > 1.0, 1.0 / np.maximum(r, 1e-300), 1.0)
        return (uv * k[:, None]).reshape(8)

    def violation(self, u: np.ndarray) -> float:
        uv = u.reshape(4, 2)
        return float(np.max(np.hypot(uv[:, 0], uv[:, 1])) - 1.0)

    def project(self, u: np.ndarray) -> np.ndarray:
        return self.finalize(u)

