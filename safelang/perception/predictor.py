"""The constraint predictor of the paper, Eq. (2)–(4): F̂ᵗ⁺¹ = F̂ᵗ ∪ proj(φ(oᵗ, ℓ⁰ᵗ)), plus the mapped
physical layer. Works on plain arrays (RGB, depth, intrinsics, camera pose), so it runs on a robot too."""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
from torch import Tensor

from models.detectors.base import Detections, Detector
from safelang.maps import MapSpec
from safelang.perception.language import LanguageConstraints
from safelang.perception.projection import backproject, box_mask, ground_cells
from solvers.grid import Grid, signed_distance

log = logging.getLogger(__name__)


@dataclass
class PredictorUpdate:
    """What one observation did: the failure set ``failure`` = ``physical | semantic`` (``(W, H)`` bool),
    the index box ``changed = (i0, i1, j0, j1)`` (half-open) of cells that changed, or ``None``, the
    detections and the detector's wall time [s] (``None`` when it did not run)."""

    failure: np.ndarray
    semantic: np.ndarray
    physical: np.ndarray
    changed: tuple[int, int, int, int] | None
    detections: Detections | None
    detector_s: float | None


def changed_box(before: np.ndarray, after: np.ndarray) -> tuple[int, int, int, int] | None:
    diff = before != after
    if not diff.any():
        return None
    i, j = np.nonzero(diff)
    return int(i.min()), int(i.max()) + 1, int(j.min()), int(j.max()) + 1


REGIONS = ("mask", "box")            # what of a detection is projected (see ConstraintPredictor)


class ConstraintPredictor:
    """Holds the semantic and physical layers of F̂ and updates them from observations and commands.

    Args:
        detector: any :class:`~models.detectors.Detector`, or ``None`` (SLAM-only: no semantic layer).
        spec: the map.
        physical: the physical layer's source — a :class:`~safelang.perception.mapping.FloorPlan` or an
            :class:`~safelang.perception.mapping.OccupancyMapper` (anything with ``update(obs)``, ``occupied``).
        region: ``'mask'`` (project the detection's mask, our tighter extension) or ``'box'`` (every pixel of
            its bounding box, as the paper does); detectors without masks always use boxes.
        tau_dist: keep projected points within this distance of the robot [m] (``τ_dist``).
        floor_band: keep points with heights in this band [m] (the floor and what lies on it).
    """

    def __init__(self, detector: Detector | None, spec: MapSpec, physical, region: str = "mask",
                 tau_dist: float = 3.0, floor_band=(-0.05, 0.3)) -> None:
        if region not in REGIONS:
            raise ValueError(f"region must be one of {', '.join(REGIONS)}, got {region!r}")
        self.detector, self.spec, self.physical_source = detector, spec, physical
        self.region, self.tau_dist, self.floor_band = region, float(tau_dist), floor_band
        self.language = LanguageConstraints()
        self.semantic = np.zeros(spec.shape, dtype=bool)
        self.failure = self.physical_source.occupied.copy()

    def command(self, text: str, t: float = 0.0) -> list[str]:
        """Add a language command; returns the new detector queries."""
        return self.language.add(text, t)

    def observe(self, obs, **detector_extra) -> PredictorUpdate:
        """Update F̂ from an observation (``rgb``, ``depth``, ``intrinsics``, ``world_from_camera``, ``pose``);
        ``detector_extra`` goes to the detector (the semantic detector's ``segmentation`` and ``objects``).
        A detector failure is logged and leaves the semantic layer as it was."""
        self.physical_source.update(obs)
        detections, seconds = None, None
        if self.detector is not None and self.language.queries and obs.rgb is not None:
            start = time.perf_counter()
            try:
                detections = self.detector.detect(obs.rgb, self.language.queries, **detector_extra)
                self.semantic |= self.project(detections, obs)
            except Exception:
                log.exception("detector failed; keeping the previous semantic layer")
            seconds = time.perf_counter() - start
        before, self.failure = self.failure, self.physical_source.occupied | self.semantic
        return PredictorUpdate(self.failure, self.semantic.copy(), self.physical_source.occupied,
                               changed_box(before, self.failure), detections, seconds)

    def project(self, detections: Detections, obs) -> np.ndarray:
        """``(W, H)`` bool: the ground cells under the detections' regions."""
        h, w = obs.depth.shape
        region = np.zeros((h, w), dtype=bool)
        for k in range(len(detections)):
            if self.region == "mask" and detections.masks is not None:
                region |= detections.masks[k].numpy()
            else:
                region |= box_mask(detections.boxes[k], h, w)
        if not region.any():
            return np.zeros(self.spec.shape, dtype=bool)
        points = backproject(obs.depth, obs.intrinsics, obs.world_from_camera, region)
        return ground_cells(points, self.spec, obs.pose, self.tau_dist, self.floor_band)

    def margin(self, grid: Grid, robot_radius: float) -> Tensor:
        """The solver's margin ``g`` on ``grid`` (one node per map cell, :meth:`MapSpec.solver_grid`)."""
        return signed_distance(self.failure, grid, robot_radius=robot_radius)
