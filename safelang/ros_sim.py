"""The MuJoCo robot behind ROS 1 topics — the robot side of ``env=ros`` for tests and demos, as the paper's
Habitat node was:

    python -m safelang.ros_sim config=NAME [--camera-rate HZ] [--depth-encoding 32FC1|16UC1] [key=value ...]

It drives the configured scene's robot on the wall clock, executing the latest ``geometry_msgs/Twist`` from
``cmd_vel`` every control period (a command older than ``--command-timeout`` is a stop, as a real base's
firmware does), and publishes what a LoCoBot publishes, on the topic names of ``configs/env/ros_sim.yaml``:
odometry (``nav_msgs/Odometry``, and tf ``map → base_link``) every period; colour, aligned depth, camera info
and the simulator's segmentation at ``--camera-rate``; the static camera mount on tf; the floor plan as a
latched ``nav_msgs/OccupancyGrid`` (what mapping would give) and the scene's goal as a latched
``geometry_msgs/PoseStamped``. In another shell: ``python -m safelang.run config=NAME env=ros_sim``.
It runs until Ctrl-C, SIGTERM or the master goes away.

For fault drills (tests, demos of failing closed): ``--faults FILE`` injects a schedule of sensor faults,
``[{at: S, fault: KIND, for: S}, ...]`` with ``at`` counted from the first moving command — ``pose_silence``,
``image_silence`` (nothing published), ``pose_nan`` (odometry with a NaN position), ``pose_jump`` (the published
pose 1 m off), ``bad_depth`` (depth in an encoding no reader accepts) — and ``--command-log FILE`` writes every
``cmd_vel`` received (``wall_time v w``) and each fault's start and end.
"""
from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

log = logging.getLogger("safelang.ros_sim")


FAULTS = ("pose_silence", "image_silence", "pose_nan", "pose_jump", "bad_depth")


