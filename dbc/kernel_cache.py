"""Numba's on-disk kernel cache kept in step with every source file a kernel depends on.

numba (``cache=True``) stamps a cached kernel with the content of its own source file only:
a kernel that calls a kernel of another file (``ecu/allocation/_qp_kernel.py`` ->
``_afv_kernel.py`` -> ``ecu/tire.py``), or compiles in a constant of another module
(``plant.layout``), keeps its compiled code when only that other file changes. A developer
who edits the callee would run stale machine code.

:func:`refresh` closes that gap before numba loads anything: for every kernel module it
follows the in-repo imports (read from the source text, relative ones too; ``if TYPE_CHECKING:``
blocks left out) to the set of files the kernel's compiled code may depend on, and each numba
cache folder keeps a stamp of those files (``kernel-sources.json``: the SHA-256 of
each). When a file's content differs from its stamp, the cached code
(``*.nbi``, ``*.nbc``) of every kernel that depends on it is deleted from that folder,
so numba compiles it afresh; kernels whose sources are unchanged keep their cache.

Cheap when nothing changed: a stamp read per cache folder and one read and hash of each
file (content, not mtime: an edit that keeps size and mtime counts too; numba hashes its
own files the same way). Safe with several processes starting at once: the check and the
purge run under an exclusive ``flock`` of the folder's lock file, re-read the stamp once
the lock is held, and replace the stamp atomically (written beside, then renamed), so
exactly one process purges and the others find the new stamp. It finds the folder numba
uses the way numba does (``NUMBA_CACHE_DIR``; else ``__pycache__`` beside the source where
writable; else the user-wide ``~/.cache/numba``). Any I/O error leaves the cache as it is:
a kernel cache must never keep a process from starting.

Here in ``dbc`` because every package with kernels (``dbc``, ``ecu``, ``plant``, ``sil``)
may import ``dbc`` and ``dbc`` imports none of them; each of those packages calls
:func:`refresh_product` first thing in its ``__init__``. Not covered: a process that was
already running when a file was edited and compiles a new specialisation afterwards
writes code built from the old source (restart it), and numba's own cache options beyond
``NUMBA_CACHE_DIR`` (a ``.numba_config.yaml``, ``NUMBA_CACHE_LOCATOR_CLASSES``).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import re
import sys
from collections.abc import Iterable, Iterator, Sequence

# Every module of the product with numba kernels (paths from the repository root). A test
# checks that each module importing numba is listed: a new kernel module is added here.
KERNEL_MODULES: tuple[str, ...] = (
    "dbc/_kernels.py",
    "ecu/_motion_kernel.py",
    "ecu/_step_kernel.py",
    "ecu/actuation/_kernel.py",
    "ecu/allocation/_afv_kernel.py",
    "ecu/allocation/_interior_kernel.py",
    "ecu/allocation/_qp_kernel.py",
    "ecu/safety/_limiter_kernel.py",
    "ecu/safety/feedback.py",
    "ecu/tire.py",
    "plant/actuators.py",
    "plant/fmu/host.py",
    "plant/model.py",
    "plant/sensor_kernels.py",
    "plant/sim.py",
    "plant/tire.py",
    "sil/scenario/_geometry_kernels.py",
    "sil/study/attainable.py",
)

STAMP_NAME = "kernel-sources.json"
LOCK_NAME = "kernel-sources.lock"
_STAMP_VERSION = 1

_IMPORT = re.compile(
    rb"^[ \t]*(?:from[ \t]+(\.*[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n#;]*)"
    rb"|import[ \t]+([^\n#;]+))",
    re.M,
)

_done = False


def refresh_product() -> None:
    """:func:`refresh` of this checkout's kernels, once per process."""
    global _done
    if _done:
        return
    _done = True
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with contextlib.suppress(OSError, ValueError):
        refresh(root, KERNEL_MODULES)


def refresh(root: str, kernels: Sequence[str]) -> list[str]:
    """Delete the cached code of every kernel module whose sources changed; the deleted paths.

    ``kernels`` are paths relative to ``root`` (the folder the packages are imported from);
    ones that do not exist there are skipped.
    """
    graph = _ImportGraph(root)
    by_dir: dict[str, list[str]] = {}
    for rel in kernels:
        path = os.path.join(root, rel)
        if not os.path.isfile(path):
            continue
        folder = cache_folder(path)
        if folder is not None:
            by_dir.setdefault(folder, []).append(path)
    deleted: list[str] = []
    for folder, paths in by_dir.items():
        deleted += _refresh_folder(folder, sorted(paths), graph)
    return deleted


def cache_folder(source: str) -> str | None:
    """The folder numba caches the kernels of ``source`` in (its locator order), or None."""
    source = os.path.abspath(source)
    user_dir = _numba_cache_dir()
    if user_dir:
        return _make_writable(os.path.join(user_dir, _cache_subpath(source)))
    in_tree = _make_writable(os.path.join(os.path.dirname(source), "__pycache__"))
    if in_tree is not None:
        return in_tree
    base = os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")
    return _make_writable(os.path.join(base, "numba", _cache_subpath(source)))


def _numba_cache_dir() -> str:
    numba = sys.modules.get("numba")
    config = getattr(numba, "config", None)
    if config is not None:
        return str(getattr(config, "CACHE_DIR", "") or "")
    return os.environ.get("NUMBA_CACHE_DIR", "")


def _cache_subpath(source: str) -> str:
    """numba's ``_CacheLocator.get_suitable_cache_subpath``: folder name plus its SHA-1."""
    folder = os.path.dirname(source)
    digest = hashlib.sha1(folder.encode()).hexdigest()
    return f"{os.path.basename(folder)}_{digest}"


