"""What the closed loop runs against: the :class:`Env` protocol and the data it hands over.

Two environments implement it: :class:`safelang.sim.SimEnv` (MuJoCo, closed loop: actions move the robot)
and :class:`safelang.sequence.SequenceEnv` (a recorded RGB-D sequence replayed open-loop: poses come from the
file, actions are logged, not applied). A robot driver implements the same five calls.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence, runtime_checkable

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
        closed_loop: ``True`` when :meth:`step` applies the action (a simulator, a robot); ``False`` for a
            replay, where the loop's actions are only logged.
        done: a replay has no more data (always ``False`` for a live environment).
        objects: ``(label, description)`` per segmentation index (index 0 the floor) — what the semantic
            detector picks from; empty where there is no segmentation.
    """

    name: str
    spec: MapSpec
    goal: tuple[float, float]
    dt: float
    pose: np.ndarray
    t: float
    closed_loop: bool
    objects: Sequence[tuple[str, str]]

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
    def close(self) -> None: ...
