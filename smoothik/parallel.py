"""Run many independent items on worker processes or on Ray, and survive a worker's death.

Three pools share one small interface (:class:`Pool`): :class:`SerialPool` (in this process),
:class:`ProcessPool` (local worker processes, the default) and :class:`RayPool` (a local Ray
cluster on the loopback interface, or an existing cluster by address; extra ``ray``).  Every
pool has ``size`` slots; a slot runs one item at a time and keeps its worker process (and what
that process cached, e.g. the robots it loaded) from one item to the next.

:func:`dispatch` feeds items to the slots.  When a worker dies (killed, out of memory, a crash
in a C extension), the pool reports the loss, replaces the worker and the item is run again,
so no item is lost; an item whose worker dies ``max_attempts`` times in a row is given up
(:class:`~smoothik.errors.WorkerLost`).  Items must be deterministic functions of their
arguments for the result to be independent of the pool: the sweep (:mod:`smoothik.sweep`) and
the batch API (:mod:`smoothik.batch`) are.

Ray is started with ``include_dashboard=False``, usage statistics off and every address on
127.0.0.1 (checked after start-up); the pool shuts down the cluster it started when closed.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
import socket
import sys
import time
from collections import Counter, deque
from collections.abc import Callable, Hashable, Iterable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Protocol, TextIO

from smoothik.errors import InvalidInput, MissingExtra, RayError, UnknownName, WorkerLost

#: Backends of :func:`make_pool`.
BACKENDS = ("serial", "process", "ray")
#: Times an item is tried before its worker's deaths are taken as the item's fault.
DEFAULT_MAX_ATTEMPTS = 3


#: Thread pools of the numerical libraries in a worker: one thread each, since a pool runs one
#: worker per core (BLAS threads of two workers on two cores only contend, and OpenBLAS's
#: spin-wait burns the other worker's time).  Set in the environment the workers start with.
WORKER_THREADS_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                      "MKL_NUM_THREADS": "1"}


@contextlib.contextmanager
def _worker_environment() -> Iterator[None]:
    """``os.environ`` with :data:`WORKER_THREADS_ENV` while workers are started (they copy
    it), restored afterwards (this process's libraries are loaded already: unaffected)."""
    saved = {k: os.environ.get(k) for k in WORKER_THREADS_ENV}
    os.environ.update(WORKER_THREADS_ENV)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _worker_ready() -> int:
    """Runs once in every new worker: imports the solver stack so that the first item does not
    pay for it, and returns the worker's process id."""
    import smoothik.check  # noqa: F401  (pinocchio, coal, proxsuite, the scenes)

    return os.getpid()


@dataclass(frozen=True)
class WorkerLoss:
    """A worker that died while it held an item (the item is rerun elsewhere).

    Attributes:
        backend: ``"process"`` or ``"ray"``.
        slot: the pool slot whose worker died (it is replaced).
        pid: the dead worker's process id (0 when unknown).
        item: the key of the item it was running.
        attempt: how many times that item has now been lost.
        reason: what the backend said.
    """

    backend: str
    slot: int
    pid: int
    item: Hashable
    attempt: int
    reason: str

    def describe(self) -> str:
        return (f"{self.backend} worker {self.slot} (pid {self.pid}) died while running "
                f"{self.item!r} (loss {self.attempt} of this item): {self.reason}; rerunning it")


class Pool(Protocol):
    """What :func:`dispatch` needs from a pool."""

    kind: str
    size: int

    def submit(self, slot: int, fn: Callable[[Any], Any], arg: Any) -> Any:
        """Start ``fn(arg)`` on ``slot``'s worker; returns a handle."""

    def wait(self, handles: Sequence[Any]) -> list[tuple[Any, bool, Any]]:
        """Block until at least one handle is done; ``(handle, lost, value)`` for each done
        one: ``lost`` True when its worker died (``value`` is then the reason)."""

    def restart(self, slot: int) -> None:
        """Replace the worker of ``slot`` (after it died)."""

    def pids(self) -> list[int]:
        """The process id of every slot's current worker."""

    def call_each(self, fn: Callable[[], Any]) -> list[Any]:
        """Run ``fn()`` once on every slot's worker (e.g. to read its caches); in slot order."""

    def close(self) -> None:
        """Stop the workers (and a Ray cluster the pool started)."""


class _PoolBase:
    kind = "base"
    size = 0

    def close(self) -> None:  # pragma: no cover - overridden
        pass

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _done_future(fn: Callable[[Any], Any], arg: Any) -> cf.Future[Any]:
    future: cf.Future[Any] = cf.Future()
    try:
        future.set_result(fn(arg))
    except BaseException as exc:  # noqa: BLE001 - handed to the caller through the future
        future.set_exception(exc)
    return future


class SerialPool(_PoolBase):
    """One slot, in this process: ``submit`` runs the item at once."""

    kind = "serial"
    size = 1

    def submit(self, slot: int, fn: Callable[[Any], Any], arg: Any) -> cf.Future[Any]:
        return _done_future(fn, arg)

    def wait(self, handles: Sequence[Any]) -> list[tuple[Any, bool, Any]]:
        return [(h, False, h.result()) for h in handles]

    def restart(self, slot: int) -> None:
        pass

    def pids(self) -> list[int]:
        return [os.getpid()]

    def call_each(self, fn: Callable[[], Any]) -> list[Any]:
        return [fn()]


def _call(fn: Callable[[], Any]) -> Any:
    return fn()


class ProcessPool(_PoolBase):
    """``workers`` local worker processes (``spawn``: fresh interpreters, no state inherited
    from the parent), one single-worker executor per slot so that a death breaks only its own
    slot and is attributed to the one item that slot was running.

    Args:
        workers: number of processes (default: the machine's CPU count).
    """

    kind = "process"

    def __init__(self, workers: int | None = None) -> None:
        self.size = _workers(workers, os.cpu_count() or 1)
        self._context = multiprocessing.get_context("spawn")
        self._executors: list[cf.ProcessPoolExecutor] = []
        self._pids: list[int] = []
        try:
            self._executors = [self._executor() for _ in range(self.size)]
            # Start every worker at once (each imports the solver stack, about a second); the
            # first submit spawns an executor's process.
            with _worker_environment():
                ready = [ex.submit(_worker_ready) for ex in self._executors]
            self._pids = [f.result() for f in ready]
        except BaseException:
            self.close()
            raise

    def _executor(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(max_workers=1, mp_context=self._context)

    def submit(self, slot: int, fn: Callable[[Any], Any], arg: Any) -> cf.Future[Any]:
        try:
            return self._executors[slot].submit(fn, arg)
        except BrokenProcessPool as exc:  # the worker died while idle: same as a loss
            future: cf.Future[Any] = cf.Future()
            future.set_exception(exc)
            return future

    def wait(self, handles: Sequence[Any]) -> list[tuple[Any, bool, Any]]:
        done, _ = cf.wait(handles, return_when=cf.FIRST_COMPLETED)
        out = []
        for future in done:
            exc = future.exception()
            if isinstance(exc, BrokenProcessPool):
                out.append((future, True, f"{type(exc).__name__}: {exc}"))
            elif exc is not None:
                raise exc
            else:
                out.append((future, False, future.result()))
        return out

    def restart(self, slot: int) -> None:
        self._executors[slot].shutdown(wait=False, cancel_futures=True)
        self._executors[slot] = self._executor()
        with _worker_environment():
            ready = self._executors[slot].submit(_worker_ready)
        self._pids[slot] = ready.result()

    def pids(self) -> list[int]:
        return list(self._pids)

    def call_each(self, fn: Callable[[], Any]) -> list[Any]:
        futures = [ex.submit(_call, fn) for ex in self._executors]
        return [f.result() for f in futures]

    def close(self) -> None:
        for ex in self._executors:
            ex.shutdown(wait=True, cancel_futures=True)
        self._executors = []


_RAY_ACTOR: Any = None


def _ray_actor_class(ray: Any) -> Any:
    """The actor of a Ray slot (defined once per process, after ``import ray``)."""
    global _RAY_ACTOR
    if _RAY_ACTOR is None:

        @ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)
        class _SlotActor:
            def ready(self) -> int:
                return _worker_ready()

            def run(self, fn: Callable[[Any], Any], arg: Any) -> Any:
                return fn(arg)

            def call(self, fn: Callable[[], Any]) -> Any:
                return fn()

        _RAY_ACTOR = _SlotActor
    return _RAY_ACTOR


def import_ray() -> Any:
    """Import Ray for a local, loopback-only cluster; :class:`MissingExtra` without it."""
    # Read by Ray at import: no usage statistics sent; with "cluster mode" off Ray takes
    # 127.0.0.1 as the node's address (its default on macOS and Windows), so every server of a
    # local cluster listens on the loopback interface only.
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    try:
        import ray
    except ImportError as exc:
        raise MissingExtra("the Ray backend", "ray", extra="ray") from exc
    # Ray imported earlier (before the variable was set) read it already: set what it read.
    constants = getattr(getattr(ray, "_private", None), "ray_constants", None)
    if constants is not None and getattr(constants, "ENABLE_RAY_CLUSTER", False):
        constants.ENABLE_RAY_CLUSTER = False
    return ray


class RayPool(_PoolBase):
    """``workers`` Ray actors, one per slot, each a worker process with its own caches.

    Args:
        workers: number of actors (default: the cluster's CPUs; a local cluster gets the
            machine's CPU count).
        address: None starts a local cluster (loopback only, no dashboard) and shuts it down
            on :meth:`close`; ``"HOST:PORT"`` or ``"auto"`` connects to an existing one
            (which is left running).  When this process is already connected to Ray
            (``ray.init`` called before), that connection is reused and left open by
            :meth:`close`: with None or ``"auto"`` whatever cluster it is; with
            ``"HOST:PORT"`` only if it is that cluster (host names resolved), else
            :class:`~smoothik.errors.RayError`; any other address (``"ray://..."``) cannot
            be checked against the connection and raises :class:`~smoothik.errors.RayError` too.

    Raises:
        RayError: connected already to another cluster than ``address``; a local cluster
            not on the loopback interface.

    Attributes:
        startup_seconds: wall time of ``ray.init`` plus the actors' start-up [s].
        address: the cluster's address.
    """

    kind = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        ray = import_ray()
        self._ray = ray
        self._owns = False
        self._actors: list[Any] = []
        t0 = time.perf_counter()
        if ray.is_initialized():
            # Reuse the caller's connection (e.g. a test that already started a cluster),
            # but never in place of another cluster the caller named.
            current = str(ray.get_runtime_context().gcs_address)
            if address not in (None, "auto") and not _same_cluster(address, current):
                raise RayError(f"this process is already connected to the Ray cluster at "
                               f"{current!r}, not to {address!r}; call ray.shutdown() first "
                               "to connect elsewhere, or pass address=None (or 'auto') to "
                               "use the cluster it is connected to")
        elif address is None:
            size = _workers(workers, os.cpu_count() or 1)
            with _worker_environment():  # the cluster's processes start with it
                context = ray.init(num_cpus=size, include_dashboard=False,
                                   log_to_driver=False, configure_logging=False)
            self._owns = True
            node_ip = str(context.address_info.get("node_ip_address", ""))
            if not node_ip.startswith("127."):
                self.close()
                raise RayError(f"the local Ray cluster is on {node_ip!r}, not on the loopback "
                               "interface; it was shut down")
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
        self.address = str(ray.get_runtime_context().gcs_address)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.size = _workers(workers, max(cpus, 1))
        try:
            self._actors = [self._new_actor() for _ in range(self.size)]
            self._pids = ray.get([a.ready.remote() for a in self._actors])
        except BaseException:
            self.close()
            raise
        self.startup_seconds = time.perf_counter() - t0
        self._lost = self._lost_types()

    def _lost_types(self) -> tuple[type[BaseException], ...]:
        exc = self._ray.exceptions
        names = ("RayActorError", "WorkerCrashedError", "ActorDiedError", "ActorUnavailableError",
                 "NodeDiedError", "LocalRayletDiedError", "ObjectLostError")
        return tuple(getattr(exc, n) for n in names if hasattr(exc, n))

    def _new_actor(self) -> Any:
        return _ray_actor_class(self._ray).remote()

    def submit(self, slot: int, fn: Callable[[Any], Any], arg: Any) -> Any:
        return self._actors[slot].run.remote(fn, arg)

    def wait(self, handles: Sequence[Any]) -> list[tuple[Any, bool, Any]]:
        ready, _ = self._ray.wait(list(handles), num_returns=1)
        out = []
        for ref in ready:
            try:
                out.append((ref, False, self._ray.get(ref)))
            except self._lost as exc:
                out.append((ref, True, f"{type(exc).__name__}: {str(exc).splitlines()[0]}"))
        return out

    def restart(self, slot: int) -> None:
        with contextlib.suppress(Exception):  # already dead is the normal case here
            self._ray.kill(self._actors[slot], no_restart=True)
        self._actors[slot] = self._new_actor()
        self._pids[slot] = self._ray.get(self._actors[slot].ready.remote())

    def pids(self) -> list[int]:
        return list(self._pids)

    def call_each(self, fn: Callable[[], Any]) -> list[Any]:
        return list(self._ray.get([a.call.remote(fn) for a in self._actors]))

    def close(self) -> None:
        for actor in self._actors:
            with contextlib.suppress(Exception):  # closing: a dead actor is fine
                self._ray.kill(actor, no_restart=True)
        self._actors = []
        if self._owns:
            self._ray.shutdown()
            self._owns = False


def _host_port(address: str) -> tuple[str, int] | None:
    """``(IP, port)`` of a ``"HOST:PORT"`` address (the host name resolved when it can be),
    None for anything else (``"auto"``, ``"ray://..."``, no port)."""
    if "://" in address:
        return None
    host, sep, port = address.strip().rpartition(":")
    if not sep or not host or not port.isdigit():
        return None
    host = host.strip("[]")
    with contextlib.suppress(OSError):  # unresolvable (or IPv6): compared as written
        host = socket.gethostbyname(host)
    return host, int(port)


def _same_cluster(address: str, current: str) -> bool:
    """Whether ``address`` names the cluster whose GCS is at ``current`` (``"IP:PORT"``)."""
    wanted, have = _host_port(address), _host_port(current)
    return wanted is not None and wanted == have


def _workers(workers: int | None, default: int) -> int:
    if workers is None:
        return default
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInput("workers", workers, "an integer >= 1 (number of worker processes)")
    return workers


def make_pool(backend: str = "process", workers: int | None = None,
              address: str | None = None) -> Any:
    """A pool of ``backend`` (one of :data:`BACKENDS`); ``address`` only for ``"ray"``."""
    if backend not in BACKENDS:
        raise UnknownName("backend", backend, BACKENDS)
    if address is not None and backend != "ray":
        raise InvalidInput("address", address, "None unless backend='ray'")
    if backend == "serial":
        _workers(workers, 1)  # validated, but one slot whatever it says
        return SerialPool()
    if backend == "process":
        return ProcessPool(workers)
    return RayPool(workers, address)


def dispatch(pool: Any, items: Iterable[tuple[Hashable, Any]], fn: Callable[[Any], Any], *,
             on_result: Callable[[Hashable, Any], None],
             on_lost: Callable[[WorkerLoss], None] | None = None,
             on_give_up: Callable[[Hashable, WorkerLost], None] | None = None,
             max_attempts: int = DEFAULT_MAX_ATTEMPTS) -> list[WorkerLoss]:
    """Run ``fn(arg)`` for every ``(key, arg)`` of ``items`` on ``pool``'s slots.

    Each finished item is handed to ``on_result(key, value)`` (in completion order; the keys
    say which item).  A worker that dies is reported to ``on_lost``, replaced, and its item
    requeued first; after ``max_attempts`` losses of the same item, ``on_give_up(key, error)``
    is called for it, or :class:`~smoothik.errors.WorkerLost` raised when there is no
    ``on_give_up``.  An exception raised by ``fn`` itself propagates (the callers' functions
    return their errors as values).

    Returns:
        Every worker loss, in the order they were seen.
    """
    if isinstance(max_attempts, bool) or not isinstance(max_attempts, int) or max_attempts < 1:
        raise InvalidInput("max_attempts", max_attempts, "an integer >= 1")
    pending = deque(items)
    attempts: Counter[Hashable] = Counter()
    running: dict[Any, tuple[int, Hashable, Any]] = {}
    free = deque(range(pool.size))
    losses: list[WorkerLoss] = []

    def fill() -> None:
        while free and pending:
            slot = free.popleft()
            key, arg = pending.popleft()
            running[pool.submit(slot, fn, arg)] = (slot, key, arg)

    fill()
    while running:
        finished: list[tuple[Hashable, Any]] = []
        for handle, lost, value in pool.wait(list(running)):
            slot, key, arg = running.pop(handle)
            if lost:
                attempts[key] += 1
                loss = WorkerLoss(pool.kind, slot, pool.pids()[slot], key, attempts[key],
                                  str(value))
                losses.append(loss)
                if on_lost is not None:
                    on_lost(loss)
                pool.restart(slot)
                if attempts[key] < max_attempts:
                    pending.appendleft((key, arg))
                else:
                    error = WorkerLost(key, attempts[key], str(value))
                    if on_give_up is None:
                        raise error
                    on_give_up(key, error)
            else:
                finished.append((key, value))
            free.append(slot)
        # Refill before reporting: a callback then finds every worker busy with an item.
        fill()
        for key, value in finished:
            on_result(key, value)
    return losses


class ProgressBar:
    """A progress bar over ``total`` items on ``stream`` (stderr by default).

    On a terminal it redraws one line; elsewhere it prints a line every 5 % of the items.

    Args:
        total: number of items.
        label: what is counted (e.g. ``"scenes"``).
        done: items already done (resumed from a file).
    """

    WIDTH = 30

    def __init__(self, total: int, label: str = "items", done: int = 0,
                 stream: TextIO | None = None, title: str = "check") -> None:
        self.total = max(int(total), 0)
        self.label = label
        self.title = title
        self.done = int(done)
        self.start_done = self.done
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self._last_line = -1
        self.draw()

    def advance(self, amount: int = 1) -> None:
        self.done += amount
        self.draw()

    def note(self, message: str) -> None:
        """A message on its own line (the bar is redrawn below it)."""
        if self.tty:
            self.stream.write("\r\x1b[2K")
        print(message, file=self.stream, flush=True)
        self.draw(force=True)

    def line(self) -> str:
        frac = self.done / self.total if self.total else 1.0
        filled = int(round(frac * self.WIDTH))
        elapsed = time.perf_counter() - self.t0
        ran = self.done - self.start_done
        rate = ran / elapsed if elapsed > 0 and ran > 0 else 0.0
        eta = f", ETA {(self.total - self.done) / rate:.0f} s" if rate > 0 else ""
        return (f"{self.title} [{'#' * filled}{'.' * (self.WIDTH - filled)}] "
                f"{self.done}/{self.total} {self.label}, {elapsed:.0f} s"
                + (f", {rate:.2f} {self.label}/s" if rate > 0 else "") + eta)

    def draw(self, force: bool = False) -> None:
        if self.tty:
            self.stream.write("\r\x1b[2K" + self.line())
            self.stream.flush()
            return
        step = max(1, self.total // 20)
        bucket = self.done // step
        if force or bucket != self._last_line or self.done == self.total:
            self._last_line = bucket
            print(self.line(), file=self.stream, flush=True)

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


__all__ = [
    "BACKENDS",
    "DEFAULT_MAX_ATTEMPTS",
    "Pool",
    "ProcessPool",
    "ProgressBar",
    "RayPool",
    "SerialPool",
    "WorkerLoss",
    "dispatch",
    "import_ray",
    "make_pool",
]
