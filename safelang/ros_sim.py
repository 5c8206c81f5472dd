"""The MuJoCo robot behind ROS topics — the robot side of ``env=ros`` (ROS 1) and ``env=ros2`` (ROS 2) for tests and
demos, as the paper's Habitat node was:

    python -m safelang.ros_sim [--ros 1|2] config=NAME [--camera-rate HZ] [--depth-encoding 32FC1|16UC1] [key=value ...]

It drives the configured scene's robot on the wall clock, executing the latest ``geometry_msgs/Twist`` from
``cmd_vel`` every control period (a command older than ``--command-timeout`` is a stop, as a real base's
firmware does), and publishes what a LoCoBot publishes, on the topic names of ``configs/env/ros_sim.yaml``:
odometry (``nav_msgs/Odometry``, and over ROS 1 tf ``map → base_link``) every period; colour, aligned depth,
camera info and the simulator's segmentation at ``--camera-rate``; over ROS 1 the static camera mount on tf (ROS
2's wheels carry no tf: ``env=ros2_sim`` takes the mount from the same robot description); the floor plan as a
latched ``nav_msgs/OccupancyGrid`` (what mapping would give) and the scene's goal as a latched
``geometry_msgs/PoseStamped``. In another shell: ``python -m safelang.run config=NAME env=ros_sim`` (ROS 1) or
``env=ros2_sim`` (ROS 2). It runs until Ctrl-C, SIGTERM or (ROS 1) the master goes away.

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
    ap.add_argument("--ros", type=int, choices=(1, 2), default=1, help="the ROS version to serve (default 1)")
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
    from safelang.ros import RosUnavailableError
    from safelang.ros.connect import connect

    try:
        schedule = read_schedule(args.faults)
        cfg = compose(*overrides, "env=sim")
        validate(cfg)
        topics = compose(*overrides, "env=ros_sim")["env"]["topics"]
        if not args.camera_rate > 0 or not args.command_timeout > 0:
            raise ConfigError("--camera-rate and --command-timeout must be > 0")
        ros = connect(args.ros, "safelang_sim")
    except (ConfigError, RosUnavailableError, ConnectionError) as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    env = ex.make_env(cfg)
    log_file = None if args.command_log is None else open(args.command_log, "w")
    try:
        serve(ros, env, topics, args, cfg, schedule, log_file)
    except KeyboardInterrupt:
        log.info("interrupted")
    finally:
        env.close()
        ros.close()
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


def serve(ros, env, topics: dict, args, cfg, schedule: list[dict], log_file) -> None:
    """Publish and step until stopped (see the module docstring); ``ros`` a
    :class:`~safelang.ros.transport.Transport`."""
    from safelang.ros import convert as cv
    from safelang.ros.env import world_from_base
    from safelang.sim.robot import world_from_camera

    frame_map, frame_base, frame_camera = "map", "base_link", "camera_color_optical_frame"
    inbox = CommandInbox(args.command_timeout, log_file)
    ros.subscribe(topics["cmd_vel"], "Twist", inbox.put, "reliable")
    pub = {name: ros.publisher(topics[name], "Image", "sensor") for name in ("rgb", "depth", "segmentation")}
    info_pub = ros.publisher(topics["camera_info"], "CameraInfo", "sensor")
    odom_pub = ros.publisher(topics["pose"], "Odometry", "sensor")
    map_pub = ros.publisher(topics["map"], "OccupancyGrid", "latched")
    goal_pub = ros.publisher(topics["goal"], "PoseStamped", "latched")

    env.reset(int(cfg["seed"]))
    now = ros.now()
    mount = world_from_camera(np.zeros(3), env.pan, env.tilt).numpy()          # the camera on the base
    ros.send_transform(frame_base, frame_camera, mount, now, static=True)
    map_pub.publish(cv.grid_message(env.floor_plan(), env.spec, now, frame_map))
    goal_pub.publish(ros.msg.PoseStamped(header=cv.header(now, frame_map), pose=cv.pose_message((*env.goal, 0.0))))
    camera_every = max(1, int(round(1.0 / (args.camera_rate * env.dt))))
    log.info("%s: serving %s over ROS %d at %g Hz (camera %g Hz), goal (%.2f, %.2f)", env.name, topics["cmd_vel"],
             ros.version, 1 / env.dt, 1 / (camera_every * env.dt), *env.goal)
    start, tick, last_check, injected = time.monotonic(), 0, time.monotonic(), set()
    while not ros.shutting_down():
        command = inbox.command()
        if tick > 0:
            env.step(command)
        stamp = ros.now()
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
        odom = ros.msg.Odometry(header=cv.header(stamp, frame_map), child_frame_id=frame_base)
        odom.pose.pose = cv.pose_message(pose)
        odom.twist.twist = cv.twist(*command)
        if "pose_silence" not in faults:
            odom_pub.publish(odom)
            ros.send_transform(frame_map, frame_base, world_from_base(env.pose), stamp)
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
        if time.monotonic() - last_check > 1.0:
            last_check = time.monotonic()
            if ros.check():                 # keep executing for a moment: the node's last stop arrives peer-to-peer
                log.info("%s: stopping in 2 s", ros.lost)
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
