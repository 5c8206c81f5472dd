"""A robot over ROS 1 as an :class:`~safelang.env.Env` (``env=ros``; the topics of ``configs/env/ros.yaml``).

It subscribes to colour and aligned depth (``sensor_msgs/Image``), ``sensor_msgs/CameraInfo``, the robot's pose
(``nav_msgs/Odometry``, ``geometry_msgs/PoseWithCovarianceStamped`` or tf ``map → base_link``), an optional
``nav_msgs/OccupancyGrid`` (the physical map, read at start-up: unknown is failure), language commands
(``std_msgs/String``, one command per message) and the goal (``geometry_msgs/PoseStamped``); it publishes the
action it is given on ``cmd_vel`` (``geometry_msgs/Twist``) once per control period, and what the loop reports:
the nominal action, F̂ and the value's unsafe slice at the robot's heading (``nav_msgs/OccupancyGrid``) and the
filter's state (``std_msgs/String``, JSON).

Safety fails closed. Whenever the data the filter relies on is not fresh and sound — no pose for longer than
``faults.max_pose_age``, a pose that jumps, images that stop or do not parse, a non-finite or malformed message —
:meth:`step` sends the admissible action nearest standstill instead of the filter's and :attr:`fault` says
why; it resumes by itself when the data is fresh again. A watchdog thread sends the same stop whenever the loop
has sent nothing for ``faults.command_timeout`` (starting up, before the first value; a stalled loop). A dying
master: the stop, then :class:`ConnectionError` (the loop writes its results and ends); Ctrl-C and every other
end leave a stop as the last message on ``cmd_vel``.

Time is the wall clock: :attr:`t` is the control tick since :meth:`reset` times ``dt``; :meth:`step` returns at
the next tick (ticks the loop overran are skipped, not replayed).
"""
from __future__ import annotations

import json
import logging
import math
import signal
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from safelang.env import EnvBase, GroundTruth, Observation
from safelang.maps import MapSpec, rasterize
from safelang.ros import require_ros
from safelang.ros import convert as cv
from safelang.sim.scenes import Scene, disc_overlaps

log = logging.getLogger(__name__)

POSE_SOURCES = ("odometry", "pose_with_covariance", "tf")


