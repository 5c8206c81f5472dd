"""A robot over ROS as an :class:`~safelang.env.Env` (``env=ros`` over ROS 1, ``env=ros2`` over ROS 2; the topics of
``configs/env/ros.yaml``). The node is written once; :mod:`safelang.ros.ros1` and :mod:`safelang.ros.ros2` only
subscribe, publish, keep the clock and shut down.

It subscribes to colour and aligned depth (``sensor_msgs/Image``), ``sensor_msgs/CameraInfo``, the robot's pose
(``nav_msgs/Odometry``, ``geometry_msgs/PoseWithCovarianceStamped`` or, over ROS 1, tf ``map → base_link``), an
optional ``nav_msgs/OccupancyGrid`` (the physical map, read at start-up: unknown is failure), language commands
(``std_msgs/String``, one command per message), the goal (``geometry_msgs/PoseStamped``) and, in filter-only mode
(``planner=external``), the nominal action (``geometry_msgs/Twist`` or ``TwistStamped`` on
``env.topics.nominal_in``) instead of the goal; it publishes the action it is given on ``cmd_vel``
(``geometry_msgs/Twist``) once per control period, and what the loop reports: the nominal action, F̂ and the
value's unsafe slice at the robot's heading (``nav_msgs/OccupancyGrid``) and the filter's state
(``std_msgs/String``, JSON).

Safety fails closed. Whenever the data the filter relies on is not fresh and sound — no pose for longer than
``faults.max_pose_age``, a pose that jumps, images that stop or do not parse, a non-finite or malformed message —
:meth:`step` sends the admissible action nearest standstill instead of the filter's and :attr:`fault` says
why; it resumes by itself when the data is fresh again. A watchdog thread sends the same stop whenever the loop
has sent nothing for ``faults.command_timeout`` (starting up, before the first value; a stalled loop). A dying
ROS 1 master: the stop, then :class:`ConnectionError` (the loop writes its results and ends); Ctrl-C and every
other end leave a stop as the last message on ``cmd_vel``.

Time is the wall clock: :attr:`t` is the control tick since :meth:`reset` times ``dt``; :meth:`step` returns at
the next tick (ticks the loop overran are skipped, not replayed).
"""
from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from safelang.env import EnvBase, GroundTruth, Observation
from safelang.maps import MapSpec, rasterize
from safelang.ros import convert as cv
from safelang.ros.connect import connect
from safelang.sequence.tum import MAX_ASSOCIATION_S
from safelang.sim.scenes import Scene, disc_overlaps

log = logging.getLogger(__name__)

POSE_SOURCES = ("odometry", "pose_with_covariance", "tf")
IMAGES_KEPT = 4                   # of each image stream, to pair colour, depth and segmentation by stamp
NOMINAL_TYPES = ("Twist", "TwistStamped")


@dataclass
class RosSettings:
    """``env.*`` of ``configs/env/ros.yaml`` (topic names, frames, fault bounds; see that file)."""

    topics: dict
    name: str = "ros"
    pose_source: str = "odometry"
    frames: dict = field(default_factory=lambda: {"map": "map", "base": "base_link", "camera": None})
    base_from_camera: list | None = None
    map_region: dict = field(default_factory=lambda: {"origin": None, "size": None})
    goal: list | None = None
    faults: dict = field(default_factory=dict)
    maps_period: float = 1.0
    node: str = "safelang"
    ground_truth: bool = False
    nominal_type: str = "Twist"

    @property
    def version(self) -> int:
        """The ROS version: 2 for ``env=ros2`` / ``env=ros2_sim``, else 1."""
        return 2 if self.name == "ros2" else 1

    @staticmethod
    def of(env_cfg: dict) -> "RosSettings":
        keep = {k: v for k, v in env_cfg.items() if k in RosSettings.__dataclass_fields__}
        return RosSettings(**keep)

    def fault_bound(self, name: str) -> float:
        defaults = {"max_pose_age": 0.5, "max_pose_jump": 0.3, "max_heading_jump": 0.5, "max_image_age": 1.0,
                    "command_timeout": 0.25, "startup_timeout": 30.0, "master_check_period": 0.5}
        return float(self.faults.get(name, defaults[name]))


