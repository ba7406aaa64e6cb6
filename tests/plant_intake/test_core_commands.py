"""The plant core commands the car only when the intake's demands changed.

Oracle: a second core on an identical car that commands it before every integration
(``_commanded_version`` forgotten each time, the behaviour of always commanding). Both
get the same command frames, with gaps past the command timeout (fail-safe ramps) and
bursts; the cars' truth rows must stay bit-identical and the demands each car holds must
be the intake's at every step.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import dbc
from dbc.types import Commands
from plant import Plant, VehicleParams
from plant.core import PlantCore

PARAMS = VehicleParams.load("default")


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@settings(max_examples=15, deadline=None)
@given(data=st.data())
def test_commanding_on_change_equals_commanding_always(data) -> None:
    clocks = [Clock(), Clock()]
    cores = [PlantCore(Plant(PARAMS, vx0=15.0), clock=c) for c in clocks]
    enc = dbc.CommandEncoder()
    t = 0.0
    for k in range(data.draw(st.integers(5, 60), label="periods")):
        t = round(t + data.draw(st.sampled_from([0.01, 0.01, 0.01, 0.03, 0.08])), 6)
        torque = data.draw(st.lists(st.floats(-400, 400), min_size=4, max_size=4))
        steer = data.draw(st.lists(st.floats(-0.05, 0.05), min_size=4, max_size=4))
        frames = enc.encode(Commands(torque_nm=np.array(torque), steer_rad=np.array(steer)))
        send = data.draw(st.booleans()) or k < 3
        for i, (core, clock) in enumerate(zip(cores, clocks, strict=True)):
            if i == 1:
                core._commanded_version = -1
            core.integrate_to(t)
            clock.t = t
            if send:
                if i == 1:
                    core._commanded_version = -1
                core.receive_all(frames, t)
            if i == 1:
                core._commanded_version = -1
            core.integrate_to(t + 0.008)
            clock.t = t + 0.008
        a, b = (c.plant.truth() for c in cores)
        for key in a:
            assert np.array_equal(np.asarray(a[key]), np.asarray(b[key])), (k, key)
        intake = cores[0].intake
        np.testing.assert_array_equal(a["demand_torque"], intake.torque_nm)
        np.testing.assert_array_equal(a["demand_steer"], intake.steer_rad)
    assert cores[0].intake.failsafe_entries == cores[1].intake.failsafe_entries
