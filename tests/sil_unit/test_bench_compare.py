"""bench/bench_compare.py --short runs and prints every figure (values are judged by people)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

FIGURES = (
    "CommonRoad MB, RK4 1 ms [anchor]", "bare piqp update+solve p50 [anchor]",
    "bare piqp update+solve p99 [anchor]", "plant, advance + sensors /10 ms",
    "lockstep DLC loop", "Controller.step p50", "Controller.step p99", "allocation p50",
    "sil run dlc lockstep: 1st cycle", "whole command, --no-plots", "of it outside the loop",
    "whole command, with plots", "ECU step p99", "sensor->cmd p99",
)


@pytest.mark.slow
def test_bench_compare_short_prints_every_figure(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "bench_compare.py"), "--short", "--no-record"],
        capture_output=True, text=True, timeout=600, cwd=ROOT,
        env={**os.environ, "SIL_CACHE_DIR": str(tmp_path)},
    )
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert re.search(r"plain Python loop of 1M s \+= i in \d+\.\d+ s", out), out
    for name in FIGURES:
        line = next((ln for ln in out.splitlines() if name in ln), None)
        assert line is not None, f"{name!r} missing:\n{out}"
        assert "n/a" not in line and "failed" not in line, line
        assert re.search(r"\d", line.split(name, 1)[1]), line
    # the sensor-to-command figure carries the ECU's side of the path, part by part
    s2c = next(ln for ln in out.splitlines() if "sensor->cmd p99" in ln)
    for part in ("rx->compute", "compute", "compute->sent"):
        assert re.search(re.escape(part) + r" \d+\.\d+ \(\d+\.\d+\)", s2c), s2c
    # the study is not run in the short mode, and says so
    assert re.search(r"paper study .*not run", out), out
