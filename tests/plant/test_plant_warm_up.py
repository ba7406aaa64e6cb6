"""PlantCore.warm_up leaves nothing to load for the first real publications.

Oracle: numba's own record of each compiled kernel's loaded signatures, in a fresh
interpreter (in this one, earlier tests may have loaded every kernel already). After the
warm-up, publishing and integrating real periods must not add a signature to any kernel
of the plant or the codec: the realistic sensor model's per-sample kernel, first loaded
at the second publication, delayed that sensor burst by tens of milliseconds inside the
schedule (and the real-time ECU's phase with it). And the warm-up, run on a copy of the
sensor model, leaves the run's measured frames as they are without it.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from plant import Plant, VehicleParams
from plant.core import PlantCore

PARAMS = VehicleParams.load("default")

_PROBE = """
import json, sys
from numba.core.registry import CPUDispatcher
from plant import Plant, VehicleParams
from plant.core import PlantCore

def kernels():
    out = {}
    for name, mod in list(sys.modules.items()):
        if name.split(".")[0] not in ("plant", "dbc") or mod is None:
            continue
        for attr, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher):
                out[f"{name}.{attr}"] = len(obj.overloads)
    return out

plant = Plant(VehicleParams.load("default"), vx0=22.0, sensors="realistic", seed=1)
core = PlantCore(plant, clock=lambda: 0.0)
core.warm_up()
before = kernels()
for k in range(20):
    core.publish(k * 0.01)
    plant.command(torque_nm=[50.0] * 4, steer_rad=[0.01] * 4)
    plant.advance(0.01)
after = kernels()
print(json.dumps({k: [before.get(k, 0), n] for k, n in after.items() if n != before.get(k, 0)}))
"""


def test_no_plant_kernel_is_loaded_in_the_first_real_publications() -> None:
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                         check=True, timeout=300)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {}


def test_warm_up_leaves_the_measured_frames_unchanged() -> None:
    warmed = Plant(PARAMS, vx0=22.0, sensors="realistic", seed=4)
    cold = Plant(PARAMS, vx0=22.0, sensors="realistic", seed=4)
    core = PlantCore(warmed, clock=lambda: 0.0)
    core.warm_up()
    for _ in range(30):
        assert np.array_equal(warmed.sensor_vector(), cold.sensor_vector())
        for p in (warmed, cold):
            p.command(torque_nm=[80.0] * 4, steer_rad=[0.02] * 4)
            p.advance(0.01)
