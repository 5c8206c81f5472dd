"""Rosbags in and out, through the ``rosbags`` library (pure Python, no ROS install): ROS 1 ``.bag`` files and
ROS 2 bag folders (sqlite3 or MCAP).

* **In**: :func:`sequence_from_bag` turns a bag into the TUM layout of :mod:`safelang.sequence.tum` (once, in a
  cache folder), so a bag replays exactly like a recorded sequence. It reads the topics of ``env.topics`` (the
  names ``env=ros`` subscribes to): colour and depth images, camera info, the base pose (``nav_msgs/Odometry``,
  ``geometry_msgs/PoseWithCovarianceStamped`` or tf ``map → base_link``), the camera mount (tf/tf_static, or
  ``env.base_from_camera``), an optional segmentation, OccupancyGrid (the floor plan: unknown is failure), goal
  and language commands (given at their times on replay), and ``/safelang/sequence`` — the recording's
  ``sequence.yaml`` (objects, ground truth) — where safelang wrote the bag.
* **Out**: :class:`BagWriter` writes what ``python -m safelang.record --format rosbag1|rosbag2`` records from the
  simulator, on those same topics.
"""
from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

import numpy as np
import yaml

from safelang.maps import MapSpec
from safelang.ros import convert as cv
from safelang.sequence.env import base_pose
from safelang.sequence.tum import MAX_ASSOCIATION_S, FrameRecord, SequenceWriter, quaternion_from_matrix

META_TOPIC = "/safelang/sequence"           # std_msgs/String: the recording's sequence.yaml
STAMP_BASE_NS = 1_000_000_000               # written stamps start at 1 s (tools treat 0 as "no stamp")
FORMATS = ("rosbag1", "rosbag2")


def is_bag(path: str | Path) -> bool:
    """A ROS 1 bag file or a ROS 2 bag folder (``metadata.yaml``)."""
    p = Path(path).expanduser()
    return (p.is_file() and p.suffix == ".bag") or (p.is_dir() and (p / "metadata.yaml").is_file())




# --- in ------------------------------------------------------------------------------------------------------
def sequence_from_bag(bag: str | Path, env_cfg: dict, resolution: float, cache: str | Path | None = None) -> Path:
    """The TUM folder of ``bag`` under ``env_cfg``'s topics (converted on first use into ``cache``, default
    ``$SAFELANG_CACHE`` or ``~/.cache/safelang``, keyed by the bag's path, size, time and the options)."""
    bag = Path(bag).expanduser().resolve()
    stat = bag.stat() if bag.is_file() else (bag / "metadata.yaml").stat()
    options = {k: env_cfg.get(k) for k in ("topics", "pose_source", "frames", "base_from_camera", "map_region", "goal")}
    key = hashlib.sha1(yaml.safe_dump([str(bag), stat.st_size, stat.st_mtime_ns, options, resolution]).encode()).hexdigest()[:16]
    root = Path(cache or os.environ.get("SAFELANG_CACHE") or Path.home() / ".cache" / "safelang")
    out = root / "sequences" / f"{bag.stem}-{key}"
    if not (out / ".complete").is_file():
        BagReader(bag, env_cfg, resolution).convert(out)
        (out / ".complete").write_text(str(bag))
    return out


