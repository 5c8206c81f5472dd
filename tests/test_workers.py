"""The asynchronous workers under the three clocks."""
import time

from safelang.config import compose as compose_config
from safelang.run import run
from tests.episode_settings import FAST


def compose(*overrides):
    return compose_config(*FAST, *overrides)


def test_realtime_clock_runs_workers_on_threads(tmp_path):
    import threading

    from safelang.runtime.workers import Worker

    worker = Worker("probe", clock="realtime")
    assert worker.submit(0.0, threading.get_ident)
    assert worker.busy and not worker.submit(0.0, threading.get_ident)      # one job at a time
    done = None
    while done is None:
        done = worker.poll(0.0)
    worker.close()
    assert done.error is None and done.value != threading.get_ident()
    # the worker threads run niced beside the loop (workers.py): give the detector three seconds on a busy machine
    results = run(compose("config=sim_hallway", "latency.clock=realtime", "sim.max_time=3.0"), tmp_path)
    assert results["complete"] and results["steps"] == 30
    assert results["detector_s"] and results["iou"] is not None and results["iou"] > 0   # a result arrived


def test_fixed_clock_publishes_after_the_configured_latency():
    from safelang.runtime.workers import Worker

    worker = Worker("probe", clock="fixed", latency=0.3)
    worker.submit(1.0, lambda: 42)
    assert worker.poll(1.2) is None
    done = worker.poll(1.3)
    assert done.value == 42 and done.t == 1.0 and not worker.busy
    measured = Worker("probe", clock="measured")
    measured.submit(2.0, lambda: time.sleep(0.2) or 7)
    assert measured.poll(2.1) is None                    # not the configured latency: the measured 0.2 s
    done = measured.poll(3.0)
    assert done.value == 7 and done.t == 2.0 and not measured.busy
    failing = Worker("probe", clock="measured")
    failing.submit(0.0, lambda: 1 / 0)
    assert isinstance(failing.poll(10.0).error, ZeroDivisionError)
