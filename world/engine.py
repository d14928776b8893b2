"""Run a pure function over a list of inputs: in this process, on local worker processes, or as
Ray tasks. Results come back in input order, and they are the same whatever the engine or the
number of workers, because each depends on its own input alone.

Work that fans out (the pusher's exploration, dataset episodes) asks `current_engine()` for the
engine in force; `with Engine(config):` puts one in force for everything inside. `fn` must be
a module-level function (it is sent to the workers by reference) and its inputs picklable.
A worker that dies fails the whole map with `WorkerError`: callers keep nothing of it.
"""

from __future__ import annotations

import socket
from collections.abc import Callable, Sequence
from contextvars import ContextVar, Token
from dataclasses import dataclass
from typing import Any, ClassVar

from world.errors import EnvironmentFailure, ImitateError
from world.fields import Rule, Rules, check_fields

ENGINES = ("local", "ray")
MAX_WORKERS = 64
RAY_PROBE_TIMEOUT_S = 5.0


class WorkerError(EnvironmentFailure):
    """A worker died (killed, out of memory) while the engine ran a map: the machine failed,
    not the input (exit code 1)."""


@dataclass(frozen=True)
class EngineConfig:
    """`local`: `workers` processes on this machine (1 runs in this process). `ray`: tasks on
    the Ray cluster at `ray_address`, or on a Ray started here with `workers` CPUs."""

    engine: str = "local"
    workers: int = 1
    ray_address: str | None = None

    FIELDS: ClassVar[Rules] = {
        "engine": Rule(choices=ENGINES, doc="where the work runs"),
        "workers": Rule(1, MAX_WORKERS, doc="processes, or CPUs of a Ray started here; use at "
                        "most the number of cores you can spare"),
        "ray_address": Rule(doc="a running Ray cluster (host:port, ray://host:port or auto)"),
    }

    def validate(self) -> EngineConfig:
        check_fields(self)
        if self.ray_address is not None and self.engine != "ray":
            raise ImitateError("a Ray address needs engine='ray' (--engine ray)")
        return self


_CURRENT: ContextVar[Engine | None] = ContextVar("imitate_engine", default=None)


def current_engine() -> Engine:
    """The engine put in force by the innermost `with Engine(...)`, else one that runs
    everything in this process."""
    return _CURRENT.get() or Engine(EngineConfig())


class Engine:
    """A context manager: entering starts the workers (if any) and puts the engine in force."""

    def __init__(self, config: EngineConfig):
        self.config = config.validate()
        self._pool: Any = None
        self._ray: Any = None
        self._token: Token | None = None
        self._started_ray = False

    @property
    def workers(self) -> int:
        return self.config.workers

    def __enter__(self) -> Engine:
        if self.config.engine == "ray":
            self._start_ray()
        elif self.config.workers > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            # spawn: workers start clean, whatever threads (progress bars, torch) this one runs.
            self._pool = ProcessPoolExecutor(
                self.config.workers, mp_context=multiprocessing.get_context("spawn"),
                initializer=_leave_interrupts_to_the_driver,
            )
        self._token = _CURRENT.set(self)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._token is not None:
            _CURRENT.reset(self._token)
            self._token = None
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self._started_ray:
            self._ray.shutdown()
            self._started_ray = False

    def _start_ray(self) -> None:
        try:
            import ray
        except ImportError:
            raise ImitateError(
                "engine 'ray' needs Ray, which is not installed: pip install -e \".[ray]\" "
                "(or use --engine local)"
            ) from None
        address = self.config.ray_address
        if address is not None and address != "auto":
            _probe(address)
        if ray.is_initialized():
            self._ray = ray
            return
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                  "logging_level": "ERROR"}
        if address is None:
            kwargs["num_cpus"] = self.config.workers
        try:
            ray.init(address=address, **kwargs)
        except (ConnectionError, RuntimeError) as exc:
            raise ConnectionError(f"no Ray cluster answers at {address!r}: {exc}") from None
        self._ray = ray
        self._started_ray = True

    def map(
        self,
        fn: Callable[[Any], Any],
        inputs: Sequence[Any],
        on_result: Callable[[int], None] | None = None,
    ) -> list[Any]:
        """[fn(x) for x in inputs], fanned out; `on_result(n)` after the n-th result arrives."""
        inputs = list(inputs)
        if self._ray is not None:
            return self._map_ray(fn, inputs, on_result)
        if self._pool is None:
            out = []
            for x in inputs:
                out.append(fn(x))
                if on_result is not None:
                    on_result(len(out))
            return out
        from concurrent.futures.process import BrokenProcessPool

        futures = [self._pool.submit(fn, x) for x in inputs]
        out = []
        try:
            for future in futures:
                out.append(future.result())
                if on_result is not None:
                    on_result(len(out))
        except BrokenProcessPool:
            for future in futures:
                future.cancel()
            raise WorkerError(
                f"a worker process died while running {fn.__name__} ({len(out)} of "
                f"{len(inputs)} tasks done); nothing was kept: run the command again"
            ) from None
        return out

    def _map_ray(self, fn, inputs, on_result):
        ray = self._ray
        remote = ray.remote(max_retries=0)(fn)
        refs = [remote.remote(x) for x in inputs]
        out = []
        try:
            for ref in refs:
                out.append(ray.get(ref))
                if on_result is not None:
                    on_result(len(out))
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                ray.exceptions.RayActorError, ray.exceptions.LocalRayletDiedError) as exc:
            raise WorkerError(
                f"a Ray worker died while running {fn.__name__} ({len(out)} of {len(inputs)} "
                f"tasks done: {type(exc).__name__}); nothing was kept: run the command again"
            ) from None
        return out


def _leave_interrupts_to_the_driver() -> None:
    """A local worker ignores Ctrl-C: the driver stops the pool (running tasks finish, queued
    ones are dropped), and an idle worker would otherwise print a KeyboardInterrupt traceback."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _probe(address: str) -> None:
    """Fail fast, with one line, when nothing listens at a Ray address (host:port or
    ray://host:port), instead of waiting for Ray's own long connection timeout."""
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise ImitateError(
            f"Ray address {address!r} is not host:port or ray://host:port (e.g. 127.0.0.1:6379)"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=RAY_PROBE_TIMEOUT_S):
            pass
    except OSError as exc:
        raise ConnectionError(
            f"no Ray cluster answers at {address!r} ({exc.strerror or exc}); start one with "
            "`ray start --head` or leave out --ray-address"
        ) from None


def chunks(items: Sequence[Any], workers: int, per_worker: int = 4) -> list[list[Any]]:
    """Split `items` into contiguous pieces, about `per_worker` per worker, so that workers
    share the load while each piece stays large enough to be worth sending."""
    n = max(1, min(len(items), workers * per_worker if workers > 1 else 1))
    size = -(-len(items) // n) if items else 0
    return [list(items[i : i + size]) for i in range(0, len(items), size)] if items else []