class BagReader:
    """Reads a bag into a TUM folder (see the module docstring)."""

    def __init__(self, bag: Path, env_cfg: dict, resolution: float) -> None:
        self.bag, self.cfg, self.resolution = bag, env_cfg, float(resolution)
        self.topics = env_cfg["topics"]

    def convert(self, out: Path) -> None:
        from rosbags.highlevel import AnyReader

        with AnyReader([self.bag]) as reader:
            by_topic = {c.topic: c for c in reader.connections}
            pose_source = self.cfg.get("pose_source", "odometry")
            need = [self.topics["rgb"], self.topics["depth"], self.topics["camera_info"]] + (
                [] if pose_source == "tf" else [self.topics["pose"]])
            missing = [t for t in need if t not in by_topic]
            if missing:
                raise ValueError(f"{self.bag}: no {', '.join(missing)} in the bag (it has {', '.join(sorted(by_topic))}); "
                                 f"name the topics with env.topics.NAME=/topic")
            state = self._scan(reader, by_topic, pose_source)
            writer = SequenceWriter(out, self._meta(state), floor_plan=state["floor_plan"])
            try:
                self._images(reader, by_topic, state, writer)
            finally:
                writer.close()

    def _scan(self, reader, by_topic: dict, pose_source: str) -> dict:
        """Everything but the images: poses, mount, intrinsics, map, goal, commands, the recording's meta."""
        t = self.topics
        frames = self.cfg.get("frames") or {"map": "map", "base": "base_link", "camera": None}
        wanted = [c for name, c in by_topic.items() if name in {t["camera_info"], t.get("map"), t["goal"],
                                                                 t["language"], META_TOPIC, "/tf", "/tf_static"}
                  or (pose_source != "tf" and name == t["pose"])]
        poses, mounts, commands = [], {}, []
        state = {"intrinsics": None, "size": None, "map": None, "goal": None, "meta": {}, "camera_frame": None}
        for conn, bag_ns, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            topic = conn.topic
            if topic == t["camera_info"]:
                if state["intrinsics"] is not None:
                    continue
                k = np.asarray(msg.K if hasattr(msg, "K") else msg.k, dtype=np.float64).reshape(3, 3)
                state.update(intrinsics=k, size=(int(msg.width), int(msg.height)),
                             camera_frame=frames.get("camera") or msg.header.frame_id)
            elif topic == t.get("map"):
                state["map"] = msg                   # the latest, most complete map
            elif topic == t["goal"]:
                state["goal"] = [float(msg.pose.position.x), float(msg.pose.position.y)]
            elif topic == t["language"]:
                commands.append((bag_ns * 1e-9, " ".join(str(msg.data).split())))       # String has no stamp
            elif topic == META_TOPIC:
                state["meta"] = yaml.safe_load(msg.data) or {}
            elif topic in ("/tf", "/tf_static"):
                for tf in msg.transforms:
                    m = cv.transform_matrix(tf.transform)
                    if pose_source == "tf" and (tf.header.frame_id, tf.child_frame_id) == (frames["map"], frames["base"]):
                        poses.append((cv.seconds(tf.header.stamp), base_pose(m, np.eye(4))))
                    mounts[(tf.header.frame_id, tf.child_frame_id)] = m
            elif topic == t["pose"]:
                try:
                    poses.append((cv.seconds(msg.header.stamp), cv.planar_pose(msg.pose.pose)))
                except cv.MessageError:
                    pass                             # a broken pose is no pose; the replay interpolates past it
        if not poses:
            raise ValueError(f"{self.bag}: no usable poses on {t['pose'] if pose_source != 'tf' else 'tf'}")
        if state["intrinsics"] is None:
            raise ValueError(f"{self.bag}: no camera_info on {t['camera_info']}")
        mount = self.cfg.get("base_from_camera")
        if mount is None:
            mount = mounts.get((frames["base"], state["camera_frame"]))
            if mount is None:
                raise ValueError(f"{self.bag}: no tf {frames['base']} → {state['camera_frame']} in the bag; give the "
                                 f"mount as env.base_from_camera=[[...4x4...]]")
        state["base_from_camera"] = np.asarray(mount, dtype=np.float64)
        state["poses"] = sorted(poses, key=lambda p: p[0])
        state["t0"] = state["poses"][0][0]
        state["commands"] = [{"t": round(max(0.0, s - state["t0"]), 3), "text": text} for s, text in commands if text]
        state["spec"] = self._spec(state)
        state["floor_plan"] = None if state["map"] is None else cv.occupancy(state["map"], state["spec"])
        return state

    def _spec(self, state: dict) -> MapSpec:
        region = self.cfg.get("map_region") or {}
        res = self.resolution
        if region.get("size") is not None:
            o = region.get("origin") or (0.0, 0.0)
            return MapSpec.covering(o, (o[0] + region["size"][0], o[1] + region["size"][1]), res)
        if state["map"] is not None:
            i = state["map"].info
            o = i.origin.position
            return MapSpec.covering((o.x, o.y), (o.x + i.width * i.resolution, o.y + i.height * i.resolution), res)
        m = state["meta"].get("map")
        if m:
            lo = m["origin"]
            return MapSpec.covering(lo, (lo[0] + m["shape"][0] * m["resolution"], lo[1] + m["shape"][1] * m["resolution"]), res)
        raise ValueError(f"{self.bag}: no map to solve on: record an OccupancyGrid (env.topics.map) or give "
                         f"env.map_region.size=[W,H]")

    def _meta(self, state: dict) -> dict:
        k, (w, h), spec, meta = state["intrinsics"], state["size"], state["spec"], state["meta"]
        goal = state["goal"] or self.cfg.get("goal") or meta.get("goal") or [float(v) for v in state["poses"][-1][1][:2]]
        out = {"name": meta.get("name", self.bag.stem),
               "camera": {"width": w, "height": h, "fx": float(k[0, 0]), "fy": float(k[1, 1]), "cx": float(k[0, 2]),
                          "cy": float(k[1, 2])},
               "base_from_camera": state["base_from_camera"].tolist(),
               "map": {"origin": list(spec.origin), "resolution": spec.resolution, "shape": list(spec.shape)},
               "goal": [float(g) for g in goal], "commands": state["commands"], "source": str(self.bag)}
        for key in ("objects", "ground_truth", "recorded_with"):
            if key in meta:
                out[key] = meta[key]
        return out

    def _images(self, reader, by_topic: dict, state: dict, writer: SequenceWriter) -> None:
        """Pair colour, depth (and segmentation) by stamp; write each pair with the camera posed from the base
        pose interpolated at its stamp."""
        from safelang.ros.env import world_from_base

        t = self.topics
        kinds = {t["rgb"]: "rgb", t["depth"]: "depth"}
        if t.get("segmentation") and t["segmentation"] in by_topic:
            kinds[t["segmentation"]] = "segmentation"
        stamps = np.array([p[0] for p in state["poses"]])
        xyt = np.array([p[1] for p in state["poses"]])
        xyt[:, 2] = np.unwrap(xyt[:, 2])
        pending: dict[str, list] = {k: [] for k in kinds.values()}        # (stamp, array), not yet written

        def flush(before: float) -> None:
            """Write the colour frames older than ``before`` with their nearest depth (within TUM's 20 ms)."""
            while pending["rgb"] and pending["rgb"][0][0] < before:
                stamp, rgb = pending["rgb"].pop(0)
                depths = pending["depth"]
                j = int(np.argmin([abs(d - stamp) for d, _ in depths])) if depths else None
                if j is None or abs(depths[j][0] - stamp) > MAX_ASSOCIATION_S:
                    continue
                depth = depths.pop(j)[1]
                seg = next((a for s_, a in pending.get("segmentation", []) if abs(s_ - stamp) < 1e-6), None)
                for kind in [k for k in ("depth", "segmentation") if k in pending]:   # too old to pair now
                    pending[kind] = [e for e in pending[kind] if e[0] > stamp - MAX_ASSOCIATION_S]
                if not stamps[0] - 1e-6 <= stamp <= stamps[-1] + 1e-6:
                    continue                         # no pose to place it by
                pose = [np.interp(stamp, stamps, xyt[:, a]) for a in range(3)]
                camera = world_from_base(pose) @ state["base_from_camera"]
                writer.write(FrameRecord(stamp - state["t0"], rgb, depth, seg, camera))

        read = {"rgb": cv.colour_image, "depth": cv.depth_image, "segmentation": cv.label_image}
        for conn, _, raw in reader.messages(connections=[by_topic[n] for n in kinds]):
            msg = reader.deserialize(raw, conn.msgtype)
            kind, stamp = kinds[conn.topic], cv.seconds(msg.header.stamp)
            try:
                pending[kind].append((stamp, read[kind](msg)))
            except cv.MessageError:
                continue                             # a frame that does not parse is dropped
            flush(stamp - 2 * MAX_ASSOCIATION_S)     # what arrives later cannot pair with these any more
        flush(math.inf)
        if writer.frames == 0:
            raise ValueError(f"{self.bag}: no colour/depth pair with matching stamps within a pose's time range")


