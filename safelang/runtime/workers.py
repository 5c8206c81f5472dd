"""Asynchronous workers for the slow parts (detector, value update) under three clocks.

* ``fixed`` / ``measured`` (simulation): a job runs at once, but its result becomes *visible* only at
  ``t_request + latency`` of simulated time, where latency is a configured constant (``fixed``: runs are
  reproducible and independent of the machine) or the job's measured wall time (``measured``).
* ``realtime`` (hardware): the job runs on a thread; its result is visible once it has finished.

One job at a time per worker (a new request waits until the previous result is out); results are handed
over whole (double buffering: the loop only ever sees completed results).
"""
from __future__ import annotations

import concurrent.futures
import logging
import time
from dataclasses import dataclass
from typing import Any, Callable

log = logging.getLogger(__name__)


@dataclass
class Completed:
    """A finished job: its ``value`` (or the ``error`` it raised), request time ``t``, compute ``seconds``."""

    name: str
    t: float
    seconds: float
    value: Any = None
    error: BaseException | None = None


class Worker:
    """A single-slot asynchronous worker (see the module docstring for the clocks)."""

    def __init__(self, name: str, clock: str = "fixed", latency: float = 0.0) -> None:
        if clock not in ("fixed", "measured", "realtime"):
            raise ValueError(f"clock must be 'fixed', 'measured' or 'realtime', got {clock!r}")
        self.name, self.clock, self.latency = name, clock, float(latency)
        self._pending: tuple[float, Completed] | None = None
        self._future: concurrent.futures.Future | None = None
        self._pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix=name) if clock == "realtime" else None

    @property
    def busy(self) -> bool:
        return self._pending is not None or self._future is not None

    def submit(self, t: float, fn: Callable, *args, **kwargs) -> bool:
        """Start ``fn(*args, **kwargs)`` requested at time ``t``; ``False`` if a job is still in flight."""
        if self.busy:
            return False
        if self._pool is not None:
            start = time.perf_counter()

            def job():
                try:
                    return Completed(self.name, t, 0.0, fn(*args, **kwargs))
                except BaseException as e:          # reported, never lost
                    return Completed(self.name, t, 0.0, error=e)
                finally:
                    job.seconds = time.perf_counter() - start

            self._future = self._pool.submit(job)
            self._job = job
            return True
        start = time.perf_counter()
        try:
            done = Completed(self.name, t, 0.0, fn(*args, **kwargs))
        except Exception as e:
            done = Completed(self.name, t, 0.0, error=e)
        done.seconds = time.perf_counter() - start
        delay = done.seconds if self.clock == "measured" else self.latency
        self._pending = (t + delay, done)
        return True

    def poll(self, t: float) -> Completed | None:
        """The finished job whose result is visible at time ``t``, if any."""
        if self._future is not None:
            if not self._future.done():
                return None
            done, self._future = self._future.result(), None
            done.seconds = getattr(self._job, "seconds", 0.0)
            return done
        if self._pending is not None and self._pending[0] <= t + 1e-9:
            done, self._pending = self._pending[1], None
            return done
        return None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
