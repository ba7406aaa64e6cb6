"""The Dask engine that runs many lockstep runs: submit RunConfigs, get records, cache by key.

One way to run many runs, for the study, sweeps and envelope searches::

    with Engine(cache_dir, workers=2) as eng:          # LocalCluster, 2 processes x 1 thread
        records = eng.run(configs)                     # key -> record

    with Engine(cache_dir, scheduler="tcp://10.0.0.5:8786") as eng:   # an existing cluster
        eng.add(cfg, tag="a"); eng.add(cfg2, tag="b")
        for tag, rec in eng.completed():               # as they finish; add() while iterating
            ...

Workers are processes with one thread each (numba kernels and piqp are not made for
threads sharing a process), and each runs its points in one persistent child process of
its own, the run process (:class:`~sil.batch.worker_setup.RunProcess`): the run then has
a GIL of its own, and Dask's event loop in the worker (heartbeats, comms, monitors)
neither takes it from the run nor stalls the run when the OS deschedules the loop while
holding it. A worker that cannot have children (daemonic) runs points in its task thread.
Where a worker sees the client's cache folder (same machine,
or a shared file system at the same path: checked with a probe file the client writes
when the cluster starts, see :func:`sees_probe`), it runs the point straight into a
temporary folder inside the cache and renames it into ``cache_dir/<key>/`` itself, and
only the summary comes back. A worker that does not see it (another host, no shared file
system) runs the point in a local temporary folder and sends the summary and the run's
files back; the client writes the entry. ``shared_cache=False`` forces the second way.
A record is ``{"key", "config", "summary" | "error", "extra", "cached", "wall_s",
"run_dir", "host"}``. A run that raises becomes a record with ``error`` (never an
exception out of the engine); a worker that dies has its task rescheduled by Dask, and a
task that raises outside the run is retried (``retries``). Failed runs are not cached.

Every worker must run the same code as the client: its :func:`~sil.batch.keys.code_version`
is checked when the engine starts and with every result.
"""

from __future__ import annotations

import collections
import importlib
import json
import logging
import os
import platform
import shutil
import socket
import tempfile
import time
import traceback
import uuid
from collections.abc import Callable, Hashable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, cast

from sil.batch.keys import cache_key, code_version, config_from_dict, process_code_version
from sil.rig.config import RunConfig

#: ``module:function`` of the default runner: one lockstep run, no plots.
DEFAULT_RUNNER = "sil.batch.engine:lockstep_runner"
#: File of a cache entry written last: its presence (with matching config and code
#: version) makes the entry valid.
META_FILE = "run_meta.json"


#: Dask settings of the LocalCluster's workers. The statistical profiler (every 10 ms),
#: the event-loop tick check (every 20 ms) and the memory monitor (every 100 ms) each take
#: the GIL from the running task, and the nanny's malloc-trim setting makes frees trim the
#: heap: with Dask's defaults a lockstep run cost about 20 % more CPU on a worker than in a
#: plain process, with these about 5 %. One thread per numerical library, as one thread
#: per worker. For ``dask worker`` on other hosts: environment variables (docs/sweeps.md).
WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.tick.interval": "500ms",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.nanny.pre-spawn-environ": {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1,
                                            "OPENBLAS_NUM_THREADS": 1,
                                            "NUMBA_NUM_THREADS": 1},
    "distributed.scheduler.allowed-failures": 3,
    # one thread per worker and tasks queued on the scheduler: nothing to balance by
    # stealing, and a task's result (a summary) is never worth spilling to disk
    "distributed.scheduler.work-stealing": False,
    "distributed.worker.memory.target": False,
    "distributed.worker.memory.spill": False,
}


class EngineError(RuntimeError):
    """The engine cannot run at all (no scheduler, workers with other code)."""


def lockstep_runner(cfg: RunConfig, out: Path) -> dict:
    """One run into ``out`` without plots or progress output; returns its summary."""
    from sil.rig.run import run

    return run(cfg, out, progress=False, plots=False)


def resolve(ref: str) -> Callable:
    """The callable named by ``module:function``."""
    module, _, name = ref.partition(":")
    if not module or not name:
        raise ValueError(f"expected 'module:function', got {ref!r}")
    return getattr(importlib.import_module(module), name)


def sees_probe(path: str, token: str) -> bool:
    """Whether this process reads ``token`` from ``path``: the client's cache folder is
    this process's too (remembered per probe, so a worker checks once)."""
    seen = _PROBES.get((path, token))
    if seen is None:
        try:
            seen = Path(path).read_text() == token
        except OSError:
            seen = False
        _PROBES[(path, token)] = seen
    return seen