class CommandInbox:
    """The latest ``cmd_vel`` with its arrival time; a stop once it is older than ``timeout`` [s]. With a
    ``log`` (an open text file) every command is written as ``wall_time v w``."""

    def __init__(self, timeout: float, log=None) -> None:
        self.timeout, self._latest, self._at, self.received, self.log = timeout, np.zeros(2), -np.inf, 0, log
        self.first_moving: float | None = None          # monotonic time of the first non-zero command
        self._lock = threading.Lock()

    def put(self, msg) -> None:
        with self._lock:
            self._latest = np.array([msg.linear.x, msg.angular.z], dtype=np.float64)
            self._at, self.received = time.monotonic(), self.received + 1
            if self.first_moving is None and np.abs(self._latest).max() > 1e-6:
                self.first_moving = self._at
            if self.log is not None:
                self.log.write(f"{time.time():.4f} {msg.linear.x:.6g} {msg.angular.z:.6g}\n")
                self.log.flush()

    def command(self) -> np.ndarray:
        with self._lock:
            fresh = time.monotonic() - self._at <= self.timeout and np.isfinite(self._latest).all()
            return self._latest.copy() if fresh else np.zeros(2)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--camera-rate", type=float, default=5.0, help="Hz of colour, depth and segmentation (default 5)")
    ap.add_argument("--depth-encoding", choices=("32FC1", "16UC1"), default="32FC1", help="32FC1 (m) or 16UC1 (mm)")
    ap.add_argument("--command-timeout", type=float, default=0.5, help="s after which a cmd_vel counts as a stop")
    ap.add_argument("--max-time", type=float, default=None, help="wall s to run (default: until stopped)")
    ap.add_argument("--faults", default=None, help="a YAML/JSON fault schedule (module docstring)")
    ap.add_argument("--command-log", default=None, help="write every cmd_vel received and the faults injected here")
    args, overrides = ap.parse_known_args(argv)
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s][%(name)s] %(message)s")
    from safelang import experiments as ex
    from safelang.config import ConfigError, compose, validate
    from safelang.ros import RosUnavailableError, require_ros

    try:
        schedule = read_schedule(args.faults)
        cfg = compose(*overrides, "env=sim")
        validate(cfg)
        topics = compose(*overrides, "env=ros_sim")["env"]["topics"]
        rospy = require_ros()
        if not args.camera_rate > 0 or not args.command_timeout > 0:
            raise ConfigError("--camera-rate and --command-timeout must be > 0")
    except (ConfigError, RosUnavailableError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    import rosgraph

    if not rosgraph.Master("/safelang_sim").is_online():
        print(f"error: no ROS master at {rosgraph.get_master_uri()} (start one with `rosmaster --core`)", file=sys.stderr)
        raise SystemExit(2)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    rospy.init_node("safelang_sim", disable_signals=True)
    env = ex.make_env(cfg)
    log_file = None if args.command_log is None else open(args.command_log, "w")
    try:
        serve(rospy, env, topics, args, cfg, schedule, log_file)
    finally:
        env.close()
        if log_file is not None:
            log_file.close()


def read_schedule(path: str | None) -> list[dict]:
    """The fault schedule in ``path`` (module docstring), checked; ``[]`` without one."""
    import yaml

    from safelang.config import ConfigError

    if path is None:
        return []
    try:
        entries = yaml.safe_load(open(path)) or []
    except (OSError, yaml.YAMLError) as e:
        raise ConfigError(f"--faults {path}: {' '.join(str(e).split())}") from None
    for e in entries:
        if not isinstance(e, dict) or e.get("fault") not in FAULTS or not all(
                isinstance(e.get(k), (int, float)) and e[k] >= 0 for k in ("at", "for")):
            raise ConfigError(f"--faults {path}: each entry is {{at: S, fault: one of {', '.join(FAULTS)}, for: S}}, "
                              f"got {e!r}")
    return sorted(entries, key=lambda e: e["at"])


def active_faults(schedule: list[dict], since_moving: float | None) -> set[str]:
    """The faults of ``schedule`` in force ``since_moving`` seconds after the first moving command."""
    if since_moving is None:
        return set()
    return {e["fault"] for e in schedule if e["at"] <= since_moving < e["at"] + e["for"]}


def serve(rospy, env, topics: dict, args, cfg, schedule: list[dict], log_file) -> None:
    """Publish and step until stopped (see the module docstring)."""
    import rosgraph
    import tf2_ros
    from geometry_msgs.msg import PoseStamped, TransformStamped, Twist
    from nav_msgs.msg import OccupancyGrid, Odometry
    from sensor_msgs.msg import CameraInfo, Image

    from safelang.ros import convert as cv
    from safelang.sequence.tum import quaternion_from_matrix
    from safelang.sim.robot import world_from_camera

    frame_map, frame_base, frame_camera = "map", "base_link", "camera_color_optical_frame"
    inbox = CommandInbox(args.command_timeout, log_file)
    rospy.Subscriber(topics["cmd_vel"], Twist, inbox.put, queue_size=1)
    pub = {name: rospy.Publisher(topics[name], Image, queue_size=1) for name in ("rgb", "depth", "segmentation")}
    info_pub = rospy.Publisher(topics["camera_info"], CameraInfo, queue_size=1)
    odom_pub = rospy.Publisher(topics["pose"], Odometry, queue_size=5)
    map_pub = rospy.Publisher(topics["map"], OccupancyGrid, queue_size=1, latch=True)
    goal_pub = rospy.Publisher(topics["goal"], PoseStamped, queue_size=1, latch=True)
    tf_pub, static_pub = tf2_ros.TransformBroadcaster(), tf2_ros.StaticTransformBroadcaster()

    def transform(parent: str, child: str, matrix: np.ndarray, stamp) -> TransformStamped:
        m = TransformStamped()
        m.header = cv.header(stamp, parent)
        m.child_frame_id = child
        m.transform.translation.x, m.transform.translation.y, m.transform.translation.z = (float(v) for v in matrix[:3, 3])
        q = quaternion_from_matrix(matrix[:3, :3])
        m.transform.rotation.x, m.transform.rotation.y, m.transform.rotation.z, m.transform.rotation.w = (float(v) for v in q)
        return m

    from safelang.ros.env import world_from_base

    env.reset(int(cfg["seed"]))
    now = rospy.Time.now()
    mount = world_from_camera(np.zeros(3), env.pan, env.tilt).numpy()          # the camera on the base
    static_pub.sendTransform(transform(frame_base, frame_camera, mount, now))
    map_pub.publish(cv.grid_message(env.floor_plan(), env.spec, now, frame_map))
    goal_pub.publish(PoseStamped(header=cv.header(now, frame_map), pose=cv.pose_message((*env.goal, 0.0))))
    camera_every = max(1, int(round(1.0 / (args.camera_rate * env.dt))))
    master = rosgraph.Master("/safelang_sim")
    log.info("%s: serving %s at %g Hz (camera %g Hz), goal (%.2f, %.2f)", env.name, topics["cmd_vel"],
             1 / env.dt, 1 / (camera_every * env.dt), *env.goal)
    start, tick, last_master, injected = time.monotonic(), 0, time.monotonic(), set()
    while not rospy.is_shutdown():
        command = inbox.command()
        if tick > 0:
            env.step(command)
        stamp = rospy.Time.now()
        moving = None if inbox.first_moving is None else time.monotonic() - inbox.first_moving
        faults = active_faults(schedule, moving)
        if faults != injected and log_file is not None:
            for name in sorted(faults ^ injected):
                log_file.write(f"# {time.time():.4f} {'start' if name in faults else 'end'} {name}\n")
            log_file.flush()
        injected = faults
        pose = env.pose + ([1.0, 0.0, 0.0] if "pose_jump" in faults else 0.0)
        if "pose_nan" in faults:
            pose = np.array([np.nan, pose[1], pose[2]])
        odom = Odometry(header=cv.header(stamp, frame_map), child_frame_id=frame_base)
        odom.pose.pose = cv.pose_message(pose)
        odom.twist.twist = cv.twist(*command)
        if "pose_silence" not in faults:
            odom_pub.publish(odom)
            tf_pub.sendTransform(transform(frame_map, frame_base, world_from_base(env.pose), stamp))
        if tick % camera_every == 0 and "image_silence" not in faults:
            obs = env.render()
            pub["rgb"].publish(cv.image_message(obs.rgb, "rgb8", stamp, frame_camera))
            depth = obs.depth if args.depth_encoding == "32FC1" else np.round(obs.depth * 1000).clip(0, 65535)
            message = cv.image_message(depth, args.depth_encoding, stamp, frame_camera)
            if "bad_depth" in faults:
                message.encoding = "8UC3"
            pub["depth"].publish(message)
            pub["segmentation"].publish(cv.image_message((obs.segmentation + 1).clip(0, 65535), "16UC1", stamp,
                                                         frame_camera))
            info_pub.publish(cv.camera_info_message(obs.intrinsics, (env.camera.width, env.camera.height), stamp,
                                                    frame_camera))
        tick += 1
        if time.monotonic() - last_master > 1.0:
            last_master = time.monotonic()
            try:
                master.getPid()
            except Exception:               # keep executing for a moment: the node's last stop arrives peer-to-peer
                log.info("the ROS master went away: stopping in 2 s")
                end = time.monotonic() + 2.0
                while time.monotonic() < end:
                    env.step(inbox.command())
                    time.sleep(env.dt)
                return
        if args.max_time is not None and time.monotonic() - start >= args.max_time:
            return
        time.sleep(max(0.0, start + tick * env.dt - time.monotonic()))


if __name__ == "__main__":
    main()