# --- out -----------------------------------------------------------------------------------------------------
class BagWriter:
    """Writes a simulator recording as a ROS 1 bag (``fmt='rosbag1'``, the file ``path``) or a ROS 2 bag
    (``'rosbag2'``, the folder ``path``; ``storage`` ``'sqlite3'`` or ``'mcap'``) on the ``env=ros`` topic names:
    per frame odometry, colour, depth (32FC1), segmentation (16UC1, index + 1) and camera info; once, at the
    start, the camera mount (``/tf_static``), the floor plan (``/map``), the goal and ``meta`` on
    :data:`META_TOPIC`. Same interface as :class:`~safelang.sequence.tum.SequenceWriter`."""

    def __init__(self, path: str | Path, fmt: str, meta: dict, floor_plan: np.ndarray | None = None,
                 topics: dict | None = None, storage: str = "sqlite3") -> None:
        from rosbags.typesys import Stores, get_typestore

        if fmt not in FORMATS:
            raise ValueError(f"format {fmt!r}: choose from {', '.join(FORMATS)}")
        self.path, self.fmt, self.meta, self.frames = Path(path), fmt, meta, 0
        self.topics = topics or {"rgb": "/rgb/image", "depth": "/depth/image", "camera_info": "/rgb/camera_info",
                                 "segmentation": "/semantic/image", "pose": "/odom", "map": "/map", "goal": "/goal"}
        self.ts = get_typestore(Stores.ROS1_NOETIC if fmt == "rosbag1" else Stores.ROS2_HUMBLE)
        if "tf2_msgs/msg/TFMessage" not in self.ts.types:            # noetic's store lacks it
            from rosbags.typesys import get_types_from_msg

            self.ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
        if fmt == "rosbag1":
            from rosbags.rosbag1 import Writer

            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = Writer(self.path)
            self._serialize = self.ts.serialize_ros1
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            self._writer = Writer(self.path, version=Writer.VERSION_LATEST,
                                  storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3)
            self._serialize = self.ts.serialize_cdr
        self._writer.open()
        self._conns: dict[str, tuple] = {}
        self.mount = np.asarray(meta["base_from_camera"], dtype=np.float64)
        cam = meta["camera"]
        self.k = np.array([[cam["fx"], 0, cam["cx"]], [0, cam["fy"], cam["cy"]], [0, 0, 1.0]])
        self.size = (int(cam["width"]), int(cam["height"]))
        self._start(floor_plan)

    def _put(self, topic: str, msgtype: str, t: float, fields: dict) -> None:
        if topic not in self._conns:
            self._conns[topic] = (self._writer.add_connection(topic, msgtype, typestore=self.ts), msgtype)
        conn, _ = self._conns[topic]
        msg = _build(self.ts, msgtype, fields)
        self._writer.write(conn, STAMP_BASE_NS + int(round(t * 1e9)), self._serialize(msg, msgtype))

    def _header(self, t: float, frame: str) -> dict:
        ns = STAMP_BASE_NS + int(round(t * 1e9))
        return {"stamp": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}, "frame_id": frame}

    def _start(self, floor_plan) -> None:
        q = quaternion_from_matrix(self.mount[:3, :3])
        self._put("/tf_static", "tf2_msgs/msg/TFMessage", 0.0, {"transforms": [{
            "header": self._header(0.0, "base_link"), "child_frame_id": "camera_color_optical_frame",
            "transform": {"translation": dict(zip("xyz", self.mount[:3, 3])), "rotation": dict(zip("xyzw", q))}}]})
        m = self.meta["map"]
        spec = MapSpec(tuple(m["origin"]), float(m["resolution"]), tuple(m["shape"]))
        if floor_plan is not None:
            cells = np.where(np.asarray(floor_plan, bool), 100, 0).astype(np.int8).T.reshape(-1)
            self._put(self.topics["map"], "nav_msgs/msg/OccupancyGrid", 0.0, {
                "header": self._header(0.0, "map"), "data": cells,
                "info": {"resolution": spec.resolution, "width": spec.shape[0], "height": spec.shape[1],
                         "origin": {"position": {"x": spec.origin[0], "y": spec.origin[1]}, "orientation": {"w": 1.0}}}})
        self._put(self.topics["goal"], "geometry_msgs/msg/PoseStamped", 0.0, {
            "header": self._header(0.0, "map"), "pose": _pose_fields((*self.meta["goal"], 0.0))})
        self._put(META_TOPIC, "std_msgs/msg/String", 0.0, {"data": yaml.safe_dump(self.meta, sort_keys=False)})

    def write(self, frame: FrameRecord) -> None:
        t, cam = frame.t, "camera_color_optical_frame"
        pose = base_pose(np.asarray(frame.world_from_camera), self.mount)
        self._put(self.topics["pose"], "nav_msgs/msg/Odometry", t, {
            "header": self._header(t, "map"), "child_frame_id": "base_link", "pose": {"pose": _pose_fields(pose)}})
        depth = np.ascontiguousarray(np.nan_to_num(frame.depth), dtype=np.float32)
        rgb = np.ascontiguousarray(frame.rgb, dtype=np.uint8)
        images = [("rgb", rgb, "rgb8"), ("depth", depth, "32FC1")]
        if frame.segmentation is not None:
            images.append(("segmentation", (np.asarray(frame.segmentation) + 1).clip(0, 65535).astype(np.uint16), "16UC1"))
        for kind, a, encoding in images:
            self._put(self.topics[kind], "sensor_msgs/msg/Image", t, {
                "header": self._header(t, cam), "height": a.shape[0], "width": a.shape[1], "encoding": encoding,
                "is_bigendian": 0, "step": a.strides[0], "data": np.frombuffer(a.tobytes(), dtype=np.uint8)})
        p = np.zeros((3, 4))
        p[:, :3] = self.k
        self._put(self.topics["camera_info"], "sensor_msgs/msg/CameraInfo", t, {
            "header": self._header(t, cam), "width": self.size[0], "height": self.size[1],
            "distortion_model": "plumb_bob", "d": np.zeros(5), "k": self.k.reshape(-1), "r": np.eye(3).reshape(-1),
            "p": p.reshape(-1)})
        self.frames += 1

    def command(self, t: float, text: str) -> None:
        """A language command said at ``t`` [s] (``std_msgs/String`` on ``/language_constraint``)."""
        self._put(self.topics.get("language", "/language_constraint"), "std_msgs/msg/String", t, {"data": text})

    def close(self) -> None:
        self._writer.close()


