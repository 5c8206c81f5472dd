"""The MuJoCo simulator: camera geometry, segmentation, ground truth, collisions, determinism, scenes."""
import math
from collections import deque

import numpy as np
import pytest
import torch

from safelang.maps import MapSpec, rasterize
from safelang.sim import SimEnv, available_scenes, load_scene
from safelang.sim.robot import ROBOT_RADIUS, world_from_camera
from safelang.sim.scenes import Box, parse_scene

SCENES = ["home_gym", "hallway", "lab_caution_tape", "household"]


@pytest.fixture(scope="module")
def hallway():
    env = SimEnv("hallway")
    yield env
    env.close()


def floor_hits(obs):
    """Per pixel: ray parameter (= depth along the optical axis) and world point where the ray meets z = 0."""
    h, w = obs.depth.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    rays = np.linalg.inv(obs.intrinsics) @ np.stack([u, v, np.ones_like(u)], 0).reshape(3, -1)   # z = 1
    R, c = obs.world_from_camera[:3, :3], obs.world_from_camera[:3, 3]
    world_rays = R @ rays
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -c[2] / world_rays[2]
    points = c[:, None] + t * world_rays
    return t.reshape(h, w), points[:2].T.reshape(h, w, 2)


@pytest.mark.parametrize("camera", ["default", "d435"])
def test_depth_of_floor_pixels_matches_ray_plane_distance(camera):
    with SimEnv("hallway", camera=camera) as env:
        obs = env.reset(0, pose=(1.0, 1.0, 0.3))
        assert obs.rgb.shape == (env.camera.height, env.camera.width, 3) and obs.rgb.dtype == np.uint8
        t, _ = floor_hits(obs)
        floor = (obs.segmentation == 0) & (t > 0)
        near_2m = floor & (np.abs(t - 2.0) < 0.3)
        assert near_2m.sum() > 100
        assert np.abs(obs.depth[near_2m] - t[near_2m]).max() < 0.01
        assert np.abs(obs.depth[floor] - t[floor]).max() < 0.02 * t[floor].max()


def test_segmentation_labels_the_rug(hallway):
    obs = hallway.reset(0)
    _, xy = floor_hits(obs)
    rug = next(b for b in hallway.scene.semantic if b.name == "rug")
    inside = rug.contains(xy) & (rug.distance(xy) == 0)
    shrunk = Box("core", rug.center, (rug.size[0] - 0.1, rug.size[1] - 0.1), rug.height, rug.yaw)
    core = shrunk.contains(xy) & (obs.depth > 0)
    rug_id = hallway.object_names.index("rug")
    assert core.sum() > 200
    assert (obs.segmentation[core] == rug_id).mean() > 0.99
    assert ((obs.segmentation == rug_id) & ~inside).sum() < 0.05 * (obs.segmentation == rug_id).sum()


def test_camera_pose_from_pytorch_kinematics_equals_mujoco():
    with SimEnv("household", render=False) as env:
        rng = np.random.default_rng(0)
        for _ in range(5):
            env.pan, env.tilt = rng.uniform(-1.0, 1.0), rng.uniform(-0.5, 1.0)
            pose = rng.uniform([0.5, 0.5, -math.pi], [7.5, 5.5, math.pi])
            obs = env.reset(0, pose=pose)
            np.testing.assert_allclose(obs.world_from_camera, env.mujoco_camera_pose(), atol=1e-6)
    batch = world_from_camera(torch.zeros(4, 3), torch.zeros(4), torch.linspace(0, 1, 4))
    assert batch.shape == (4, 4, 4)


@pytest.mark.parametrize("yaw", [0.0, 0.4])
def test_rasterised_footprint_area_within_one_cell_perimeter(yaw):
    box = Box("b", (2.03, 1.51), (1.37, 0.82), 0.1, yaw=yaw)
    for res in (0.05, 0.1):
        spec = MapSpec.covering((0, 0), (4, 3), res)
        area = rasterize([box], spec).sum() * res ** 2
        perimeter = 2 * (box.size[0] + box.size[1])
        assert abs(area - box.size[0] * box.size[1]) <= perimeter * res


def test_ground_truth_layers(hallway):
    truth = hallway.ground_truth(0.1)
    assert truth.physical.shape == (90, 40)
    assert np.array_equal(truth.union, truth.physical | truth.semantic)
    rug_cells = truth.semantic.sum() * 0.01
    assert abs(rug_cells - 3.0 * 1.6) <= 2 * (3.0 + 1.6) * 0.1
    assert truth.physical[0].all() and truth.physical[:, -1].all()             # the room boundary


