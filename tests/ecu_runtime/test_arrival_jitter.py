"""The ECU's outputs do not depend on when in its period a sensor burst arrives.

The plant samples its sensors at the publication instants t_k of its own time, exactly
10 ms apart, and the ECU's filters and derivatives take the period as 10 ms; in real time
the burst arrives 0.1-0.5 ms after t_k and the ECU's release and computation fall
0.2-1.5 ms after it (more under load), against 0.3 ms, always, in lockstep. Injected
timing, not the machine's: one core runs at lockstep's fixed phase, a twin gets the
same frames one by one at jittered instants and computes at a random phase inside the
burst wait; the oracle is the fixed-phase core, which the twin must repeat bit for bit
(commands and command frames) through the closed-loop limit DLC's first saturated periods.
"""

from __future__ import annotations

import numpy as np

import dbc
from ecu import Calibration, Options
from ecu.node import EcuCore
from plant import Plant, VehicleParams
from sil.scenario.maneuvers import build_dlc

PERIOD_S = 0.01


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _commands(frames: list) -> list[tuple[int, bytes]]:
    return [(m.arbitration_id, bytes(m.data)) for m in frames
            if m.arbitration_id in dbc.COMMAND_FRAME_IDS]


def test_commands_do_not_depend_on_the_burst_arrival_phase() -> None:
    ref = build_dlc().reference
    cal = Calibration.load("default")
    clock_a, clock_b = Clock(), Clock()
    fixed = EcuCore(cal, Options(), ref, clock=clock_a)
    jittered = EcuCore(cal, Options(), ref, clock=clock_b)
    plant = Plant(VehicleParams.load("default"), vx0=float(ref.speed_mps[0]),
                  actuators="hardware", sensors="realistic", seed=2)
    enc = dbc.SensorEncoder()
    rng = np.random.default_rng(7)
    commanded = at_limit = frames_sent = 0
    for k in range(round(3.5 / PERIOD_S)):
        t_k = k * PERIOD_S
        frames = enc.encode(plant.sensors())
        # lockstep's timing: the burst at t_k, the cycle 0.3 ms later
        clock_a.t = t_k
        fixed.feed_all(frames)
        clock_a.t = t_k + 0.0003
        ra = fixed.cycle(now=clock_a.t)
        sent_a = fixed.release(ra, clock_a.t)
        # real-time-like: the frames one by one 0.05-1.0 ms after t_k, the cycle 0.2-1.5 ms
        arrivals = np.sort(t_k + rng.uniform(0.00005, 0.001, len(frames)))
        for t, frame in zip(arrivals, frames, strict=True):
            clock_b.t = float(t)
            jittered.feed(frame)
        clock_b.t = max(float(arrivals[-1]), t_k + rng.uniform(0.0002, 0.0015))
        rb = jittered.cycle(now=clock_b.t)
        sent_b = jittered.release(rb, clock_b.t)
        assert ra.mode == rb.mode, k
        # the command frames (the status frame carries the step's measured time)
        assert _commands(sent_a) == _commands(sent_b), k
        frames_sent += len(_commands(sent_a))
        if ra.commands is not None:
            assert rb.commands is not None
            assert np.array_equal(ra.commands.torque_nm, rb.commands.torque_nm), k
            assert np.array_equal(ra.commands.steer_rad, rb.commands.steer_rad), k
            plant.command(torque_nm=ra.commands.torque_nm, steer_rad=ra.commands.steer_rad)
            commanded += 1
            at_limit += ra.output is not None and ra.output.diagnostics.solver_iterations > 0
        plant.advance(PERIOD_S)
    # not vacuous: the ECU drove most of the run, through periods at the limit
    assert commanded > 250 and at_limit > 0 and frames_sent > 1000
