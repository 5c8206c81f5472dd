"""The cases the ROS test files share (tests/test_ros.py over ROS 1, tests/test_ros2.py over ROS 2): each takes the
``world`` of its file (:class:`~safelang.ros.launch.RosProcesses` of that version) and ``tmp_path``.

The node against real ROS: it drives the simulator behind ROS (``python -m safelang.ros_sim --ros V``) to the goal
around a constraint said on the language topic, holds the robot when its data goes bad, leaves a stop as the last
command when interrupted (or, ROS 1, when the master dies), and in filter-only mode (``planner=external``) keeps a
person's nominal out of F* while passing it unchanged where it is safe. Every participant is its own process, as
on a robot; the robot side logs each ``cmd_vel`` it receives (``--command-log``). No test process imports a ROS
client itself: ROS 1's and ROS 2's message packages share names (safelang/ros/__init__.py)."""
from __future__ import annotations

import csv
import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from safelang.ros import ros2_available, ros_available
from safelang.ros.launch import injected, received, wait_moving
from safelang.sim.scenes import load_scene
from tests.episode_settings import FAST

COMMAND = "Avoid the area surrounded by caution tape"
# the hardware config (the Kobuki base, the D435) at the suite's lighter settings; the end-to-end and Ctrl-C runs
# in a small copy of the lab (a 5 x 4 m room, the tape a 1.0 m square): the same path through ROS, a shorter drive
SMALL_LAB = f"scene={Path(__file__).parent / 'data' / 'lab_small.yaml'}"


def node_args(version: int, *extra: str) -> list[str]:
    return ["config=hardware", "env=ros_sim" if version == 1 else "env=ros2_sim", "commands=[]", *FAST, *extra]


def ros_world(version: int, folder):
    """The processes of one ROS world in ``folder``, for each test file's ``world`` fixture."""
    from safelang.ros.launch import RosProcesses

    return RosProcesses(folder, version=version)


def require(version: int):
    """The module's skip mark for ROS ``version`` — or, under ``SAFELANG_REQUIRE_ROS[2]=1`` (CI), the failure."""
    available = ros_available() if version == 1 else ros2_available()
    flag = "SAFELANG_REQUIRE_ROS" if version == 1 else "SAFELANG_REQUIRE_ROS2"
    install = "apt-get install python3-rospy ..." if version == 1 else 'pip install -e ".[ros2]"'
    if os.environ.get(flag) == "1" and not available:
        raise RuntimeError(f"{flag}=1 but ROS {version} does not import ({install})")
    return pytest.mark.skipif(not available, reason=f"ROS {version} not installed ({install})")


def case_the_node_drives_the_robot_behind_ros_to_the_goal_around_a_spoken_constraint(world, tmp_path):
    from safelang.config import compose
    from safelang.run import run

    log = world.robot("config=hardware", SMALL_LAB)
    node = world.node(tmp_path / "node", *node_args(world.version), SMALL_LAB)
    world.say(COMMAND, after=1.0)                # after start-up, on the language topic, the robot ≥ 1 m from the tape
    wait_moving(log, node)
    assert node.wait(150) == 0, (tmp_path / "node.log").read_text()[-3000:]
    r = json.loads((tmp_path / "node" / "results.json").read_text())
    assert r["env"] == ("ros" if world.version == 1 else "ros2") and r["actions_applied"] and r["complete"]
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


