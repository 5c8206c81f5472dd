"""The constraint predictor of the paper, Eq. (2)–(4): F̂ᵗ⁺¹ = F̂ᵗ ∪ proj(φ(oᵗ, ℓ⁰ᵗ)), plus the mapped
physical layer. Works on plain arrays (RGB, depth, intrinsics, camera pose), so it runs on a robot too.

Each language constraint keeps its own layer (the cells its detections projected to, accumulated); the
semantic part of F̂ is the union of the layers of the constraints in force, each grown by its distance
(:func:`grow`). A lifted or expired constraint leaves F̂ at the next observation.

The layers may be kept on sub-cells (``subcells`` ``k``: ``k × k`` to a map cell): the failure set the map,
the planner and the metrics see is then the map cells any marked sub-cell lies in, as before, and the margin
(:meth:`ConstraintPredictor.margin`) is the distance to the marked sub-cells themselves — so a projection a few
millimetres past a cell boundary (a pose error, a pixel's footprint) costs millimetres, not a whole cell."""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import cv2
import numpy as np
from torch import Tensor

from models.detectors.base import Detections, Detector
from safelang.maps import MapSpec, coarsen, refine
from safelang.perception.language import LanguageConstraints
from safelang.perception.projection import backproject, box_mask, ground_cells
from solvers.grid import Grid, signed_distance

log = logging.getLogger(__name__)


@dataclass
class PredictorUpdate:
    """What one observation did: the failure set ``failure`` = ``physical | semantic`` (``(W, H)`` bool),
    the index box ``changed = (i0, i1, j0, j1)`` (half-open, map cells) of cells whose sub-cells changed, or
    ``None``, the detections, the detector's wall time [s] (``None`` when it did not run) and ``detail``, the
    failure set on the predictor's sub-cells (``(k·W, k·H)`` bool; ``failure`` itself when ``k`` is 1)."""

    failure: np.ndarray
    semantic: np.ndarray
    physical: np.ndarray
    changed: tuple[int, int, int, int] | None
    detections: Detections | None
    detector_s: float | None
    detail: np.ndarray


def grow(cells: np.ndarray, distance: float, spec: MapSpec) -> np.ndarray:
    """``(W, H)`` bool: every cell whose square comes within ``distance`` [m] of a square of ``cells`` —
    conservative, so each point within ``distance`` of the covered area lies in a marked cell."""
    if distance <= 0 or not cells.any():
        return cells.copy()
    k = int(np.ceil(distance / spec.resolution)) + 1
    di, dj = np.mgrid[-k:k + 1, -k:k + 1]
    gap = np.hypot(np.maximum(np.abs(di) - 1, 0), np.maximum(np.abs(dj) - 1, 0)) * spec.resolution
    kernel = (gap <= distance + 1e-9).astype(np.uint8)
    return cv2.dilate(cells.astype(np.uint8), kernel).astype(bool)


def changed_box(before: np.ndarray, after: np.ndarray, subcells: int = 1) -> tuple[int, int, int, int] | None:
    """The half-open index box ``(i0, i1, j0, j1)`` of the map cells where two rasters differ (each ``(k·W,
    k·H)`` for ``subcells`` ``k``), or ``None``."""
    diff = before != after
    if not diff.any():
        return None
    i, j = np.nonzero(diff)
    k = int(subcells)
    return int(i.min()) // k, int(i.max()) // k + 1, int(j.min()) // k, int(j.max()) // k + 1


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
        subcells: the semantic layers' sub-cells per map cell a side (odd; 1: the map's own cells).
    """

    def __init__(self, detector: Detector | None, spec: MapSpec, physical, region: str = "mask",
                 tau_dist: float = 3.0, floor_band=(-0.05, 0.3), subcells: int = 1) -> None:
        if region not in REGIONS:
            raise ValueError(f"region must be one of {', '.join(REGIONS)}, got {region!r}")
        self.detector, self.spec, self.physical_source = detector, spec, physical
        self.region, self.tau_dist, self.floor_band = region, float(tau_dist), floor_band
        self.subcells, self.detail_spec = int(subcells), spec.refined(subcells)
        self.language = LanguageConstraints()
        self.layers: dict[str, np.ndarray] = {}          # query -> the sub-cells its detections covered
        self.semantic = np.zeros(spec.shape, dtype=bool)
        self.failure = self.physical_source.occupied.copy()
        self.detail = refine(self.failure, self.subcells)

    def command(self, text: str, t: float = 0.0) -> list[str]:
        """Add a language command; returns the new detector queries."""
        return self.language.add(text, t)

    def observe(self, obs, **detector_extra) -> PredictorUpdate:
        """Update F̂ from an observation (``rgb``, ``depth``, ``intrinsics``, ``world_from_camera``, ``pose``);
        ``detector_extra`` goes to the detector (the semantic detector's ``segmentation`` and ``objects``).
        A detector failure is logged and leaves the semantic layer as it was."""
        self.physical_source.update(obs)
        detections, seconds = None, None
        active = self.language.in_force(float(obs.t))
        queries = [c.query for c in active]
        if self.detector is not None and queries and obs.rgb is not None:
            start = time.perf_counter()
            try:
                detections = self.detector.detect(obs.rgb, queries, **detector_extra)
                for k, query in enumerate(queries):
                    cells = self.project(detections, obs, detections.query_index == k)
                    self.layers[query] = self.layers.get(query, np.zeros(self.detail_spec.shape, bool)) | cells
            except Exception:
                log.exception("detector failed; keeping the previous semantic layer")
            seconds = time.perf_counter() - start
        semantic = np.zeros(self.detail_spec.shape, dtype=bool)
        for c in active:
            if c.query in self.layers:
                semantic |= grow(self.layers[c.query], c.distance_m, self.detail_spec)
        physical = self.physical_source.occupied
        self.semantic = coarsen(semantic, self.subcells)
        self.failure = physical | self.semantic
        before, self.detail = self.detail, refine(physical, self.subcells) | semantic
        return PredictorUpdate(self.failure, self.semantic.copy(), physical,
                               changed_box(before, self.detail, self.subcells), detections, seconds, self.detail)

    def project(self, detections: Detections, obs, which=None) -> np.ndarray:
        """``(k·W, k·H)`` bool: the ground sub-cells under the regions of the detections (those ``which``
        selects, a ``(N,)`` bool, or all)."""
        h, w = obs.depth.shape
        region = np.zeros((h, w), dtype=bool)
        for k in range(len(detections)):
            if which is not None and not bool(which[k]):
                continue
            if self.region == "mask" and detections.masks is not None:
                region |= detections.masks[k].numpy()
            else:
                region |= box_mask(detections.boxes[k], h, w)
        if not region.any():
            return np.zeros(self.detail_spec.shape, dtype=bool)
        points = backproject(obs.depth, obs.intrinsics, obs.world_from_camera, region)
        return ground_cells(points, self.detail_spec, obs.pose, self.tau_dist, self.floor_band)

    def margin(self, grid: Grid, robot_radius: float, detail: np.ndarray | None = None) -> Tensor:
        """The solver's margin ``g`` on ``grid`` (one node per map cell, :meth:`MapSpec.solver_grid`): the
        distance to the sub-cells of F̂ — ``detail`` (a :attr:`PredictorUpdate.detail` the caller kept) or the
        latest (:attr:`detail`)."""
        detail = self.detail if detail is None else detail
        return signed_distance(detail, grid, robot_radius=robot_radius, subcells=self.subcells)