class RosEnv(EnvBase):
    """The robot behind the topics of ``settings``.

    Args:
        settings: topics, frames and fault bounds (:class:`RosSettings`).
        dt: the control period [s] (``cmd_vel`` is published at ``1/dt``).
        resolution: the map's cells [m] (an OccupancyGrid is resampled onto them).
        v_bounds, w_max: the admissible actions ``v ∈ v_bounds``, ``|ω| ≤ w_max``; the stop is the one
            nearest standstill.
        radius: the robot's disc for the exact contact test against a known scene's footprints.
        images: whether the loop needs images (a language detector or depth mapping): then images that stop
            are a fault.
        scene: the scene the robot is known to be in (a simulator behind ROS): F*, footprints and the
            segmentation's object names come from it; ``None`` on a robot.
        external: filter-only mode (``planner=external``): the nominal action arrives on
            ``topics.nominal_in`` (:meth:`nominal`) and no goal is needed.
    """

    closed_loop = True
    live = True
    done = False

    def __init__(self, settings: RosSettings, dt: float, resolution: float, v_bounds: tuple[float, float],
                 w_max: float, radius: float, images: bool = True, scene: Scene | None = None,
                 external: bool = False) -> None:
        if settings.pose_source not in POSE_SOURCES:
            raise ValueError(f"env.pose_source={settings.pose_source!r}: choose from {', '.join(POSE_SOURCES)}")
        if settings.nominal_type not in NOMINAL_TYPES:
            raise ValueError(f"env.nominal_type={settings.nominal_type!r}: choose from {', '.join(NOMINAL_TYPES)}")
        self.settings, self.dt, self.radius, self.external = settings, float(dt), float(radius), bool(external)
        self.resolution = float(resolution)
        self.v_bounds, self.w_max, self.needs_images, self.scene = tuple(v_bounds), float(w_max), images, scene
        self.stop_action = np.array([float(np.clip(0.0, *self.v_bounds)), 0.0])
        self.name = scene.name if scene is not None else settings.node
        self.objects = [] if scene is None else [("floor", "")] + [(b.label, b.description) for b in scene.objects]
        self._lock = threading.Lock()
        self._poses: deque = deque(maxlen=200)              # (stamp [s], received [wall s], pose (3,))
        self._images: dict[str, deque] = {}                 # topic kind -> its latest (stamp, received, array)
        self._rejected: dict[str, str] = {}                 # stream -> why its latest message was refused
        self._jump_at: float | None = None                  # wall time of the latest pose jump
        self._commands: list[str] = []
        self._nominal: tuple[float, np.ndarray] | None = None  # (received [wall s], (v, ω)) from topics.nominal_in
        self._map_msg = None
        self.intrinsics: np.ndarray | None = None
        self.image_size: tuple[int, int] | None = None
        self.base_from_camera = None if settings.base_from_camera is None else np.asarray(settings.base_from_camera, float)
        self.goal = None if settings.goal is None else (float(settings.goal[0]), float(settings.goal[1]))
        self.fault: str | None = None
        self.faults: list[dict] = []
        self._last_sent = -math.inf                          # wall time of the loop's last action
        self._silent = False                                 # the watchdog is standing in for the loop
        self._closed = False
        self._t0: float | None = None
        self._tick = 0
        self._last_maps = -math.inf
        self.t = 0.0
        self._set_fault("starting up: no value function yet (the watchdog sends the stop)")
        self._connect()
        self._wait_ready()

    # --- wiring ----------------------------------------------------------------------------------------------
    def _connect(self) -> None:
        s, topics = self.settings, self.settings.topics
        tf = s.pose_source == "tf" or self.base_from_camera is None
        self.ros = ros = connect(s.version, s.node, tf=tf)
        self.cmd_pub = ros.publisher(topics["cmd_vel"], "Twist", "reliable")
        self._pubs = {"nominal": ros.publisher(topics["nominal"], "Twist"),
                      "failure_set": ros.publisher(topics["failure_set"], "OccupancyGrid", "latched"),
                      "value_slice": ros.publisher(topics["value_slice"], "OccupancyGrid", "latched"),
                      "filter_state": ros.publisher(topics["filter_state"], "String")}
        subs = [(topics["camera_info"], "CameraInfo", self._on_camera_info, "sensor"),
                (topics["language"], "String", self._on_language, "reliable")]
        if self.external:
            subs.append((topics["nominal_in"], s.nominal_type, self._on_nominal, "sensor"))   # any publisher's QoS
        else:
            subs.append((topics["goal"], "PoseStamped", self._on_goal, "latched"))
        if self.needs_images:
            subs += [(topics["rgb"], "Image", lambda m: self._on_image("rgb", cv.colour_image, m), "sensor"),
                     (topics["depth"], "Image", lambda m: self._on_image("depth", cv.depth_image, m), "sensor")]
            if topics.get("segmentation"):
                subs.append((topics["segmentation"], "Image",
                             lambda m: self._on_image("segmentation", cv.label_image, m), "sensor"))
        if topics.get("map"):
            subs.append((topics["map"], "OccupancyGrid", self._on_map, "latched"))
        if s.pose_source == "odometry":
            subs.append((topics["pose"], "Odometry", lambda m: self._on_pose(m.header.stamp, m.pose.pose), "sensor"))
        elif s.pose_source == "pose_with_covariance":
            subs.append((topics["pose"], "PoseWithCovarianceStamped",
                         lambda m: self._on_pose(m.header.stamp, m.pose.pose), "sensor"))
        for topic, kind, callback, qos in subs:
            ros.subscribe(topic, kind, callback, qos)
        threading.Thread(target=self._watch, daemon=True, name="ros-watchdog").start()

    def _wait_ready(self) -> None:
        """Block until pose, camera info, the map (when configured) and the goal have arrived."""
        deadline = time.monotonic() + self.settings.fault_bound("startup_timeout")
        while True:
            missing = self._missing()
            if not missing:
                break
            if time.monotonic() > deadline or self.ros.lost:
                self.close()
                raise TimeoutError(f"env={self.settings.name}: nothing on {', '.join(missing)} within "
                                   f"{self.settings.fault_bound('startup_timeout'):g} s (env.faults.startup_timeout)")
            if self.settings.pose_source == "tf":
                self._poll_tf()
            time.sleep(0.05)
        self.spec = self._map_spec()
        self._floor = (np.zeros(self.spec.shape, bool) if self._map_msg is None
                       else cv.occupancy(self._map_msg, self.spec))
        self.pose = self._poses[-1][2].copy()
        log.info("env=%s: ready — map %s cells at %.2f m, %s, pose (%.2f, %.2f, %.2f)", self.settings.name,
                 self.spec.shape, self.spec.resolution, f"the nominal from {self.settings.topics['nominal_in']}"
                 if self.external else "goal (%.2f, %.2f)" % self.goal, *self.pose)

    def _missing(self) -> list[str]:
        t, s = self.settings.topics, self.settings
        missing = [] if self._poses else [t["pose"] if s.pose_source != "tf" else
                                         f"tf {s.frames['map']} → {s.frames['base']}"]
        if self.intrinsics is None:
            missing.append(t["camera_info"])
        if t.get("map") and self._map_msg is None:
            missing.append(t["map"])
        if self.goal is None and not self.external:
            missing.append(t["goal"])
        if self.needs_images and self.base_from_camera is None and not self._lookup_mount():
            missing.append(f"tf {s.frames['base']} → the camera frame")
        return missing

    def _map_spec(self) -> MapSpec:
        region, res = self.settings.map_region or {}, self.resolution
        if region.get("size") is not None:
            origin = region.get("origin") or (0.0, 0.0)
            return MapSpec.covering(origin, (origin[0] + region["size"][0], origin[1] + region["size"][1]), res)
        info = self._map_msg.info
        o = info.origin.position
        return MapSpec.covering((o.x, o.y), (o.x + info.width * info.resolution, o.y + info.height * info.resolution), res)

    # --- callbacks (the transport's threads) -----------------------------------------------------------------------------
    def _accept(self, stream: str, parse: Callable, msg):
        try:
            value = parse(msg)
        except (cv.MessageError, ValueError, TypeError, AttributeError) as e:
            with self._lock:
                if self._rejected.get(stream) is None:
                    log.error("env=%s: %s message rejected: %s", self.settings.name, stream, e)
                self._rejected[stream] = f"{stream} message rejected: {e}"
            return None
        with self._lock:
            self._rejected.pop(stream, None)
        return value

    def _on_pose(self, stamp, pose_msg) -> None:
        pose = self._accept("pose", cv.planar_pose, pose_msg)
        if pose is not None:
            self._store_pose(cv.seconds(stamp), pose)

    def _store_pose(self, stamp: float, pose: np.ndarray) -> None:
        """Keep a parsed pose (its stamp [s]); a jump from the previous one is a fault."""
        now = time.monotonic()
        with self._lock:
            if self._poses:
                prev = self._poses[-1][2]
                step = float(np.hypot(*(pose[:2] - prev[:2])))
                turn = abs((pose[2] - prev[2] + math.pi) % (2 * math.pi) - math.pi)
                if step > self.settings.fault_bound("max_pose_jump") or turn > self.settings.fault_bound("max_heading_jump"):
                    self._jump_at = now
                    self._jump = f"pose jumped by {step:.2f} m, {turn:.2f} rad"
            self._poses.append((stamp, now, pose))

    def _on_image(self, kind: str, parse: Callable, msg) -> None:
        array = self._accept(kind, parse, msg)
        if array is None:
            return
        size = self.image_size
        if size is not None and (array.shape[1], array.shape[0]) != size:
            with self._lock:
                self._rejected[kind] = (f"{kind} message rejected: {array.shape[1]}×{array.shape[0]} pixels, "
                                        f"camera_info says {size[0]}×{size[1]}")
            return
        with self._lock:
            self._images.setdefault(kind, deque(maxlen=IMAGES_KEPT)).append(
                (cv.seconds(msg.header.stamp), time.monotonic(), array))

    def _on_camera_info(self, msg) -> None:
        got = self._accept("camera_info", cv.intrinsics, msg)
        if got is not None:
            self.intrinsics, self.image_size = got
            self._camera_frame = self.settings.frames.get("camera") or msg.header.frame_id

    def _on_map(self, msg) -> None:
        if self._map_msg is None:                   # the physical map is read once, at start-up
            o = msg.info.origin.position
            try:                                    # parses: sizes agree, axis-aligned
                cv.occupancy(msg, MapSpec((o.x, o.y), max(1e-3, float(msg.info.resolution)), (2, 2)))
                self._map_msg = msg
            except cv.MessageError as e:
                log.error("env=%s: map rejected: %s", self.settings.name, e)

    def _on_language(self, msg) -> None:
        text = " ".join(str(msg.data).split())
        if text:
            with self._lock:
                self._commands.append(text)

    def _on_goal(self, msg) -> None:
        p = msg.pose.position
        if math.isfinite(p.x) and math.isfinite(p.y):
            self.goal = (float(p.x), float(p.y))
        else:
            log.error("env=%s: goal (%s, %s) is not finite; keeping %s", self.settings.name, p.x, p.y, self.goal)

    def _on_nominal(self, msg) -> None:
        """The latest nominal action (``planner=external``); a non-finite one is kept and refused by
        :class:`~safelang.planners.ExternalPlanner` as a stop."""
        v, w = cv.twist_of(msg)
        with self._lock:
            self._nominal = (time.monotonic(), np.array([v, w], dtype=np.float64))

    def nominal(self) -> tuple[np.ndarray, float] | None:
        """The latest nominal action ``(v, ω)`` and its age [s], or ``None`` before the first."""
        with self._lock:
            if self._nominal is None:
                return None
            received, action = self._nominal
            return action.copy(), time.monotonic() - received

    def _lookup_mount(self) -> bool:
        frame = getattr(self, "_camera_frame", None)
        if not frame:
            return False
        found = self.ros.lookup(self.settings.frames["base"], frame)
        if found is not None:
            self.base_from_camera = found[0]
        return found is not None

    def _poll_tf(self) -> None:
        f = self.settings.frames
        found = self.ros.lookup(f["map"], f["base"])
        if found is None:
            return
        m, stamp = found
        with self._lock:
            fresh = not self._poses or self._poses[-1][0] != stamp
        if fresh:                                   # tf repeats its latest: a pose arrives with a new stamp
            self._store_pose(stamp, np.array([m[0, 3], m[1, 3], math.atan2(m[1, 0], m[0, 0])]))

    # --- faults --------------------------------------------------------------------------------------------
    def current_fault(self) -> str | None:
        """Why the robot must stand still now, or ``None`` when pose and images are fresh and sound."""
        b, now = self.settings.fault_bound, time.monotonic()
        if self.ros.lost:
            return self.ros.lost
        with self._lock:
            if "pose" in self._rejected:
                return self._rejected["pose"]
            age = now - self._poses[-1][1] if self._poses else math.inf
            if age > b("max_pose_age"):
                return f"no pose for {age:.2f} s (env.faults.max_pose_age = {b('max_pose_age'):g} s)"
            if self._jump_at is not None:
                if now - self._jump_at <= b("max_pose_age"):
                    return self._jump
                self._jump_at = None
            if self.needs_images:
                for kind in ("rgb", "depth"):
                    if kind in self._rejected:
                        return self._rejected[kind]
                    age = now - self._images[kind][-1][1] if kind in self._images else math.inf
                    if age > b("max_image_age"):
                        return f"no {kind} image for {age:.2f} s (env.faults.max_image_age = {b('max_image_age'):g} s)"
        return None

    def _set_fault(self, fault: str | None) -> None:
        if fault != self.fault:
            (log.warning if fault else log.info)("env=%s t=%.1f s: %s", self.settings.name, self.t,
                                                 f"holding the robot at standstill: {fault}" if fault else "data fresh again: resuming")
            self.faults.append({"t": round(self.t, 3), "fault": fault})
        self.fault = fault

    def _watch(self) -> None:
        """Send the stop whenever the loop is silent; check that ROS is still there (ROS 1: the master)."""
        b = self.settings.fault_bound
        last_check = 0.0
        while not self._closed and not self.ros.shutting_down():
            now = time.monotonic()
            if now - last_check > b("master_check_period"):
                last_check = now
                self.ros.check()
            silent = now - self._last_sent
            if silent > b("command_timeout"):
                self._send(self.stop_action)
                if self._t0 is not None and not self._silent:       # the loop stalled (not start-up)
                    self._silent = True
                    log.warning("env=%s: no action from the loop %s; the watchdog sends the stop", self.settings.name,
                                "since its clock started" if math.isinf(silent) else f"for {silent:.2f} s")
                    self.faults.append({"t": round(self.t, 3), "fault": f"loop silent for > {b('command_timeout'):g} s: "
                                                                         f"watchdog stop"})
            else:
                self._silent = False
            if self.settings.pose_source == "tf":
                self._poll_tf()
            time.sleep(self.dt / 2)

    def _send(self, action) -> None:
        try:
            self.cmd_pub.publish(cv.twist(*action))
        except Exception as e:                      # a closed publisher at shutdown
            log.debug("cmd_vel publish failed: %s", e)

    # --- Env ---------------------------------------------------------------------------------------------
    def reset(self, seed: int | None = 0) -> Observation:
        """Start the wall clock (``t = 0``) at the robot's current pose."""
        self._t0, self._tick, self.t, self.started_unix = time.monotonic(), 0, 0.0, time.time()
        self.pose = self._latest_pose()
        self._set_fault(self.current_fault())
        return self._observation(None)

    def step(self, action) -> Observation:
        """Send ``action`` (or the stop, when :meth:`current_fault` finds one) and return at the next tick."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        fault = self.current_fault()
        if fault is None and (a.shape != (2,) or not np.isfinite(a).all()):
            fault = f"the loop's action {action!r} is not a finite (v, ω) pair"
        self._set_fault(fault)
        command = self.stop_action if fault else np.array([np.clip(a[0], *self.v_bounds),
                                                           np.clip(a[1], -self.w_max, self.w_max)])
        self._send(command)
        self._last_sent = time.monotonic()
        if self.ros.lost:
            raise ConnectionError(f"{self.ros.lost}; the robot was sent a stop (v={command[0]:g}, ω=0) and the run ends")
        self._tick += 1
        wake = self._t0 + self._tick * self.dt
        now = time.monotonic()
        if now < wake:
            time.sleep(wake - now)
        else:                                       # overran: skip to the current tick
            self._tick = int((now - self._t0) / self.dt)
        self.t = self._tick * self.dt
        self.pose = self._latest_pose()
        return self._observation(None)

    def render(self) -> Observation:
        """The latest colour image with the depth (and, where the segmentation topic is configured, the
        segmentation) of the same stamp (:data:`~safelang.sequence.tum.MAX_ASSOCIATION_S`), the camera posed by
        the base pose nearest that stamp; images ``None`` when no such set has arrived (yet)."""
        with self._lock:
            kept = {k: list(v) for k, v in self._images.items()}
        kinds = ("depth", "segmentation") if self.settings.topics.get("segmentation") else ("depth",)
        for stamp, _, rgb in reversed(kept.get("rgb", [])):
            match = {"rgb": (stamp, rgb)}
            for kind in kinds:
                near = [(abs(s - stamp), s, a) for s, _, a in kept.get(kind, [])]
                best = min(near, key=lambda e: e[0], default=None)
                if best is None or best[0] > (MAX_ASSOCIATION_S if kind == "depth" else 1e-3):
                    break
                match[kind] = best[1:]
            else:
                return self._observation(match)
        return self._observation(None)

    def _latest_pose(self) -> np.ndarray:
        with self._lock:
            return self._poses[-1][2].copy()

    def _pose_at(self, stamp: float) -> np.ndarray:
        with self._lock:
            stamps = np.array([p[0] for p in self._poses])
            return self._poses[int(np.argmin(np.abs(stamps - stamp)))][2].copy()

    def _observation(self, frame: dict | None) -> Observation:
        rgb = depth = seg = None
        pose = self.pose
        if frame is not None:
            rgb, depth, seg = frame["rgb"][1], frame["depth"][1], frame.get("segmentation", (None, None))[1]
            pose = self._pose_at(frame["rgb"][0])
        camera = world_from_base(pose) @ (np.eye(4) if self.base_from_camera is None else self.base_from_camera)
        hit = self.scene is not None and disc_overlaps(self.scene.physical, self.pose, self.radius)
        return Observation(rgb=rgb, depth=depth, segmentation=seg, pose=self.pose.copy(),
                           intrinsics=self.intrinsics, world_from_camera=camera, t=self.t, in_collision=hit)

    def take_commands(self) -> list[str]:
        with self._lock:
            out, self._commands = self._commands, []
        return out

    def report(self, row: dict, failure: np.ndarray, value_slice: Callable[[], np.ndarray | None]) -> None:
        """Publish the nominal action and the filter's state each step, F̂ and the value slice every
        ``maps_period`` seconds."""
        stamp, frame = self.ros.now(), self.settings.frames["map"]
        self._pubs["nominal"].publish(cv.twist(row["v_nom"], row["w_nom"]))
        state = {"t": row["t"], "active": bool(row["filter_active"]), "value": row["V"],
                 "value_staleness_s": row["value_staleness_s"], "fault": self.fault}
        self._pubs["filter_state"].publish(self.ros.msg.String(data=json.dumps(state)))
        if time.monotonic() - self._last_maps >= self.settings.maps_period:
            self._last_maps = time.monotonic()
            self._pubs["failure_set"].publish(cv.grid_message(failure, self.spec, stamp, frame))
            unsafe = value_slice()
            if unsafe is not None:
                self._pubs["value_slice"].publish(cv.grid_message(unsafe, self.spec, stamp, frame))

    def floor_plan(self) -> np.ndarray:
        return self._floor.copy()

    def ground_truth(self) -> GroundTruth | None:
        if self.scene is None:
            return None
        physical, semantic = rasterize(self.scene.physical, self.spec), rasterize(self.scene.semantic, self.spec)
        return GroundTruth(self.spec, physical, semantic, physical | semantic)

    def footprints(self):
        return None if self.scene is None else (self.scene.physical, self.scene.semantic)

    def close(self) -> None:
        """Leave a stop as the last command (three times, a period apart), then stop publishing."""
        if self._closed:
            return
        self._closed = True
        for _ in range(3):
            self._send(self.stop_action)
            time.sleep(self.dt / 2)
        if hasattr(self, "ros"):
            self.ros.close()


def world_from_base(pose) -> np.ndarray:
    """``(4, 4)`` of a planar base pose ``(x, y, θ)`` (z = 0)."""
    x, y, th = (float(v) for v in pose)
    out = np.eye(4)
    out[:2, :2] = [[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]
    out[:2, 3] = x, y
    return out
