"""The anchors every speed figure of ``bench_compare`` is quoted against, timed in the same run.

Absolute times on a shared VM drift 2-4x between hours, so a figure means something only
beside an anchor measured minutes apart in the same process: the machine's speed (a plain
Python loop), a published vehicle model run as its users run it (CommonRoad MB, RK4 at
1 ms, plain Python) and a bare QP solve of the allocation's shape (piqp). Kept apart from
the figures so other benches (``bench_lockstep``) time against the same anchors.
"""

from __future__ import annotations

import math
import time

import numpy as np


def ref_loop_s(repeats: int = 3) -> float:
    """Best-of-N wall time of a plain Python loop of 1M ``s += i``."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        s = 0
        for i in range(1_000_000):
            s += i
        best = min(best, time.perf_counter() - t0)
    return best


def commonroad_mb_rtf(sim_s: float) -> float:
    """Real-time factor of the CommonRoad MB model, RK4 at 1 ms, gentle sine steering."""
    from vehiclemodels.init_mb import init_mb
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2
    from vehiclemodels.vehicle_dynamics_mb import vehicle_dynamics_mb

    p = parameters_vehicle2()
    x = np.asarray(init_mb([0.0, 0.0, 0.0, 22.2, 0.0, 0.0, 0.0], p), dtype=float)
    h = 0.001

    def f(state: np.ndarray, u: list[float]) -> np.ndarray:
        return np.asarray(vehicle_dynamics_mb(state, u, p), dtype=float)

    n = round(sim_s / h)
    t0 = time.perf_counter()
    for k in range(n):
        u = [0.05 * math.sin(2.0 * math.pi * 0.4 * k * h), 0.0]
        k1 = f(x, u)
        k2 = f(x + 0.5 * h * k1, u)
        k3 = f(x + 0.5 * h * k2, u)
        k4 = f(x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    wall = time.perf_counter() - t0
    if not np.all(np.isfinite(x)):
        raise RuntimeError("CommonRoad MB diverged")
    return sim_s / wall


def _ecu_shaped_qp(rng: np.random.Generator, edges: int = 8) -> tuple[np.ndarray, ...]:
    """P, c, G, h of an allocation-shaped QP: 8 scaled forces, ``edges`` polygon rows per
    wheel (8: the octagon, the size the goal names; 24: the AFV polygons the default ECU
    solves)."""
    a, b, half_track = 1.2, 1.5, 0.8
    delta = rng.uniform(-0.1, 0.1, 4)
    pos = [(a, half_track), (a, -half_track), (-b, half_track), (-b, -half_track)]
    M = np.zeros((3, 8))
    for i, (px, py) in enumerate(pos):
        cd, sd = math.cos(delta[i]), math.sin(delta[i])
        M[:, 2 * i] = (cd, sd, px * sd - py * cd)
        M[:, 2 * i + 1] = (-sd, cd, px * cd + py * sd)
    scale = np.repeat(rng.uniform(2500.0, 4500.0, 4), 2)
    Ms = M * scale / np.array([15000.0, 15000.0, 20000.0])[:, None]
    d = rng.uniform(-0.5, 0.5, 3)
    W = np.diag([1.0, 1.0, 1.0])
    P = 2.0 * Ms.T @ W @ Ms + 2e-3 * np.eye(8)
    c = -2.0 * Ms.T @ W @ d
    ang = np.arange(edges) * (2.0 * math.pi / edges)
    normals = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    G = np.zeros((4 * edges, 8))
    for i in range(4):
        G[edges * i:edges * i + edges, 2 * i:2 * i + 2] = normals
    h = np.full(4 * edges, math.cos(math.pi / edges))
    return P, c, G, h


def piqp_solve_us(n: int, edges: int = 8) -> tuple[float, float]:
    """p50, p99 of a bare piqp update+solve (us) over n allocation-shaped problems."""
    import piqp

    rng = np.random.default_rng(7)
    problems = [_ecu_shaped_qp(rng, edges) for _ in range(n)]
    s = piqp.DenseSolver()
    s.settings.max_iter = 50
    s.settings.eps_abs = 1e-8
    s.settings.eps_rel = 1e-9
    P, c, G, h = problems[0]
    s.setup(P, c, None, None, G, None, h)
    s.solve()
    times = np.empty(n)
    for k, (P, c, G, h) in enumerate(problems):
        t0 = time.perf_counter()
        s.update(P=P, c=c, G=G, h_u=h)
        s.solve()
        times[k] = time.perf_counter() - t0
    us = times * 1e6
    return float(np.percentile(us, 50)), float(np.percentile(us, 99))
