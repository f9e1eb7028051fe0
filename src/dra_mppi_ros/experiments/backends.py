"""Backends that run a campaign's tasks, and the one driver loop over them.

A *task* is a plain, picklable value (a run's dict, a bag's path); a *work* object says how to execute one:

- ``work.run(task)``: here, in a pool worker, or on a worker that sees the driver's files (``--shared-out``);
- ``work.prepare(task)`` on the driver, ``work.run_remote(payload)`` on a worker that shares no file system with
  it, ``work.receive(task, result)`` back on the driver (writes what came back, e.g. the bag, under ``--out``);
- ``work.failed(task, error, traceback)``: the result of a task whose worker died or whose result was lost;
- ``work.is_failure(result)``: whether the attempt is worth a retry.

Files travel as :class:`FileData` (in one piece, or in :data:`CHUNK_BYTES` chunks through Ray's object store).

A *backend* has ``start()``, ``slots()`` (tasks it runs at once), ``submit(key, work, task)``,
``next_completion()`` (blocks; a :class:`Completion`), ``outstanding()``, ``running()``, ``cancel()`` (drops every
outstanding task and stops what runs them) and ``close()``:

- :class:`LocalBackend`: ``jobs`` spawned processes (a ``multiprocessing`` pool, SIGINT ignored in the
  workers), or this process for ``jobs == 1``; the default;
- :class:`RayBackend`: one Ray task (1 CPU) per task on a cluster (``--address``) or on a local Ray instance
  started with ``jobs`` CPUs; ``ray`` is imported only here, so the package works without it.

:func:`drive` submits tasks (at most twice the backend's slots at a time), retries a failed attempt once and
yields each task's final result as it completes; :func:`dra_mppi_ros.experiments.runner.run_tasks` (runs) and
:func:`dra_mppi_ros.experiments.scoring.score_bags_on` (scoring) are built on it.
"""

from __future__ import annotations

import argparse
import collections
import logging
import multiprocessing
import os
import queue
import signal
import socket
import threading
import time
import traceback
from typing import Any, Callable, Deque, Dict, Iterator, List, NamedTuple, Optional, Sequence, Tuple

from dra_mppi_ros.configuration import ConfigError

BACKENDS = ("local", "ray")
#: Further attempts of a task whose attempt failed (it raised, or its worker died) before it counts as failed.
RETRIES = 1
#: Files larger than this travel through Ray's object store in chunks of this size.
CHUNK_BYTES = 50 * 1024 * 1024
#: The pinned Ray of requirements.txt (the message when ``ray`` cannot be imported).
RAY_REQUIREMENT = "ray==2.61.0"
#: Read by torch and the BLAS libraries when they are imported in a worker.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")

_POLL_SECONDS = 0.5  # longest wait between checks for Ctrl-C while waiting for a completion
_SLOTS_REFRESH_SECONDS = 10.0  # how often a Ray cluster's CPUs are counted again (nodes may join)


class BackendError(Exception):
    """A backend that cannot be used (Ray not installed, no cluster at the address); the message says why."""


class Completion(NamedTuple):
    """One finished attempt: ``result``, or ``error`` (``"Type: message"``) with its ``traceback``."""

    key: Any
    result: Any
    error: Optional[str] = None
    traceback: Optional[str] = None