def case_bad_or_stale_data_stops_the_robot_until_it_is_fresh_again(world, tmp_path):
    """The fault drill, then the end: over ROS 1 the master dies (the run ends, failed, with a stop last); over
    ROS 2, which has no master, Ctrl-C (a stop last, the results written)."""
    schedule = [{"at": 1.0, "fault": "pose_silence", "for": 1.5}, {"at": 4.0, "fault": "pose_nan", "for": 1.0},
                {"at": 6.5, "fault": "image_silence", "for": 2.5}, {"at": 10.5, "fault": "bad_depth", "for": 1.0},
                {"at": 13.0, "fault": "pose_jump", "for": 1.0}]
    (tmp_path / "faults.yaml").write_text(yaml.safe_dump(schedule))
    log = world.robot("config=hardware", "--faults", str(tmp_path / "faults.yaml"))
    node = world.node(tmp_path / "node", *node_args(world.version, "sim.max_time=120"))    # perceives: images matter
    start = wait_moving(log, node)
    deadline = time.monotonic() + 60
    while "pose_jump" not in injected(log) or time.time() < injected(log)["pose_jump"][1] + 1.5:
        assert time.monotonic() < deadline and node.poll() is None
        time.sleep(0.2)
    if world.version == 1:
        world.master.send_signal(signal.SIGINT)           # the master dies
        assert node.wait(30) != 0                         # the run ends, failed, with its results on disk
    else:
        node.send_signal(signal.SIGINT)
        node.wait(30)
    time.sleep(0.5)
    r = json.loads((tmp_path / "node" / "results.json").read_text())
    assert ("master" in r["status"] if world.version == 1 else r["status"] == "interrupted") and r["steps"] > 50
    c, windows = received(log), injected(log)
    assert c[-1, 1] == 0 and c[-1, 2] == 0                # the last command is a stop
    reasons = [f["fault"] for f in r["faults"] if f["fault"]]
    expected = {"pose_silence": "no pose for", "pose_nan": "pose message rejected", "image_silence": "no rgb image",
                "bad_depth": "depth message rejected", "pose_jump": "pose jumped"}
    assert set(windows) == set(expected)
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


def case_ctrl_c_leaves_a_stop_and_the_results(world, tmp_path):
    log = world.robot("config=hardware", SMALL_LAB)
    node = world.node(tmp_path / "node", *node_args(world.version, SMALL_LAB, "method=plan_slam"))   # no value to wait for
    wait_moving(log, node)
    time.sleep(1.0)
    node.send_signal(signal.SIGINT)
    node.wait(30)
    time.sleep(0.5)
    r = json.loads((tmp_path / "node" / "results.json").read_text())
    assert r["status"] == "interrupted" and r["steps"] > 5
    c = received(log)
    assert np.abs(c[:, 1]).max() > 0 and c[-1, 1] == 0 and c[-1, 2] == 0


# a person's nominal, timed from the node's first control step: straight at the lab's taped-off area at top speed
# for the whole run, the command given at 2 s; the filter turns the robot away, and then the same nominal points
# away from everything for a while
DRIVE = [{"for": 30.0, "v": 0.5, "w": 0.0}]
REACH_M = 1.2          # [m] beyond a top-speed stop, the level at top speed and the robot's radius
CLEAR_M = 0.7          # [m] the Kobuki's filter level at top speed (0.335 m), the robot's radius (0.18 m) and what
                       # the tube keeps for its pose error, delay and the push while it turns (V there: 0.30-0.49 m)


def pointing_away(xy: np.ndarray, theta: np.ndarray, footprints) -> np.ndarray:
    """``(N,)`` whether each pose heads away (within 60°) from every footprint within :data:`REACH_M` (the exact
    geometry: the direction to a footprint is its distance's descent) and is :data:`CLEAR_M` clear of all."""
    heading = np.stack([np.cos(theta), np.sin(theta)], 1)
    ok = np.ones(len(xy), bool)
    eps = 1e-3
    for box in footprints:
        d = box.distance(xy)
        grad = np.stack([box.distance(xy + [eps, 0]) - box.distance(xy - [eps, 0]),
                         box.distance(xy + [0, eps]) - box.distance(xy - [0, eps])], 1) / (2 * eps)
        ok &= (d > REACH_M) | (((heading * grad).sum(1) > 0.5) & (d > CLEAR_M))
    return ok


