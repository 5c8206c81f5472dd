"""The TUM RGB-D sequence layout, read and written (Sturm et al. 2012, vision.in.tum.de/data/datasets/rgbd-dataset):

    DIR/rgb/<t>.png            colour, 8-bit
    DIR/depth/<t>.png          depth, 16-bit, ``depth_scale`` units per metre (5000 as TUM), 0 = no data
    DIR/rgb.txt, depth.txt     ``timestamp filename`` per line, ``#`` comments
    DIR/groundtruth.txt        ``timestamp tx ty tz qx qy qz qw``: the colour camera's optical frame
                               (OpenCV: x right, y down, z forward) in the world, metres
    DIR/sequence.yaml          what TUM keeps elsewhere, and what safelang needs besides:

        name: hallway
        camera: {width: 320, height: 240, fx: ..., fy: ..., cx: ..., cy: ..., depth_scale: 5000}
        base_from_camera: [[4×4]]     # the camera's mount on the base (the robot description)
        map: {origin: [x, y], resolution: 0.1, shape: [W, H]}
        floor_plan: floor_plan.png    # optional: ROS map_server image, black = occupied, row 0 = max y
        goal: [x, y]                  # optional (default: the last pose)
        objects: [[label, description], ...]    # optional: names of segmentation/ indices (0 = floor)
        ground_truth: {physical: [box...], semantic: [box...]}   # optional: footprints {name, label,
                                      # center, size, yaw} for IoU and the exact abides check

    DIR/segmentation/<t>.png   optional (not TUM): 16-bit object index + 1 (0 = nothing), listed in
                               segmentation.txt — what the simulator-semantic detector reads

Rows are appended and flushed as frames arrive, so an interrupted recording is a valid, shorter sequence.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from safelang.maps import MapSpec

TUM_DEPTH_SCALE = 5000.0
MAX_ASSOCIATION_S = 0.02                 # TUM's associate.py default: rgb and depth stamps this close pair up


def quaternion_from_matrix(r: np.ndarray) -> np.ndarray:
    """``(qx, qy, qz, qw)`` with ``qw ≥ 0`` of a rotation matrix ``(3, 3)``."""
    m = np.asarray(r, dtype=np.float64)
    tr = np.trace(m)
    if tr > 0:
        w = math.sqrt(1.0 + tr) / 2
        q = [(m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w), w]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(max(0.0, 1.0 + m[i, i] - m[j, j] - m[k, k])) * 2
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i], q[j], q[k] = s / 4, (m[j, i] + m[i, j]) / s, (m[k, i] + m[i, k]) / s
    q = np.array(q)
    return q * (1 if q[3] >= 0 else -1) / np.linalg.norm(q)


def matrix_from_pose(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The ``(4, 4)`` transform of a translation ``(3,)`` and a quaternion ``(qx, qy, qz, qw)``."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    out = np.eye(4)
    out[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                   [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                   [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    out[:3, 3] = t
    return out


def read_list(path: Path) -> list[tuple[float, list[str]]]:
    """``(timestamp, fields)`` of a TUM list file, comments and blank lines skipped, sorted by time."""
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = line.split()
        try:
            rows.append((float(parts[0]), parts[1:]))
        except ValueError:
            raise ValueError(f"{path}:{n}: a row starts with a timestamp, got {line!r}") from None
    return sorted(rows, key=lambda r: r[0])


def associate(a: list[float], b: list[float], max_difference: float = MAX_ASSOCIATION_S) -> list[tuple[int, int]]:
    """Index pairs ``(i, j)`` matching each stamp of ``a`` to the nearest of ``b`` within ``max_difference``
    [s], each used once (greedy by time difference, as TUM's associate.py)."""
    order = np.argsort(b)
    sorted_b = np.asarray(b, dtype=np.float64)[order]
    candidates = []
    for i, x in enumerate(a):                      # only the stamps of b within the window (binary search)
        lo = np.searchsorted(sorted_b, x - max_difference, side="left")
        hi = np.searchsorted(sorted_b, x + max_difference, side="right")
        candidates += [(abs(x - sorted_b[k]), i, int(order[k])) for k in range(lo, hi)]
    candidates.sort()
    used_a, used_b, pairs = set(), set(), []
    for _, i, j in candidates:
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            pairs.append((i, j))
    return sorted(pairs)


def box_dict(box) -> dict:
    """A footprint (:class:`~safelang.sim.scenes.Box`) as ``sequence.yaml`` stores it."""
    return {"name": box.name, "label": box.label, "center": [float(c) for c in box.center],
            "size": [float(s) for s in box.size], "yaw": float(box.yaw), "aliases": list(box.aliases)}


def write_floor_plan(path: Path, occupied: np.ndarray) -> None:
    """``(W, H)`` bool in state order → a ROS map_server PNG (black occupied, white free, row 0 = max y)."""
    image = np.where(np.asarray(occupied, bool).T[::-1], 0, 255).astype(np.uint8)
    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")


def read_floor_plan(path: Path) -> np.ndarray:
    """A ROS map_server image → ``(W, H)`` bool: occupied where the occupancy ``(255 − p)/255 > 0.65``."""
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise ValueError(f"{path}: not a readable image")
    return ((255.0 - image) / 255.0 > 0.65)[::-1].T.copy()


@dataclass
class FrameRecord:
    """One recorded frame: ``t`` [s], the images, the camera pose ``(4, 4)``."""

    t: float
    rgb: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray | None
    world_from_camera: np.ndarray


class SequenceWriter:
    """Writes a sequence into ``folder`` (the layout of the module docstring); ``meta`` is ``sequence.yaml``
    (written first, so even an interrupted recording can be replayed) and ``floor_plan`` an optional
    ``(W, H)`` bool map on ``meta['map']``."""

    def __init__(self, folder: str | Path, meta: dict, floor_plan: np.ndarray | None = None) -> None:
        self.folder = Path(folder)
        for sub in ("rgb", "depth", "segmentation"):
            (self.folder / sub).mkdir(parents=True, exist_ok=True)
        meta = dict(meta)
        meta.setdefault("camera", {}).setdefault("depth_scale", TUM_DEPTH_SCALE)
        if floor_plan is not None:
            write_floor_plan(self.folder / "floor_plan.png", floor_plan)
            meta["floor_plan"] = "floor_plan.png"
        self.depth_scale = float(meta["camera"]["depth_scale"])
        (self.folder / "sequence.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
        self._lists = {name: open(self.folder / f"{name}.txt", "w") for name in ("rgb", "depth", "groundtruth",
                                                                                 "segmentation")}
        for name, header in (("rgb", "timestamp filename"), ("depth", "timestamp filename"),
                             ("groundtruth", "timestamp tx ty tz qx qy qz qw"),
                             ("segmentation", "timestamp filename")):
            self._lists[name].write(f"# {name} written by safelang.record\n# {header}\n")
        self.frames = 0

    def write(self, frame: FrameRecord) -> None:
        stamp = f"{frame.t:.6f}"
        depth = np.clip(np.round(np.nan_to_num(frame.depth) * self.depth_scale), 0, 65535).astype(np.uint16)
        images = [("rgb", np.ascontiguousarray(frame.rgb[..., ::-1])), ("depth", depth)]
        if frame.segmentation is not None:
            images.append(("segmentation", (np.asarray(frame.segmentation) + 1).clip(0, 65535).astype(np.uint16)))
        for name, image in images:
            if not cv2.imwrite(str(self.folder / name / f"{stamp}.png"), image):
                raise OSError(f"could not write {self.folder / name / stamp}.png")
            self._lists[name].write(f"{stamp} {name}/{stamp}.png\n")
        pose = np.asarray(frame.world_from_camera, dtype=np.float64)
        q = quaternion_from_matrix(pose[:3, :3])
        self._lists["groundtruth"].write(stamp + " " + " ".join(f"{v:.6f}" for v in (*pose[:3, 3], *q)) + "\n")
        for f in self._lists.values():
            f.flush()
        self.frames += 1

    def close(self) -> None:
        for f in self._lists.values():
            f.close()


def map_spec(meta: dict) -> MapSpec:
    """The :class:`~safelang.maps.MapSpec` of ``sequence.yaml``'s ``map``."""
    m = meta.get("map") or {}
    missing = {"origin", "resolution", "shape"} - set(m)
    if missing:
        raise ValueError(f"sequence.yaml: map needs {sorted(missing)} (origin [x, y], resolution m/cell, shape [W, H])")
    return MapSpec((float(m["origin"][0]), float(m["origin"][1])), float(m["resolution"]),
                   (int(m["shape"][0]), int(m["shape"][1])))