def error_completion(key: Any, exc: BaseException) -> Completion:
    lines = str(exc).strip().splitlines()
    error = "%s: %s" % (type(exc).__name__, lines[0] if lines else "")
    return Completion(key, None, error, "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))


def init_worker() -> None:
    """One torch thread per worker process (each run and each bag's scoring is single-threaded)."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency of the planner and the scorer
        return
    torch.set_num_threads(1)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # already set in this process
        pass


# ---- files on their way between the driver and a worker ------------------------------------------------------

class FileData:
    """The bytes of one file, moving between the driver and a worker that share no file system: in one piece,
    or (when split) as object-store references of at most ``chunk_bytes`` each, fetched one at a time by
    :meth:`write`."""

    def __init__(self, data: bytes = b"", chunks: Optional[List[Any]] = None, size: Optional[int] = None) -> None:
        self.data = data
        self.chunks = chunks
        self.size = len(data) if size is None else int(size)

    @classmethod
    def read(cls, path: str) -> FileData:
        with open(path, "rb") as stream:
            return cls(stream.read())

    def split(self, chunk_bytes: int, put: Callable[[bytes], Any]) -> FileData:
        """This file as chunks stored with ``put`` (``ray.put``) when larger than ``chunk_bytes``, else itself."""
        if self.chunks is not None or self.size <= chunk_bytes:
            return self
        view = memoryview(self.data)
        chunks = [put(bytes(view[start:start + chunk_bytes])) for start in range(0, self.size, chunk_bytes)]
        return FileData(chunks=chunks, size=self.size)

    def pieces(self) -> Iterator[bytes]:
        if self.chunks is None:
            yield self.data
            return
        import ray

        for chunk in self.chunks:
            yield ray.get(chunk)

    def write(self, path: str) -> None:
        """Write the bytes to ``path``, flushed and fsync'ed; OSError when fewer arrived than were sent."""
        written = 0
        with open(path, "wb") as stream:
            for piece in self.pieces():
                stream.write(piece)
                written += len(piece)
            stream.flush()
            os.fsync(stream.fileno())
        if written != self.size:
            raise OSError("%s: %d of %d bytes arrived" % (path, written, self.size))


def for_transport(value: Any, chunk_bytes: int, put: Callable[[bytes], Any]) -> Any:
    """``value`` with every :class:`FileData` in it (in dicts, lists, tuples) split for the object store."""
    if isinstance(value, FileData):
        return value.split(chunk_bytes, put)
    if isinstance(value, dict):
        return {k: for_transport(v, chunk_bytes, put) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(for_transport(v, chunk_bytes, put) for v in value)
    return value


# ---- the driver loop -----------------------------------------------------------------------------------------

def drive(backend, work, tasks: Sequence[Any], retries: int = RETRIES,
          on_retry: Optional[Callable[[int, Any, int], None]] = None) -> Iterator[Tuple[int, Any]]:
    """Run ``tasks`` on ``backend``; yield ``(index, result)`` as each task's last attempt completes.

    An attempt fails when the backend reports an error (the task's worker died, its result could not be
    received) or ``work.is_failure(result)``; a failed attempt is reported to ``on_retry(index, result,
    attempt)`` and the task is submitted again, ahead of the tasks not tried yet, up to ``retries`` more times.
    The last attempt's result is yielded as it is (``work.failed(...)`` for an error). At most twice the
    backend's slots are outstanding at a time, so cancelling is quick and memory stays bounded."""
    backend.start()
    attempts = [0] * len(tasks)
    todo: Deque[int] = collections.deque(range(len(tasks)))
    in_flight = 0
    while todo or in_flight:
        window = 2 * max(1, backend.slots())
        while todo and in_flight < window:
            index = todo.popleft()
            attempts[index] += 1
            backend.submit(index, work, tasks[index])
            in_flight += 1
        done = backend.next_completion()
        in_flight -= 1
        index = done.key
        if done.error is None:
            result = done.result
        else:
            result = work.failed(tasks[index], done.error, done.traceback)
        if (done.error is not None or work.is_failure(result)) and attempts[index] <= retries:
            if on_retry is not None:
                on_retry(index, result, attempts[index])
            todo.appendleft(index)
            continue
        yield index, result


# ---- local process pool ----------------------------------------------------------------------------------------

def _init_pool_worker() -> None:
    # Ctrl-C in a terminal signals the whole process group: the driver alone handles it (by terminating the
    # pool), so workers never print KeyboardInterrupt tracebacks.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    init_worker()


def _start_pool(jobs: int):
    """A ``spawn`` pool of ``jobs`` workers that ignore SIGINT from their first instruction: SIGINT is ignored
    while they are started (an ignored signal stays ignored across exec, and Python then installs no
    KeyboardInterrupt handler), and again in the initializer (for workers the pool starts later)."""
    context = multiprocessing.get_context("spawn")
    with _sigint_ignored():
        return context.Pool(jobs, initializer=_init_pool_worker)


class _sigint_ignored:
    """SIGINT ignored inside the block (in the main thread; elsewhere signals cannot be changed)."""

    def __enter__(self) -> None:
        self.previous = None
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, signal.SIG_IGN)

    def __exit__(self, *exc) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


def _pool_execute(work, task):
    return work.run(task)


class LocalBackend:
    """``jobs`` spawned processes with one torch thread each (``jobs == 1``: this process, one task at a time,
    so a test's monkeypatching reaches the task)."""

    name = "local"

    def __init__(self, jobs: int = 1) -> None:
        self.jobs = max(1, int(jobs))
        self._pool = None
        self._started = False
        self._done: queue.Queue = queue.Queue()
        self._waiting: Deque[Tuple[Any, Any, Any]] = collections.deque()
        self._outstanding = 0

    def start(self) -> None:
        if self._started:
            return
        if self.jobs == 1:
            init_worker()
        else:
            for var in THREAD_VARIABLES:  # read by torch / BLAS at import in the spawned workers
                os.environ[var] = "1"
            self._pool = _start_pool(self.jobs)
        self._started = True

    def slots(self) -> int:
        return self.jobs

    def outstanding(self) -> int:
        return self._outstanding

    def running(self) -> int:
        return min(self._outstanding, self.jobs)

    def submit(self, key: Any, work, task: Any) -> None:
        self.start()
        self._outstanding += 1
        if self._pool is None:
            self._waiting.append((key, work, task))
            return
        done = self._done
        self._pool.apply_async(_pool_execute, (work, task),
                               callback=lambda result: done.put(Completion(key, result)),
                               error_callback=lambda exc: done.put(error_completion(key, exc)))

    def next_completion(self) -> Completion:
        if self._outstanding <= 0:
            raise RuntimeError("next_completion: no task outstanding")
        if self._pool is None:
            key, work, task = self._waiting.popleft()
            try:
                completion = Completion(key, work.run(task))
            except Exception as exc:  # noqa: BLE001 - reported like a worker's error
                completion = error_completion(key, exc)
        else:
            while True:
                try:
                    completion = self._done.get(timeout=_POLL_SECONDS)
                    break
                except queue.Empty:
                    continue
        self._outstanding -= 1
        return completion

    def cancel(self) -> None:
        self._waiting.clear()
        self._outstanding = 0
        self._done = queue.Queue()
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None
            self._started = False

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool.join()
            self._pool = None
        self._started = False

    def __enter__(self) -> LocalBackend:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---- Ray -----------------------------------------------------------------------------------------------------

def _ray_execute(work, mode: str, payload: Any, chunk_bytes: int) -> Any:
    """One task on a Ray worker: ``work.run`` (``shared``: the driver's paths are valid here) or
    ``work.run_remote``, its files split for the object store."""
    import ray

    init_worker()
    result = work.run(payload) if mode == "shared" else work.run_remote(payload)
    return for_transport(result, chunk_bytes, ray.put)


def _package_on_pythonpath() -> None:
    """Workers of a local Ray instance inherit this environment: make them find this copy of the package (a
    checkout run without catkin has it on ``sys.path`` only)."""
    import dra_mppi_ros

    root = os.path.dirname(os.path.dirname(os.path.abspath(dra_mppi_ros.__file__)))
    entries = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    if root not in entries:
        os.environ["PYTHONPATH"] = os.pathsep.join([root] + entries)


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """A ``HOST:PORT`` head that accepts no connection fails here at once, rather than in Ray's retries (which go
    on for many minutes). Checked at the address Ray will use: it replaces 127.0.0.1 and localhost by this
    machine's address, unless Ray runs as local-only."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise BackendError("--address: %r is not 'auto', HOST:PORT or ray://HOST:PORT" % address)
    target = address
    try:
        from ray._private.services import canonicalize_bootstrap_address

        target = canonicalize_bootstrap_address(address) or address
    except Exception:  # noqa: BLE001 - another Ray version: check the address as given
        pass
    host, _, port = target.rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except (OSError, ValueError) as exc:
        raise BackendError("--address %s: no Ray head answers at %s (%s); start one there with "
                           "'ray start --head --port %s'" % (address, target, exc, port)) from None


class RayBackend:
    """One Ray task (``num_cpus=1``) per task, on the cluster at ``address`` (``auto``, ``HOST:PORT``,
    ``ray://HOST:PORT``) or, with no address, on a local Ray instance of ``jobs`` CPUs (bound to 127.0.0.1,
    stopped by :meth:`close`). Without ``shared_out`` the workers share no file system with the driver: files
    travel as :class:`FileData` (``chunk_bytes`` chunks through the object store when larger). A process
    already connected to Ray (``ray.is_initialized()``) is used as it is and left connected. Ray's own task
    retries are off: :func:`drive` retries."""

    name = "ray"

    def __init__(self, address: Optional[str] = None, jobs: int = 1, shared_out: bool = False,
                 chunk_bytes: int = CHUNK_BYTES) -> None:
        self.address = address
        self.jobs = max(1, int(jobs))
        self.shared_out = shared_out
        self.chunk_bytes = max(1, int(chunk_bytes))
        self._ray = None
        self._remote = None
        self._owns_connection = False
        self._pending: Dict[Any, Tuple[Any, Any, Any, str]] = {}
        self._slots = 1
        self._slots_counted = 0.0

    def describe(self) -> str:
        where = self.address or "a local Ray instance"
        return "Ray (%s, %d CPUs)" % (where, self.slots()) if self._ray is not None else "Ray (%s)" % where

    def start(self) -> None:
        if self._ray is not None:
            return
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # a campaign reports nothing to anyone
        if self.address is None:
            # A local instance is this machine's alone: Ray then binds every process to 127.0.0.1 (read when ray
            # is imported; Ray's name for "local Ray only" mentions the systems where that is the default).
            os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        try:
            import ray
        except ImportError as exc:
            raise BackendError("--backend ray: cannot import ray (%s); install it: pip install %s"
                               % (exc, RAY_REQUIREMENT)) from None
        if not ray.is_initialized():
            self._connect(ray)
            self._owns_connection = True
        self._ray = ray
        self._remote = ray.remote(_ray_execute).options(num_cpus=1, max_retries=0)
        self._count_slots(force=True)

    def _connect(self, ray) -> None:
        quiet = dict(logging_level=logging.WARNING, log_to_driver=False)
        address = self.address
        try:
            if address is None:
                for var in THREAD_VARIABLES:  # inherited by the instance's workers
                    os.environ[var] = "1"
                _package_on_pythonpath()
                ray.init(address="local", num_cpus=self.jobs, include_dashboard=False, **quiet)
            elif address.startswith("ray://"):
                ray.init(address=address)
            else:
                if address != "auto":
                    _check_reachable(address)
                ray.init(address=address, **quiet)
        except BackendError:
            raise
        except Exception as exc:  # noqa: BLE001 - Ray raises ConnectionError, RuntimeError, ValueError, ...
            lines = str(exc).strip().splitlines()
            raise BackendError("--backend ray: cannot %s: %s: %s" % (
                "start a local Ray instance" if address is None else "connect to %s" % address,
                type(exc).__name__, lines[0] if lines else "")) from None

    def _count_slots(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._slots_counted < _SLOTS_REFRESH_SECONDS:
            return
        self._slots_counted = now
        try:
            self._slots = max(1, int(self._ray.cluster_resources().get("CPU", 1)))
        except Exception:  # noqa: BLE001 - keep the last count while the cluster does not answer
            pass

    def slots(self) -> int:
        return self._slots

    def outstanding(self) -> int:
        return len(self._pending)

    def running(self) -> int:
        return min(len(self._pending), self._slots)

    def submit(self, key: Any, work, task: Any) -> None:
        self.start()
        if self.shared_out:
            mode, payload = "shared", task
        else:
            mode, payload = "remote", for_transport(work.prepare(task), self.chunk_bytes, self._ray.put)
        ref = self._remote.remote(work, mode, payload, self.chunk_bytes)
        self._pending[ref] = (key, work, task, mode)

    def next_completion(self) -> Completion:
        if not self._pending:
            raise RuntimeError("next_completion: no task outstanding")
        while True:
            ready, _ = self._ray.wait(list(self._pending), num_returns=1, timeout=_POLL_SECONDS)
            if ready:
                break
        ref = ready[0]
        key, work, task, mode = self._pending.pop(ref)
        try:
            result = self._ray.get(ref)
            if mode == "remote":
                result = work.receive(task, result)
            completion = Completion(key, result)
        except Exception as exc:  # noqa: BLE001 - the worker died, the task raised, the bag could not be written
            completion = error_completion(key, exc)
        self._count_slots()
        return completion

    def cancel(self) -> None:
        """Cancel every outstanding task (``ray.cancel(force=True)``: a running one's worker is killed)."""
        if self._ray is not None:
            for ref in list(self._pending):
                try:
                    self._ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001 - finished meanwhile, or the cluster is gone
                    pass
        self._pending.clear()

    def close(self) -> None:
        """Disconnect (a local instance is stopped); a connection that was there before is left open."""
        self._pending.clear()
        if self._ray is not None and self._owns_connection:
            self._ray.shutdown()
        self._ray = None
        self._owns_connection = False

    def __enter__(self) -> RayBackend:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---- command line ----------------------------------------------------------------------------------------------

def add_backend_arguments(parser: argparse.ArgumentParser, shared_out: bool = True) -> None:
    """``--backend``, ``--address`` (and ``--shared-out``) on a campaign's command line."""
    group = parser.add_argument_group("where the tasks run")
    group.add_argument("--backend", choices=BACKENDS, default="local",
                       help="local: processes on this machine (default); ray: one Ray task per task, on a Ray "
                            "cluster (pip install %s)" % RAY_REQUIREMENT)
    group.add_argument("--address", default=None, metavar="ADDR",
                       help="with --backend ray: the cluster ('auto', HOST:PORT of a head started with 'ray "
                            "start --head', or ray://HOST:10001); default: a local Ray instance with --jobs CPUs")
    if shared_out:
        group.add_argument("--shared-out", action="store_true",
                           help="with --backend ray: the workers see --out at the same path (a shared file "
                                "system) and write there; default: each bag comes back to this process, which "
                                "writes it under --out")


def backend_from_args(args: argparse.Namespace, jobs: int) -> Optional[RayBackend]:
    """The backend the parsed options ask for (not started); None for the local pool. ConfigError for options
    that need ``--backend ray``."""
    shared = bool(getattr(args, "shared_out", False))
    if args.backend == "local":
        for option, given in (("--address", args.address is not None), ("--shared-out", shared)):
            if given:
                raise ConfigError("%s: only with --backend ray" % option)
        return None
    return RayBackend(address=args.address, jobs=jobs, shared_out=shared)
