"""Where study tasks run: ``concurrent.futures`` executors for this process, local
worker processes, or Ray.

Every backend is a :class:`concurrent.futures.Executor`: ``submit(fn, *args)`` returns
a :class:`concurrent.futures.Future`, so the runner has one code path
(:func:`concurrent.futures.wait` on the futures, submitting more work as results
arrive) whatever the backend, and any other executor works too. Each backend also
carries ``name`` and ``workers`` for the results document.

- ``serial``: :class:`SerialExecutor` runs each call at ``submit`` in this process
  (tests, debugging, profiling).
- ``local`` (the default): :class:`LocalExecutor`, a ``ProcessPoolExecutor`` with the
  *spawn* start method: a forked child would inherit numba's and the threading layer's
  state from the parent, which is fragile; spawned workers import the package afresh
  and warm up once. Leaving its ``with`` block on an exception (an error, Ctrl-C) ends
  the running tasks rather than waiting minutes for them.
- ``ray``: :class:`RayExecutor`, an adapter from Ray remote functions to futures
  (``ObjectRef.future()``). Ray is imported lazily (an optional extra,
  ``pip install sbc[ray]``); with no address it starts a private local instance and
  shuts it down afterwards; an address is probed with a connect timeout first, so that a
  cluster that does not answer is a one-line error within seconds, not a long hang.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import math
import multiprocessing
import os
import socket
import threading
from collections.abc import Callable
from types import TracebackType
from typing import Any, Literal

from learning.study.trial import warm_up
from sbc.kernel.errors import ConfigError

BACKENDS = ("local", "ray", "serial")

#: Seconds a Ray address has to accept a TCP connection, and then ``ray.init`` to connect,
#: before we give up on it (``--connect-timeout``).
RAY_CONNECT_TIMEOUT = 5.0


def executor_name(executor: cf.Executor) -> str:
    """The backend name recorded in the results (the class name for a foreign executor)."""
    return str(getattr(executor, "name", type(executor).__name__))


def executor_workers(executor: cf.Executor) -> int:
    """Parallel workers of an executor (1 when it does not say)."""
    return int(getattr(executor, "workers", getattr(executor, "_max_workers", 1)) or 1)


class SerialExecutor(cf.Executor):
    """Runs each call when it is submitted, in this process; returns a done future."""

    name = "serial"
    workers = 1

    def __init__(self) -> None:
        self._closed = False

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        if self._closed:
            raise RuntimeError("cannot submit after shutdown")
        fut: cf.Future = cf.Future()
        try:
            result = fn(*args, **kwargs)
        except BaseException as exc:  # noqa: BLE001 - delivered through the future
            fut.set_exception(exc)
        else:
            fut.set_result(result)
        return fut

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._closed = True


class LocalExecutor(cf.ProcessPoolExecutor):
    """``workers`` spawned local processes, each warmed up once (see module doc).

    Args:
        workers: Number of worker processes (default: the CPU count).

    Raises:
        ConfigError: if ``workers`` is not a positive integer.
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = _workers(workers)
        super().__init__(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=warm_up,
        )

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> bool | None:
        if exc_type is not None:
            self.terminate()
        return super().__exit__(exc_type, exc, tb)

    def terminate(self) -> None:
        """Stop at once (Ctrl-C, errors): drop queued tasks, end the running ones.

        ``shutdown`` alone would wait for the running trials, which can take minutes.
        """
        # Our own worker processes only; the executor has no public handle on them
        # before Python 3.14 (terminate_workers).
        procs = list((getattr(self, "_processes", None) or {}).values())
        manager = getattr(self, "_executor_manager_thread", None)
        self.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:
            proc.join(timeout=2)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5)
        # The executor's own thread joins the workers too. Until it has recorded their
        # exit codes a worker it has reaped looks alive to everyone else (waitpid finds
        # no child): wait for it, so that no caller sees a finished worker as running.
        if manager is not None:
            manager.join(timeout=10)


