"""Recorded RGB-D sequences: the TUM layout read and written, a hallway recording replayed open-loop."""
import csv
import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml

from safelang.config import ConfigError, compose, validate
from safelang.run import run
from safelang.sequence import SequenceEnv
from safelang.sequence.tum import (associate, matrix_from_pose, quaternion_from_matrix, read_floor_plan,
                                   write_floor_plan)
from tests.episode_settings import FAST


def test_poses_round_trip_through_tum_quaternions():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        m = matrix_from_pose(rng.normal(size=3), q)
        np.testing.assert_allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-12)
        back = quaternion_from_matrix(m[:3, :3])
        np.testing.assert_allclose(back, q * np.sign(q[3]), atol=1e-9)
    np.testing.assert_allclose(matrix_from_pose([1, 2, 3], [0, 0, math.sin(0.5), math.cos(0.5)])[:2, :2],
                               [[math.cos(1), -math.sin(1)], [math.sin(1), math.cos(1)]], atol=1e-12)


def test_frames_associate_by_nearest_stamp_and_the_floor_plan_keeps_its_orientation(tmp_path):
    assert associate([0.0, 0.1, 0.2, 0.5], [0.005, 0.19, 0.31, 0.499]) == [(0, 0), (2, 1), (3, 3)]
    plan = np.zeros((6, 4), bool)
    plan[2, 0] = plan[5, 3] = True                  # (ix, iy): bottom row, and the top-right corner
    write_floor_plan(tmp_path / "plan.png", plan)
    import cv2

    image = cv2.imread(str(tmp_path / "plan.png"), cv2.IMREAD_GRAYSCALE)
    assert image.shape == (4, 6) and image[3, 2] == 0 and image[0, 5] == 0      # ROS map_server: row 0 = max y
    assert np.array_equal(read_floor_plan(tmp_path / "plan.png"), plan)


@pytest.fixture(scope="module")
def hallway_recording(tmp_path_factory):
    """3 s of the hallway recorded at every control step (driven by plan_lang: no value to solve)."""
    out = tmp_path_factory.mktemp("hallway_sequence")
    proc = subprocess.run([sys.executable, "-m", "safelang.record", "config=sim_hallway", "--out", str(out),
                           "sim.max_time=3.0", "method=plan_lang", *FAST],     # the streams, not a value, matter
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return out


def test_a_recording_is_in_the_tum_layout(hallway_recording):
    out = hallway_recording
    rows = [line.split() for line in (out / "groundtruth.txt").read_text().splitlines() if not line.startswith("#")]
    assert len(rows) == 31 and all(len(r) == 8 for r in rows)
    rgb = [line.split() for line in (out / "rgb.txt").read_text().splitlines() if not line.startswith("#")]
    import cv2

    depth = cv2.imread(str(out / "depth" / f"{rgb[0][0]}.png"), cv2.IMREAD_UNCHANGED)
    assert depth.dtype == np.uint16 and depth.max() > 0
    meta = yaml.safe_load((out / "sequence.yaml").read_text())
    assert meta["camera"]["depth_scale"] == 5000 and np.asarray(meta["base_from_camera"]).shape == (4, 4)
    env = SequenceEnv(out)
    live = list(csv.DictReader((out / "run" / "trajectory.csv").open()))
    for row in live:                                    # the replayed poses are the recorded trajectory
        env.t = float(row["t"])
        pose = env._pose_at(env.t0 + env.t)
        assert abs(pose[0] - float(row["x"])) < 1e-4 and abs(pose[1] - float(row["y"])) < 1e-4
        assert abs(math.remainder(pose[2] - float(row["theta"]), 2 * math.pi)) < 1e-4
    env.reset()
    frame = env.render()                                # the first frame is the simulator's view at the start
    from safelang.sim import SimEnv

    with SimEnv("hallway", render=False) as sim:
        sim.reset(0)
        view = sim.render()
    assert np.array_equal(frame.rgb, view.rgb) and np.array_equal(frame.segmentation, view.segmentation)
    assert np.abs(frame.depth - view.depth).max() <= 0.5 / 5000 + 1e-6          # TUM's 16-bit depth quantum
    np.testing.assert_allclose(frame.world_from_camera, view.world_from_camera, atol=1e-5)
    np.testing.assert_allclose(frame.pose, view.pose, atol=1e-5)


def test_a_replay_runs_the_whole_loop_open_loop(hallway_recording, tmp_path):
    cfg = compose("env=sequence", f"env.path={hallway_recording}", *FAST)
    results = run(cfg, tmp_path)
    live = json.loads((hallway_recording / "run" / "results.json").read_text())
    assert results["complete"] and results["env"] == "sequence" and not results["actions_applied"]
    assert results["steps"] >= 30 and results["abides"] is True
    assert results["detector_s"] and results["value_updates"] and results["brt_update_s"]
    assert results["filter_active_frac"] is not None
    assert results["iou"] is not None and abs(results["iou"] - live["iou"]) < 0.05    # the same rug, inferred again
    replayed, recorded = np.load(tmp_path / "failure_set.npy"), np.load(hallway_recording / "run" / "failure_set.npy")
    assert (replayed & recorded).sum() / (replayed | recorded).sum() > 0.95
    assert results["inferred_failure"]["semantic_cells"] > 0
    assert (tmp_path / "plot.png").stat().st_size > 0
    # the logged actions are the planner's and the filter's, not the recording's
    rows = list(csv.DictReader((tmp_path / "trajectory.csv").open()))
    assert len(rows) == results["steps"] and all(r["v_nom"] != "" for r in rows)


def test_a_sequence_without_ground_truth_or_segmentation(hallway_recording, tmp_path):
    bare = tmp_path / "bare"
    shutil.copytree(hallway_recording, bare, ignore=shutil.ignore_patterns("run"))
    meta = yaml.safe_load((bare / "sequence.yaml").read_text())
    del meta["ground_truth"]
    (bare / "sequence.yaml").write_text(yaml.safe_dump(meta))
    (bare / "segmentation.txt").unlink()
    with pytest.raises(ConfigError, match="detector=semantic reads the simulator's segmentation"):
        validate(compose("env=sequence", f"env.path={bare}"))
    results = run(compose("env=sequence", f"env.path={bare}", "method=safe_slam", "sim.max_time=1.0", *FAST),
                  tmp_path / "run")
    assert results["complete"] and results["abides"] is None and results["collided"] is None
    with pytest.raises(ConfigError, match="not a recorded sequence"):
        validate(compose("env=sequence", f"env.path={tmp_path / 'nowhere'}"))
    with pytest.raises(ConfigError, match="sim.disturbance='uniform'"):
        validate(compose("env=sequence", f"env.path={bare}", "method=safe_slam", "sim.disturbance=uniform"))
