"""The ECU's warm-up covers the allocation at its limit, and leaves no trace in the outputs.

The allocator's QP path (piqp, the check of its result, the constraint polygons, the
circle set's cuts and re-solves) runs only when the demand is beyond the interior
optimum, in the lane change first about 2.4 s in. Its compiled kernels used to be loaded
there, inside a period: 6-12 ms from numba's cache and 0.13-0.28 s in a fresh checkout
(measured in the real-time DLC), a command gap beyond the plant's 50 ms timeout.

Oracles: numba's own record of each kernel's loaded signatures, in a fresh interpreter
(in this one an earlier test may have loaded them already); and a controller without a
warm-up, whose outputs the warmed one must repeat bit for bit.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from dbc.types import Sensors
from ecu import Calibration, Controller, Options
from plant import Plant, VehicleParams
from sil.scenario.maneuvers import build_dlc

CONSTRAINTS = ("afv", "box", "octagon", "circle")
LOOP_S = 3.5  # the limit dlc's first saturated periods are at about 2.4 s

_CHILD = textwrap.dedent("""
    import json, sys
    import numpy as np
    from numba.core.registry import CPUDispatcher
    from ecu import Calibration, Options
    from ecu.node import EcuCore
    from plant import Plant, VehicleParams
    from sil.scenario.maneuvers import build_dlc

    def kernels():
        out = {}
        for name, mod in list(sys.modules.items()):
            if mod is None or name.split(".")[0] not in ("ecu", "dbc"):
                continue
            for attr, obj in vars(mod).items():
                if isinstance(obj, CPUDispatcher):
                    out[f"{name}.{attr}"] = len(obj.overloads)
        return out

    ref = build_dlc().reference
    result = {}
    for constraint in sys.argv[1].split(","):
        core = EcuCore(Calibration.load("default"), Options(constraint=constraint), ref)
        core.warm_up()
        before = kernels()
        plant = Plant(VehicleParams.load("default"), vx0=float(ref.speed_mps[0]),
                      actuators="hardware", sensors="realistic", seed=0)
        qp_periods = 0
        for _ in range(round(float(sys.argv[2]) / 0.01)):
            out = core.controller.step(plant.sensors(), ref)
            qp_periods += out.diagnostics.solver_iterations > 0
            plant.command(torque_nm=out.commands.torque_nm, steer_rad=out.commands.steer_rad)
            plant.advance(0.01)
        after = kernels()
        result[constraint] = {
            "loaded_in_loop": {k: [before.get(k, 0), n] for k, n in after.items()
                               if n > before.get(k, 0)},
            "kernels_before": sum(1 for n in before.values() if n),
            "qp_periods": int(qp_periods),
        }
    print(json.dumps(result))
""")


def test_no_kernel_is_loaded_in_the_periods_at_the_limit() -> None:
    """Oracle: numba's record of loaded signatures, fresh interpreter. After
    ``EcuCore.warm_up``, the closed-loop limit DLC (realistic sensors, hardware actuators)
    with each constraint set through its first saturated periods adds no signature to any
    kernel of the ECU or the codec."""
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, ",".join(CONSTRAINTS), str(LOOP_S)],
        capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    for constraint in CONSTRAINTS:
        r = result[constraint]
        assert r["kernels_before"] > 20, "no compiled kernels found: the oracle looks in " \
                                         "the wrong place"
        # not vacuous: the loop did reach the QP beyond the interior optimum
        assert r["qp_periods"] > 0, constraint
        assert r["loaded_in_loop"] == {}, constraint


def _base_sensors(cal: Calibration, speed_mps: float) -> Sensors:
    return Sensors(vx_mps=speed_mps, wheel_speed_rad_s=np.full(4, speed_mps / cal.wheel_radius_m),
                   wheel_load_n=cal.static_fz_n)


@pytest.mark.parametrize("constraint", ["afv", "circle"])
def test_warm_up_leaves_the_outputs_as_without_it(constraint: str) -> None:
    """Oracle: a controller without a warm-up. A warmed-up twin, given the same sensors
    each period of the closed-loop limit DLC (the car driven by the cold one), gives the
    same commands, allocation, solver status and iterations, bit for bit, through the
    first saturated periods."""
    cal = Calibration.load("default")
    ref = build_dlc().reference
    speed = float(ref.speed_mps[0])
    cold = Controller(cal, Options(constraint=constraint))
    warm = Controller(cal, Options(constraint=constraint))
    warm.warm_up(_base_sensors(cal, speed), ref)
    assert warm.cycle == 0
    plant = Plant(VehicleParams.load("default"), vx0=speed, actuators="hardware",
                  sensors="realistic", seed=1)
    qp_periods = 0
    for k in range(round(LOOP_S / 0.01)):
        s = plant.sensors()
        a = cold.step(s, ref)
        b = warm.step(s, ref)
        da, db = a.diagnostics, b.diagnostics
        qp_periods += da.solver_iterations > 0
        for x, y in ((a.commands.torque_nm, b.commands.torque_nm),
                     (a.commands.steer_rad, b.commands.steer_rad),
                     (da.f_alloc, db.f_alloc), (da.demand, db.demand)):
            assert np.array_equal(x, y), k
        assert (da.solver_status, da.solver_iterations, da.fallback) == (
            db.solver_status, db.solver_iterations, db.fallback), k
        plant.command(torque_nm=a.commands.torque_nm, steer_rad=a.commands.steer_rad)
        plant.advance(0.01)
    assert qp_periods > 0


def test_warm_up_reaches_the_qp_path_for_every_constraint() -> None:
    """The warm-up's own allocation is beyond every set's reach: piqp runs (iterations
    > 0) and the allocation delivers less than asked, for each constraint set."""
    cal = Calibration.load("default")
    ref = build_dlc().reference
    speed = float(ref.speed_mps[0])
    weight_n = cal.mass_kg * 9.81 * cal.mu_nominal
    demand = weight_n * np.array(Controller.WARM_UP_DEMAND)
    for constraint in CONSTRAINTS:
        ctl = Controller(cal, Options(constraint=constraint))
        ctl.step(_base_sensors(cal, speed), ref)
        res = ctl.allocator.solve(demand, ctl._steer_now, np.asarray(cal.static_fz_n, float),
                                  cal.mu_nominal, ctl._f_prev, ctl._ci)
        assert res.iterations > 0, constraint
        assert abs(float(res.achieved[1])) < abs(float(demand[1])), constraint