def test_collision_test_is_exact_for_a_disc_and_a_box(hallway):
    table = next(b for b in hallway.scene.furniture if b.name == "side_table")   # centre (2.0, 3.55), 0.7 × 0.6
    left_face = table.center[0] - table.size[0] / 2
    y = table.center[1]
    assert not hallway.in_collision((left_face - ROBOT_RADIUS - 1e-6, y, 0.0))
    assert hallway.in_collision((left_face - ROBOT_RADIUS + 1e-6, y, 0.0))
    corner = np.array([left_face, table.center[1] - table.size[1] / 2])
    diagonal = corner - ROBOT_RADIUS / math.sqrt(2) * np.array([1.0, 1.0]) * (1 + 1e-6)
    assert not hallway.in_collision((*diagonal, 0.0))
    assert hallway.in_collision((*(corner - 0.99 * ROBOT_RADIUS / math.sqrt(2)), 0.0))


def test_same_seed_same_trajectory_under_random_disturbance():
    def run(seed):
        with SimEnv("household", disturbance="uniform", render=False) as env:
            env.reset(seed)
            return np.array([env.step((0.6, 0.2)).pose for _ in range(30)])

    a, b, c = run(3), run(3), run(4)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
    # bounded: the disturbance moves the robot at most d_max·dt per axis per step away from the nominal
    with SimEnv("household", render=False) as env:
        env.reset(0)
        nominal = np.array([env.step((0.6, 0.2)).pose for _ in range(30)])
    assert np.abs(a[:, :2] - nominal[:, :2]).max() <= 0.1 * 0.1 * 30 + 1e-9


def test_actions_are_clipped_and_adversarial_disturbance_is_used():
    with SimEnv("hallway", render=False, disturbance=lambda pose: np.array([5.0, 0.0])) as env:
        env.reset(0, pose=(1.0, 2.0, 0.0))
        pose = env.step((3.0, -4.0)).pose
    v, w = 1.0, -1.0                                            # clipped
    expected_x = 1.0 + v / w * (math.sin(w * 0.1)) + 0.1 * 0.1  # disturbance clipped to d_max = 0.1
    assert pose[0] == pytest.approx(expected_x) and pose[2] == pytest.approx(-0.1)
    with pytest.raises(ValueError, match="finite"):
        SimEnv("hallway", render=False).step((float("nan"), 0.0))


@pytest.mark.parametrize("name", SCENES)
def test_scene_straight_path_crosses_a_constraint_and_a_detour_exists(name):
    scene = load_scene(name)
    env = SimEnv(scene, render=False)
    start, goal = np.array(scene.start[:2]), np.array(scene.goal)
    line = start + np.linspace(0, 1, 200)[:, None] * (goal - start)
    assert any(box.contains(line).any() for box in scene.semantic), "the straight path avoids every constraint"
    assert not env.in_collision(scene.start) and not env.in_collision((*scene.goal, 0.0))
    # breadth-first search on the map with F* inflated by the robot's radius
    truth = env.ground_truth(0.05)
    blocked = np.zeros_like(truth.union)
    centers = truth.spec.cell_centers()
    for box in scene.physical + scene.semantic:
        blocked |= box.distance(centers) < ROBOT_RADIUS
    s = tuple(truth.spec.world_to_cell(torch.tensor(start)).tolist())
    g = tuple(truth.spec.world_to_cell(torch.tensor(goal)).tolist())
    seen, queue = {s}, deque([s])
    while queue:
        i, j = queue.popleft()
        for n in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= n[0] < blocked.shape[0] and 0 <= n[1] < blocked.shape[1] and not blocked[n] and n not in seen:
                seen.add(n)
                queue.append(n)
    assert g in seen, "no detour around the constraints"


def test_scene_schema_errors():
    assert set(SCENES) <= set(available_scenes())
    with pytest.raises(ValueError, match="room.size"):
        parse_scene({"name": "x"})
    with pytest.raises(ValueError, match="unknown keys"):
        parse_scene({"name": "x", "room": {"size": [2, 2]}, "semantic": [{"name": "r", "center": [1, 1],
                                                                          "size": [1, 1], "colour": 1}]})
    with pytest.raises(ValueError, match="unique"):
        parse_scene({"name": "x", "room": {"size": [2, 2]},
                     "furniture": [{"name": "a", "center": [1, 1], "size": [1, 1]}] * 2})
    with pytest.raises(FileNotFoundError, match="shipped scenes"):
        load_scene("moon_base")


def test_show_writes_a_png(tmp_path):
    import cv2

    from safelang.sim.show import main

    out = main(["hallway", "--out", str(tmp_path / "hallway.png")])
    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] >= 480 and img.shape[1] > 320
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50          # not blank


def test_torch_compile_and_transformers_still_load_after_rendering():
    """Rendering first, then the lazy import of torch._dynamo / triton (torch.compile, transformers' models),
    used to kill the process with a segfault; run in a fresh interpreter so a crash fails only this test."""
    import subprocess
    import sys

    code = ("from safelang.sim import SimEnv\nenv = SimEnv('hallway', render=False)\nenv.reset(0)\nenv.render()\n"
            "import torch\nprint(float(torch.compile(lambda x: 2 * x)(torch.ones(2)).sum()))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("4.0"), proc.stderr[-2000:]
