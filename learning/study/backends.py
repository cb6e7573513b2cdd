"""Where study tasks run: in this process, in local worker processes, or on Ray.

Every backend runs :func:`learning.study.trial.run_task` on JSON-able task dicts and
offers the same three calls, so that the runner can submit more work as results arrive
(trials of a cell are submitted once its exact optimum is known):

- ``submit(task) -> handle``
- ``wait(handles) -> (finished [(handle, result)], still pending handles)``, blocking
  until at least one has finished
- use as a context manager (start / shut down workers).

``local`` (the default) uses a ``ProcessPoolExecutor`` with the *spawn* start method: a
forked child would inherit numba's and the threading layer's state from the parent,
which is fragile; spawned workers import the package afresh and warm up once. ``ray``
imports Ray lazily (an optional extra, ``pip install sbc[ray]``); with no address it
starts a private local instance and shuts it down afterwards.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
from collections.abc import Iterable
from typing import Any

from learning.study.trial import run_task, warm_up
from sbc.errors import ConfigError

BACKENDS = ("local", "ray", "serial")


class Backend:
    """Interface of a task backend (see module doc)."""

    name = "backend"
    workers = 1

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Release the workers (idempotent)."""

    def submit(self, task: dict[str, Any]) -> Any:
        """Start ``task``; returns a handle for :meth:`wait`."""
        raise NotImplementedError

    def wait(self, handles: Iterable[Any]) -> tuple[list[tuple[Any, dict[str, Any]]], set[Any]]:
        """Block until at least one handle has finished; return finished and pending."""
        raise NotImplementedError


class SerialBackend(Backend):
    """Runs each task in this process when submitted (tests, debugging, profiling)."""

    name = "serial"

    def __init__(self) -> None:
        self._results: dict[int, dict[str, Any]] = {}
        self._next = 0

    def submit(self, task: dict[str, Any]) -> int:
        handle = self._next
        self._next += 1
        self._results[handle] = run_task(task)
        return handle

    def wait(self, handles: Iterable[Any]) -> tuple[list[tuple[Any, dict[str, Any]]], set[Any]]:
        done = [(h, self._results.pop(h)) for h in handles]
        return done, set()


class LocalBackend(Backend):
    """``workers`` spawned local processes (``concurrent.futures``).

    Args:
        workers: Number of worker processes (default: the CPU count).
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = _workers(workers)
        self._pool: cf.ProcessPoolExecutor | None = cf.ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=warm_up,
        )

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is not None:
            self.terminate()
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def terminate(self) -> None:
        """Stop at once (Ctrl-C, errors): drop queued tasks, end the running ones.

        ``shutdown`` alone would wait for the running trials, which can take minutes.
        """
        if self._pool is None:
            return
        # Our own worker processes only; the executor has no public handle on them
        # before Python 3.14 (terminate_workers).
        procs = list(getattr(self._pool, "_processes", {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:
            proc.join(timeout=5)
        self._pool = None

    def submit(self, task: dict[str, Any]) -> cf.Future:
        assert self._pool is not None, "backend is closed"
        return self._pool.submit(run_task, task)

    def wait(self, handles: Iterable[Any]) -> tuple[list[tuple[Any, dict[str, Any]]], set[Any]]:
        done, pending = cf.wait(set(handles), return_when=cf.FIRST_COMPLETED)
        out = []
        for fut in done:
            try:
                out.append((fut, fut.result()))
            except Exception as exc:  # a worker died (e.g. killed for memory)
                out.append((fut, {"status": "error", "error": f"{type(exc).__name__}: {exc}"}))
        return out, set(pending)


class RayBackend(Backend):
    """Tasks as Ray remote functions, one CPU each.

    Args:
        address: A Ray cluster address (``"auto"``, ``"ray://host:10001"``, ...); None
            starts a private local instance with ``workers`` CPUs.
        workers: CPUs of the local instance (ignored with an address).

    Raises:
        ConfigError: if Ray is not installed or the cluster cannot be reached.
    """

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise ConfigError(
                "--backend ray: Ray is not installed (pip install 'sbc[ray]')"
            ) from None
        self._ray = ray
        self._owned = False
        if not ray.is_initialized():
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            try:
                if address is None:
                    ray.init(num_cpus=_workers(workers), **kw)
                else:
                    ray.init(address=address, **kw)
            except Exception as exc:  # Ray raises ConnectionError, RuntimeError, ...
                where = address or "a local instance"
                raise ConfigError(f"--backend ray: cannot start or reach {where}: {exc}") from None
            self._owned = True
        self.workers = int(ray.cluster_resources().get("CPU", 1))
        self._remote = ray.remote(num_cpus=1)(run_task)

    def close(self) -> None:
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()
        self._owned = False

    def submit(self, task: dict[str, Any]) -> Any:
        return self._remote.remote(task)

    def wait(self, handles: Iterable[Any]) -> tuple[list[tuple[Any, dict[str, Any]]], set[Any]]:
        pending = list(handles)
        done, rest = self._ray.wait(pending, num_returns=1)
        # Collect everything else that is already finished too (fewer round trips).
        more, rest = self._ray.wait(rest, num_returns=len(rest), timeout=0) if rest else ([], [])
        out = []
        for ref in done + more:
            try:
                out.append((ref, self._ray.get(ref)))
            except Exception as exc:  # a worker died or the task could not be run
                out.append((ref, {"status": "error", "error": f"{type(exc).__name__}: {exc}"}))
        return out, set(rest)


def _workers(workers: int | None) -> int:
    if workers is None:
        return max(1, os.cpu_count() or 1)
    if type(workers) is not int or workers < 1:
        raise ConfigError(f"--workers: expected a positive integer, got {workers!r}")
    return workers


def make_backend(name: str, workers: int | None = None, address: str | None = None) -> Backend:
    """The backend called ``name`` (one of :data:`BACKENDS`).

    Raises:
        ConfigError: for an unknown name, an address without Ray, or bad workers.
    """
    if name == "local":
        if address is not None:
            raise ConfigError("--address: only valid with --backend ray")
        return LocalBackend(workers)
    if name == "serial":
        if address is not None:
            raise ConfigError("--address: only valid with --backend ray")
        return SerialBackend()
    if name == "ray":
        return RayBackend(address, workers)
    raise ConfigError(f"--backend: expected one of {', '.join(BACKENDS)}, got {name!r}")