def _make_writable(folder: str) -> str | None:
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return None
    return folder if os.access(folder, os.W_OK | os.X_OK) else None


class _ImportGraph:
    """The in-repo modules each source file imports, from its text; read once per file."""

    def __init__(self, root: str) -> None:
        self.root = root
        self._text: dict[str, bytes] = {}
        self._edges: dict[str, list[str]] = {}
        self._digest: dict[str, str] = {}

    def text(self, path: str) -> bytes:
        if path not in self._text:
            with open(path, "rb") as f:
                self._text[path] = f.read()
        return self._text[path]

    def digest(self, path: str) -> str:
        if path not in self._digest:
            self._digest[path] = hashlib.sha256(self.text(path)).hexdigest()
        return self._digest[path]

    def closure(self, path: str) -> list[str]:
        """``path`` and every in-repo file it reaches by imports, sorted."""
        seen = {path}
        todo = [path]
        while todo:
            for nxt in self._imports(todo.pop()):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return sorted(seen)

    def _imports(self, path: str) -> list[str]:
        if path not in self._edges:
            files = (self._module_file(name) for name in _imported_names(self._package(path),
                                                                        self.text(path)))
            self._edges[path] = sorted({f for f in files if f is not None})
        return self._edges[path]

    def _package(self, path: str) -> list[str]:
        return os.path.relpath(os.path.dirname(path), self.root).split(os.sep)

    def _module_file(self, name: str) -> str | None:
        base = os.path.join(self.root, *name.split("."))
        for candidate in (base + ".py", os.path.join(base, "__init__.py")):
            if os.path.isfile(candidate):
                return candidate
        return None


def _imported_names(package: list[str], text: bytes) -> Iterator[str]:
    """Dotted names an import statement may load: modules, and ``from`` names (submodules)."""
    for match in _IMPORT.finditer(_without_type_checking(text)):
        source, names, plain = match.groups()
        if plain is not None:
            for part in plain.decode("utf-8", "replace").split(","):
                module = part.split(" as ")[0].strip()
                if module:
                    yield module
            continue
        written = source.decode("utf-8", "replace")
        level = len(written) - len(written.lstrip("."))
        module = written[level:]
        if level:
            parent = package[: len(package) - level + 1]
            module = ".".join([*parent, module] if module else parent)
        if not module:
            continue
        yield module
        for part in names.decode("utf-8", "replace").strip("()").replace("\n", " ").split(","):
            name = part.split(" as ")[0].strip()
            if name and name != "*":
                yield f"{module}.{name}"


def _without_type_checking(text: bytes) -> bytes:
    """The source without its ``if TYPE_CHECKING:`` blocks (never run, so never compiled in)."""
    if b"TYPE_CHECKING:" not in text:
        return text
    kept: list[bytes] = []
    block_indent: int | None = None
    for line in text.splitlines(keepends=True):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        if block_indent is not None:
            if not stripped.strip() or indent > block_indent:
                continue
            block_indent = None
        if stripped.startswith((b"if TYPE_CHECKING:", b"if typing.TYPE_CHECKING:")):
            block_indent = indent
            continue
        kept.append(line)
    return b"".join(kept)


def _refresh_folder(folder: str, kernels: list[str], graph: _ImportGraph) -> list[str]:
    stamp_path = os.path.join(folder, STAMP_NAME)
    if _stamp_holds(_read_stamp(stamp_path), kernels, graph):
        return []
    with _locked(os.path.join(folder, LOCK_NAME)):
        old = _read_stamp(stamp_path)
        if _stamp_holds(old, kernels, graph):
            return []
        closures = {k: graph.closure(k) for k in kernels}
        digests = {f: graph.digest(f) for c in closures.values() for f in c}
        known = old.get("files") if old.get("version") == _STAMP_VERSION else None
        known = known if isinstance(known, dict) else {}
        changed = {f for f, digest in digests.items() if known.get(f) != digest}
        stale = [k for k in kernels if changed.intersection(closures[k])]
        deleted = _purge(folder, stale)
        _write_stamp(stamp_path, kernels, digests)
    return deleted


def _stamp_holds(stamp: dict, kernels: list[str], graph: _ImportGraph) -> bool:
    """True when the stamp is of these kernels and every file still has its content."""
    if stamp.get("version") != _STAMP_VERSION or stamp.get("kernels") != kernels:
        return False
    files = stamp.get("files")
    if not isinstance(files, dict):
        return False
    try:
        return all(graph.digest(path) == digest for path, digest in files.items())
    except OSError:
        return False


def _read_stamp(path: str) -> dict:
    try:
        with open(path, "rb") as f:
            stamp = json.loads(f.read())
    except (OSError, ValueError):
        return {}
    return stamp if isinstance(stamp, dict) else {}


def _write_stamp(path: str, kernels: list[str], digests: dict[str, str]) -> None:
    body = json.dumps({"version": _STAMP_VERSION, "kernels": kernels,
                       "files": dict(sorted(digests.items()))}, indent=0).encode()
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "wb") as f:
        f.write(body)
    os.replace(tmp, path)


def _purge(folder: str, kernels: Iterable[str]) -> list[str]:
    """Delete numba's index and data files of these kernel modules in ``folder``."""
    prefixes = tuple(os.path.splitext(os.path.basename(k))[0] + "." for k in kernels)
    if not prefixes:
        return []
    deleted = []
    for name in os.listdir(folder):
        if name.startswith(prefixes) and name.endswith((".nbi", ".nbc")):
            path = os.path.join(folder, name)
            with contextlib.suppress(FileNotFoundError):
                os.unlink(path)
                deleted.append(path)
    return deleted


@contextlib.contextmanager
def _locked(path: str) -> Iterator[None]:
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)
