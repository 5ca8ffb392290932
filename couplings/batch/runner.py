"""Chunked evaluation of a configuration table: serially or on Dask, resumable, streamed to disk.

A run directory holds ``chunks/manifest.json`` (what is being computed, a
hash of the task) and one ``chunks/chunk_NNNNNN.npz`` per finished chunk,
written atomically as soon as the chunk finishes.  An interrupted run keeps
its finished chunks; ``resume=True`` checks the manifest and computes only
the missing ones.  Chunks are independent and deterministic, so the
assembled result is the same whichever scheduler ran them (serial, a local
Dask cluster, or ``scheduler="tcp://host:8786"`` for an existing cluster).

Memory: :func:`stream_chunks` keeps no result in memory once it is on disk
(a :class:`ChunkStore` reads chunks back one at a time); at most
``max(2, 2 * workers)`` chunks are in flight on Dask.  :func:`run_chunks`
concatenates a store into arrays, for runs that fit in memory.

Progress: a line (tqdm) at least every ``RunSettings.progress_interval`` s
(default 1 s) with the configurations done and an ETA, from the a-priori
cost estimate until the first chunk finishes and from the measured rate
after, whatever the chunk size.  Ctrl-C (SIGINT) ends a run with
:class:`RunInterrupted` ("interrupted after K of N chunks; rerun with
--resume to continue"); the chunks written so far stay valid for resume.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import pickle
import shutil
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, Iterator, List, Optional

import numpy as np

from fmu_src.atomic import atomic_path

__all__ = ["RunSettings", "run_chunks", "stream_chunks", "chunk_bounds", "ChunkStore", "RunInterrupted",
           "RequestRefused", "RunEstimate", "check_request", "DEFAULT_TIME_LIMIT_S"]

log = logging.getLogger(__name__)

#: Estimated run time (s) above which a run needs ``yes=True`` (CLI ``--yes``).
DEFAULT_TIME_LIMIT_S = 600.0
#: Start-up of a local Dask cluster (workers import numpy, scipy, the models), in the estimate.
DASK_STARTUP_S = 4.0


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a chunked run: ``done`` of ``total`` chunks are on disk (valid for resume)."""

    def __init__(self, done: int, total: int, resumable: bool = True):
        self.done, self.total, self.resumable = done, total, resumable
        tail = "; rerun with --resume to continue" if resumable else " (no output directory: nothing kept)"
        super().__init__(f"interrupted after {done} of {total} chunks{tail}")


class RequestRefused(ValueError):
    """A run refused before any work (output larger than the free disk, or too long without ``yes``)."""


@dataclass(frozen=True)
class RunSettings:
    """How to run the chunks.

    Attributes
    ----------
    out_dir : Path or None
        Run directory for the chunk files; None keeps everything in memory
        (no resume).
    chunk_size : int
        Configurations per chunk.
    scheduler : str
        ``"serial"`` (this process), ``"local"`` (a Dask LocalCluster on this
        machine, no setup) or the address of an existing Dask scheduler.
    workers : int or None
        Workers of the local cluster (default: the CPU count).
    processes : bool
        Local cluster with worker processes (True) or threads (False).
    resume : bool
        Continue a run in ``out_dir``: keep its finished chunks.
    progress : bool
        tqdm progress bar over configurations, with an ETA.
    progress_interval : float
        Seconds between progress refreshes (s, > 0; the issue's bound is 2 s).
    yes : bool
        Run even when the estimated time exceeds ``time_limit_s``.
    time_limit_s : float
        Estimated run time (s) above which ``yes`` is needed.
    while_running : callable, optional
        Called once, in a daemon thread of this process, when the first chunk of a cluster run is
        back: the workers are forked and busy, and this process only waits.  E.g.
        :func:`couplings.batch.plots.warm_up` (matplotlib's import and font set-up, about 0.8 s
        that otherwise follow the run serially).  Never called by the serial scheduler (it would
        compete with the run for the interpreter); an exception in it is logged, not raised.
    """

    out_dir: Optional[Path] = None
    chunk_size: int = 2000
    scheduler: str = "local"
    workers: Optional[int] = None
    processes: bool = True
    resume: bool = False
    progress: bool = True
    progress_interval: float = 1.0
    yes: bool = False
    time_limit_s: float = DEFAULT_TIME_LIMIT_S
    while_running: Optional[Callable[[], None]] = None

    def __post_init__(self):
        if not isinstance(self.chunk_size, int) or self.chunk_size < 1:
            raise ValueError(f"chunk_size must be an integer >= 1, got {self.chunk_size!r}")
        if self.workers is not None and (not isinstance(self.workers, int) or self.workers < 1):
            raise ValueError(f"workers must be an integer >= 1, got {self.workers!r}")
        if not self.scheduler:
            raise ValueError("scheduler must be 'serial', 'local' or a Dask scheduler address")
        if self.resume and self.out_dir is None:
            raise ValueError("resume needs an output directory (out_dir)")
        if not self.progress_interval > 0:
            raise ValueError(f"progress_interval must be > 0 s, got {self.progress_interval!r}")
        if not self.time_limit_s > 0:
            raise ValueError(f"time_limit_s must be > 0 s, got {self.time_limit_s!r}")
        if self.while_running is not None and not callable(self.while_running):
            raise ValueError(f"while_running must be a callable or None, got {self.while_running!r}")

    @property
    def n_workers(self) -> int:
        if self.scheduler == "serial":
            return 1
        return self.workers or os.cpu_count() or 1