def case_filter_only_keeps_a_nominal_at_the_tape_out_of_it_and_passes_one_that_points_away(world, tmp_path):
    (tmp_path / "drive.yaml").write_text(yaml.safe_dump(DRIVE))
    log = world.robot("config=hardware")
    node = world.node(tmp_path / "node", "config=hardware", "env=ros_sim" if world.version == 1 else "env=ros2_sim",
                      "planner=external", f"commands=[{{t: 2.0, text: {COMMAND}}}]", *FAST, "sim.max_time=20")
    teleop = world.teleop("--script", str(tmp_path / "drive.yaml"), "--start-on", "/safelang/filter_state")
    assert node.wait(240) == 0, (tmp_path / "node.log").read_text()[-3000:]
    teleop.wait(30)
    r = json.loads((tmp_path / "node" / "results.json").read_text())
    assert r["abides"] and not r["collided"] and r["max_depth_m"] == 0.0         # judged on the exact footprints
    assert r["constraints"][0]["min_clearance_m"] > 0 and r["goal_reachable"] is None
    n = r["external_nominal"]
    # until the teleop's first nominal arrives the nominal is stale: the stop
    assert n["topic"] == "/cmd_vel_nav" and n["clipped_steps"] == 0 and n["steps"] == r["steps"]
    assert n["stale_steps"] < n["steps"] / 2 and n["oldest_used_s"] <= n["max_age_s"]
    rows = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(open(tmp_path / "node" / "trajectory.csv"))]
    nominal = np.array([[row["v_nom"], row["w_nom"]] for row in rows])
    executed = np.array([[row["v"], row["w"]] for row in rows])
    active = np.array([row["filter_active"] for row in rows], bool)
    assert (nominal[:, 0] == 0.5).sum() > 50 and active.any()      # it drove at the tape; the filter took over
    assert r["filter_changes"]["changed_steps"] == int((np.abs(executed - nominal).max(1) > 0).sum()) > 0
    np.testing.assert_array_equal(executed[~active], nominal[~active])           # least restrictive
    # where the nominal points away from every constraint, clear of them: unchanged, the filter never acting
    scene = load_scene("lab_caution_tape")
    xy = np.array([[row["x"], row["y"]] for row in rows])
    away = pointing_away(xy, np.array([row["theta"] for row in rows]), scene.physical + scene.semantic)
    away &= np.arange(len(rows)) > np.argmax(active)                 # after the filter turned it round
    assert away.sum() >= 5, away.sum()
    assert not active[away].any(), [rows[k] for k in np.flatnonzero(away & active)][:3]
    np.testing.assert_array_equal(executed[away], nominal[away])
    c = received(log)
    assert c[-1, 1] == 0 and c[-1, 2] == 0


def case_keyboard_teleop_drives_and_stops_the_robot(world, tmp_path):
    """The teleop on a terminal (a pseudo-terminal here), straight to the robot's cmd_vel."""
    import pty
    import subprocess
    import sys

    log = world.robot("config=hardware", SMALL_LAB, "--command-timeout", "0.3")
    leader, follower = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "safelang.ros.teleop", "--ros", str(world.version), "--topic",
                             "/cmd_vel"], stdin=follower, stdout=follower, stderr=follower, env=world.env,
                            cwd=Path(__file__).resolve().parents[1])
    world.procs.append(proc)
    os.close(follower)

    def keys(text: str, settle: float = 1.5) -> None:
        os.write(leader, text.encode())
        time.sleep(settle)

    deadline = time.monotonic() + 120
    while len(received(log)) < 5:                # the teleop's standstill reaches the robot: connected
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.2)
    keys("www")                                  # 0.3 m/s
    keys("a")                                    # and 0.25 rad/s
    moving = time.time()
    keys(" ")                                    # stop
    stopped = time.time()
    keys("q", 1.0)
    assert proc.wait(15) == 0
    c = received(log)
    driving = c[(c[:, 0] > moving - 0.8) & (c[:, 0] < moving)]
    assert len(driving) and np.allclose(driving[-1, 1:], [0.3, 0.25]), driving[-3:]
    after = c[c[:, 0] > stopped - 0.8]
    assert len(after) and not np.abs(after[:, 1:]).any()