_PROBES: dict[tuple[str, str], bool] = {}


def commit_entry(cache_dir: Path, key: str, part: Path, cfg_dict: dict, version: str,
                 summary: dict, extra: object, post: str | None, wall_s: float | None,
                 host: str | None, files_kept: bool = True) -> dict:
    """Turn the run folder ``part`` (inside ``cache_dir``) into the cache entry ``key``:
    summary with its final ``out_dir``, ``run_meta.json`` last, then one rename. Returns
    the summary as stored."""
    final = cache_dir / key
    files = sorted(p.name for p in part.iterdir()
                   if p.is_file() and p.name not in ("summary.json", META_FILE))
    summary = cast(dict, json_safe(dict(summary, out_dir=str(final))))
    (part / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True))
    meta = {"config": cfg_dict, "code_version": version, "wall_s": wall_s, "host": host,
            "extra": {post: extra} if post else {}, "files": files, "files_kept": files_kept}
    (part / META_FILE).write_text(
        json.dumps(json_safe(meta), indent=2, sort_keys=True, allow_nan=False))
    if final.exists():
        shutil.rmtree(final, ignore_errors=True)
    try:
        part.rename(final)
    except OSError:  # another sweep stored the same run meanwhile: keep theirs
        shutil.rmtree(part, ignore_errors=True)
    return summary


def part_dir(cache_dir: Path, key: str) -> Path:
    """A fresh temporary folder next to the entry ``key`` (same file system: the rename
    into place is atomic)."""
    part = cache_dir / f".{key}.{uuid.uuid4().hex[:8]}.part"
    part.mkdir(parents=True)
    return part


def run_point(cfg_dict: dict, runner: str, post: str | None, keep_files: bool,
              store: dict | None = None) -> dict:
    """Worker task: :func:`run_point_here` in the worker's run process when it has one
    (see :class:`~sil.batch.worker_setup.RunProcess`), else in the task thread."""
    from sil.batch.worker_setup import in_run_process

    return in_run_process(run_point_here, cfg_dict, runner, post, keep_files, store)


def run_point_here(cfg_dict: dict, runner: str, post: str | None, keep_files: bool,
                   store: dict | None = None) -> dict:
    """One run in this process; its summary and extra metrics back, and its files either
    written into the cache here or sent back.

    ``store`` (``{"dir", "key", "version", "probe", "token"}``) lets the worker write the
    cache entry itself when it sees the probe file with the token and runs the client's
    code version; the result then carries ``stored`` and no files. An exception from the
    run (or from ``post``) is returned as ``error``: a failed point is a result, not a
    failed task.
    """
    t0 = time.perf_counter()
    host = socket.gethostname()
    version = process_code_version()
    direct = (store if store is not None and store["version"] == version
              and sees_probe(store["probe"], store["token"]) else None)
    out = None
    if direct is not None:
        try:
            out = part_dir(Path(direct["dir"]), direct["key"])
        except OSError:  # seen but not writable here: send the files instead
            direct = None
    out = out or Path(tempfile.mkdtemp(prefix="sil-point-"))
    try:
        cfg = config_from_dict(cfg_dict)
        summary = resolve(runner)(cfg, out)
        extra = resolve(post)(cfg, out) if post else None
        wall_s = time.perf_counter() - t0
        if direct is not None:
            summary = commit_entry(Path(direct["dir"]), direct["key"], out, cfg_dict, version,
                                   summary, extra, post, wall_s, host)
            return {"summary": summary, "extra": extra, "stored": True, "host": host,
                    "code_version": version, "wall_s": wall_s}
        files: dict[str, bytes] = {}
        if keep_files:
            for path in sorted(out.iterdir()):
                if path.is_file() and path.name not in ("summary.json", META_FILE):
                    files[path.name] = path.read_bytes()
        return {"summary": summary, "extra": extra, "files": files, "host": host,
                "code_version": version, "wall_s": wall_s}
    except Exception:  # a failed run is a finding, reported in its row
        return {"error": traceback.format_exc(), "host": host,
                "code_version": version, "wall_s": time.perf_counter() - t0}
    finally:
        shutil.rmtree(out, ignore_errors=True)  # gone already when committed


