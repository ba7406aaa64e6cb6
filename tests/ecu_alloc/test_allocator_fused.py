"""``Allocator.solve`` (the fused compiled path) against ``Allocator.solve_reference``.

Oracle: the reference path, the allocation's readable sequence of steps (objective build,
null term, constraint rows, move term, interior check, piqp, violation check, fallback),
run by a twin allocator on the same inputs in lockstep. Every field of every result must be
bit-identical, over a closed-loop double lane change and over random problems that drive
the fallback chain (iteration-starved piqp, non-finite inputs).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ecu import Calibration, Controller, Options
from ecu.allocation import Allocator
from plant import Plant, VehicleParams
from sil.scenario.maneuvers import build_dlc

from .helpers import CAL, random_inputs


def _same(a: object, b: object) -> bool:
    if a is None or b is None:
        return a is None and b is None
    x = np.asarray(a)
    y = np.asarray(b)
    return x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes()


def _assert_identical(r, q, k: int) -> None:
    assert (r.status, r.iterations, r.fallback, r.solves) == \
        (q.status, q.iterations, q.fallback, q.solves), k
    assert _same(r.f, q.f), k
    assert _same(r.achieved, q.achieved), k
    assert _same(r.polygons, q.polygons), k


class _Lockstep:
    """Wraps a controller's allocator: each solve is repeated by a reference twin."""

    def __init__(self, alloc: Allocator, twin: Allocator) -> None:
        self.alloc = alloc
        self.twin = twin
        self.results: list[tuple[object, object]] = []
        self.fast = alloc.solve
        alloc.solve = self  # type: ignore[method-assign]

    def __call__(self, *args: object):
        r = self.fast(*args)
        q = self.twin.solve_reference(*args)
        self.results.append((r, q))
        return r


def _dlc(cal: Calibration, opts: Options, periods: int) -> list[tuple[object, object]]:
    man = build_dlc(speed_mps=80.0 / 3.6)
    plant = Plant(VehicleParams.load("default"), vx0=80.0 / 3.6, actuators="hardware")
    ctl = Controller(cal, opts)
    lock = _Lockstep(ctl.allocator, Allocator(opts.objective, opts.constraint, cal))
    for _ in range(periods):
        out = ctl.step(plant.sensors(), man.reference)
        plant.command(torque_nm=out.commands.torque_nm, steer_rad=out.commands.steer_rad)
        plant.advance(0.01)
    return lock.results


def test_default_dlc_bit_identical() -> None:
    """The default controller (jd, afv) through the lane change: both solver paths occur."""
    res = _dlc(CAL, Options(), 450)
    assert len(res) == 450
    for k, (r, q) in enumerate(res):
        _assert_identical(r, q, k)
    iters = np.array([r.iterations for r, _ in res])
    assert (iters == 0).any() and (iters > 0).any()


@pytest.mark.parametrize("objective,constraint", [("jz", "box"), ("jd", "octagon"),
                                                  ("jd", "circle")])
def test_other_sets_dlc_bit_identical(objective: str, constraint: str) -> None:
    opts = dataclasses.replace(Options(), objective=objective, constraint=constraint)
    for k, (r, q) in enumerate(_dlc(CAL, opts, 250)):
        _assert_identical(r, q, k)


def test_move_and_null_terms_dlc_bit_identical() -> None:
    """Move suppression with the extrapolated anchor and the null-space term switched on."""
    cal = dataclasses.replace(CAL, alloc_move_weight=0.05, alloc_move_util_start=0.5,
                              alloc_move_extrapolation=1.0, alloc_null_weight=1e-3)
    for k, (r, q) in enumerate(_dlc(cal, Options(), 300)):
        _assert_identical(r, q, k)


