"""A per-period command-delay schedule (scripts/rt_chatter.py) reaches the lockstep engine.

Oracle: the engine's own fixed ``command_delay_s``. A schedule of one value everywhere
must give the trace of that fixed delay, bit for bit; a schedule that differs in one
period must leave the trace as it was up to that period and change it after.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[2] / "scripts" / "rt_chatter.py"
COLUMNS = ("torque_cmd_nm_FL", "steer_cmd_rad_FR", "y_m", "yaw_rate_rad_s")


def _load():
    if "fourwis_rt_chatter" in sys.modules:
        return sys.modules["fourwis_rt_chatter"]
    spec = importlib.util.spec_from_file_location("fourwis_rt_chatter", _PATH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["fourwis_rt_chatter"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_a_bad_schedule_is_refused() -> None:
    from sil.rig.config import RunConfig
    from sil.rig.lockstep import run_lockstep
    from sil.scenario import maneuvers

    man = maneuvers.build("dlc-gentle", speed_mps=22.2)
    for bad in ([], [0.002, 0.010], [-0.001]):
        with pytest.raises(ValueError, match="schedule"):
            run_lockstep(RunConfig(maneuver="dlc-gentle", mode="lockstep"), man.reference,
                         0.1, Path("."), command_delay_s=bad)


def test_a_schedule_reaches_the_lockstep_engine() -> None:
    probe = _load()
    n = 1000
    _, fixed = probe.lockstep_trace("dlc-gentle", 0, 0.001)
    _, same = probe.lockstep_trace("dlc-gentle", 0, [0.001] * n)
    for col in COLUMNS:
        assert np.array_equal(fixed[col], same[col], equal_nan=True), col
    k = 300  # one period with its command taking effect 1 ms later
    one_late = np.full(n, 0.001)
    one_late[k] = 0.002
    _, late = probe.lockstep_trace("dlc-gentle", 0, one_late.tolist())
    t = fixed["t_s"]
    before = t <= k * 0.01 + 1e-9
    for col in COLUMNS:
        assert np.array_equal(fixed[col][before], late[col][before], equal_nan=True), col
    assert not np.array_equal(fixed["yaw_rate_rad_s"], late["yaw_rate_rad_s"])
