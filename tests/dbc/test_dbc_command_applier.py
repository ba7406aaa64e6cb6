"""The compiled per-ID form of ``dbc.limits.apply_command_values`` against it.

Oracle: ``limits.apply_command_values`` with the ID's ``command_targets``: the same
elements written with the same values, bit for bit, the others left as they were, for
raw values at and beyond the limits and at random.
"""

from __future__ import annotations

import numpy as np
import pytest

import dbc
from dbc import limits
from dbc.command_unpack import command_applier


@pytest.mark.parametrize("fid", sorted(dbc.COMMAND_FRAME_IDS))
def test_applier_writes_what_apply_command_values_writes(fid: int) -> None:
    rng = np.random.default_rng(fid)
    names = dbc.command_signal_names(fid)
    targets = limits.command_targets(names)
    apply = command_applier(fid)
    extremes = [0, 1, -1, 12500, -12500, 30000, -30000, 32767, -32768]
    for _ in range(500):
        values = tuple(int(v) for v in (rng.choice(extremes, len(names)) if rng.random() < 0.3
                                        else rng.integers(-32768, 32768, len(names))))
        start = rng.normal(0, 100, (2, 4))
        ref_t, ref_s = start[0].copy(), start[1].copy()
        got_t, got_s = start[0].copy(), start[1].copy()
        limits.apply_command_values(values, targets, ref_t, ref_s)
        apply(values, got_t, got_s)
        assert got_t.tobytes() == ref_t.tobytes() and got_s.tobytes() == ref_s.tobytes()


def test_applier_of_a_non_command_id_is_refused() -> None:
    with pytest.raises(KeyError):
        command_applier(0x110)