@pytest.mark.parametrize("constraint", ["afv", "circle"])
def test_fallback_chain_bit_identical(constraint: str) -> None:
    """Iteration-starved piqp and non-finite inputs: the fallbacks, both paths alike."""
    seen = set()
    for max_iter in (6, 10):
        cal = dataclasses.replace(CAL, alloc_qp_max_iter=max_iter, alloc_move_weight=0.05,
                                  alloc_move_extrapolation=1.0)
        a = Allocator("jd", constraint, cal)
        b = Allocator("jd", constraint, cal)
        rng = np.random.default_rng(7)
        for k in range(200):
            demand, steer, fz, mu, f_prev, ci = random_inputs(rng)
            demand = demand * (0.1 if k % 2 else 2.5)  # mostly feasible / saturated
            if k % 17 == 5:
                f_prev[3] = np.nan
            if k % 23 == 7:
                demand[1] = np.inf
            if k % 29 == 11:
                fz = list(fz)  # not the cycle's arrays: the general conversion
            r = a.solve(demand, steer, fz, mu, f_prev, ci)
            q = b.solve_reference(demand, steer, fz, mu, f_prev, ci)
            _assert_identical(r, q, k)
            seen.add((r.fallback, r.status))
    # solved and unsolved statuses, accepted and replaced iterates
    assert len({s for _, s in seen}) >= 2 and len({f for f, _ in seen}) >= 2, seen


def test_interior_optimum_refused_goes_the_fallback_chain_bit_identical() -> None:
    """An exact interior optimum the acceptance test refuses (made impossible here: a
    negative tolerance) goes the fallback chain, alike in the fused AFV call and the
    reference path (closed-loop lane change): solved in 0 iterations, then projected."""
    cal = dataclasses.replace(CAL, alloc_feas_tol=-1.0)
    man = build_dlc(speed_mps=80.0 / 3.6)
    plant = Plant(VehicleParams.load("default"), vx0=80.0 / 3.6, actuators="hardware")
    ctl = Controller(cal, Options())
    lock = _Lockstep(ctl.allocator, Allocator("jd", "afv", cal))
    for alloc in (lock.alloc, lock.twin):
        alloc.constraint.accept_tol = -1.0
    lock.alloc._accept_tol = -1.0  # taken from the set at construction
    for _ in range(200):
        out = ctl.step(plant.sensors(), man.reference)
        plant.command(torque_nm=out.commands.torque_nm, steer_rad=out.commands.steer_rad)
        plant.advance(0.01)
    refused = 0
    for k, (r, q) in enumerate(lock.results):
        _assert_identical(r, q, k)
        refused += r.iterations == 0 and r.fallback == "projected"
    assert refused > 20


def test_the_controllers_cycle_arrays_are_taken_as_they_are() -> None:
    """The controller hands the allocator its cycle arrays (some made by compiled kernels,
    whose float64 dtype is not numpy's own dtype object): the allocator takes them as they
    are, without the general conversion."""
    from ecu.allocation.allocator import _cycle_arrays

    man = build_dlc(speed_mps=80.0 / 3.6)
    plant = Plant(VehicleParams.load("default"), vx0=80.0 / 3.6, actuators="hardware")
    ctl = Controller(CAL, Options())
    seen: list[bool] = []
    fast = ctl.allocator.solve

    def spy(demand, steer, fz, mu, f_prev, inputs):  # type: ignore[no-untyped-def]
        seen.append(_cycle_arrays(demand, steer, fz, f_prev))
        return fast(demand, steer, fz, mu, f_prev, inputs)

    ctl.allocator.solve = spy  # type: ignore[method-assign]
    for _ in range(30):
        out = ctl.step(plant.sensors(), man.reference)
        plant.command(torque_nm=out.commands.torque_nm, steer_rad=out.commands.steer_rad)
        plant.advance(0.01)
    assert len(seen) == 30 and all(seen)
    assert not _cycle_arrays(np.zeros(3), np.zeros(8)[::2], np.zeros(4), np.zeros(8))
    assert not _cycle_arrays(np.zeros(3), np.zeros(4, dtype=np.float32), np.zeros(4),
                             np.zeros(8))
