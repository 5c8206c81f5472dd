"""env=ros against a real ROS 1 master: the node drives the simulator behind ROS (``python -m safelang.ros_sim``)
to the goal around a constraint said on the language topic, holds the robot when its data goes bad, and leaves
a stop as the last command when interrupted or when the master dies. Every participant is its own process, as
on a robot; the robot side logs each ``cmd_vel`` it receives (``--command-log``).

Skipped where ROS 1 is not installed, except under ``SAFELANG_REQUIRE_ROS=1`` (CI), where that fails."""
from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from safelang.ros import ros_available
from safelang.ros.launch import injected, received, wait_moving
from tests.episode_settings import FAST

REQUIRED = os.environ.get("SAFELANG_REQUIRE_ROS") == "1"
if REQUIRED and not ros_available():
    raise RuntimeError("SAFELANG_REQUIRE_ROS=1 but ROS 1 does not import (apt-get install python3-rospy ...)")
pytestmark = pytest.mark.skipif(not ros_available(), reason="ROS 1 not installed (apt-get install python3-rospy ...)")

COMMAND = "Avoid the area surrounded by caution tape"
# the hardware config (the Kobuki base, the D435) at the suite's lighter settings; the end-to-end and Ctrl-C runs
# in a small copy of the lab (a 5 x 4 m room, the tape a 1.0 m square): the same path through ROS, a shorter drive
SMALL_LAB = f"scene={Path(__file__).parent / 'data' / 'lab_small.yaml'}"
NODE = ["config=hardware", "env=ros_sim", "commands=[]", *FAST]


@pytest.fixture
def world(tmp_path):
    from safelang.ros.launch import RosProcesses

    with RosProcesses(tmp_path) as w:
        yield w


def test_the_node_drives_the_robot_behind_ros_to_the_goal_around_a_spoken_constraint(world, tmp_path):
    from safelang.config import compose
    from safelang.run import run

    log = world.robot("config=hardware", SMALL_LAB)
    node = world.node(tmp_path / "node", *NODE, SMALL_LAB)
    wait_moving(log, node)
    world.say(COMMAND)                           # after start-up, on the language topic
    assert node.wait(150) == 0, (tmp_path / "node.log").read_text()[-3000:]
    r = json.loads((tmp_path / "node" / "results.json").read_text())
    assert r["env"] == "ros" and r["actions_applied"] and r["complete"]
    assert r["reached_goal"] and r["abides"] and not r["collided"]
    assert [c["text"] for c in r["commands"]] == [COMMAND] and r["commands"][0]["t"] > 0
    assert r["constraints"] and r["value_updates"] and r["iou"] > 0.3
    for name in ("trajectory.csv", "plot.png", "failure_set.npy"):
        assert (tmp_path / "node" / name).is_file()
    sim = run(compose("config=hardware", SMALL_LAB, *FAST, "method=plan_slam", "sim.max_time=0.5"), tmp_path / "sim")
    assert set(r) == set(sim), set(r) ^ set(sim)
    c = received(log)
    assert c[-1, 1] == 0 and c[-1, 2] == 0                # the robot was left standing
    before = c[c[:, 0] < r["clock_started_unix"]]        # start-up: no value yet, the watchdog's stops
    assert len(before) > 5 and not np.abs(before[:, 1:]).any()
    assert r["faults"][0]["fault"].startswith("starting up") and r["faults"][1]["fault"] is None


def test_bad_or_stale_data_stops_the_robot_until_it_is_fresh_again_and_a_dead_master_ends_the_run(world, tmp_path):
    schedule = [{"at": 1.0, "fault": "pose_silence", "for": 1.5}, {"at": 4.0, "fault": "pose_nan", "for": 1.0},
                {"at": 6.5, "fault": "image_silence", "for": 2.5}, {"at": 10.5, "fault": "bad_depth", "for": 1.0},
                {"at": 13.0, "fault": "pose_jump", "for": 1.0}]
    (tmp_path / "faults.yaml").write_text(yaml.safe_dump(schedule))
    log = world.robot("config=hardware", "--faults", str(tmp_path / "faults.yaml"))
    node = world.node(tmp_path / "node", *NODE, "sim.max_time=120")      # perceives: images matter
    start = wait_moving(log, node)
    deadline = time.monotonic() + 60
    while "pose_jump" not in injected(log) or time.time() < injected(log)["pose_jump"][1] + 1.5:
        assert time.monotonic() < deadline and node.poll() is None
        time.sleep(0.2)
    world.master.send_signal(signal.SIGINT)               # the master dies
    assert node.wait(30) != 0                             # the run ends, failed, with its results on disk
    r = json.loads((tmp_path / "node" / "results.json").read_text())
    assert "master" in r["status"] and r["steps"] > 50
    c, windows = received(log), injected(log)
    assert c[-1, 1] == 0 and c[-1, 2] == 0                # the last command is a stop
    reasons = [f["fault"] for f in r["faults"] if f["fault"]]
    expected = {"pose_silence": "no pose for", "pose_nan": "pose message rejected", "image_silence": "no rgb image",
                "bad_depth": "depth message rejected", "pose_jump": "pose jumped"}
    for name, (a, b) in windows.items():
        assert any(expected[name] in why for why in reasons), (name, reasons)
        # only stops from a detection delay (max_pose_age / max_image_age) after the fault starts to its end;
        # a jump holds the robot until the new pose has been steady for max_pose_age (0.5 s)
        window = {"pose_silence": (a + 0.8, b), "image_silence": (a + 1.3, b), "pose_jump": (a + 0.15, a + 0.45)}
        lo, hi = window.get(name, (a + 0.3, b))
        held = c[(c[:, 0] > lo) & (c[:, 0] < hi)]
        assert len(held) and np.all(held[:, 1] == 0), (name, held[:, 1].max() if len(held) else None)
        after = c[(c[:, 0] > b + 0.8) & (c[:, 0] < b + 1.4)]
        assert len(after) and np.abs(after[:, 1]).max() > 0, name          # it resumes
    assert start < min(a for a, _ in windows.values())


def test_ctrl_c_leaves_a_stop_and_the_results(world, tmp_path):
    log = world.robot("config=hardware", SMALL_LAB)
    node = world.node(tmp_path / "node", *NODE, SMALL_LAB, "method=plan_slam")     # no value to wait for
    wait_moving(log, node)
    time.sleep(1.0)
    node.send_signal(signal.SIGINT)
    node.wait(30)
    time.sleep(0.5)
    r = json.loads((tmp_path / "node" / "results.json").read_text())
    assert r["status"] == "interrupted" and r["steps"] > 5
    c = received(log)
    assert np.abs(c[:, 1]).max() > 0 and c[-1, 1] == 0 and c[-1, 2] == 0
