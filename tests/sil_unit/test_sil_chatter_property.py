"""Property: commands do not chatter, over random factor options, actuator modes and maneuvers.

Lockstep runs (the real ECU core, plant, codec and bus on virtual time), shortened to the
part of each maneuver where the car starts turning. Oracle: the chatter definition of
``sil.scenario.metrics.chatter_share`` (the same figure the bus check derives from
bus.blf); the bound is the product goal, 2 % of the periods for the worst command.

Calibration: the shipped one, as ``sil run`` uses it (no override). Domain: the maneuvers
below the handling limit (dlc-gentle, circle); ideal and realistic sensors with any seed
0-3; every load estimator, constraint set, steering option, objective, compensation
setting (auto, on, off), preset and plant actuator mode, the ECU told the plant's actuator
model. Not in the domain, because they do not meet the goal (docs/control.md, "Command
chatter: what is left"): the maneuvers at or beyond the handling limit (dlc, slalom,
step-yaw, dlc-limit). With the default options the limit dlc and the slalom now meet it
(1.0-1.7 % over seeds 0-3), but not every option sampled here does: objective jz and
compensation off 4.0-4.7 %, the step yaw's seed 1 2.4 %.
"""

from __future__ import annotations

from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sil.rig import records
from sil.rig.config import RunConfig
from sil.rig.lockstep import run_lockstep
from sil.scenario import maneuvers
from sil.scenario.metrics import command_chatter

#: maneuver -> (speed km/h, seconds simulated: into the first turns)
MANEUVERS = {"dlc-gentle": (80.0, 3.2), "circle": (60.0, 3.0)}
CHATTER_GOAL = 0.02


@st.composite
def configs(draw: st.DrawFn) -> RunConfig:
    maneuver = draw(st.sampled_from(sorted(MANEUVERS)))
    return RunConfig(
        maneuver=maneuver, mode="lockstep", speed_kmh=MANEUVERS[maneuver][0],
        load=draw(st.sampled_from(["st", "ltxy", "ltrpz", "true"])),
        constraint=draw(st.sampled_from(["box", "octagon", "circle", "afv"])),
        steering=draw(st.sampled_from(["normal", "ff"])),
        objective=draw(st.sampled_from(["jz", "jd"])),
        compensation=draw(st.sampled_from(["auto", "on", "off"])),
        actuators=draw(st.sampled_from(["hardware", "lag-only", "rate-only", "ideal"])),
        vehicle=draw(st.sampled_from(["default", "paper"])),
        sensors=draw(st.sampled_from(["ideal", "realistic"])),
        seed=draw(st.integers(0, 3)),
    )


@settings(max_examples=10, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(cfg=configs())
def test_worst_command_chatter_within_goal(cfg: RunConfig, tmp_path: Path) -> None:
    man = maneuvers.build(cfg.maneuver, speed_mps=cfg.speed_mps)
    duration = MANEUVERS[cfg.maneuver][1]
    out = tmp_path / (f"{cfg.maneuver}-{cfg.actuators}-{cfg.objective}-{cfg.compensation}-"
                      f"{cfg.constraint}")
    out.mkdir(parents=True, exist_ok=True)
    raw = run_lockstep(cfg, man.reference, duration, out)
    trace = records.build_trace(raw.plant_rows, raw.ecu_rows)
    chatter = command_chatter(trace)
    assert raw.plant["limit_violations"] == 0
    assert chatter["worst"] is not None
    assert chatter["worst"] <= CHATTER_GOAL, (cfg.options(), cfg.actuators, chatter)
