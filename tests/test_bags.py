"""Rosbags in and out (the rosbags library; no ROS install needed): hallway recordings written as a ROS 1 bag
and a ROS 2 bag replay like a TUM folder — same poses, the rug inferred — and a bag's own language commands
are given at their times."""
import csv

import numpy as np
import pytest

from safelang.config import ConfigError, compose, validate
from safelang.record import main as record
from safelang.run import run
from safelang.sequence.bags import BagWriter, is_bag, sequence_from_bag
from tests.episode_settings import FAST

RECORD = ["config=sim_hallway", "method=plan_lang", "sim.max_time=4.0", "--period", "0.5", *FAST]


@pytest.fixture(scope="module", params=[("rosbag1", "hallway.bag", "sqlite3"), ("rosbag2", "hallway_db3", "sqlite3"),
                                        ("rosbag2", "hallway_mcap", "mcap")], ids=["ros1", "ros2-sqlite3", "ros2-mcap"])
def bag(request, tmp_path_factory):
    fmt, name, storage = request.param
    out = tmp_path_factory.mktemp(fmt) / name
    record(["--out", str(out), "--format", fmt, "--storage", storage, *RECORD])
    return out


def test_a_recorded_bag_replays_with_one_command_and_shows_the_rug(bag, tmp_path):
    assert is_bag(bag)
    results = run(compose("env=sequence", f"env.path={bag}", "method=plan_lang", *FAST), tmp_path)
    assert results["complete"] and results["env"] == "sequence" and not results["actions_applied"]
    assert [c["query"] for c in results["constraints"]] == ["rug"]
    assert results["inferred_failure"]["semantic_cells"] > 50 and results["iou"] > 0.3      # the rug is inferred
    assert (tmp_path / "plot.png").stat().st_size > 10_000
    recorded = list(csv.DictReader(open(f"{bag}.run/trajectory.csv")))
    replayed = list(csv.DictReader(open(tmp_path / "trajectory.csv")))
    for a, b in zip(recorded[:: 5], replayed[:: 5]):                 # the recording's poses, step by step
        assert abs(float(a["x"]) - float(b["x"])) < 0.02 and abs(float(a["y"]) - float(b["y"])) < 0.02


def test_a_bags_language_commands_are_given_at_their_times(tmp_path):
    meta = {"name": "tiny", "camera": {"width": 8, "height": 6, "fx": 5.0, "fy": 5.0, "cx": 4.0, "cy": 3.0},
            "base_from_camera": np.eye(4).tolist(), "goal": [1.5, 0.5],
            "map": {"origin": [0.0, 0.0], "resolution": 0.1, "shape": [20, 10]}}
    writer = BagWriter(tmp_path / "tiny.bag", "rosbag1", meta, floor_plan=np.zeros((20, 10), bool))
    from safelang.sequence.tum import FrameRecord

    for k in range(11):
        pose = np.eye(4)
        pose[0, 3] = 0.1 * k
        writer.write(FrameRecord(0.2 * k, np.full((6, 8, 3), 100, np.uint8), np.full((6, 8), 1.5, np.float32), None, pose))
    writer.command(1.0, "avoid the rug")
    writer.close()
    folder = sequence_from_bag(tmp_path / "tiny.bag", compose("env=sequence", "env.path=x")["env"], 0.1, cache=tmp_path)
    from safelang.sequence import SequenceEnv

    env = SequenceEnv(folder, dt=0.5)
    given = []
    while not env.done:
        given.append((env.t, env.take_commands()))
        env.step(None)
    assert [t for t, c in given if c] == [1.0] and given[2][1] == ["avoid the rug"]
    np.testing.assert_allclose(env.render().depth, 1.5)
    assert env.spec.shape == (20, 10) and env.goal == (1.5, 0.5)


def test_a_bag_without_the_topics_says_which(tmp_path):
    meta = {"name": "x", "camera": {"width": 4, "height": 4, "fx": 2.0, "fy": 2.0, "cx": 2.0, "cy": 2.0},
            "base_from_camera": np.eye(4).tolist(), "goal": [0.0, 0.0],
            "map": {"origin": [0.0, 0.0], "resolution": 0.1, "shape": [4, 4]}}
    BagWriter(tmp_path / "x.bag", "rosbag1", meta).close()
    env_cfg = compose("env=sequence", "env.path=x", "env.topics.rgb=/camera/color/image_raw")["env"]
    with pytest.raises(ValueError, match="/camera/color/image_raw"):
        sequence_from_bag(tmp_path / "x.bag", env_cfg, 0.1, cache=tmp_path)
    with pytest.raises(ConfigError, match="not a recorded sequence"):
        validate(compose("env=sequence", f"env.path={tmp_path / 'missing.bag'}"))
