"""scripts/chatter_stages.py's AFV probes change the bound as they say, and nothing else.

Oracles: the windows of eqs. (27)-(36) in closed form (a rate window X times wider is X
times wider in slip when nothing clips it), the compiled AFV kernel against the readable
construction with the widened constants, and geometry for the arc anchoring: the added
vertices lie on the unit (friction) circle at multiples of the step, and the anchored
polygon contains the original one (every original vertex inside or on it).
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from ecu.allocation import allocator
from ecu.allocation.afv import AfvConstraint

from .helpers import CAL, cruise_inputs

_SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def _load():
    if "fourwis_chatter_stages" in sys.modules:
        return sys.modules["fourwis_chatter_stages"]
    sys.path.insert(0, str(_SCRIPTS))  # the script imports its sibling lockstep_probe
    spec = importlib.util.spec_from_file_location("fourwis_chatter_stages",
                                                  _SCRIPTS / "chatter_stages.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["fourwis_chatter_stages"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def probes(monkeypatch: pytest.MonkeyPatch):
    """The script, with every class attribute its probes replace restored afterwards."""
    for cls, name in ((AfvConstraint, "__init__"), (AfvConstraint, "prepare"),
                      (allocator.Allocator, "__init__")):
        monkeypatch.setattr(cls, name, getattr(cls, name))
    return _load()


def test_rate_windows_widen_by_the_factor_in_both_paths(probes) -> None:
    ci = cruise_inputs(torque=np.zeros(4))
    k0_lo, k0_hi, a0_lo, a0_hi = AfvConstraint(CAL).windows(ci)
    probes._widen_afv_rates(2.0, 5.0)
    afv = AfvConstraint(CAL)
    k_lo, k_hi, a_lo, a_hi = afv.windows(ci)
    # nothing clips at cruise (0 +- 1000 N m, 0 +- 2.5 deg): the kappa window is linear
    # in the torque window
    np.testing.assert_allclose(k_hi - k_lo, 2.0 * (k0_hi - k0_lo), rtol=1e-12)
    np.testing.assert_allclose(a_hi - a_lo, 5.0 * (a0_hi - a0_lo), rtol=1e-12)
    np.testing.assert_allclose(0.5 * (k_hi + k_lo), 0.5 * (k0_hi + k0_lo), atol=1e-15)
    afv.prepare(ci.fz_hat, 1.0, ci)  # compiled kernel, constants from _params
    np.testing.assert_allclose(afv.kappa_range, np.stack([k_lo, k_hi], axis=1), atol=1e-15)
    np.testing.assert_allclose(afv.alpha_range, np.stack([a_lo, a_hi], axis=1), atol=1e-15)


def _inside(p: np.ndarray, poly: np.ndarray, tol: float) -> bool:
    e = np.roll(poly, -1, axis=0) - poly
    cross = e[:, 0] * (p[1] - poly[:, 1]) - e[:, 1] * (p[0] - poly[:, 0])
    length = np.hypot(e[:, 0], e[:, 1])
    ok = length > 1e-12
    return bool(np.all(cross[ok] / length[ok] >= -tol))  # counter-clockwise polygon


def _unique(poly: np.ndarray) -> np.ndarray:
    keep = [0] + [i for i in range(1, len(poly))
                  if np.hypot(*(poly[i] - poly[i - 1])) > 1e-12]
    return poly[keep]


def test_arc_anchoring_adds_circle_points_and_keeps_the_polygon(probes) -> None:
    # windows twice as wide, steered at 0.1 rad: eight of the hull's 18 vertices slide fully
    probes._widen_afv_rates(2.0, 2.0)
    ci = cruise_inputs(torque=np.zeros(4), steer=np.full(4, 0.1))
    plain = AfvConstraint(CAL)
    plain.prepare_reference(ci.fz_hat, 1.0, ci)
    step = math.radians(5.0)
    probes._anchor_afv_arc(step)
    anchored = AfvConstraint(CAL)
    anchored.prepare(ci.fz_hat, 1.0, ci)
    added = 0
    for w in range(4):
        p0 = _unique(plain.polygons()[w])
        p1 = _unique(anchored.polygons()[w])
        assert all(_inside(v, p1, 1e-12) for v in p0)
        for v in p1:
            if min(np.hypot(*(p0 - v).T)) > 1e-9:  # a vertex the plain polygon lacks
                added += 1
                assert math.hypot(*v) == pytest.approx(1.0, abs=1e-12)
                k = math.atan2(v[1], v[0]) / step
                assert k == pytest.approx(round(k), abs=1e-9)
    assert added > 0


def test_negative_step_is_the_readable_path_unchanged(probes) -> None:
    ci = cruise_inputs(torque=np.full(4, 200.0), steer=np.full(4, 0.02))
    plain = AfvConstraint(CAL)
    plain.prepare_reference(ci.fz_hat, 1.0, ci)
    probes._anchor_afv_arc(-1.0)
    same = AfvConstraint(CAL)
    same.prepare(ci.fz_hat, 1.0, ci)
    np.testing.assert_array_equal(same.normals, plain.normals)
    np.testing.assert_array_equal(same.offsets, plain.offsets)
