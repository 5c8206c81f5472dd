"""Asynchronous workers for the slow parts (detector, value update) under three clocks.

* ``fixed`` / ``measured`` (simulation): a job runs at once, but its result becomes *visible* only at
  ``t_request + latency`` of simulated time, where latency is a configured constant (``fixed``: runs are
  reproducible and independent of the machine) or the job's measured wall time (``measured``).
* ``realtime`` (hardware): the job runs on a thread; its result is visible once it has finished.

One job at a time per worker (a new request waits until the previous result is out); results are handed
over whole (double buffering: the loop only ever sees completed results). A job that has not finished within
its wall-clock ``timeout`` is reported as a :class:`TimeoutError` and the loop keeps what it had. Under the
realtime clock the job runs on a daemon thread and is abandoned (its result, should it still come, is
dropped; the next job gets a fresh thread); that thread runs torch single-threaded, because a second OpenMP team
beside the loop's makes small-tensor solves ~5× slower on a 2-core machine (1 thread: ~2×). Under the simulation clocks it runs on the calling thread — torch's
OpenMP pools make small-tensor solves several times slower on a second thread — and the timeout is a
``SIGALRM`` that interrupts it (on the main thread of a POSIX system; elsewhere there is no timeout).
"""
from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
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


class _Job(threading.Thread):
    """``fn(*args, **kwargs)`` on a daemon thread, recording its value or exception and its wall time."""

    def __init__(self, name: str, fn: Callable, args, kwargs) -> None:
        super().__init__(daemon=True, name=name)
        self.fn, self.args, self.kwargs = fn, args, kwargs
        self.value, self.error, self.seconds = None, None, 0.0
        self.started = time.perf_counter()

    def run(self) -> None:
        try:
            import torch

            torch.set_num_threads(1)            # this thread's OpenMP team only (module docstring)
            _yield_to_the_loop()
            self.value = self.fn(*self.args, **self.kwargs)
        except BaseException as e:              # reported, never lost
            self.error = e
        finally:
            self.seconds = time.perf_counter() - self.started

    def completed(self, name: str, t: float, timeout: float | None) -> Completed:
        if self.is_alive():
            return Completed(name, t, float(timeout), error=TimeoutError(
                f"{name} update did not finish within {timeout:g} s; abandoned"))
        return Completed(name, t, self.seconds, self.value, self.error)


BESIDE_THE_LOOP_NICE = 5
"""The niceness a realtime job's thread runs at (Linux): the control loop's thread (niceness 0) takes the CPU
first, with three times the job's share where both want it, and the job still gets a quarter of a busy core
beside other processes."""


def _yield_to_the_loop() -> None:
    """Lower the calling thread's scheduling priority to :data:`BESIDE_THE_LOOP_NICE` where the system allows
    a priority per thread (Linux); elsewhere nothing changes."""
    if sys.platform.startswith("linux"):
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), BESIDE_THE_LOOP_NICE)
        except OSError as e:                    # a sandbox that forbids it: run at the loop's priority
            log.debug("could not lower the worker thread's priority: %s", e)


@contextlib.contextmanager
def _deadline(seconds: float | None, name: str):
    """Raise :class:`TimeoutError` in the calling (main) thread after ``seconds`` of wall time."""
    usable = (seconds is not None and hasattr(signal, "SIGALRM")
              and threading.current_thread() is threading.main_thread())
    if not usable:
        yield
        return

    def expire(signum, frame):
        raise TimeoutError(f"{name} update did not finish within {seconds:g} s; abandoned")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


CLOCKS = ("fixed", "measured", "realtime")      # see the module docstring


class Worker:
    """A single-slot asynchronous worker (see the module docstring for the clocks).

    Args:
        name: what it computes (for messages).
        clock: ``'fixed'``, ``'measured'`` or ``'realtime'``.
        latency: the configured latency of the ``fixed`` clock [s of simulated time].
        timeout: wall-clock seconds after which a job counts as failed (``None``: wait for ever).
    """

    def __init__(self, name: str, clock: str = "fixed", latency: float = 0.0, timeout: float | None = None) -> None:
        if clock not in CLOCKS:
            raise ValueError(f"clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
        if timeout is not None and not timeout > 0:
            raise ValueError(f"timeout must be positive or None, got {timeout!r}")
        self.name, self.clock, self.latency, self.timeout = name, clock, float(latency), timeout
        self._pending: tuple[float, Completed] | None = None
        self._running: tuple[float, _Job] | None = None

    @property
    def busy(self) -> bool:
        return self._pending is not None or self._running is not None

    def submit(self, t: float, fn: Callable, *args, **kwargs) -> bool:
        """Start ``fn(*args, **kwargs)`` requested at time ``t``; ``False`` if a job is still in flight."""
        if self.busy:
            return False
        if self.clock == "realtime":
            job = _Job(self.name, fn, args, kwargs)
            job.start()
            self._running = (t, job)
            return True
        start = time.perf_counter()
        try:
            with _deadline(self.timeout, self.name):
                done = Completed(self.name, t, 0.0, fn(*args, **kwargs))
        except Exception as e:                  # reported, never lost (a timeout included)
            done = Completed(self.name, t, 0.0, error=e)
        done.seconds = time.perf_counter() - start
        delay = done.seconds if self.clock == "measured" else self.latency
        self._pending = (t + delay, done)
        return True

    def poll(self, t: float) -> Completed | None:
        """The finished (or timed-out) job whose result is visible at time ``t``, if any."""
        if self._running is not None:
            t_request, job = self._running
            late = self.timeout is not None and time.perf_counter() - job.started > self.timeout
            if job.is_alive() and not late:
                return None
            self._running = None
            return job.completed(self.name, t_request, self.timeout)
        if self._pending is not None and self._pending[0] <= t + 1e-9:
            done, self._pending = self._pending[1], None
            return done
        return None

    def close(self) -> None:
        """Wait for a job still running (up to its timeout); an abandoned one is left to its daemon thread."""
        if self._running is not None:
            self._running[1].join(self.timeout)
