"""numba's disk cache follows edits of the files a kernel calls into (dbc.kernel_cache).

Oracle: the compiled result itself. A small package in a temporary folder has a kernel that
calls another file's kernel; each run is a fresh interpreter (the way a developer reruns a
command), so the second run loads from numba's cache. After an edit of the callee's file
the result must be the new one. The same package without the refresh shows what numba
alone does: the old result (the stale cache this module exists to remove).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from dbc import kernel_cache

ROOT = Path(__file__).resolve().parents[2]

CALLEE = """\
from numba import njit

FACTOR = {factor}


@njit(cache=True)
def scale(x):
    return FACTOR * x
"""

CALLER = """\
from numba import njit

from kpkg.callee import scale


@njit(cache=True)
def twice_plus_one(x):
    return scale(x) + 1.0
"""

INIT_WITH_REFRESH = """\
import os

from dbc import kernel_cache

kernel_cache.refresh(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                     ["kpkg/caller.py", "kpkg/callee.py"])
"""


def _package(tmp: Path, refresh: bool) -> Path:
    pkg = tmp / "kpkg"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text(INIT_WITH_REFRESH if refresh else "")
    (pkg / "callee.py").write_text(CALLEE.format(factor="2.0"))
    (pkg / "caller.py").write_text(CALLER)
    return pkg


def _edit_callee(pkg: Path, factor: str) -> None:
    (pkg / "callee.py").write_text(CALLEE.format(factor=factor))


def _run(tmp: Path, env_extra: dict[str, str] | None = None) -> float:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp), str(ROOT)])
    env.update(env_extra or {})
    out = subprocess.run(
        [sys.executable, "-c", "import kpkg.caller as c; print(c.twice_plus_one(1.0))"],
        cwd=tmp, env=env, capture_output=True, text=True, timeout=120, check=True)
    return float(out.stdout.strip())


def _cache_files(folder: Path, stem: str) -> list[str]:
    return sorted(p.name for p in folder.glob(f"{stem}.*") if p.suffix in (".nbi", ".nbc"))


def test_without_refresh_numba_keeps_the_stale_callers_code(tmp_path: Path) -> None:
    pkg = _package(tmp_path, refresh=False)
    assert _run(tmp_path) == 3.0
    _edit_callee(pkg, "30.0")
    assert _run(tmp_path) == 3.0  # numba alone: the caller's cached code still uses 2.0


def test_callee_edit_reaches_the_callers_compiled_code(tmp_path: Path) -> None:
    pkg = _package(tmp_path, refresh=True)
    assert _run(tmp_path) == 3.0
    cache = pkg / "__pycache__"
    assert _cache_files(cache, "caller")  # cached, so the next run loads it
    assert _run(tmp_path) == 3.0
    _edit_callee(pkg, "30.0")
    assert _run(tmp_path) == 31.0
    _edit_callee(pkg, "4.0")  # same size as "2.0": a content change, not a size change
    assert _run(tmp_path) == 5.0
    stamp = json.loads((cache / kernel_cache.STAMP_NAME).read_text())
    assert set(stamp["files"]) == {str(pkg / "caller.py"), str(pkg / "callee.py")}


def test_user_cache_dir_is_refreshed_where_numba_writes(tmp_path: Path) -> None:
    pkg = _package(tmp_path / "src", refresh=True)
    cache_root = tmp_path / "numba-cache"
    env = {"NUMBA_CACHE_DIR": str(cache_root)}
    assert _run(tmp_path / "src", env) == 3.0
    assert not list(pkg.glob("__pycache__/*.nbi"))
    assert list(cache_root.rglob("caller.*.nbi"))
    _edit_callee(pkg, "30.0")
    assert _run(tmp_path / "src", env) == 31.0


def test_unrelated_kernels_keep_their_cache(tmp_path: Path) -> None:
    """Only kernels whose import closure holds the edited file are deleted."""
    pkg = tmp_path / "kp"
    pkg.mkdir()
    (pkg / "a.py").write_text("from numba import njit\n\n\n@njit(cache=True)\ndef f():\n"
                              "    return 1\n")
    (pkg / "b.py").write_text("from .c import K\n")
    (pkg / "c.py").write_text("K = 1\n")
    cache = pkg / "__pycache__"
    cache.mkdir()
    for name in ("a.f-3.py311.nbi", "a.f-3.py311.1.nbc", "b.g-1.py311.nbi", "other.nbi"):
        (cache / name).write_bytes(b"x")
    kernels = ["kp/a.py", "kp/b.py"]
    # no stamp yet: cache files of unknown provenance are removed, others' files kept
    deleted = kernel_cache.refresh(str(tmp_path), kernels)
    assert sorted(Path(p).name for p in deleted) == [
        "a.f-3.py311.1.nbc", "a.f-3.py311.nbi", "b.g-1.py311.nbi"]
    assert (cache / "other.nbi").exists()
    for name in ("a.f-3.py311.nbi", "b.g-1.py311.nbi"):
        (cache / name).write_bytes(b"x")
    assert kernel_cache.refresh(str(tmp_path), kernels) == []
    (pkg / "c.py").write_text("K = 2\n")  # b's closure only (a relative import)
    deleted = kernel_cache.refresh(str(tmp_path), kernels)
    assert [Path(p).name for p in deleted] == ["b.g-1.py311.nbi"]
    assert (cache / "a.f-3.py311.nbi").exists()
    assert not list(cache.glob("*.tmp"))


def test_type_checking_imports_are_not_dependencies(tmp_path: Path) -> None:
    pkg = tmp_path / "kq"
    pkg.mkdir()
    (pkg / "a.py").write_text(textwrap.dedent("""\
        from typing import TYPE_CHECKING

        if TYPE_CHECKING:
            from kq.heavy import Big
        from kq import light
    """))
    (pkg / "heavy.py").write_text("Big = 1\n")
    (pkg / "light.py").write_text("X = 1\n")
    graph = kernel_cache._ImportGraph(str(tmp_path))
    assert graph.closure(str(pkg / "a.py")) == [str(pkg / "a.py"), str(pkg / "light.py")]


def test_processes_starting_at_once_agree(tmp_path: Path) -> None:
    """Two fresh interpreters after a callee edit: both see the new code, the stamp is whole."""
    pkg = _package(tmp_path, refresh=True)
    assert _run(tmp_path) == 3.0
    _edit_callee(pkg, "30.0")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), str(ROOT)])
    procs = [subprocess.Popen(
        [sys.executable, "-c", "import kpkg.caller as c; print(c.twice_plus_one(1.0))"],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=120)[0] for p in procs]
    assert [float(o) for o in outs] == [31.0, 31.0]
    stamp = json.loads((pkg / "__pycache__" / kernel_cache.STAMP_NAME).read_text())
    assert stamp["kernels"] == sorted([str(pkg / "caller.py"), str(pkg / "callee.py")])
    assert _run(tmp_path) == 31.0


def test_every_kernel_module_of_the_product_is_listed() -> None:
    """Each product module that imports numba is in KERNEL_MODULES, and each listed one exists."""
    found = set()
    for package in ("dbc", "ecu", "faults", "plant", "sil"):
        for path in (ROOT / package).rglob("*.py"):
            if re.search(r"^\s*(from numba\b|import numba\b)", path.read_text(), re.M):
                found.add(path.relative_to(ROOT).as_posix())
    assert found == set(kernel_cache.KERNEL_MODULES)


def test_product_closure_reaches_the_called_kernels_files() -> None:
    graph = kernel_cache._ImportGraph(str(ROOT))
    closure = graph.closure(str(ROOT / "ecu/allocation/_qp_kernel.py"))
    for callee in ("ecu/allocation/_afv_kernel.py", "ecu/tire.py"):
        assert str(ROOT / callee) in closure
    assert str(ROOT / "plant/layout.py") in graph.closure(str(ROOT / "plant/model.py"))


@pytest.mark.parametrize("package", ["dbc", "ecu", "plant", "sil"])
def test_each_compiled_package_refreshes_first(package: str) -> None:
    """The refresh runs in each package's __init__ before any other product import."""
    text = (ROOT / package / "__init__.py").read_text()
    body = text.split('"""', 2)[2]
    imports = [line for line in body.splitlines()
               if re.match(r"(from|import) (dbc|ecu|plant|sil|faults)\b", line)]
    assert imports[0] == "from dbc import kernel_cache as _kernel_cache"
    assert body.index("_kernel_cache.refresh_product()") < body.index(imports[1]) \
        if len(imports) > 1 else "_kernel_cache.refresh_product()" in body