def _pose_fields(xyt) -> dict:
    x, y, th = (float(v) for v in xyt)
    return {"position": {"x": x, "y": y, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(th / 2), "w": math.cos(th / 2)}}


def _build(ts, msgtype: str, values: dict):
    """A message of ``msgtype`` from ``values`` (nested dicts; field names matched case-insensitively, so ROS 1's
    ``K`` and ROS 2's ``k`` take the same key), every field not given at its zero."""
    from rosbags.interfaces import Nodetype

    given = {k.lower(): v for k, v in values.items()}
    fields = {}
    for name, (kind, info) in ts.fielddefs[msgtype][1]:
        value = given.get(name.lower())
        if kind == Nodetype.NAME:
            fields[name] = _build(ts, info, value or {})
        elif kind == Nodetype.BASE:
            base = info[0]
            fields[name] = value if value is not None else ("" if base == "string" else False if base == "bool" else
                                                           0.0 if base.startswith("float") else 0)
            if base.startswith("float") and fields[name] is not None:
                fields[name] = float(fields[name])
        else:                                        # ARRAY (fixed length) or SEQUENCE
            (sub_kind, sub_info), length = info
            if sub_kind == Nodetype.NAME:
                fields[name] = [_build(ts, sub_info, v) for v in (value or [])]
            elif sub_info[0] == "string":
                fields[name] = list(value or [])
            else:
                dtype = np.dtype({"bool": "bool", "byte": "uint8", "char": "uint8", "octet": "uint8"}.get(sub_info[0], sub_info[0]))
                a = np.asarray(value if value is not None else np.zeros(length or 0), dtype=dtype)
                fields[name] = a
    return ts.types[msgtype](**fields)
