"""Under the fixed clock (the studies' and the docs' figures) an episode is a function of its config and seed:
the same results.json metrics and the same trajectory on a loaded machine as on an idle one."""
from __future__ import annotations

import csv
import json
import multiprocessing
import os

from safelang.config import compose
from safelang.run import run
from tests.episode_settings import FAST

# a short hallway episode, the rug said at once: perception, value updates, the planner and the filter all act
EPISODE = ["config=sim_hallway", "sim.max_time=6", "latency.clock=fixed", *FAST]
WALL_CLOCK_KEYS = {"setup_s", "wall_s", "real_time_factor", "plan_time_s", "brt_update_s", "detector_s", "timing_s",
                   "deadline", "clock_started_unix", "value_backend"}
"""What results.json measures of the machine itself (seconds of compute), not of the episode."""


def _spin(stop) -> None:
    x = 0
    while not stop.is_set():
        x = (x * 1103515245 + 12345) % 2 ** 31


def episode(folder) -> tuple[dict, list[list[str]]]:
    """The metrics of results.json without the machine's timings, and trajectory.csv's rows."""
    r = run(compose(*EPISODE), folder)
    for u in r["value_updates"]:
        u.pop("compute_s")
    rows = list(csv.reader(open(folder / "trajectory.csv")))
    return {k: v for k, v in r.items() if k not in WALL_CLOCK_KEYS}, rows


def test_a_fixed_clock_episode_is_the_same_on_a_loaded_machine(tmp_path):
    idle = episode(tmp_path / "idle")
    stop = multiprocessing.Event()
    hogs = [multiprocessing.Process(target=_spin, args=(stop,), daemon=True) for _ in range(os.cpu_count() or 2)]
    for h in hogs:
        h.start()
    try:
        loaded = episode(tmp_path / "loaded")
    finally:
        stop.set()
        for h in hogs:
            h.join(5)
    assert idle[0]["steps"] > 30 and idle[0]["value_updates"] and idle[0]["constraints"]
    assert json.dumps(idle[0], sort_keys=True, default=str) == json.dumps(loaded[0], sort_keys=True, default=str)
    assert idle[1] == loaded[1]
