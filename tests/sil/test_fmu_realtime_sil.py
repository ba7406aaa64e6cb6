"""The plant FMU in the real-time rig: the plant process hosts it over the real bus.

Oracle: the native plant in lockstep (itself checked against the FMU in lockstep), within
the same 5 cm the native real-time tests use, on the same gentle DLC they probe (at the
handling limit the outcome is sensitive to real-time timing by itself).
"""

from __future__ import annotations

import pytest
from stalls import run_unstalled

from sil.rig.config import RunConfig
from sil.rig.run import run

pytestmark = pytest.mark.sil

RIG_DLC = "dlc-gentle"


@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory):
    from plant.fmu.build import build_fmu

    return build_fmu(tmp_path_factory.mktemp("fmu_rt") / "plant.fmu")


def test_realtime_dlc_with_the_plant_fmu_agrees_with_native_lockstep(fmu_path,
                                                                     tmp_path) -> None:
    rt, _ = run_unstalled(RunConfig(maneuver=RIG_DLC, mode="realtime",
                                    plant_fmu=str(fmu_path)), tmp_path / "rt")
    ls = run(RunConfig(maneuver=RIG_DLC, mode="lockstep"), tmp_path / "ls", progress=False,
             plots=False)
    assert rt["crashed"] == [] and rt["process_return_codes"] == {"plant": 0, "ecu": 0}
    assert rt["ok"], rt["bus_check"]
    assert rt["limit_violations"] == 0
    assert rt["cycles"] >= 0.95 * rt["duration_s"] / 0.01
    if rt["safe_state_entered"]:  # only as the documented reaction to a stall it recorded
        assert rt["plant_late_publications"] > 0 or rt["overruns"] > 0, rt["safe_state_reason"]
    assert abs(rt["max_lateral_error_m"] - ls["max_lateral_error_m"]) < 0.05
