"""Trace: appending rows, column access, bit-exact CSV round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sil.scenario.trace import STANDARD_COLUMNS, Trace, afv_columns, wheel_columns


def test_append_backfills_new_columns_and_missing_keys_with_nan() -> None:
    """Oracle: the documented append rule."""
    tr = Trace(["t_s"])
    tr.append({"t_s": 0.0, "x_m": 1.0})
    tr.append({"t_s": 0.01})
    tr.append({"t_s": 0.02, "y_m": 3.0})
    assert len(tr) == 3
    np.testing.assert_array_equal(tr["t_s"], [0.0, 0.01, 0.02])
    np.testing.assert_array_equal(tr["x_m"], [1.0, math.nan, math.nan])
    np.testing.assert_array_equal(tr["y_m"], [math.nan, math.nan, 3.0])
    assert tr.columns == ["t_s", "x_m", "y_m"]
    assert tr.has_data("y_m") and not tr.has_data("z_m")
    with pytest.raises(KeyError):
        tr["z_m"]


def test_wheels_and_afv_polygons_stack_in_fl_fr_rl_rr_order() -> None:
    """Oracle: the column naming convention of the module docstring."""
    row = {c: float(i) for i, c in enumerate(wheel_columns("fz_true_n"))}
    fx_cols, fy_cols = afv_columns("RL")
    row.update({c: 10.0 + k for k, c in enumerate(fx_cols)})
    row.update({c: -10.0 - k for k, c in enumerate(fy_cols)})
    tr = Trace()
    tr.append(row)
    np.testing.assert_array_equal(tr.wheels("fz_true_n"), [[0.0, 1.0, 2.0, 3.0]])
    poly = tr.afv_polygons()
    assert poly.shape == (1, 4, 24, 2)
    np.testing.assert_array_equal(poly[0, 2, :, 0], 10.0 + np.arange(24))
    np.testing.assert_array_equal(poly[0, 2, :, 1], -10.0 - np.arange(24))
    assert np.all(np.isnan(poly[0, 0]))


def test_standard_columns_are_unique_and_cover_the_wheels() -> None:
    """Oracle: the brief's column list: 22 scalars + 12 quantities x 4 wheels."""
    assert len(STANDARD_COLUMNS) == len(set(STANDARD_COLUMNS)) == 22 + 12 * 4
    assert "slip_angle_rad_RR" in STANDARD_COLUMNS


finite_or_nan = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False, width=64), st.just(math.nan)
)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(finite_or_nan, min_size=3, max_size=3), min_size=0, max_size=20))
def test_csv_round_trip_is_bit_exact(tmp_path_factory, rows: list[list[float]]) -> None:
    """Oracle: identity: from_csv(to_csv(trace)) equals the trace bit for bit (NaN as NaN)."""
    tr = Trace(["t_s", "mode", "afv_FL_0_fx"])
    for r in rows:
        tr.append(dict(zip(tr.columns, r, strict=True)))
    path = tmp_path_factory.mktemp("trace") / "trace.csv"
    tr.to_csv(path)
    back = Trace.from_csv(path)
    assert back.columns == tr.columns and len(back) == len(tr)
    for c in tr.columns:
        np.testing.assert_array_equal(back[c].view(np.uint64)[~np.isnan(back[c])],
                                      tr[c].view(np.uint64)[~np.isnan(tr[c])])
        np.testing.assert_array_equal(np.isnan(back[c]), np.isnan(tr[c]))


def test_from_columns_rejects_ragged_columns() -> None:
    """Oracle: the equal-length invariant."""
    with pytest.raises(ValueError):
        Trace.from_columns({"a": [1.0, 2.0], "b": [1.0]})


def test_records_keep_every_constraint_polygon_vertex_and_the_plant_states() -> None:
    """Oracle: the records' contents: a 24-vertex polygon of the ECU row arrives in the trace
    whole and in order (not its first 8 vertices), and the plant's transient slips, wheel
    speeds, actuator states and held commands become their documented columns."""
    from sil.rig.records import build_trace

    poly = [[[100.0 * w + k, -float(k)] for k in range(24)] for w in range(4)]
    wheels = {key: [1.0, 2.0, 3.0, 4.0] for key in (
        "slip_ratio_tire", "slip_angle_tire", "wheel_speed", "steer_actuator", "motor_torque",
        "brake_torque", "demand_torque", "demand_steer")}
    prow = {"t_s": 0.0, "t_mono_s": 1.0, "vx": 20.0, **wheels}
    erow = {"t_mono_s": 1.0001, "mode": "normal", "polygons": poly}
    tr = build_trace([prow], [erow])
    got = tr.afv_polygons()[0]
    np.testing.assert_array_equal(got, np.array(poly))
    for col in ("slip_ratio_tire", "slip_angle_tire_rad", "wheel_speed_rad_s",
                "steer_actuator_rad", "motor_torque_nm", "brake_torque_nm",
                "plant_torque_demand_nm", "plant_steer_demand_rad"):
        np.testing.assert_array_equal(tr.wheels(col), [[1.0, 2.0, 3.0, 4.0]])


def test_from_arrays_takes_the_columns_and_still_grows() -> None:
    import numpy as np
    import pytest

    from sil.scenario.trace import Trace

    a, b = np.arange(3.0), np.full(3, 2.5)
    t = Trace.from_arrays({"a": a, "b": b})
    assert len(t) == 3 and t.columns == ["a", "b"]
    assert np.shares_memory(t["a"], a)  # no copy
    t.append({"a": 7.0, "c": 1.0})
    assert t["a"].tolist() == [0.0, 1.0, 2.0, 7.0] and np.isnan(t["c"][:3]).all()
    assert a.tolist() == [0.0, 1.0, 2.0]  # growing copies, never writes the given array
    with pytest.raises(ValueError):
        Trace.from_arrays({"a": np.zeros(2), "b": np.zeros(3)})
    with pytest.raises(ValueError):
        Trace.from_arrays({"a": np.zeros((2, 2))})