# --------------------------------------------------------------------------- up-front estimate
def _fmt_bytes(b: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if b < 1000 or unit == "PB":
            return f"{b:.3g} {unit}"
        b /= 1000.0
    return f"{b:.3g} PB"  # pragma: no cover


def _fmt_time(s: float) -> str:
    if not math.isfinite(s):
        return "forever"
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        return f"{s / 60:.0f} min"
    if s < 86400 * 2:
        return f"{s / 3600:.1f} h"
    if s < 86400 * 365 * 2:
        return f"{s / 86400:.0f} days"
    return f"{s / (86400 * 365):.3g} years"


@dataclass(frozen=True)
class RunEstimate:
    """A-priori size of a run: configurations, output bytes, wall time on the workers (s)."""

    configurations: int
    output_bytes: float
    seconds: float
    workers: int
    noun: str = "configurations"

    def describe(self) -> str:
        return (f"{self.configurations:,} {self.noun}, about {_fmt_bytes(self.output_bytes)} of output, "
                f"about {_fmt_time(self.seconds)} on {self.workers} worker{'s' if self.workers > 1 else ''}")


def estimate_run(n: int, n_distinct: int, bytes_per_row: float, seconds_per_distinct: float,
                 settings: RunSettings, noun: str = "configurations") -> RunEstimate:
    """Estimate of a run of ``n`` configurations of which ``n_distinct`` need their own margins."""
    w = settings.n_workers
    startup = DASK_STARTUP_S if settings.scheduler == "local" else 0.0
    return RunEstimate(int(n), float(n) * bytes_per_row, startup + float(n_distinct) * seconds_per_distinct / w, w,
                       noun)


def check_request(est: RunEstimate, settings: RunSettings, what: str = "run") -> None:
    """Refuse (:class:`RequestRefused`, one line with the estimate) before any work.

    Refused when the output alone would not fit on the disk of ``out_dir`` (always), or when the
    estimated time exceeds ``settings.time_limit_s`` without ``settings.yes``.
    """
    where = Path(settings.out_dir) if settings.out_dir is not None else Path.cwd()
    probe = where
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    free = shutil.disk_usage(probe).free
    if est.output_bytes > free:
        raise RequestRefused(f"refused: {est.describe()}; the output would not fit on the disk of {probe} "
                             f"({_fmt_bytes(free)} free)")
    if est.seconds > settings.time_limit_s and not settings.yes:
        raise RequestRefused(f"refused: {est.describe()}, above the {_fmt_time(settings.time_limit_s)} limit; "
                             f"rerun with --yes to run it anyway, or make the {what} smaller")


# --------------------------------------------------------------------------- chunk files
def chunk_bounds(n: int, size: int) -> List[tuple]:
    return [(i, min(i + size, n)) for i in range(0, n, size)]


def _n_chunks(n: int, size: int) -> int:
    return -(-n // size)


def _bounds(k: int, n: int, size: int) -> tuple:
    return k * size, min((k + 1) * size, n)


def _task_hash(task, n: int, size: int) -> str:
    h = hashlib.sha256(pickle.dumps((task.fingerprint(), n, size)))
    return h.hexdigest()[:20]


def _chunk_path(d: Path, k: int) -> Path:
    return d / f"chunk_{k:06d}.npz"


def _save_chunk(d: Path, k: int, data: Dict[str, np.ndarray]) -> None:
    with atomic_path(_chunk_path(d, k), suffix=".tmp.npz") as tmp:  # np.savez wants its .npz ending
        np.savez(tmp, **data)


def _load_chunk(d: Path, k: int) -> Dict[str, np.ndarray]:
    with np.load(_chunk_path(d, k), allow_pickle=False) as z:
        return {name: z[name] for name in z.files}


#: Bytes of chunk columns a :class:`ChunkStore` keeps after reading them (least recently used
#: dropped first): the multi-pass summaries read small runs from memory, large ones from disk.
CACHE_BYTES = 64 * 1024 * 1024


class ChunkStore:
    """The chunks of a finished run, read back one at a time (on disk) or held (in memory).

    Columns read from disk are kept in a cache of at most :data:`CACHE_BYTES` (LRU), so repeated
    passes over a small run do not re-read the files and memory stays bounded for a large one.
    """

    def __init__(self, n: int, chunk_size: int, directory: Optional[Path] = None,
                 memory: Optional[Dict[int, Dict[str, np.ndarray]]] = None):
        from collections import OrderedDict
        self.n, self.chunk_size, self.directory = n, chunk_size, directory
        self._memory = memory
        self._cache: "OrderedDict[tuple, np.ndarray]" = OrderedDict()
        self._cached_bytes = 0

    def column(self, k: int, key: str) -> np.ndarray:
        """One column of chunk ``k`` (cached)."""
        if self._memory is not None:
            return self._memory[k][key]
        ck = (k, key)
        if ck in self._cache:
            self._cache.move_to_end(ck)
            return self._cache[ck]
        with np.load(_chunk_path(self.directory, k), allow_pickle=False) as z:
            v = z[key]
        self._cache[ck] = v
        self._cached_bytes += v.nbytes
        while self._cached_bytes > CACHE_BYTES and len(self._cache) > 1:
            _, old = self._cache.popitem(last=False)
            self._cached_bytes -= old.nbytes
        return v

    def columns(self, key: str) -> Iterator[np.ndarray]:
        """Column ``key`` of every chunk, in order (a fresh iterator each call)."""
        return (self.column(k, key) for k in range(self.n_chunks))

    @property
    def n_chunks(self) -> int:
        return _n_chunks(self.n, self.chunk_size)

    def bounds(self, k: int) -> tuple:
        return _bounds(k, self.n, self.chunk_size)

    def load(self, k: int) -> Dict[str, np.ndarray]:
        if self._memory is not None:
            return self._memory[k]
        return _load_chunk(self.directory, k)

    def __iter__(self) -> Iterator[Dict[str, np.ndarray]]:
        for k in range(self.n_chunks):
            yield self.load(k)

    def concatenate(self, keys=None) -> Dict[str, np.ndarray]:
        parts = [self.load(k) for k in range(self.n_chunks)]
        keys = keys or (parts[0].keys() if parts else ())
        return {key: np.concatenate([p[key] for p in parts]) for key in keys}


def _prepare_dir(settings: RunSettings, digest: str, n_chunks: int) -> Optional[Path]:
    if settings.out_dir is None:
        return None
    d = Path(settings.out_dir) / "chunks"
    manifest = d / "manifest.json"
    if settings.resume:
        if not manifest.is_file():
            raise ValueError(f"--resume: {d} holds no run to resume (no manifest.json)")
        old = json.loads(manifest.read_text())
        if old.get("hash") != digest:
            raise ValueError(f"--resume: {d} holds chunks of a different run (other parameters or chunk size); "
                             f"use another output directory or drop --resume")
        return d
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    manifest.write_text(json.dumps({"hash": digest, "n_chunks": n_chunks}, indent=2) + "\n")
    return d


def _evaluate(task, bounds):
    return task(*bounds)


# --------------------------------------------------------------------------- progress
class _Progress:
    """tqdm bar over configurations, refreshed by a timer thread every ``interval`` s with an ETA.

    Before the first chunk finishes the ETA is the a-priori estimate minus the elapsed time;
    after, the measured rate of this run.
    """

    def __init__(self, total: int, initial: int, interval: float, prior_s: Optional[float], desc: str = "configs"):
        from tqdm import tqdm
        self.total, self.done0, self.prior_s = total, initial, prior_s
        self.t0 = time.monotonic()
        self.bar = tqdm(total=total, initial=initial, unit="cfg", desc=desc, mininterval=0.0,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]")
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.refreshes: List[tuple] = []
        self._tick()
        self._thread = threading.Thread(target=self._run, args=(interval,), daemon=True)
        self._thread.start()

    def eta(self) -> Optional[float]:
        elapsed = time.monotonic() - self.t0
        done = self.bar.n - self.done0
        left = self.total - self.bar.n
        if done > 0:
            return elapsed / done * left
        if self.prior_s is not None and elapsed <= self.prior_s:
            return self.prior_s - elapsed
        return None

    def _tick(self) -> None:
        with self._lock:
            eta = self.eta()
            late = self.prior_s is not None and eta is None
            text = ("ETA ? (past the a-priori estimate, no chunk finished yet)" if late else
                    "ETA ?" if eta is None else f"ETA {_fmt_time(eta)}")
            self.bar.set_postfix_str(text, refresh=False)
            self.bar.refresh()
            self.refreshes.append((time.monotonic(), self.bar.n, eta))

    def _run(self, interval: float) -> None:
        while not self._stop.wait(interval):
            self._tick()

    @contextlib.contextmanager
    def paused(self):
        """No refresh inside (the timer thread waits for the lock): a fork made inside copies no
        half-written stderr buffer or held tqdm lock into the child."""
        with self._lock:
            yield

    def update(self, k: int) -> None:
        with self._lock:
            self.bar.update(k)
        self._tick()

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.bar.close()


# --------------------------------------------------------------------------- running
def stream_chunks(task: Callable, n: int, settings: RunSettings, prior_s: Optional[float] = None,
                  check: Optional[Callable[[], None]] = None) -> ChunkStore:
    """Evaluate ``task(start, stop) -> dict of arrays`` over ``range(n)`` in chunks, to disk.

    ``task`` must be picklable and have a ``fingerprint()`` (for the resume check).  Returns a
    :class:`ChunkStore`; with ``settings.out_dir`` the chunks are on disk and none is kept in
    memory.  ``prior_s``: a-priori time estimate (s) for the first ETA.  ``check``: called before
    the run directory is touched (e.g. one configuration evaluated here, so a study that cannot be
    built fails with its own message, before any manifest is written).
    """
    if check is not None:
        check()
    size = settings.chunk_size
    n_chunks = _n_chunks(n, size)
    digest = _task_hash(task, n, size)
    d = _prepare_dir(settings, digest, n_chunks)
    memory: Optional[Dict[int, Dict[str, np.ndarray]]] = None if d is not None else {}
    finished = set()
    if d is not None and settings.resume:
        finished = {k for k in range(n_chunks) if _chunk_path(d, k).is_file()}
        log.info("resuming: %d of %d chunks already done", len(finished), n_chunks)
    todo = [k for k in range(n_chunks) if k not in finished]
    done_rows = sum(_bounds(k, n, size)[1] - _bounds(k, n, size)[0] for k in finished)
    bar = _Progress(n, done_rows, settings.progress_interval, prior_s) if settings.progress else None

    side_job = settings.while_running if settings.scheduler != "serial" else None

    def done(k, data):
        nonlocal side_job
        if d is not None:
            _save_chunk(d, k, data)
        else:
            memory[k] = data
        finished.add(k)
        if side_job is not None:
            threading.Thread(target=_side_job, args=(side_job,), name="pilotfmu-while-running", daemon=True).start()
            side_job = None
        if bar is not None:
            lo, hi = _bounds(k, n, size)
            bar.update(hi - lo)

    try:
        if settings.scheduler == "serial" or not todo:
            with one_blas_thread():
                for k in todo:
                    done(k, _evaluate(task, _bounds(k, n, size)))
        else:
            _run_dask(task, n, size, todo, settings, done, bar.paused if bar is not None else contextlib.nullcontext)
    except KeyboardInterrupt:
        raise RunInterrupted(len(finished), n_chunks, d is not None) from None
    except BaseException:
        if d is not None and not finished:  # nothing to resume: leave no stray manifest behind
            shutil.rmtree(d, ignore_errors=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    return ChunkStore(n, size, d, memory)


def _side_job(job: Callable[[], None]) -> None:
    try:
        job()
    except Exception:  # noqa: BLE001 - a convenience (e.g. preloading plots) must not end the run
        log.debug("while_running job %r failed", job, exc_info=True)


def run_chunks(task: Callable, n: int, settings: RunSettings, prior_s: Optional[float] = None,
               check: Optional[Callable[[], None]] = None) -> Dict[str, np.ndarray]:
    """:func:`stream_chunks`, concatenated in order into arrays (for runs that fit in memory)."""
    return stream_chunks(task, n, settings, prior_s, check).concatenate()


@contextlib.contextmanager
def _quiet_distributed():
    """Dask's own loggers: silent unless ``pilotfmu -v`` (a failing task is re-raised here, once)."""
    names = ("distributed", "distributed.worker", "distributed.scheduler", "distributed.nanny",
             "distributed.client", "distributed.core", "tornado")
    verbose = logging.getLogger().isEnabledFor(logging.DEBUG)
    old = {nm: logging.getLogger(nm).level for nm in names}
    if not verbose:
        for nm in names:
            logging.getLogger(nm).setLevel(logging.CRITICAL)
    try:
        yield verbose
    finally:
        for nm, lv in old.items():
            logging.getLogger(nm).setLevel(lv)


def _worker_init():  # pragma: no cover - runs in the worker processes
    """Worker processes ignore SIGINT (Ctrl-C reaches the whole process group, the client handles it)
    and use one BLAS thread (:func:`local_start_method`)."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(ImportError):
        from threadpoolctl import threadpool_limits
        threadpool_limits(limits=1)


def local_start_method() -> str:
    """How a local cluster starts its worker processes: ``"fork"`` on Linux (with threadpoolctl), else
    ``"spawn"`` (Dask's default).

    Forked workers start with this process's modules imported and its caches filled (the task's
    ``warm_up``, e.g. the reference subject and the vehicle's Pade form), instead of importing numpy,
    scipy and the models again: about 2.5 s of CPU per worker, a sixth of a 1000-pilot population on
    2 cores.  A forked worker inherits this process's BLAS thread pools (spawned ones get one thread
    from Dask's ``pre-spawn-environ``), so :func:`_worker_init` limits them to one thread
    (threadpoolctl): each worker is one core's worth of work already.
    """
    import importlib.util
    import multiprocessing
    import sys
    fork = sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()
    return "fork" if fork and importlib.util.find_spec("threadpoolctl") is not None else "spawn"


@contextlib.contextmanager
def one_blas_thread():
    """BLAS limited to one thread inside (threadpoolctl, when installed): the serial scheduler and
    the workers evaluate many small matrices (a 146 x 146 ``eig`` of the upper-body ROM: 7 ms on one
    thread, about 30 ms of CPU with two on a busy 2-core machine)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:   # pragma: no cover - threadpoolctl is a dependency
        yield
        return
    with threadpool_limits(limits=1):
        yield


def _local_cluster(settings: RunSettings, task, verbose: bool, paused=contextlib.nullcontext):
    import warnings

    import dask
    from dask.distributed import LocalCluster
    method = local_start_method() if settings.processes else "spawn"
    if method == "fork" and callable(getattr(task, "warm_up", None)):
        task.warm_up()
    # No dashboard here, so the workers' statistical profiler (a stack sample every 10 ms) and the 0.5 s
    # system monitor only cost CPU: about 1 s of a 1000-pilot population's 22 s (issue 27).  The memory
    # manager keeps its own monitor (distributed.worker.memory.monitor-interval).
    quiet_workers = {"distributed.worker.multiprocessing-method": method, "distributed.worker.profile.enabled": False,
                     "distributed.admin.system-monitor.interval": "5s"}
    with dask.config.set(quiet_workers), warnings.catch_warnings(), paused():
        # Python >= 3.12 warns on fork() in a process with threads: the workers are Dask workers that
        # use none of the client's threads, and the progress bar's timer is paused (no stderr write or
        # tqdm lock is caught half-way in the copy).
        warnings.filterwarnings("ignore", message=".*fork.*", category=DeprecationWarning)
        return LocalCluster(n_workers=settings.n_workers, threads_per_worker=1, processes=settings.processes,
                            dashboard_address=None, silence_logs=logging.WARNING if verbose else logging.CRITICAL)


def _run_dask(task, n, size, todo, settings: RunSettings, done, paused=contextlib.nullcontext) -> None:
    from dask.distributed import Client, wait
    with _quiet_distributed() as verbose:
        cluster = None
        if settings.scheduler == "local":
            cluster = _local_cluster(settings, task, verbose, paused)
            client = Client(cluster)
            if settings.processes:
                with contextlib.suppress(Exception):
                    client.run(_worker_init)
        else:
            try:
                client = Client(settings.scheduler, timeout="10s")
            except OSError as exc:
                raise ValueError(f"cannot reach the Dask scheduler at '{settings.scheduler}': {exc}") from None
        try:
            remote = client.scatter(task, broadcast=True)
            window = max(2, 2 * settings.n_workers)
            pending = iter(todo)
            running = {}
            for k in pending:
                running[client.submit(_evaluate, remote, _bounds(k, n, size), pure=False)] = k
                if len(running) >= window:
                    break
            while running:
                finished, _ = wait(list(running), return_when="FIRST_COMPLETED")
                for fut in finished:
                    k = running.pop(fut)
                    data = fut.result()
                    fut.release()
                    done(k, data)
                    nxt = next(pending, None)
                    if nxt is not None:
                        running[client.submit(_evaluate, remote, _bounds(nxt, n, size), pure=False)] = nxt
        finally:
            with contextlib.suppress(Exception):
                client.close()
            if cluster is not None:
                with contextlib.suppress(Exception):
                    cluster.close()