@dataclass
class RosSettings:
    """``env.*`` of ``configs/env/ros.yaml`` (topic names, frames, fault bounds; see that file)."""

    topics: dict
    pose_source: str = "odometry"
    frames: dict = field(default_factory=lambda: {"map": "map", "base": "base_link", "camera": None})
    base_from_camera: list | None = None
    map_region: dict = field(default_factory=lambda: {"origin": None, "size": None})
    goal: list | None = None
    faults: dict = field(default_factory=dict)
    maps_period: float = 1.0
    node: str = "safelang"
    ground_truth: bool = False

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
    """

    closed_loop = True
    live = True
    done = False

    def __init__(self, settings: RosSettings, dt: float, resolution: float, v_bounds: tuple[float, float],
                 w_max: float, radius: float, images: bool = True, scene: Scene | None = None) -> None:
        rospy = require_ros()
        if settings.pose_source not in POSE_SOURCES:
            raise ValueError(f"env.pose_source={settings.pose_source!r}: choose from {', '.join(POSE_SOURCES)}")
        self.rospy, self.settings, self.dt, self.radius = rospy, settings, float(dt), float(radius)
        self.resolution = float(resolution)
        self.v_bounds, self.w_max, self.needs_images, self.scene = tuple(v_bounds), float(w_max), images, scene
        self.stop_action = np.array([float(np.clip(0.0, *self.v_bounds)), 0.0])
        self.name = scene.name if scene is not None else settings.node
        self.objects = [] if scene is None else [("floor", "")] + [(b.label, b.description) for b in scene.objects]
        self._lock = threading.Lock()
        self._poses: deque = deque(maxlen=200)              # (stamp [s], received [wall s], pose (3,))
        self._images: dict[str, tuple] = {}                 # topic kind -> (stamp, received, array)
        self._rejected: dict[str, str] = {}                 # stream -> why its latest message was refused
        self._jump_at: float | None = None                  # wall time of the latest pose jump
        self._commands: list[str] = []
        self._map_msg = None
        self.intrinsics: np.ndarray | None = None
        self.image_size: tuple[int, int] | None = None
        self.base_from_camera = None if settings.base_from_camera is None else np.asarray(settings.base_from_camera, float)
        self.goal = None if settings.goal is None else (float(settings.goal[0]), float(settings.goal[1]))
        self.fault: str | None = None
        self.faults: list[dict] = []
        self._last_sent = -math.inf                          # wall time of the loop's last action
        self._master_lost = False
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
        import rosgraph
        from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist
        from nav_msgs.msg import OccupancyGrid, Odometry
        from sensor_msgs.msg import CameraInfo, Image
        from std_msgs.msg import String

        rospy, s, topics = self.rospy, self.settings, self.settings.topics
        master = rosgraph.Master(f"/{s.node}")
        if not master.is_online():
            raise ConnectionError(f"no ROS master at {rosgraph.get_master_uri()} (start one with `rosmaster --core` "
                                  f"or `roscore`, or set ROS_MASTER_URI)")
        if not rospy.core.is_initialized():
            rospy.init_node(s.node, anonymous=False, disable_signals=True)   # Ctrl-C stays Python's
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.SIG_IGN):
            # started in the background of a script (SIGINT inherited as ignored): a robot's node must still stop
            # on Ctrl-C and on the SIGINT roslaunch stops it with
            signal.signal(signal.SIGINT, signal.default_int_handler)
            log.info("env=ros: SIGINT was ignored by the parent process; the node stops on it again")
        self._master = master
        self.cmd_pub = rospy.Publisher(topics["cmd_vel"], Twist, queue_size=1)
        self._pubs = {"nominal": rospy.Publisher(topics["nominal"], Twist, queue_size=1),
                      "failure_set": rospy.Publisher(topics["failure_set"], OccupancyGrid, queue_size=1, latch=True),
                      "value_slice": rospy.Publisher(topics["value_slice"], OccupancyGrid, queue_size=1, latch=True),
                      "filter_state": rospy.Publisher(topics["filter_state"], String, queue_size=1)}
        subs = [(topics["camera_info"], CameraInfo, self._on_camera_info),
                (topics["language"], String, self._on_language), (topics["goal"], PoseStamped, self._on_goal)]
        if self.needs_images:
            subs += [(topics["rgb"], Image, lambda m: self._on_image("rgb", cv.colour_image, m)),
                     (topics["depth"], Image, lambda m: self._on_image("depth", cv.depth_image, m))]
            if topics.get("segmentation"):
                subs.append((topics["segmentation"], Image, lambda m: self._on_image("segmentation", cv.label_image, m)))
        if topics.get("map"):
            subs.append((topics["map"], OccupancyGrid, self._on_map))
        if s.pose_source == "odometry":
            subs.append((topics["pose"], Odometry, lambda m: self._on_pose(m.header.stamp, m.pose.pose)))
        elif s.pose_source == "pose_with_covariance":
            subs.append((topics["pose"], PoseWithCovarianceStamped, lambda m: self._on_pose(m.header.stamp, m.pose.pose)))
        self._subs = [rospy.Subscriber(name, kind, cb, queue_size=2, buff_size=2 ** 24) for name, kind, cb in subs]
        self._tf = None
        if s.pose_source == "tf" or self.base_from_camera is None:
            import tf2_ros

            self._tf = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
            self._tf_listener = tf2_ros.TransformListener(self._tf)
        threading.Thread(target=self._watch, daemon=True, name="ros-watchdog").start()

    def _wait_ready(self) -> None:
        """Block until pose, camera info, the map (when configured) and the goal have arrived."""
        deadline = time.monotonic() + self.settings.fault_bound("startup_timeout")
        while True:
            missing = self._missing()
            if not missing:
                break
            if time.monotonic() > deadline or self._master_lost:
                self.close()
                raise TimeoutError(f"env=ros: nothing on {', '.join(missing)} within "
                                   f"{self.settings.fault_bound('startup_timeout'):g} s (env.faults.startup_timeout)")
            if self.settings.pose_source == "tf":
                self._poll_tf()
            time.sleep(0.05)
        self.spec = self._map_spec()
        self._floor = (np.zeros(self.spec.shape, bool) if self._map_msg is None
                       else cv.occupancy(self._map_msg, self.spec))
        self.pose = self._poses[-1][2].copy()
        log.info("env=ros: ready — map %s cells at %.2f m, goal (%.2f, %.2f), pose (%.2f, %.2f, %.2f)",
                 self.spec.shape, self.spec.resolution, *self.goal, *self.pose)

    def _missing(self) -> list[str]:
        t, s = self.settings.topics, self.settings
        missing = [] if self._poses else [t["pose"] if s.pose_source != "tf" else
                                         f"tf {s.frames['map']} → {s.frames['base']}"]
        if self.intrinsics is None:
            missing.append(t["camera_info"])
        if t.get("map") and self._map_msg is None:
            missing.append(t["map"])
        if self.goal is None:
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

    # --- callbacks (rospy's threads) ---------------------------------------------------------------------------
    def _accept(self, stream: str, parse: Callable, msg):
        try:
            value = parse(msg)
        except (cv.MessageError, ValueError, TypeError, AttributeError) as e:
            with self._lock:
                if self._rejected.get(stream) is None:
                    log.error("env=ros: %s message rejected: %s", stream, e)
                self._rejected[stream] = f"{stream} message rejected: {e}"
            return None
        with self._lock:
            self._rejected.pop(stream, None)
        return value

    def _on_pose(self, stamp, pose_msg) -> None:
        pose = self._accept("pose", cv.planar_pose, pose_msg)
        if pose is None:
            return
        now = time.monotonic()
        with self._lock:
            if self._poses:
                prev = self._poses[-1][2]
                step = float(np.hypot(*(pose[:2] - prev[:2])))
                turn = abs((pose[2] - prev[2] + math.pi) % (2 * math.pi) - math.pi)
                if step > self.settings.fault_bound("max_pose_jump") or turn > self.settings.fault_bound("max_heading_jump"):
                    self._jump_at = now
                    self._jump = f"pose jumped by {step:.2f} m, {turn:.2f} rad"
            self._poses.append((stamp.to_sec(), now, pose))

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
            self._images[kind] = (msg.header.stamp.to_sec(), time.monotonic(), array, msg.header.frame_id)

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
                log.error("env=ros: map rejected: %s", e)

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
            log.error("env=ros: goal (%s, %s) is not finite; keeping %s", p.x, p.y, self.goal)

    def _lookup_mount(self) -> bool:
        frame = getattr(self, "_camera_frame", None)
        if self._tf is None or not frame:
            return False
        try:
            tf = self._tf.lookup_transform(self.settings.frames["base"], frame, self.rospy.Time(0))
        except Exception:                           # not (yet) on tf
            return False
        self.base_from_camera = cv.transform_matrix(tf.transform)
        return True

    def _poll_tf(self) -> None:
        f = self.settings.frames
        try:
            tf = self._tf.lookup_transform(f["map"], f["base"], self.rospy.Time(0))
        except Exception:
            return
        from geometry_msgs.msg import Pose

        pose = Pose(position=tf.transform.translation, orientation=tf.transform.rotation)
        if not self._poses or self._poses[-1][0] != tf.header.stamp.to_sec():
            self._on_pose(tf.header.stamp, pose)

    # --- faults --------------------------------------------------------------------------------------------
    def current_fault(self) -> str | None:
        """Why the robot must stand still now, or ``None`` when pose and images are fresh and sound."""
        b, now = self.settings.fault_bound, time.monotonic()
        if self._master_lost:
            return "ROS master unreachable"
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
                    age = now - self._images[kind][1] if kind in self._images else math.inf
                    if age > b("max_image_age"):
                        return f"no {kind} image for {age:.2f} s (env.faults.max_image_age = {b('max_image_age'):g} s)"
        return None

    def _set_fault(self, fault: str | None) -> None:
        if fault != self.fault:
            (log.warning if fault else log.info)("env=ros t=%.1f s: %s", self.t,
                                                 f"holding the robot at standstill: {fault}" if fault else "data fresh again: resuming")
            self.faults.append({"t": round(self.t, 3), "fault": fault})
        self.fault = fault

    def _watch(self) -> None:
        """Send the stop whenever the loop is silent; check the master."""
        b = self.settings.fault_bound
        last_check = 0.0
        while not self._closed and not self.rospy.is_shutdown():
            now = time.monotonic()
            if now - last_check > b("master_check_period"):
                last_check = now
                try:
                    self._master.getPid()
                except Exception:
                    if not self._master_lost:
                        log.error("env=ros: the ROS master stopped answering")
                    self._master_lost = True
            silent = now - self._last_sent
            if silent > b("command_timeout"):
                self._send(self.stop_action)
                if self._t0 is not None and not self._silent:       # the loop stalled (not start-up)
                    self._silent = True
                    log.warning("env=ros: no action from the loop for %.2f s; the watchdog sends the stop", silent)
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
        if self._master_lost:
            raise ConnectionError(f"the ROS master stopped answering; the robot was sent a stop "
                                  f"(v={command[0]:g}, ω=0) and the run ends")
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
        """The latest colour/depth pair (and segmentation), the camera posed by the base pose nearest the
        image's stamp; images ``None`` when there are none yet."""
        with self._lock:
            frame = {k: v for k, v in self._images.items()}
        return self._observation(frame if "rgb" in frame and "depth" in frame else None)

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
            rgb, depth = frame["rgb"][2], frame["depth"][2]
            pose = self._pose_at(frame["rgb"][0])
            if "segmentation" in frame and abs(frame["segmentation"][0] - frame["rgb"][0]) < 1e-3:
                seg = frame["segmentation"][2]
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
        from std_msgs.msg import String

        stamp, frame = self.rospy.Time.now(), self.settings.frames["map"]
        self._pubs["nominal"].publish(cv.twist(row["v_nom"], row["w_nom"]))
        state = {"t": row["t"], "active": bool(row["filter_active"]), "value": row["V"],
                 "value_staleness_s": row["value_staleness_s"], "fault": self.fault}
        self._pubs["filter_state"].publish(String(data=json.dumps(state)))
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
        for sub in getattr(self, "_subs", []):
            sub.unregister()


def world_from_base(pose) -> np.ndarray:
    """``(4, 4)`` of a planar base pose ``(x, y, θ)`` (z = 0)."""
    x, y, th = (float(v) for v in pose)
    out = np.eye(4)
    out[:2, :2] = [[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]
    out[:2, 3] = x, y
    return out
