"""A recorded RGB-D sequence (TUM layout, :mod:`safelang.sequence.tum`) as an :class:`~safelang.env.Env`,
replayed open-loop: the poses come from ``groundtruth.txt``, the loop's actions are logged, not applied."""
from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import yaml

from safelang.env import EnvBase, GroundTruth, Observation
from safelang.maps import rasterize
from safelang.sequence.tum import (TUM_DEPTH_SCALE, associate, map_spec, matrix_from_pose, read_floor_plan,
                                   read_list)
from safelang.sim.robot import ROBOT_RADIUS
from safelang.sim.scenes import disc_overlaps, parse_box


def base_pose(world_from_camera: np.ndarray, base_from_camera: np.ndarray) -> np.ndarray:
    """``(x, y, θ)`` of the base whose camera (mounted at ``base_from_camera``) is at ``world_from_camera``."""
    world_from_base = world_from_camera @ np.linalg.inv(base_from_camera)
    return np.array([world_from_base[0, 3], world_from_base[1, 3], math.atan2(world_from_base[1, 0], world_from_base[0, 0])])


class SequenceEnv(EnvBase):
    """Replays the sequence in ``path`` at the control period ``dt`` [s]: time starts at the first pose's
    stamp; :meth:`step` advances ``dt`` and interpolates the base pose; :meth:`render` returns the latest
    frame at or before the current time; the language commands recorded with it (``sequence.yaml``
    ``commands``: a rosbag's language topic) are given at their times. ``radius`` [m] is the robot's disc for
    the exact contact test against the ground-truth footprints (when the sequence has them)."""

    closed_loop = False

    def __init__(self, path: str | Path, dt: float = 0.1, radius: float = ROBOT_RADIUS,
                 resolution: float | None = None) -> None:
        self.path = Path(path).expanduser()
        meta_file = self.path / "sequence.yaml"
        if not meta_file.is_file():
            raise FileNotFoundError(f"{self.path}: not a recorded sequence (no sequence.yaml; write one with "
                                    f"`python -m safelang.record config=NAME --out DIR`)")
        self.meta = yaml.safe_load(meta_file.read_text()) or {}
        self.name = str(self.meta.get("name", self.path.name))
        self.dt, self.radius = float(dt), float(radius)
        self.spec = map_spec(self.meta)
        if resolution is not None and not math.isclose(resolution, self.spec.resolution):
            raise ValueError(f"{self.path}: the sequence's map has {self.spec.resolution} m cells; run with "
                             f"map.resolution={self.spec.resolution}")
        cam = self.meta.get("camera") or {}
        try:
            self.intrinsics = np.array([[cam["fx"], 0, cam["cx"]], [0, cam["fy"], cam["cy"]], [0, 0, 1]], dtype=np.float64)
        except KeyError as e:
            raise ValueError(f"{meta_file}: camera needs fx, fy, cx, cy (missing {e})") from None
        self.depth_scale = float(cam.get("depth_scale", TUM_DEPTH_SCALE))
        self.base_from_camera = np.asarray(self.meta.get("base_from_camera"), dtype=np.float64)
        if self.base_from_camera.shape != (4, 4):
            raise ValueError(f"{meta_file}: base_from_camera must be a 4×4 transform")
        self._load_lists()
        self.objects = [tuple(o) for o in self.meta.get("objects") or []]
        self._recorded_commands = sorted((float(c["t"]), str(c["text"])) for c in self.meta.get("commands") or [])
        self.goal = tuple(float(v) for v in self.meta.get("goal", self._poses[-1, :2]))
        truth = self.meta.get("ground_truth")
        self._footprints = None if truth is None else tuple(
            tuple(parse_box(dict(b), kind, self.name, 0.0) for b in truth.get(kind) or ()) for kind in ("physical", "semantic"))
        plan = self.meta.get("floor_plan")
        self._floor_plan = np.zeros(self.spec.shape, bool) if plan is None else read_floor_plan(self.path / plan)
        if self._floor_plan.shape != self.spec.shape:
            raise ValueError(f"{self.path / plan}: {self._floor_plan.shape} cells, the map says {self.spec.shape}")
        self.reset()

    def _load_lists(self) -> None:
        gt = read_list(self.path / "groundtruth.txt")
        if not gt:
            raise ValueError(f"{self.path}: groundtruth.txt has no poses")
        self._gt_t = np.array([t for t, _ in gt])
        cams = [matrix_from_pose(np.array(f[:3], float), np.array(f[3:7], float)) for _, f in gt]
        self._cameras = np.stack(cams)
        self._poses = np.stack([base_pose(c, self.base_from_camera) for c in cams])
        self._poses[:, 2] = np.unwrap(self._poses[:, 2])        # interpolate headings without the ±π jump
        rgb, depth = read_list(self.path / "rgb.txt"), read_list(self.path / "depth.txt")
        pairs = associate([t for t, _ in rgb], [t for t, _ in depth])
        if not pairs:
            raise ValueError(f"{self.path}: no rgb/depth frames with matching timestamps")
        seg_file = self.path / "segmentation.txt"
        seg = {t: f[0] for t, f in read_list(seg_file)} if seg_file.is_file() else {}
        self._frames = [(rgb[i][0], rgb[i][1][0], depth[j][1][0], seg.get(rgb[i][0])) for i, j in pairs]
        self._frame_t = np.array([f[0] for f in self._frames])
        self.has_segmentation = all(f[3] is not None for f in self._frames)
        self.t0, self.t_end = float(self._gt_t[0]), float(self._gt_t[-1])

    # --- Env ---------------------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.t0 + self.t > self.t_end + 1e-9

    def reset(self, seed: int | None = 0) -> Observation:
        self.t = 0.0
        self._next_command = 0
        self.pose = self._pose_at(self.t0)
        return self._observation(None)

    def step(self, action) -> Observation:
        """Advance ``dt`` along the recording; ``action`` is not applied (the loop logs it)."""
        self.t += self.dt
        self.pose = self._pose_at(self.t0 + self.t)
        return self._observation(None)

    def take_commands(self) -> list[str]:
        """The recorded commands due by the current time."""
        due = []
        while self._next_command < len(self._recorded_commands) and \
                self._recorded_commands[self._next_command][0] <= self.t + 1e-9:
            due.append(self._recorded_commands[self._next_command][1])
            self._next_command += 1
        return due

    def render(self) -> Observation:
        """The latest frame at or before the current time, with the camera pose recorded nearest to it."""
        k = max(0, int(np.searchsorted(self._frame_t, self.t0 + self.t + 1e-9)) - 1)
        return self._observation(self._frames[k])

    def _pose_at(self, stamp: float) -> np.ndarray:
        pose = np.array([np.interp(stamp, self._gt_t, self._poses[:, i]) for i in range(3)])
        pose[2] = (pose[2] + math.pi) % (2 * math.pi) - math.pi
        return pose

    def _observation(self, frame) -> Observation:
        rgb = depth = seg = None
        if frame is None:
            camera = self._camera_at(self.t0 + self.t)
        else:
            stamp, rgb_file, depth_file, seg_file = frame
            camera = self._camera_at(stamp)
            rgb = self._image(rgb_file, cv2.IMREAD_COLOR)[..., ::-1].copy()
            depth = self._image(depth_file, cv2.IMREAD_UNCHANGED).astype(np.float32) / self.depth_scale
            if seg_file is not None:
                seg = self._image(seg_file, cv2.IMREAD_UNCHANGED).astype(np.int64) - 1
        hit = self._footprints is not None and disc_overlaps(self._footprints[0], self.pose, self.radius)
        return Observation(rgb=rgb, depth=depth, segmentation=seg, pose=self.pose.copy(), intrinsics=self.intrinsics,
                           world_from_camera=camera, t=self.t, in_collision=hit)

    def _camera_at(self, stamp: float) -> np.ndarray:
        return self._cameras[int(np.argmin(np.abs(self._gt_t - stamp)))]

    def _image(self, name: str, flags: int) -> np.ndarray:
        image = cv2.imread(str(self.path / name), flags)
        if image is None:
            raise ValueError(f"{self.path / name}: missing or not an image")
        return image

    def floor_plan(self) -> np.ndarray:
        return self._floor_plan.copy()

    def ground_truth(self) -> GroundTruth | None:
        if self._footprints is None:
            return None
        physical, semantic = (rasterize(f, self.spec) for f in self._footprints)
        return GroundTruth(self.spec, physical, semantic, physical | semantic)

    def footprints(self):
        """``(physical, semantic)`` footprints from ``sequence.yaml``'s ``ground_truth``, or ``None``."""
        return self._footprints

    def close(self) -> None:
        """Nothing held open."""
