"""Entry point re-executed by the launcher inside a fresh private network namespace.

Sets up loopback with a multicast route (refusing to go on if any other interface is
visible), then runs the two processes over udp_multicast and writes their raw record,
also when a process fails to start, the set-up fails or a signal (SIGINT/SIGTERM, from
the terminal or forwarded by the launcher) stops the run.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from sil.rig.config import RunConfig
from sil.rig.outcome import catch_interrupts
from sil.rig.realtime import run_processes
from sil.rig.run import _print_progress
from sil.rig.transport import netns_transport, setup_netns_loopback


def main() -> int:
    cfg_doc, out, progress = sys.argv[1], Path(sys.argv[2]), sys.argv[4]
    duration = float(sys.argv[3])
    doc = json.loads(cfg_doc)
    doc["faults"] = tuple(doc.get("faults", ()))
    cfg = RunConfig(**doc)
    with catch_interrupts() as stop:
        try:
            setup_netns_loopback()
        except Exception as exc:  # no private loopback: nothing may be sent
            raw: dict = {"launcher_failure": f"namespace set-up failed: {exc}"}
        else:
            raw = run_processes(cfg, out, netns_transport(), out / "reference.json", duration,
                                _print_progress(duration) if progress == "1" else None,
                                stop=stop.event, lower_logger=True)
    raw["interrupted_by"] = stop.which
    (out / "realtime_raw.json").write_text(json.dumps(raw))
    return 0


if __name__ == "__main__":
    sys.exit(main())
