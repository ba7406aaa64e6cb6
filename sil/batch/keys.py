"""Cache keys of lockstep runs: a hash of the run's full config and of the code that decides it.

A run's outcome is a pure function of its :class:`RunConfig` and the source that executes
it, so ``cache_key(cfg, code_version())`` names a finished run for good: the study, sweeps
and envelope searches share cached runs whenever both agree.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import platform
from functools import lru_cache
from pathlib import Path
from typing import Any

from sil.rig.config import RunConfig

#: Files whose content does not change a run's outcome (reporting, plotting, the CLI and
#: the batch engine, which only moves configs and results).
NOT_RUN_CODE = frozenset({
    "sil/study/runner.py", "sil/study/report.py", "sil/study/claims.py",
    "sil/study/answer.py", "sil/study/analysis.py", "sil/study/quality.py",
    "sil/study/groups.py", "sil/study/tables.py", "sil/study/plots.py",
    "sil/rig/plots.py", "sil/rig/plot_worker.py", "sil/cli.py", "sil/__main__.py",
})
NOT_RUN_DIRS = ("sil/batch/",)
RUN_PACKAGES = ("dbc", "ecu", "faults", "plant", "sil")
RUN_SUFFIXES = (".py", ".toml", ".dbc")


def repo_root() -> Path:
    return Path(__file__).resolve().parent.parent.parent


def code_version(root: Path | None = None) -> str:
    """SHA-256 (16 hex) of every source file that determines a run's outcome.

    All .py/.toml/.dbc files of dbc, ecu, faults, plant and sil except the reporting, CLI
    and batch modules, plus the Python and numpy versions: change any of them and every
    cached run is stale.
    """
    import numpy

    root = root or repo_root()
    h = hashlib.sha256()
    h.update(f"python {platform.python_version()} numpy {numpy.__version__}\n".encode())
    for pkg in RUN_PACKAGES:
        for path in sorted((root / pkg).rglob("*")):
            rel = path.relative_to(root).as_posix()
            if (not path.is_file() or path.suffix not in RUN_SUFFIXES
                    or "__pycache__" in rel or rel in NOT_RUN_CODE
                    or rel.startswith(NOT_RUN_DIRS)):
                continue
            h.update(rel.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)
def process_code_version() -> str:
    """:func:`code_version` of this process's checkout, computed once per process."""
    return code_version()


def cache_key(cfg: RunConfig, version: str) -> str:
    """Key of one run: hash of its full config and the code version."""
    blob = json.dumps({"config": cfg.as_dict(), "code": version}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def config_from_dict(d: dict) -> RunConfig:
    """The RunConfig of ``cfg.as_dict()`` (JSON lists back to tuples)."""
    names = {f.name for f in dataclasses.fields(RunConfig)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ValueError(f"unknown RunConfig fields {unknown}")
    fields: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    return RunConfig(**fields)
