"""The allocation strategy: objective + constraint set + QP solver, with defined fallbacks.

Kept apart (PX4 style): :mod:`.effectiveness` gives M (eq. 7), :mod:`.objectives` builds the
scaled P and c, :mod:`.constraints` / :mod:`.afv` give half-planes, :mod:`.solver` runs piqp.
This module only wires them together, times them, and guarantees a finite, feasible answer.

Fallback rules (for any piqp status other than solved, or a solved iterate that violates the
set by more than ``alloc_feas_tol`` in scaled units):
  1. ``iterate``:   the iterate is finite and feasible within the tolerance: use it;
  2. ``projected``: the iterate is finite: scale each wheel radially towards an interior
     point of its set until every half-plane holds (for the circle: onto the circle);
  3. ``previous``:  the iterate is not finite: the previous allocation, moved into the
     current set the same way (an interior point if the previous one is not finite either).
``fallback == "none"`` means the QP was solved (by its exact interior optimum or by piqp,
see :mod:`.solver`) and the answer was used as is.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ecu.calibration import Calibration
from ecu.numeric import all_finite

from ._qp_kernel import (
    N_CONSTS,
    ROWS_ACCEPTED,
    ROWS_PIQP,
    add_move_term,
    add_null_term,
    assemble_rows,
    cycle_afv_rows,
    cycle_qp_constraints,
    cycle_qp_objective,
    halfplane_violation,
    sanitise_and_build_qp,
)
from .afv import AfvConstraint
from .constraints import (
    BoxConstraint,
    CircleConstraint,
    ConstraintInputs,
    ConstraintSet,
    OctagonConstraint,
)
from .objectives import DynamicsObjective, Objective
from .solver import SOLVED, PiqpSolver


@dataclass(slots=True)
class AllocationResult:
    """One cycle's allocation, in newtons (wheel frames), with solver diagnostics.

    f: (8,) [fx_fl, fy_fl, fx_fr, fy_fr, fx_rl, fy_rl, fx_rr, fy_rr].
    status: piqp status (1 solved, -1 max iter, -2 primal infeasible, -8 numerics, ...).
    iterations: piqp iterations, summed over the circle's re-solves (0: every solve was the
        exact interior optimum, piqp not needed).
    fallback: "none" | "iterate" | "projected" | "previous" (see module docstring).
    polygons: (4, K, 2) per-wheel allowed-force polygon vertices in newtons (box, octagon,
        afv), or None (circle). achieved: M f (3,). solves: QP solves this cycle.
    """

    f: np.ndarray
    status: int
    iterations: int
    fallback: str
    polygons: np.ndarray | None
    build_us: float
    solve_us: float
    achieved: np.ndarray
    solves: int = 1


def make_constraint(name: str, cal: Calibration) -> ConstraintSet:
    """Constraint set by option name: "box" | "octagon" | "circle" | "afv"."""
    if name == "box":
        return BoxConstraint()
    if name == "octagon":
        return OctagonConstraint()
    if name == "circle":
        return CircleConstraint(
            n_initial=int(cal.alloc_circle_initial_cuts),
            max_cuts=int(cal.alloc_circle_max_cuts),
            tol=float(cal.alloc_circle_tol),
        )
    if name == "afv":
        return AfvConstraint(cal)
    raise ValueError(f"unknown constraint set {name!r}")


def make_objective(name: str, cal: Calibration) -> Objective:
    """Objective by option name: "jz" (eq. 19) | "jd" (eq. 22)."""
    c = cal
    weights = np.array([c.alloc_weight_fx, c.alloc_weight_fy, c.alloc_weight_mz])
    if name == "jz":
        return Objective(c.k_gamma, weights, c.demand_scale_n, c.alloc_moment_scale_m)
    if name == "jd":
        return DynamicsObjective(c.k_gamma, c.k_d, weights, c.demand_scale_n,
                                 c.alloc_moment_scale_m)
    raise ValueError(f"unknown objective {name!r}")


def _finite_sum(a: np.ndarray) -> bool:
    """Cheap proof that every entry is finite: NaN/inf propagate into the sum (False may
    also mean a finite overflow: callers then take the exact, elementwise path)."""
    return math.isfinite(sum(a.tolist()))


def _as_f64(x: object, n: int) -> np.ndarray | None:
    """x itself if it is a contiguous float64 (n,) array (the controller's cycle), else None."""
    if (type(x) is np.ndarray and x.shape == (n,) and x.dtype == _F64
            and x.flags.c_contiguous):
        return x
    return None


_F64 = np.dtype(np.float64)
_ND = np.ndarray
_STRIDE = (8,)  # a 1-D float64 array with this stride is contiguous


def _cycle_arrays(demand: object, steer: object, fz: object, f_prev: object) -> bool:
    """All four are contiguous float64 arrays of shapes (3,), (4,), (4,), (8,): the
    controller's cycle, taken as they are (``_as_f64`` each, in one expression)."""
    return (type(demand) is _ND and type(steer) is _ND and type(fz) is _ND
            and type(f_prev) is _ND and demand.dtype == _F64 and steer.dtype == _F64
            and fz.dtype == _F64 and f_prev.dtype == _F64 and demand.shape == (3,)
            and steer.shape == (4,) and fz.shape == (4,) and f_prev.shape == (8,)
            and demand.strides == _STRIDE and steer.strides == _STRIDE
            and fz.strides == _STRIDE and f_prev.strides == _STRIDE)


def _finite4(x: object, default: float) -> np.ndarray:
    """A new float (4,) array of x, non-finite entries (or a wrong size) set to default."""
    a = np.array(x, dtype=float).reshape(-1)
    if a.size != 4:
        return np.full(4, default)
    if not _finite_sum(a):
        a[~np.isfinite(a)] = default
    return a


class Allocator:
    """Tire-force allocation of eqs. (19)/(22) under a chosen constraint set, with piqp."""

    def __init__(self, objective: str = "jd", constraint: str = "afv",
                 cal: Calibration | None = None) -> None:
        if cal is None:
            raise ValueError("Allocator needs a Calibration")
        self.cal = cal
        self.objective = make_objective(objective, cal)
        self.constraint = make_constraint(constraint, cal)
        k = self.constraint.rows_per_wheel
        m = 4 * k
        self.qp = PiqpSolver(8, m, max_iter=int(cal.alloc_qp_max_iter),
                             eps_abs=float(cal.alloc_qp_eps_abs),
                             eps_rel=float(cal.alloc_qp_eps_rel))
        self._a = float(cal.a_m)
        self._b = float(cal.b_m)
        self._track = float(cal.track_m)
        self._fz_min = float(cal.alloc_fz_min_n)
        self._mu_nominal = float(cal.mu_nominal)
        self._feas_tol = float(cal.alloc_feas_tol)
        fs = float(cal.demand_scale_n)
        self._dinv = 1.0 / np.array([fs, fs, fs * float(cal.alloc_moment_scale_m)])
        rx = (cal.relaxation_x_front_m, cal.relaxation_x_rear_m)
        ry = (cal.relaxation_y_front_m, cal.relaxation_y_rear_m)
        self._relax_x = np.array([rx[0], rx[0], rx[1], rx[1]], dtype=float)
        self._relax_y = np.array([ry[0], ry[0], ry[1], ry[1]], dtype=float)
        self._taus = (float(cal.tau_drive_s), float(cal.tau_brake_s), float(cal.tau_steer_s))
        # braking force the motor gives alone (regen), beyond which the brake's tau applies
        self._brake_from_n = float(cal.regen_limit_nm) / float(cal.wheel_radius_m)
        # Preallocated work arrays (hot path).
        self.M = np.zeros((3, 8))
        self._ms = np.zeros((3, 8))
        self._ds = np.zeros(3)
        self._P = np.zeros((8, 8), order="F")
        self._c = np.zeros(8)
        self._G = np.zeros((m, 8), order="F")
        self._h = np.zeros(m)
        self._scale = np.ones(8)
        # the previous cycle's scale mu Fz_hat (0: none yet), for the move-suppression
        # anchor f_prev / scale_prev (the previous utilisation)
        self._scale_prev = np.zeros(8)
        # the previous cycle's sanitised f_prev and the scale before it: the anchor's
        # extrapolation (second difference) of the move term
        self._fp_prev = np.zeros(8)
        self._scale_prev2 = np.zeros(8)
        self._anchor = np.zeros(8)
        self._solved_once = False
        if not (cal.alloc_move_weight >= 0.0 and 0.0 <= cal.alloc_move_util_start < 1.0
                and 0.0 <= cal.alloc_move_radial_share <= 1.0):
            raise ValueError("alloc_move_weight must be >= 0, alloc_move_util_start in [0, 1) "
                             "and alloc_move_radial_share in [0, 1]")
        self._move_w = float(cal.alloc_move_weight)
        self._move_u0 = float(cal.alloc_move_util_start)
        self._move_k = float(cal.alloc_move_radial_share)
        self._move_x = float(cal.alloc_move_extrapolation)
        if not cal.alloc_null_weight >= 0.0:
            raise ValueError("alloc_null_weight must be >= 0")
        self._null_w = float(cal.alloc_null_weight)
        self._tau = np.zeros(8)
        self._u_prev = np.zeros(8)
        self._d = np.zeros(3)
        self._steer = np.zeros(4)
        self._fz = np.zeros(4)
        self._fp = np.zeros(8)
        # the per-cycle vectors as rows of packed arrays and the constants as one array: few
        # arguments for the compiled calls of ``solve`` (rows in the kernels' V*_ order)
        self._v8 = np.array([self._scale, self._scale_prev, self._scale_prev2, self._fp,
                             self._fp_prev, self._anchor, self._u_prev, self._tau, self._c])
        (self._scale, self._scale_prev, self._scale_prev2, self._fp, self._fp_prev,
         self._anchor, self._u_prev, self._tau, self._c) = self._v8
        self._v4 = np.array([self._steer, self._fz, self._relax_x, self._relax_y])
        self._steer, self._fz, self._relax_x, self._relax_y = self._v4
        self._v3 = np.array([self._d, self._ds, self._dinv])
        self._d, self._ds, self._dinv = self._v3
        obj = self.objective
        self._consts = np.array([
            self._fz_min, self._a, self._b, self._track, *self._taus, self._brake_from_n,
            obj.rho, obj.rate_gain, self._null_w, self._move_w, self._move_u0, self._move_k,
            self._move_x])
        assert self._consts.shape == (N_CONSTS,)
        cs = self.constraint
        # the circle accepts its own refinement tolerance (then scales onto the circle)
        self._accept_tol = max(self._feas_tol, cs.accept_tol)
        # the base class's half-plane violation, called on the kernel directly
        self._identity_finalize = type(cs).finalize is ConstraintSet.finalize
        self._violation = (self._halfplane_violation
                           if type(cs).violation is ConstraintSet.violation else cs.violation)
        # the AFV set as it is (half-plane violation, identity finalize): its polygon, rows,
        # interior check and accepted result in one compiled call (``cycle_afv_rows``)
        self._afv_rows: AfvConstraint | None = (
            cs if (isinstance(cs, AfvConstraint) and type(cs) is AfvConstraint
                   and self._identity_finalize
                   and self._violation == self._halfplane_violation and not cs.iterative)
            else None)
        self._poly_shape = (4, cs.rows_per_wheel, 2)

    # -- helpers --------------------------------------------------------------------------
    def _assemble_constraints(self) -> None:
        cs = self.constraint
        assemble_rows(cs.normals, cs.offsets, self._G, self._h)

    def _sanitise_mu(self, mu: float) -> float:
        mu = float(mu)
        if not math.isfinite(mu):
            mu = self._mu_nominal
        return min(max(mu, 0.05), 2.0)

    # -- the cycle ------------------------------------------------------------------------
    def solve(
        self,
        demand: np.ndarray,
        steer_rad: np.ndarray,
        fz_hat: np.ndarray,
        mu: float,
        f_prev: np.ndarray,
        inputs: ConstraintInputs | None = None,
    ) -> AllocationResult:
        """Allocate demand [sum Fx N, sum Fy N, sum Mz Nm] to eight wheel-frame tire forces.

        The steps of :meth:`solve_reference` (same arithmetic, same results), with the QP
        build fused into two compiled calls around the constraint set's ``prepare``."""
        t0 = time.perf_counter()
        mu = float(mu)
        if not math.isfinite(mu):
            mu = self._mu_nominal
        mu = min(max(mu, 0.05), 2.0)
        vx = float(inputs.vx_mps) if inputs is not None else 0.0
        if _cycle_arrays(demand, steer_rad, fz_hat, f_prev):
            d_in, steer_in, fz_in, fp_in = demand, steer_rad, fz_hat, f_prev
        else:
            d_in = np.array(demand, dtype=float).reshape(3)
            steer_in = _finite4(steer_rad, 0.0)
            fz_in = _finite4(fz_hat, self._fz_min)
            fp_in = np.array(f_prev, dtype=float).reshape(8)
        v8 = self._v8
        P = self._P
        G = self._G
        h = self._h
        cycle_qp_objective(self._solved_once, d_in, steer_in, fz_in, fp_in, mu, vx,
                           self._consts, self.objective.q, v8, self._v4, self._v3, self.M,
                           self._ms, P)
        self._solved_once = True
        cs = self.constraint
        qp = self.qp
        afv = self._afv_rows
        polys: np.ndarray | None
        if afv is not None:
            # prepare, the rows, the interior check and (accepted) f and polygons at once
            f = np.empty(8)
            polys = np.empty(self._poly_shape)
            found = cycle_afv_rows(*afv.kernel_inputs(inputs), mu, *afv.kernel_arrays,
                                   self._consts, v8, G, h, P, qp.exact_interior, qp.chol,
                                   qp.x, self._accept_tol, f, polys)
            if found == ROWS_ACCEPTED:
                t1 = time.perf_counter()
                status, total_iter = qp.interior_solved()
                achieved = self.M @ f
                t2 = time.perf_counter()
                return AllocationResult(f, status, total_iter, "none", polys,
                                        (t1 - t0) * 1e6, (t2 - t1) * 1e6, achieved, 1)
            interior = found != ROWS_PIQP
        else:
            cs.prepare(self._fz, mu, inputs)
            interior = cycle_qp_constraints(cs.normals, cs.offsets, self._consts, v8, G, h,
                                            P, qp.exact_interior, qp.chol, qp.x)
        scale = self._scale
        c = self._c
        t1 = time.perf_counter()

        status, total_iter = qp.interior_solved() if interior else qp.solve_piqp(P, c, G, h)
        solves = 1
        if cs.iterative:
            while status == SOLVED and cs.refine(qp.x):
                self._assemble_constraints()
                status, it = qp.solve(P, c, G, h)
                total_iter += it
                solves += 1
        u = qp.x  # read only: every result array below is a new one

        finite = all_finite(u.tolist())
        accept = self._accept_tol
        violation = self._violation
        if status == SOLVED and finite and violation(u) <= accept:
            fallback = "none"
            if self._identity_finalize:
                # u is already finite: the finiteness check below would only repeat it
                f = u * scale
                polys = cs.scaled_polygons(scale)
                t2 = time.perf_counter()
                return AllocationResult(f, status, total_iter, fallback, polys,
                                        (t1 - t0) * 1e6, (t2 - t1) * 1e6, self.M @ f, solves)
            u = cs.finalize(u)
        elif cs.iterative and status == SOLVED and finite:
            fallback = "projected"
            u = cs.project(u)
        elif finite and violation(u) <= accept:
            fallback = "iterate"
            u = cs.finalize(u)
        elif finite:
            fallback = "projected"
            u = cs.project(u)
        else:
            fallback = "previous"
            u = cs.project(self._u_prev)
        if not all_finite(u.tolist()):
            u = cs.project(np.zeros(8))
            if not all_finite(u.tolist()):
                u = np.zeros(8)
        f = u * scale
        polys = cs.scaled_polygons(scale)
        t2 = time.perf_counter()
        return AllocationResult(f, status, total_iter, fallback, polys, (t1 - t0) * 1e6,
                                (t2 - t1) * 1e6, self.M @ f, solves)

    def _halfplane_violation(self, u: np.ndarray) -> float:
        """``ConstraintSet.violation`` of the allocator's own contiguous (8,) iterate."""
        cs = self.constraint
        return float(halfplane_violation(cs.normals, cs.offsets, u))

    def solve_reference(
        self,
        demand: np.ndarray,
        steer_rad: np.ndarray,
        fz_hat: np.ndarray,
        mu: float,
        f_prev: np.ndarray,
        inputs: ConstraintInputs | None = None,
    ) -> AllocationResult:
        """``solve`` as the readable sequence of steps (one call per step): its oracle.

        Each instance should use one of the two (they keep the same per-cycle history)."""
        t0 = time.perf_counter()
        mu = self._sanitise_mu(mu)
        vx = float(inputs.vx_mps) if inputs is not None else 0.0
        d_in = _as_f64(demand, 3)
        steer_in = _as_f64(steer_rad, 4)
        fz_in = _as_f64(fz_hat, 4)
        fp_in = _as_f64(f_prev, 8)
        if d_in is None or steer_in is None or fz_in is None or fp_in is None:
            # not the cycle's float arrays: the general conversion (same guards)
            d_in = np.array(demand, dtype=float).reshape(3)
            steer_in = _finite4(steer_rad, 0.0)
            fz_in = _finite4(fz_hat, self._fz_min)
            fp_in = np.array(f_prev, dtype=float).reshape(8)
        scale = self._scale
        M = self.M
        u_prev = self._u_prev
        fz = self._fz
        # input guards, effectiveness_matrix, force_time_constants and objective.build in
        # one kernel
        obj = self.objective
        if self._solved_once:
            self._scale_prev2[:] = self._scale_prev
            self._scale_prev[:] = scale
            self._fp_prev[:] = self._fp
        self._solved_once = True
        sanitise_and_build_qp(
            d_in, steer_in, fz_in, fp_in, mu, vx, self._fz_min, self._a, self._b, self._track,
            self._dinv, self._relax_x, self._relax_y, *self._taus, self._brake_from_n, obj.q,
            obj.rho, obj.rate_gain, self._d, self._steer, fz, self._fp,
            M, self._ms, self._ds, scale, u_prev, self._tau, self._P, self._c)
        # workload on the demand's null space (objectives.null_term)
        add_null_term(self._ms, self._null_w, self._P)
        cs = self.constraint
        cs.prepare(fz, mu, inputs)
        self._assemble_constraints()
        # move suppression on wheels at their bound (objectives.move_term)
        anchor = self._fp
        if self._move_x > 0.0 and self._move_w > 0.0 and self._scale_prev2[0] > 0.0:
            # anchor on the extrapolated utilisation a1 + x (a1 - a2): a penalty on the
            # second difference (a reversal) for x = 1
            anchor = self._anchor
            np.multiply(self._fp_prev, self._scale_prev, out=anchor)
            anchor /= self._scale_prev2
            np.subtract(self._fp, anchor, out=anchor)
            anchor *= self._move_x
            anchor += self._fp
        add_move_term(anchor, self._scale_prev, scale, cs.normals, cs.offsets,
                      self._move_w, self._move_u0, self._move_k, self._P, self._c)
        t1 = time.perf_counter()

        total_iter = 0
        solves = 0
        while True:
            status, it = self.qp.solve(self._P, self._c, self._G, self._h)
            total_iter += it
            solves += 1
            if not (cs.iterative and status == SOLVED and cs.refine(self.qp.x)):
                break
            self._assemble_constraints()
        u = self.qp.x.copy()

        finite = all_finite(u.tolist())
        # the circle accepts its own refinement tolerance (then scales onto the circle)
        accept = max(self._feas_tol, cs.accept_tol)
        if status == SOLVED and finite and cs.violation(u) <= accept:
            fallback = "none"
            u = cs.finalize(u)
        elif cs.iterative and status == SOLVED and finite:
            # cut budget exhausted: the outer-approximation optimum, scaled onto the circle
            fallback = "projected"
            u = cs.project(u)
        elif finite and cs.violation(u) <= accept:
            fallback = "iterate"
            u = cs.finalize(u)
        elif finite:
            fallback = "projected"
            u = cs.project(u)
        else:
            fallback = "previous"
            u = cs.project(u_prev)
        if not all_finite(u.tolist()):
            u = cs.project(np.zeros(8))
            if not all_finite(u.tolist()):
                u = np.zeros(8)
        f = u * scale
        polys = cs.scaled_polygons(scale)
        t2 = time.perf_counter()
        return AllocationResult(
            f=f,
            status=status,
            iterations=total_iter,
            fallback=fallback,
            polygons=polys,
            build_us=(t1 - t0) * 1e6,
            solve_us=(t2 - t1) * 1e6,
            achieved=M @ f,
            solves=solves,
        )
