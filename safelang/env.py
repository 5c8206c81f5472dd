"""What the closed loop runs against: the :class:`Env` protocol and the data it hands over.

Three environments implement it: :class:`safelang.sim.SimEnv` (MuJoCo, closed loop: actions move the robot),
:class:`safelang.sequence.SequenceEnv` (a recorded RGB-D sequence or rosbag replayed open-loop: poses come from
the file, actions are logged, not applied) and :class:`safelang.ros.env.RosEnv` (a robot over ROS 1 or ROS 2,
on the wall clock). :class:`EnvBase` holds what only a live robot needs, as no-ops, for the other two.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol, Sequence, runtime_checkable

import numpy as np

from safelang.maps import MapSpec


@dataclass
class Observation:
    """One sensor reading.

    ``rgb`` ``(H, W, 3)`` uint8; ``depth`` ``(H, W)`` float32 metres along the optical axis (0 where nothing
    was hit or measured); ``segmentation`` ``(H, W)`` int: the index into :attr:`Env.objects` (0 = floor,
    -1 = nothing / the robot itself), ``None`` where no segmentation exists (a real camera); ``pose`` ``(3,)``
    (x, y, θ); ``intrinsics`` ``(3, 3)``; ``world_from_camera`` ``(4, 4)`` (OpenCV optical frame: x right,
    y down, z forward); ``t`` [s]; ``in_collision``: the robot's disc overlaps a physical obstacle (exact
    geometry; ``False`` where the environment knows none). Images are ``None`` when not rendered.
    """

    rgb: np.ndarray | None
    depth: np.ndarray | None
    segmentation: np.ndarray | None
    pose: np.ndarray
    intrinsics: np.ndarray
    world_from_camera: np.ndarray
    t: float
    in_collision: bool


@dataclass
class GroundTruth:
    """Rasterised failure sets on ``spec``: ``physical`` (walls + furniture — the floor plan and what
    mapping sees), ``semantic`` (the language constraints' objects) and their ``union`` F*; ``(W, H)`` bool."""

    spec: MapSpec
    physical: np.ndarray
    semantic: np.ndarray
    union: np.ndarray


@runtime_checkable
class Env(Protocol):
    """An environment the loop can run.

    Attributes:
        name: what results.json calls the scene.
        spec: the map the robot plans and solves on.
        goal: the planner's goal (x, y) [m].
        dt: the control period [s].
        pose: the current pose ``(3,)``; ``t`` the current time [s].
        measured_pose: the pose ``(3,)`` the robot's localiser reports, what the planner and the filter see (a
            simulator's with its pose error; where the true pose is not known, :attr:`pose` itself).
        closed_loop: ``True`` when :meth:`step` applies the action (a simulator, a robot); ``False`` for a
            replay, where the loop's actions are only logged.
        done: a replay has no more data (always ``False`` for a live environment).
        objects: ``(label, description)`` per segmentation index (index 0 the floor) — what the semantic
            detector picks from; empty where there is no segmentation.
        live: ``True`` when the environment keeps the wall clock itself (a robot): :meth:`step` returns at the
            next control tick, so the loop does not pace itself.
        fault: why the robot is being held at standstill right now (stale or broken sensor data), else ``None``.
    """

    name: str
    spec: MapSpec
    goal: tuple[float, float]
    dt: float
    pose: np.ndarray
    t: float
    closed_loop: bool
    objects: Sequence[tuple[str, str]]

    live: bool
    fault: str | None

    @property
    def measured_pose(self) -> np.ndarray: ...
    @property
    def done(self) -> bool: ...
    def reset(self, seed: int | None = 0) -> Observation: ...
    def step(self, action) -> Observation: ...
    def render(self) -> Observation: ...
    def floor_plan(self) -> np.ndarray:
        """``(W, H)`` bool on :attr:`spec`: the physical map known before the run (all ``False`` if none)."""
    def ground_truth(self) -> GroundTruth | None:
        """F* on :attr:`spec` when the environment knows it (for IoU and the plot), else ``None``."""
    def footprints(self) -> tuple[Sequence, Sequence] | None:
        """The exact ground-truth geometry ``(physical, semantic)``: footprints with ``distance(xy)``,
        ``label`` and ``name`` (:class:`~safelang.sim.scenes.Box`); ``None`` where the environment knows none."""
    def take_commands(self) -> list[str]:
        """Language commands that arrived since the last call (a robot's language topic), in order."""
    def nominal(self) -> tuple[np.ndarray, float] | None:
        """The latest nominal action ``(v, ω)`` from outside and its age [s] (filter-only mode,
        ``planner=external``), or ``None`` where none has arrived or the environment has no such source."""
    def report(self, row: dict, failure: np.ndarray, value_slice: Callable[[], np.ndarray | None]) -> None:
        """The loop's step ``row`` (trajectory.csv's fields), the inferred F̂ ``(W, H)`` and a call giving the
        value's unsafe slice at the robot's heading, for an environment that publishes them."""
    def close(self) -> None: ...


class EnvBase:
    """Defaults of the :class:`Env` calls only a live robot implements: no wall clock of its own, never a
    fault, no command stream, nothing published. ``faults`` lists the fault changes ``{t, fault}``."""

    live = False
    fault: str | None = None
    faults: tuple = ()
    started_unix: float | None = None       # a live environment's wall clock at t = 0 (Unix time [s])

    @property
    def measured_pose(self) -> np.ndarray:
        """The pose as measured: :attr:`pose` (only a simulator knows a truth to differ from)."""
        return self.pose

    def take_commands(self) -> list[str]:
        return []

    def nominal(self) -> tuple[np.ndarray, float] | None:
        """No nominal from outside."""
        return None

    def report(self, row: dict, failure: np.ndarray, value_slice: Callable[[], np.ndarray | None]) -> None:
        """Nothing to publish."""
