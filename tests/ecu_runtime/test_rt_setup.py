"""Real-time set-up falls back cleanly: SCHED_FIFO, else a lower niceness, else as is.

The OS calls are replaced by fakes that grant or deny each request (the oracle is the
fake's own record of what was set), so the test runs the same without privileges.
"""

from __future__ import annotations

import os

import pytest

from ecu import rt


class FakeOs:
    def __init__(self, fifo: bool, nice_ok: bool, nice: int = 0) -> None:
        self.fifo, self.nice_ok, self.nice = fifo, nice_ok, nice
        self.fifo_asked: list[int] = []

    def sched_setscheduler(self, pid: int, policy: int, param: os.sched_param) -> None:
        self.fifo_asked.append(param.sched_priority)
        if not self.fifo:
            raise PermissionError(1, "Operation not permitted")

    def getpriority(self, which: int, who: int) -> int:
        return self.nice

    def setpriority(self, which: int, who: int, value: int) -> None:
        if not self.nice_ok:
            raise PermissionError(13, "Permission denied")
        self.nice = value


@pytest.fixture
def fake(monkeypatch: pytest.MonkeyPatch):
    def install(**kw) -> FakeOs:
        f = FakeOs(**kw)
        for name in ("sched_setscheduler", "getpriority", "setpriority"):
            monkeypatch.setattr(rt.os, name, getattr(f, name))
        return f
    return install


def test_fifo_granted_leaves_the_niceness(fake) -> None:
    f = fake(fifo=True, nice_ok=True)
    got = rt.configure_realtime(priority=50, gc_freeze=False)
    assert got["sched"] == "fifo" and got["priority"] == 50 and "nice" not in got
    assert f.fifo_asked == [50] and f.nice == 0


def test_fifo_denied_falls_back_to_a_lower_niceness(fake) -> None:
    f = fake(fifo=False, nice_ok=True)
    got = rt.configure_realtime(priority=50, gc_freeze=False)
    assert got["sched"] == "other" and "sched_error" in got
    assert got["nice"] == rt.FALLBACK_NICE == f.nice


def test_both_denied_runs_as_it_is_and_says_why(fake) -> None:
    f = fake(fifo=False, nice_ok=False)
    got = rt.configure_realtime(priority=50, gc_freeze=False)
    assert got["sched"] == "other" and "sched_error" in got and "nice_error" in got
    assert f.nice == 0


def test_a_process_already_nicer_is_left_as_it_is(fake) -> None:
    f = fake(fifo=False, nice_ok=True, nice=-15)
    got = rt.configure_realtime(priority=50, gc_freeze=False)
    assert got["nice"] == -15 == f.nice


def test_no_real_time_asked_changes_nothing(fake) -> None:
    f = fake(fifo=True, nice_ok=True)
    got = rt.configure_realtime(priority=None, gc_freeze=False)
    assert got["sched"] == "other" and f.fifo_asked == [] and f.nice == 0 and "nice" not in got
