"""EcuCore.warm_up leaves nothing to load for the first real cycle.

Oracle: numba's own record of each compiled kernel's loaded signatures. After the
warm-up, a run of real cycles (sensor frames fed, commands encoded, released) must not
add a signature to any kernel of the ECU or the codec: a kernel first loaded inside a
real cycle costs milliseconds of its deadline (4-5 ms measured for the feedback check).
"""

from __future__ import annotations

import sys

import numpy as np
from numba.core.registry import CPUDispatcher

import dbc
from dbc.types import Sensors
from ecu.calibration import Calibration
from ecu.node import EcuCore
from ecu.options import Options
from ecu.reference import PathReference

CAL = Calibration.load("default")


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _kernels() -> dict[str, int]:
    out = {}
    for name, mod in list(sys.modules.items()):
        if name.split(".")[0] not in ("ecu", "dbc") or mod is None:
            continue
        for attr, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher):
                out[f"{name}.{attr}"] = len(obj.overloads)
    return out


def test_no_kernel_is_loaded_in_the_first_real_cycles() -> None:
    s = np.linspace(0.0, 1000.0, 201)
    z = np.zeros_like(s)
    clock = Clock()
    core = EcuCore(CAL, Options(), PathReference(s, s.copy(), z + 0.5, z, z, z + 22.0),
                   clock=clock)
    enc = dbc.SensorEncoder()
    core.warm_up()
    before = _kernels()
    for k in range(30):
        clock.t = 0.01 * k
        frames = enc.encode(Sensors(vx_mps=22.0, x_m=0.22 * k, wheel_load_n=CAL.static_fz_n,
                                    wheel_speed_rad_s=np.full(4, 22.0 / CAL.wheel_radius_m)))
        for frame in frames:
            core.feed(frame)
        res = core.cycle(now=clock.t)
        core.release(res, clock.t)
    after = _kernels()
    assert before, "no compiled kernels found: the oracle looks in the wrong place"
    grown = {k: (before.get(k, 0), n) for k, n in after.items() if n > before.get(k, 0)}
    assert grown == {}