def json_safe(value: object) -> object:
    """NaN/inf to None, tuples to lists, recursively (the cache is strict JSON)."""
    if isinstance(value, float):
        return value if value == value and abs(value) != float("inf") else None
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def load_cached(run_dir: Path, cfg: RunConfig, version: str, post: str | None = None,
                keep_files: bool = True) -> dict | None:
    """The record of a cached run, or None when absent, incomplete, from other code or
    without what this engine needs (the ``post`` metrics, the run's files)."""
    meta_path, summary_path = run_dir / META_FILE, run_dir / "summary.json"
    if not (meta_path.exists() and summary_path.exists()):
        return None
    try:
        meta = json.loads(meta_path.read_text())
        summary = json.loads(summary_path.read_text())
    except (OSError, ValueError):
        return None
    if meta.get("code_version") != version or meta.get("config") != cfg.as_dict():
        return None
    extras = meta.get("extra") or {}
    if post and post not in extras:
        return None
    if keep_files and not (meta.get("files_kept")
                           and all((run_dir / f).exists() for f in meta.get("files", []))):
        return None
    return {"key": run_dir.name, "config": cfg.as_dict(), "summary": summary,
            "extra": extras.get(post) if post else None, "cached": True,
            "wall_s": meta.get("wall_s"), "run_dir": str(run_dir), "host": meta.get("host")}


def machine_info() -> dict:
    """Where the client runs (for sweep.json and reports)."""
    import dask
    import distributed

    return {"hostname": socket.gethostname(), "platform": platform.platform(),
            "python": platform.python_version(), "cpu_count": os.cpu_count(),
            "dask": dask.__version__, "distributed": distributed.__version__}


