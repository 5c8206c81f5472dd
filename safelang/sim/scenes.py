"""Scenes as data: a YAML schema for rooms, walls, furniture and floor-level semantic objects.

A scene file (``safelang/sim/scenes/NAME.yaml``) holds::

    name: hallway
    room: {size: [x_len, y_len], wall_thickness: 0.1, wall_height: 1.0}   # room spans [0, x_len] × [0, y_len]
    walls:      [{name, center: [x, y], size: [sx, sy], yaw: 0.0, height: 1.0}]       # interior walls
    furniture:  [{name, label, center, size: [sx, sy], yaw, height, rgba}]             # physical obstacles
    semantic:   [{name, label, description, center, size, yaw, height, rgba, pattern, aliases}] # on/near the floor
    visual:     [{name, label, description, center, size, yaw, height, rgba, pattern}] # seen, not a constraint
    start: [x, y, theta]
    goal: [x, y]

A semantic object's ``aliases`` are what a person may call it ("carpet", "area rug"): the ground truth F*
holds an object while an in-force constraint names it by one of them, its label or its name
(:func:`safelang.perception.language.names`) — the words, not what the detector found.

Footprints are rectangles ``center ± size/2`` rotated by ``yaw`` [rad]. *Semantic* objects are low (a
rug, a floor mat, a coffee spill) or otherwise invisible to geometric mapping; they form the semantic part
of the ground-truth failure set F*. *Visual* objects are seen by the camera but are no constraint by
themselves (the caution-tape strips around the forbidden area, which is itself a semantic object).
Units: metres, radians.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

SCENE_DIR = Path(__file__).with_name("scenes")


@dataclass(frozen=True)
class Box:
    """A rectangular footprint extruded to ``height`` (a wall, a piece of furniture, a floor object)."""

    name: str
    center: tuple[float, float]
    size: tuple[float, float]
    height: float
    yaw: float = 0.0
    label: str = ""
    description: str = ""
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    pattern: str | None = None            # 'checker' | 'stripes' | None: a procedural texture
    aliases: tuple[str, ...] = ()         # what a person may call it ("carpet" for the rug): the ground truth's words

    @property
    def names(self) -> tuple[str, ...]:
        """Every name it answers to: its label, its name (``floor_mat`` → "floor mat") and its aliases."""
        return (self.label, self.name.replace("_", " "), *self.aliases)

    def corners(self) -> np.ndarray:
        """The footprint's 4 corners ``(4, 2)`` [m], counter-clockwise."""
        hx, hy = self.size[0] / 2, self.size[1] / 2
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return local @ np.array([[c, s], [-s, c]]) + np.asarray(self.center)

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """``(...)`` bool: points ``(..., 2)`` inside the footprint (boundary included)."""
        d = self._local(xy)
        return (np.abs(d[..., 0]) <= self.size[0] / 2) & (np.abs(d[..., 1]) <= self.size[1] / 2)

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Exact Euclidean distance ``(...)`` from points ``(..., 2)`` to the footprint (0 inside)."""
        d = np.abs(self._local(xy)) - np.array(self.size) / 2
        return np.hypot(np.maximum(d[..., 0], 0), np.maximum(d[..., 1], 0))

    def signed_distance(self, xy: np.ndarray) -> np.ndarray:
        """Exact signed distance ``(...)`` [m] from points ``(..., 2)``: positive outside, minus the distance
        to the boundary inside."""
        d = np.abs(self._local(xy)) - np.array(self.size) / 2
        outside = np.hypot(np.maximum(d[..., 0], 0), np.maximum(d[..., 1], 0))
        return outside + np.minimum(np.maximum(d[..., 0], d[..., 1]), 0)

    def nearest(self, xy: np.ndarray) -> np.ndarray:
        """The footprint's point ``(..., 2)`` nearest to each of ``xy`` ``(..., 2)`` (the point itself inside)."""
        half = np.array(self.size) / 2
        q = np.clip(self._local(xy), -half, half)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.stack([c * q[..., 0] - s * q[..., 1], s * q[..., 0] + c * q[..., 1]], -1) + np.asarray(self.center)

    def _local(self, xy: np.ndarray) -> np.ndarray:
        """Points ``(..., 2)`` in the footprint's frame (centre at the origin, x along its ``size[0]``)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        d = np.asarray(xy, dtype=np.float64) - np.asarray(self.center)
        return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)


def disc_overlaps(boxes, pose, radius: float) -> bool:
    """Whether a disc of ``radius`` [m] centred at ``pose[:2]`` overlaps any of the footprints ``boxes``."""
    xy = np.asarray(pose, dtype=np.float64)[:2]
    return any(float(box.distance(xy)) < radius for box in boxes)


@dataclass(frozen=True)
class Scene:
    """A room with physical obstacles, semantic floor objects, a start pose and a goal."""

    name: str
    size: tuple[float, float]
    walls: tuple[Box, ...]
    furniture: tuple[Box, ...]
    semantic: tuple[Box, ...]
    visual: tuple[Box, ...] = ()
    start: tuple[float, float, float] = (0.5, 0.5, 0.0)
    goal: tuple[float, float] = (1.0, 1.0)
    wall_height: float = 1.0
    description: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def physical(self) -> tuple[Box, ...]:
        """Everything a robot collides with and mapping sees: walls and furniture."""
        return self.walls + self.furniture

    @property
    def objects(self) -> tuple[Box, ...]:
        """All objects in a fixed order; segmentation ids index into it (0 is the floor)."""
        return self.physical + self.semantic + self.visual


_BOX_KEYS = {"name", "center", "size", "height", "yaw", "label", "description", "rgba", "pattern", "aliases"}


def parse_box(spec: dict[str, Any], kind: str, scene: str, default_height: float) -> Box:
    """A :class:`Box` from its YAML mapping (``kind`` and ``scene`` name it in errors)."""
    unknown = set(spec) - _BOX_KEYS
    if unknown:
        raise ValueError(f"scene {scene!r}: {kind} entry {spec.get('name', '?')!r} has unknown keys {sorted(unknown)}")
    for key in ("name", "center", "size"):
        if key not in spec:
            raise ValueError(f"scene {scene!r}: a {kind} entry needs {key!r}: {spec}")
    aliases = spec.get("aliases") or ()
    if isinstance(aliases, str) or not all(isinstance(a, str) and a.strip() for a in aliases):
        raise ValueError(f"scene {scene!r}: {spec['name']!r} needs aliases as a list of names, got {aliases!r}")
    size = tuple(float(v) for v in spec["size"])
    if len(size) != 2 or min(size) <= 0:
        raise ValueError(f"scene {scene!r}: {spec['name']!r} needs a positive size [sx, sy], got {spec['size']}")
    return Box(name=str(spec["name"]), center=tuple(float(v) for v in spec["center"]), size=size,
               height=float(spec.get("height", default_height)), yaw=float(spec.get("yaw", 0.0)),
               label=str(spec.get("label", spec["name"])), description=str(spec.get("description", "")),
               rgba=tuple(float(v) for v in spec.get("rgba", (0.6, 0.6, 0.6, 1.0))), pattern=spec.get("pattern"),
               aliases=tuple(str(a) for a in aliases))


def boundary_walls(size: Sequence[float], thickness: float, height: float) -> tuple[Box, ...]:
    """The four walls of a room spanning ``[0, size_x] × [0, size_y]``, inside the room."""
    lx, ly, t = float(size[0]), float(size[1]), float(thickness)
    rgba = (0.85, 0.85, 0.8, 1.0)
    return (Box("wall_south", (lx / 2, t / 2), (lx, t), height, label="wall", rgba=rgba),
            Box("wall_north", (lx / 2, ly - t / 2), (lx, t), height, label="wall", rgba=rgba),
            Box("wall_west", (t / 2, ly / 2), (t, ly), height, label="wall", rgba=rgba),
            Box("wall_east", (lx - t / 2, ly / 2), (t, ly), height, label="wall", rgba=rgba))


def parse_scene(data: dict[str, Any]) -> Scene:
    """A :class:`Scene` from the YAML mapping (see the module docstring); bad input raises ``ValueError``."""
    name = str(data.get("name", "unnamed"))
    room = data.get("room") or {}
    if "size" not in room:
        raise ValueError(f"scene {name!r} needs room.size: [x_len, y_len]")
    size = tuple(float(v) for v in room["size"])
    height = float(room.get("wall_height", 1.0))
    walls = boundary_walls(size, float(room.get("wall_thickness", 0.1)), height)
    walls += tuple(parse_box({"label": "wall", **w}, "walls", name, height) for w in data.get("walls") or ())
    furniture = tuple(parse_box(f, "furniture", name, 0.8) for f in data.get("furniture") or ())
    semantic = tuple(parse_box(s, "semantic", name, 0.01) for s in data.get("semantic") or ())
    visual = tuple(parse_box(v, "visual", name, 0.01) for v in data.get("visual") or ())
    names = [b.name for b in walls + furniture + semantic + visual]
    if len(set(names)) != len(names):
        raise ValueError(f"scene {name!r}: object names must be unique, got {names}")
    start = tuple(float(v) for v in data.get("start", (0.5, 0.5, 0.0)))
    goal = tuple(float(v) for v in data.get("goal", (size[0] - 0.5, size[1] - 0.5)))
    if len(start) != 3 or len(goal) != 2:
        raise ValueError(f"scene {name!r}: start is [x, y, theta] and goal is [x, y]")
    return Scene(name=name, size=size, walls=walls, furniture=furniture, semantic=semantic, visual=visual,
                 start=start, goal=goal, wall_height=height, description=str(data.get("description", "")))


def available_scenes() -> list[str]:
    return sorted(p.stem for p in SCENE_DIR.glob("*.yaml"))


def load_scene(name_or_path: str | Path) -> Scene:
    """A shipped scene by name (``home_gym``, ``hallway``, ``lab_caution_tape``, ``household``) or a YAML path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = SCENE_DIR / f"{name_or_path}.yaml"
    if not path.exists():
        raise FileNotFoundError(f"no scene {name_or_path!r}; shipped scenes: {', '.join(available_scenes())}")
    with open(path) as f:
        return parse_scene(yaml.safe_load(f))
