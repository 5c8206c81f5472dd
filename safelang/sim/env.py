"""The MuJoCo simulator: a kinematic unicycle base with an RGB-D camera in a scene, and its ground truth."""
from __future__ import annotations

import importlib
import math
import os
from typing import Callable

import numpy as np
import torch

from safelang.env import EnvBase, GroundTruth, Observation
from safelang.maps import MapSpec, rasterize
from safelang.safety.imperfections import Imperfections, SimulatedBase
from safelang.sim.mjcf import scene_mjcf
from safelang.sim.robot import CAMERA_NAME, JOINTS, ROBOT_RADIUS, CameraSpec, camera_spec, world_from_camera
from safelang.sim.scenes import Scene, disc_overlaps, load_scene

Disturbance = Callable[[np.ndarray], np.ndarray]
DISTURBANCES = ("none", "uniform")   # or a callable (see SimEnv)


def unicycle_step(pose: np.ndarray, v: float, w: float, d: np.ndarray, dt: float) -> np.ndarray:
    """Exact integration over ``dt`` of ``ẋ = v cosθ + dx, ẏ = v sinθ + dy, θ̇ = ω`` for constant inputs."""
    x, y, th = pose
    if abs(w) > 1e-9:
        x += v / w * (math.sin(th + w * dt) - math.sin(th))
        y -= v / w * (math.cos(th + w * dt) - math.cos(th))
    else:
        x += v * math.cos(th) * dt
        y += v * math.sin(th) * dt
    th = (th + w * dt + math.pi) % (2 * math.pi) - math.pi
    return np.array([x + d[0] * dt, y + d[1] * dt, th])