class Engine:
    """Runs RunConfigs on a Dask cluster with a key-addressed cache (see the module doc).

    ``scheduler``: address of an existing scheduler (``tcp://HOST:PORT``); None starts a
    LocalCluster of ``workers`` processes (default: the number of cores) with one thread
    each. With a scheduler, ``workers`` is how many workers to wait for. ``runner`` and
    ``post`` are ``module:function`` names importable on the workers: ``runner(cfg, out)``
    makes a run in ``out`` and returns its summary, ``post(cfg, out)`` derives extra
    metrics from the run's folder (stored in the cache with the run). ``shared_cache``:
    None lets each worker write the entries it runs when it sees ``cache_dir`` (probe
    file), False makes every worker send its run's files back to the client.
    ``run_process``: each worker runs its points in a persistent child process with a
    GIL of its own (:class:`~sil.batch.worker_setup.RunProcess`; a worker that cannot
    have children runs them in its task thread); False runs them in the task thread.
    ``worker_config``: Dask settings for the LocalCluster's workers over
    :data:`WORKER_CONFIG`.
    """

    def __init__(self, cache_dir: Path, *, scheduler: str | None = None,
                 workers: int | None = None, processes: bool = True, force: bool = False,
                 runner: str = DEFAULT_RUNNER, post: str | None = None,
                 keep_files: bool = True, retries: int = 2, progress: bool = True,
                 desc: str = "runs", version: str | None = None,
                 connect_timeout_s: float = 30.0, shared_cache: bool | None = None,
                 run_process: bool = True, worker_config: dict | None = None) -> None:
        if workers is not None and workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.cache_dir = Path(cache_dir)
        self.scheduler = scheduler
        self.workers = workers
        self.processes = processes
        self.force = force
        self.runner = runner
        self.post = post
        self.keep_files = keep_files
        self.retries = retries
        self.progress = progress
        self.desc = desc
        self.version = version or code_version()
        self.connect_timeout_s = connect_timeout_s
        self.shared_cache = shared_cache
        self.run_process = run_process
        self.worker_config = dict(worker_config or {})
        self._probe: Path | None = None
        self._token = uuid.uuid4().hex
        self.client: Any = None  # distributed objects, imported lazily
        self.cluster: Any = None
        self._ac: Any = None
        self._expected: int | None = None
        self._bar: Any = None
        self._done: dict[str, dict] = {}
        self._inflight: dict[str, list[Any]] = {}
        self._futures: dict[object, tuple[str, RunConfig]] = {}
        self._ready: collections.deque[tuple[Any, dict]] = collections.deque()
        self.executed = 0
        self.failed = 0
        self.cached = 0

    # -- cluster --------------------------------------------------------------------

    def __enter__(self) -> Engine:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> None:
        """Make the cache folder; the cluster starts with the first run not in the cache."""
        self.cache_dir.mkdir(parents=True, exist_ok=True)

    def _ensure_client(self, expected: int | None = None) -> None:
        """Connect to the scheduler or start the LocalCluster (at most ``expected`` workers)."""
        if self.client is not None:
            return
        import dask
        from distributed import Client, LocalCluster, as_completed

        if self.scheduler:
            try:
                self.client = Client(self.scheduler, timeout=f"{self.connect_timeout_s}s")
            except (OSError, TimeoutError) as exc:
                raise EngineError(f"cannot reach the Dask scheduler at {self.scheduler}: "
                                  f"{exc}") from None
            try:
                self.client.wait_for_workers(self.workers or 1, timeout=self.connect_timeout_s)
            except TimeoutError:
                self.close()
                raise EngineError(f"fewer than {self.workers or 1} workers joined "
                                  f"{self.scheduler} within {self.connect_timeout_s:g} s"
                                  ) from None
        else:
            n = self.workers or os.cpu_count() or 1
            n = max(1, min(n, expected)) if expected else n
            from sil.batch.worker_setup import LocalWorkerSetup, ignoring_interrupts

            config = dict(WORKER_CONFIG)
            if self.run_process and self.processes:
                config["distributed.worker.daemon"] = False  # may start the run process
            config.update(self.worker_config)
            # worker processes inherit the ignored SIGINT (Ctrl-C is the client's)
            with dask.config.set(config), ignoring_interrupts():
                # in processes: TCP on loopback only; in threads: in-process comms
                where = {"host": "127.0.0.1"} if self.processes else {}
                self.cluster = LocalCluster(
                    n_workers=n, threads_per_worker=1, processes=self.processes,
                    dashboard_address=":0", silence_logs=logging.ERROR, **where)
            self.client = Client(self.cluster)
            if self.processes:
                # with a run process the worker itself need not import the run code
                self.client.register_plugin(LocalWorkerSetup(
                    [] if self.run_process else self._modules()))
        if self.run_process and (self.scheduler or self.processes):
            from sil.batch.worker_setup import RunProcess

            self.client.register_plugin(RunProcess(self._modules()))
        self._check_worker_code()
        if self.shared_cache is not False:
            self._probe = self.cache_dir / f".probe-{self._token[:12]}"
            self._probe.write_text(self._token)
        self._ac = as_completed()

    def _modules(self) -> list[str]:
        return sorted({ref.partition(":")[0] for ref in (self.runner, self.post) if ref})

    def _check_worker_code(self) -> None:
        versions = self.client.run(process_code_version)
        other = {w: v for w, v in versions.items() if v != self.version}
        if other:
            self.close()
            raise EngineError(f"workers run other code than this checkout ({self.version}): "
                              + ", ".join(f"{w} has {v}" for w, v in sorted(other.items())))

    def close(self) -> None:
        """Cancel what is still running, close the client, then the LocalCluster (its
        workers first), quietly; Ctrl-C meanwhile is ignored."""
        from contextlib import AbstractContextManager, nullcontext

        if self._bar is not None:
            self._bar.close()
            self._bar = None
        quiet: AbstractContextManager[None] = nullcontext()
        if self.client is not None and self.cluster is not None:
            from sil.batch.worker_setup import ignoring_interrupts, quiet_shutdown

            quiet = ignoring_interrupts()
        with quiet:
            if self.client is not None:
                try:
                    if self._futures:
                        self.client.cancel(list(self._futures))
                    if self.cluster is not None:
                        self.client.run(quiet_shutdown)
                except Exception:  # a cluster that is going away anyway
                    pass
                self.client.close()
                self.client = None
            if self.cluster is not None:
                self.cluster.close()
                self.cluster = None
        self._futures.clear()
        self._inflight.clear()
        if self._probe is not None:
            self._probe.unlink(missing_ok=True)
            self._probe = None

    def info(self) -> dict:
        """Scheduler address and workers (host, threads) of the running cluster."""
        if self.client is None:
            return {"scheduler": self.scheduler, "local_cluster": self.scheduler is None,
                    "workers": 0, "note": "every run came from the cache"}
        workers = self.client.scheduler_info(n_workers=-1).get("workers", {})
        return {"scheduler": self.client.scheduler.address,
                "local_cluster": self.cluster is not None,
                "workers": len(workers),
                "worker_hosts": sorted({w.get("host", "?") for w in workers.values()}),
                "threads_per_worker": sorted({w.get("nthreads", 0) for w in workers.values()})}

    # -- submitting and collecting ----------------------------------------------------

    def _progress_bar(self):
        if self._bar is None:
            from tqdm import tqdm

            self._bar = tqdm(total=0, disable=not self.progress, unit="run", desc=self.desc,
                             dynamic_ncols=True)
        return self._bar

    def add(self, cfg: RunConfig, tag: Hashable = None, priority: int = 0) -> str:
        """Queue one run (or take it from the cache); its record comes out of
        :meth:`completed` with ``tag`` (default: the key). Returns the run's key."""
        key = cache_key(cfg, self.version)
        tag = key if tag is None else tag
        bar = self._progress_bar()
        bar.total += 1
        bar.refresh()
        if key in self._done:
            self._ready.append((tag, self._done[key]))
            bar.update(1)
        elif key in self._inflight:
            self._inflight[key].append(tag)
        else:
            rec = None if self.force else load_cached(self.cache_dir / key, cfg, self.version,
                                                      self.post, self.keep_files)
            if rec is not None:
                self.cached += 1
                self._done[key] = rec
                self._ready.append((tag, rec))
                bar.update(1)
            else:
                self._ensure_client(self._expected)
                store = None if self._probe is None else {
                    "dir": str(self.cache_dir.resolve()), "key": key, "version": self.version,
                    "probe": str(self._probe.resolve()), "token": self._token}
                fut = self.client.submit(run_point, cfg.as_dict(), self.runner, self.post,
                                         self.keep_files, store,
                                         key=f"lockstep-{key}-{uuid.uuid4().hex}",
                                         pure=False, retries=self.retries, priority=priority)
                self._futures[fut] = (key, cfg)
                self._inflight[key] = [tag]
                self._ac.add(fut)
        bar.set_postfix(cached=self.cached, failed=self.failed, refresh=False)
        return key

    def completed(self) -> Iterator[tuple[Any, dict]]:
        """(tag, record) of every added run as it finishes; runs may be added meanwhile."""
        while self._ready or self._inflight:
            while self._ready:
                yield self._ready.popleft()
            if not self._inflight:
                break
            fut = next(self._ac)
            key, cfg = self._futures.pop(fut)
            try:
                result = fut.result()
            except Exception as exc:  # the task itself failed (e.g. its workers died)
                result = {"error": f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"}
            finally:
                fut.release()
            rec = self._finish(key, cfg, result)
            for tag in self._inflight.pop(key):
                self._ready.append((tag, rec))
                self._bar.update(1)
            self._bar.set_postfix(cached=self.cached, failed=self.failed, refresh=False)

    def expect(self, configs: Iterable[RunConfig]) -> int:
        """Announce the runs about to be added: a LocalCluster then starts no more workers
        than there are runs to execute. Returns that number."""
        keys = {cache_key(c, self.version): c for c in configs}
        todo = [k for k, c in keys.items() if self.force or load_cached(
            self.cache_dir / k, c, self.version, self.post, self.keep_files) is None]
        self._expected = len(todo) or None
        return len(todo)

    def run(self, configs: Iterable[RunConfig],
            priorities: Sequence[int] | None = None) -> dict[str, dict]:
        """Every distinct config run (or taken from the cache); key -> record."""
        configs = list(configs)
        self.expect(configs)
        for i, cfg in enumerate(configs):
            self.add(cfg, priority=priorities[i] if priorities else 0)
        return {key: rec for key, rec in self.completed()}

    def _finish(self, key: str, cfg: RunConfig, result: dict) -> dict:
        rec = {"key": key, "config": cfg.as_dict(), "cached": False, "extra": None,
               "wall_s": result.get("wall_s"), "run_dir": str(self.cache_dir / key),
               "host": result.get("host")}
        worker_version = result.get("code_version")
        if "error" not in result and worker_version != self.version:
            result = {"error": f"worker {result.get('host')} runs code version "
                               f"{worker_version}, this checkout {self.version}"}
        self.executed += 1
        if "error" in result:
            self.failed += 1
            rec["error"] = result["error"]
            self._bar.write(f"{self.desc}: run {cfg.maneuver} {cfg.options()} "
                            f"failed: {result['error'].strip().splitlines()[-1]}")
        else:
            rec["summary"] = (result["summary"] if result.get("stored")
                              else self._store(key, cfg, result))
            rec["extra"] = result.get("extra")
        self._done[key] = rec
        return rec

    def _store(self, key: str, cfg: RunConfig, result: dict) -> dict:
        """Write a run whose files came back into ``cache_dir/key`` atomically; its
        summary as stored."""
        part = part_dir(self.cache_dir, key)
        files = result.get("files") or {}
        for name, data in files.items():
            (part / name).write_bytes(data)
        # the entry's summary names its folder absolutely, as a worker writing it does
        summary = commit_entry(self.cache_dir.resolve(), key, part, cfg.as_dict(), self.version,
                               result["summary"], result.get("extra"), self.post,
                               result.get("wall_s"), result.get("host"), self.keep_files)
        return summary