class RayExecutor(cf.Executor):
    """Calls as Ray remote functions (one CPU each), returned as futures.

    Args:
        address: A Ray cluster address (``"auto"``, ``"host:6379"``,
            ``"ray://host:10001"``, ...); None starts a private local instance with
            ``workers`` CPUs.
        workers: CPUs of the local instance (ignored with an address).
        connect_timeout: Seconds an address has to accept a TCP connection, and then
            Ray to connect to it.

    Raises:
        ConfigError: if Ray is not installed or the cluster cannot be reached.
    """

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        workers: int | None = None,
        connect_timeout: float = RAY_CONNECT_TIMEOUT,
    ) -> None:
        try:
            import ray
        except ImportError:
            raise ConfigError(
                "--backend ray: Ray is not installed (pip install 'sbc[ray]')"
            ) from None
        self._ray = ray
        self._owned = False
        self._remotes: dict[Callable[..., Any], Any] = {}
        self._refs: dict[cf.Future, Any] = {}
        if not ray.is_initialized():
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            where = address or "a local instance"
            try:
                if address is None:
                    # "local": a new private instance even if this machine runs a
                    # cluster (ray.init() alone would join one started by `ray start`).
                    ray.init(address="local", num_cpus=_workers(workers), **kw)
                else:
                    # Ray retries an address for a long time on its own (a silent host
                    # minutes, a port that answers but is not Ray 20-40 s), with timeouts
                    # it does not let a caller set: a plain TCP connect answers the first
                    # case, a deadline on ray.init the second.
                    _probe(address, connect_timeout)
                    _init_within(ray, connect_timeout, address=address, **kw)
            except TimeoutError:
                raise ConfigError(
                    f"--address: Ray did not connect to {address} within "
                    f"{connect_timeout:g} s (is it a Ray cluster?)"
                ) from None
            except ConfigError:
                raise
            except Exception as exc:  # Ray raises ConnectionError, RuntimeError, ...
                msg = " ".join(str(exc).split())  # one line
                raise ConfigError(f"--backend ray: cannot start or reach {where}: {msg}") from None
            self._owned = True
        self.workers = int(ray.cluster_resources().get("CPU", 1))

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future:
        remote = self._remotes.get(fn)
        if remote is None:
            remote = self._remotes[fn] = self._ray.remote(num_cpus=1)(fn)
        ref = remote.remote(*args, **kwargs)
        fut = ref.future()
        self._refs[fut] = ref
        # Forget finished tasks: the mapping only serves cancelling the pending ones.
        fut.add_done_callback(lambda f: self._refs.pop(f, None))
        return fut

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Cancel pending tasks if asked (forcefully: a trial can run for minutes) and
        shut down the Ray instance this executor started (idempotent)."""
        if cancel_futures:
            for ref in list(self._refs.values()):
                # A task may have finished meanwhile, or its worker be gone already.
                with contextlib.suppress(Exception):
                    self._ray.cancel(ref, force=True)
        self._refs.clear()
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()
        self._owned = False

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> Literal[False]:
        self.shutdown(wait=exc_type is None, cancel_futures=exc_type is not None)
        return False


def _init_within(ray: Any, timeout: float, **kw: Any) -> None:
    """``ray.init(**kw)``, given up (:class:`TimeoutError`) after ``timeout`` seconds.

    Ray offers no timeout of its own for connecting, so the call runs in a daemon
    thread; one that is given up keeps retrying in the background until Ray stops it or
    the process exits (the CLI exits at once with the error).
    """
    outcome: dict[str, BaseException] = {}

    def connect() -> None:
        try:
            ray.init(**kw)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
            outcome["error"] = exc

    thread = threading.Thread(target=connect, name="sbc-ray-init", daemon=True)
    thread.start()
    thread.join(timeout)
    if thread.is_alive():
        raise TimeoutError(f"ray.init did not return within {timeout:g} s")
    if "error" in outcome:
        raise outcome["error"]


def _probe(address: str, timeout: float) -> None:
    """Raise :class:`ConfigError` unless ``[ray://]host:port`` accepts a TCP connection
    within ``timeout`` seconds. Other forms (``auto``, ``local``) are left to Ray, which
    answers them at once when no cluster is known."""
    rest = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit():
        if "://" in address:
            raise ConfigError(f"--address: expected host:port, got {address!r}")
        return
    host = host.strip("[]") or "127.0.0.1"
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except TimeoutError:
        raise ConfigError(
            f"--address: Ray cluster at {address} does not answer within {timeout:g} s"
        ) from None
    except OSError as exc:  # refused, unknown host, unreachable network
        why = exc.strerror or str(exc)
        raise ConfigError(f"--address: cannot reach a Ray cluster at {address} ({why})") from None


def _workers(workers: int | None) -> int:
    if workers is None:
        return max(1, os.cpu_count() or 1)
    if type(workers) is not int or workers < 1:
        raise ConfigError(f"--workers: expected a positive integer, got {workers!r}")
    return workers


def make_backend(
    name: str,
    workers: int | None = None,
    address: str | None = None,
    connect_timeout: float = RAY_CONNECT_TIMEOUT,
) -> cf.Executor:
    """The executor of backend ``name`` (one of :data:`BACKENDS`); use it in a ``with``.

    Args:
        name: ``local``, ``serial`` or ``ray``.
        workers: Worker processes (local) or CPUs of a private Ray instance.
        address: A Ray cluster address (``ray`` only).
        connect_timeout: Seconds to reach a Ray ``address`` (``ray`` only).

    Raises:
        ConfigError: for an unknown name, an address without Ray, bad workers or
            timeout, or a Ray cluster that cannot be reached.
    """
    if not (isinstance(connect_timeout, int | float) and 0 < connect_timeout < math.inf):
        raise ConfigError(
            f"--connect-timeout: expected a positive number of seconds, got {connect_timeout!r}"
        )
    if name not in BACKENDS:
        raise ConfigError(f"--backend: expected one of {', '.join(BACKENDS)}, got {name!r}")
    if name != "ray" and address is not None:
        raise ConfigError("--address: only valid with --backend ray")
    if name == "local":
        return LocalExecutor(workers)
    if name == "serial":
        if workers is not None:
            _workers(workers)  # still validated: a typo should not pass silently
        return SerialExecutor()
    return RayExecutor(address, workers, connect_timeout)