class SimEnv(EnvBase):
    """A scene rendered by MuJoCo around a kinematically driven LoCoBot-like base (an :class:`~safelang.env.Env`).

    Args:
        scene: a :class:`~safelang.sim.scenes.Scene` or a shipped scene's name.
        camera: a camera preset name (``'default'`` 320×240, ``'d435'`` 640×480) or a ``CameraSpec``.
        dt: control period [s].
        v_min, v_max, w_max: control bounds; actions are clipped to them.
        d_max: disturbance bound per axis [m/s].
        disturbance: ``'none'``, ``'uniform'`` (i.i.d. in the box each step, from the reset seed) or a
            callable ``pose (3,) -> d (2,)`` (e.g. the worst case from a value function), clipped to the box.
        pan, tilt: camera head angles [rad] (tilt > 0 looks down).
        render: render images on every step (``False``: only on :meth:`render`).
        radius: the robot's disc [m] in the collision test (default: the robot description's base).
        resolution: the map's cells [m] (:attr:`spec`, :meth:`floor_plan`, :meth:`ground_truth`).
        imperfections: the base's actuation delay and acceleration limits (the executed command lags and
            ramps) and pose error bounds (:attr:`measured_pose` is off by a bias drawn at reset plus fresh noise
            each step, the noise up to half the jitter bound — its step between ticks — and half the error
            bound, the bias the rest of the error bound); default: the ideal robot.
    """

    closed_loop = True
    done = False

    def __init__(self, scene: Scene | str = "hallway", camera: str | CameraSpec = "default", dt: float = 0.1,
                 v_min: float = 0.1, v_max: float = 1.0, w_max: float = 1.0, d_max: float = 0.1,
                 disturbance: str | Disturbance = "none", pan: float = 0.0, tilt: float = 0.45,
                 render: bool = True, radius: float = ROBOT_RADIUS, resolution: float = 0.1,
                 imperfections: Imperfections = Imperfections()) -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        import mujoco

        self.scene = load_scene(scene) if isinstance(scene, str) else scene
        self.camera = camera_spec(camera)
        if not dt > 0 or v_min > v_max or w_max < 0 or d_max < 0 or not radius > 0:
            raise ValueError(f"bad stepping parameters dt={dt}, v=[{v_min}, {v_max}], w_max={w_max}, d_max={d_max}, "
                             f"radius={radius}")
        if not (disturbance in DISTURBANCES or callable(disturbance)):
            raise ValueError(f"disturbance must be 'none', 'uniform' or a callable, got {disturbance!r}")
        self.dt, self.v_min, self.v_max, self.w_max, self.d_max = dt, v_min, v_max, w_max, d_max
        self.disturbance, self.pan, self.tilt, self.render_every_step = disturbance, pan, tilt, render
        self._mj = mujoco
        self.model = mujoco.MjModel.from_xml_string(scene_mjcf(self.scene, self.camera))
        self.data = mujoco.MjData(self.model)
        self._qpos = [self.model.joint(j).qposadr[0] for j in JOINTS]
        self.radius, self.name, self.goal = float(radius), self.scene.name, tuple(self.scene.goal)
        self.spec = MapSpec.covering((0.0, 0.0), self.scene.size, resolution)
        self.objects = [("floor", "")] + [(b.label, b.description) for b in self.scene.objects]
        self.object_names = ["floor"] + [b.name for b in self.scene.objects]
        self._geom_to_object = np.full(self.model.ngeom + 1, -1, dtype=np.int64)   # last slot: "no geom" (-1)
        for index, name in enumerate(self.object_names):
            self._geom_to_object[self.model.geom(name).id] = index
        self._renderer = None
        self.pose = np.array(self.scene.start, dtype=np.float64)
        self.t = 0.0
        self._rng = np.random.default_rng(0)
        self.imperfections = imperfections
        self._base = SimulatedBase(imperfections, dt, v_bounds=(v_min, v_max), w_max=w_max)
        self._pose_rng = np.random.default_rng(0)
        self._bias = self._error = np.zeros(3)

    @property
    def measured_pose(self) -> np.ndarray:
        """The pose ``(3,)`` the robot's localiser reports: the true :attr:`pose` plus the pose error."""
        pose = self.pose + self._error
        pose[2] = (pose[2] + math.pi) % (2 * math.pi) - math.pi
        return pose

    def _draw_error(self, noise: bool) -> np.ndarray:
        """The pose error's ``noise`` part (up to half the jitter bounds — its step between ticks stays within
        them — and half the error bounds) or its bias (the rest of the error bounds), uniform in the disc × the
        heading interval."""
        imp = self.imperfections
        p = min(imp.pose_step, imp.pose_error_m) / 2
        q = min(imp.heading_step, imp.heading_error_rad) / 2
        if not noise:
            p, q = imp.pose_error_m - p, imp.heading_error_rad - q
        angle, radius = self._pose_rng.uniform(-math.pi, math.pi), p * math.sqrt(self._pose_rng.uniform())
        return np.array([radius * math.cos(angle), radius * math.sin(angle), self._pose_rng.uniform(-q, q)])

    # --- episode -----------------------------------------------------------------------------------------
    def reset(self, seed: int | None = 0, pose=None) -> Observation:
        """Back to the scene's start (or ``pose``) at ``t = 0``; ``seed`` seeds the random disturbance."""
        self._rng = np.random.default_rng(seed)
        self._pose_rng = np.random.default_rng(None if seed is None else seed + 7919)
        self.pose = np.array(self.scene.start if pose is None else pose, dtype=np.float64)
        self.t = 0.0
        self._base.reset()
        self._bias = self._draw_error(noise=False)
        self._error = self._bias + self._draw_error(noise=True)
        return self._observe(self.render_every_step)

    def step(self, action) -> Observation:
        """Issue ``(v, ω)`` (clipped to the bounds) and advance ``dt`` under the configured disturbance; on an
        imperfect base the command acts after the delay, through the ramp."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,) or not np.isfinite(a).all():
            raise ValueError(f"an action is a finite (v, omega) pair, got {action!r}")
        v = float(np.clip(a[0], self.v_min, self.v_max))
        w = float(np.clip(a[1], -self.w_max, self.w_max))
        d = self._disturbance()
        if self._base.ideal:
            self.pose = unicycle_step(self.pose, v, w, d, self.dt)
        else:
            self.pose = self._base.step(self.pose, (v, w))
            self.pose[:2] += d * self.dt
        self._error = self._bias + self._draw_error(noise=True)
        self.t += self.dt
        return self._observe(self.render_every_step)

    def _disturbance(self) -> np.ndarray:
        if self.disturbance == "none" or self.d_max == 0:
            return np.zeros(2)
        if self.disturbance == "uniform":
            d = self._rng.uniform(-self.d_max, self.d_max, size=2)
        else:
            d = np.asarray(self.disturbance(self.pose.copy()), dtype=np.float64).reshape(2)
        return np.clip(d, -self.d_max, self.d_max)

    # --- sensing -----------------------------------------------------------------------------------------
    def render(self) -> Observation:
        """An observation with images at the current pose."""
        return self._observe(True)

    def _observe(self, render: bool) -> Observation:
        """Images from the true pose; the pose and the camera's pose as the localiser reports them."""
        measured = self.measured_pose
        cam = world_from_camera(torch.as_tensor(measured), self.pan, self.tilt).numpy()
        rgb = depth = seg = None
        if render:
            rgb, depth, seg = self._render()
        return Observation(rgb=rgb, depth=depth, segmentation=seg, pose=measured,
                           intrinsics=self.camera.matrix().numpy(), world_from_camera=cam, t=self.t,
                           in_collision=self.in_collision(self.pose))

    def _sync(self) -> None:
        self.data.qpos[self._qpos] = [self.pose[0], self.pose[1], self.pose[2], self.pan, self.tilt]
        self._mj.mj_forward(self.model, self.data)

    def _render(self):
        self._sync()
        if self._renderer is None:
            # triton's CUDA libraries loaded after Mesa's EGL context crash the process (a segfault when
            # torch.compile or transformers imports torch._dynamo later), so load them first (~1 s, once)
            importlib.import_module("torch._dynamo")

            self._renderer = self._mj.Renderer(self.model, self.camera.height, self.camera.width)
        r = self._renderer
        r.update_scene(self.data, camera=CAMERA_NAME)
        rgb = r.render().copy()
        r.enable_depth_rendering()
        r.update_scene(self.data, camera=CAMERA_NAME)
        depth = r.render().astype(np.float32)
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        r.update_scene(self.data, camera=CAMERA_NAME)
        ids = r.render()
        r.disable_segmentation_rendering()
        depth[(depth >= self.camera.far) | ~np.isfinite(depth)] = 0.0
        geom = np.where(ids[..., 1] == int(self._mj.mjtObj.mjOBJ_GEOM), ids[..., 0], -1)
        return rgb, depth, self._geom_to_object[geom]

    def mujoco_camera_pose(self) -> np.ndarray:
        """MuJoCo's own ``(4, 4)`` pose of the rendering camera, converted to the OpenCV optical frame."""
        self._sync()
        cid = self.model.camera(CAMERA_NAME).id
        pose = np.eye(4)
        pose[:3, :3] = self.data.cam_xmat[cid].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
        pose[:3, 3] = self.data.cam_xpos[cid]
        return pose

    # --- ground truth ------------------------------------------------------------------------------------
    def in_collision(self, pose, radius: float | None = None) -> bool:
        """Exact disc-rectangle test: the robot's disc (``radius``, default :attr:`radius`) at ``pose``
        overlaps a physical obstacle."""
        return disc_overlaps(self.scene.physical, pose, self.radius if radius is None else radius)

    def footprints(self):
        """``(physical, semantic)`` footprints of the scene (exact geometry)."""
        return self.scene.physical, self.scene.semantic

    def floor_plan(self) -> np.ndarray:
        """The walls and furniture on :attr:`spec` (the SLAM prior), conservatively rasterised."""
        return rasterize(self.scene.physical, self.spec)

    def ground_truth(self, resolution: float | None = None) -> GroundTruth:
        """F* rasterised over the room (on :attr:`spec`, or at ``resolution``), conservatively: a cell is in a
        set when any part of it overlaps a footprint (:func:`safelang.maps.rasterize`)."""
        spec = self.spec if resolution is None else MapSpec.covering((0.0, 0.0), self.scene.size, resolution)
        physical = rasterize(self.scene.physical, spec)
        semantic = rasterize(self.scene.semantic, spec)
        return GroundTruth(spec, physical, semantic, physical | semantic)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> "SimEnv":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
