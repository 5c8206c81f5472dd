"""Run outputs: trajectory.csv (streamed), results.json (atomic, also when interrupted), TensorBoard
events, plot.png and the resolved config.yaml — one folder per run."""
from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import cv2
import numpy as np

TRAJECTORY_COLUMNS = ["t", "x", "y", "theta", "v_nom", "w_nom", "v", "w", "V", "filter_active"]


def write_json(path: Path, data: dict) -> None:
    """Write atomically: a reader never sees half a file."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=_plain))
    os.replace(tmp, path)


def _plain(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x)}")


class RunWriter:
    """Streams one run's outputs into ``folder``."""

    def __init__(self, folder: str | Path, tensorboard: bool = True) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._csv_file = open(self.folder / "trajectory.csv", "w", newline="")
        self._csv = csv.writer(self._csv_file)
        self._csv.writerow(TRAJECTORY_COLUMNS)
        self.tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(self.folder))

    def step(self, step: int, row: dict) -> None:
        self._csv.writerow([row[c] if not isinstance(row[c], bool) else int(row[c]) for c in TRAJECTORY_COLUMNS])
        self._csv_file.flush()
        if self.tb is not None:
            for key in ("plan_time_s", "filter_time_s", "V", "speed", "value_staleness_s"):
                value = row.get(key)
                if value is not None and math.isfinite(value):
                    self.tb.add_scalar(f"step/{key}", value, step)
            self.tb.add_scalar("step/filter_active", float(row["filter_active"]), step)

    def scalar(self, tag: str, value: float, step: int) -> None:
        if self.tb is not None and value is not None:
            self.tb.add_scalar(tag, value, step)

    def image(self, tag: str, bgr: np.ndarray, step: int) -> None:
        if self.tb is not None:
            self.tb.add_image(tag, bgr[..., ::-1].copy(), step, dataformats="HWC")

    def results(self, results: dict) -> None:
        write_json(self.folder / "results.json", results)

    def close(self) -> None:
        self._csv_file.close()
        if self.tb is not None:
            self.tb.close()


def detections_image(rgb: np.ndarray, detections) -> np.ndarray:
    """BGR copy of ``rgb`` ``(H, W, 3)`` with the detections' boxes, labels and scores drawn."""
    img = np.ascontiguousarray(rgb[..., ::-1])
    for k in range(len(detections)):
        x0, y0, x1, y1 = (int(v) for v in detections.boxes[k].tolist())
        cv2.rectangle(img, (x0, y0), (x1, y1), (0, 0, 255), 2)
        label = detections.labels[k] if detections.labels else str(int(detections.query_index[k]))
        cv2.putText(img, f"{label} {float(detections.scores[k]):.2f}", (x0, max(10, y0 - 3)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 255), 1, cv2.LINE_AA)
    return img


def map_image(spec, layers: list[tuple[np.ndarray, tuple[int, int, int]]], pixels_per_cell: int = 6) -> np.ndarray:
    """BGR top-down image (x right, y up) of boolean ``(W, H)`` layers drawn in order with their colours."""
    img = np.full((*spec.shape, 3), 250, np.uint8)
    for mask, colour in layers:
        img[mask] = colour
    img = np.flipud(img.transpose(1, 0, 2))
    return np.ascontiguousarray(cv2.resize(img, None, fx=pixels_per_cell, fy=pixels_per_cell,
                                           interpolation=cv2.INTER_NEAREST))


def plot_run(path: Path, spec, truth_physical, truth_semantic, inferred, brt_slice, trajectory: np.ndarray,
             active: np.ndarray, goal, title: str, pixels_per_cell: int = 6) -> None:
    """plot.png: ground truth (physical grey, semantic pink; ``None`` where unknown), the inferred failure set
    F̂ (red outline, its cells off the known obstacles filled light red), the BRT slice at the final heading
    (blue), the trajectory (green; orange where the filter acted)."""
    truth_physical = np.zeros(spec.shape, bool) if truth_physical is None else truth_physical
    truth_semantic = np.zeros(spec.shape, bool) if truth_semantic is None else truth_semantic
    layers = [(truth_semantic, (200, 170, 250)), (inferred & ~truth_physical, (150, 150, 245)),
              (truth_physical, (90, 90, 90))]
    if brt_slice is not None:
        layers.insert(0, (brt_slice & ~truth_physical, (240, 200, 160)))
    img = map_image(spec, layers, pixels_per_cell)
    edges = cv2.morphologyEx(np.flipud(inferred.T).astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))
    edges = cv2.resize(edges, None, fx=pixels_per_cell, fy=pixels_per_cell, interpolation=cv2.INTER_NEAREST) > 0
    img[edges] = (40, 40, 220)
    x0, _, _, y1 = spec.extent
    ppm = pixels_per_cell / spec.resolution
    px = lambda x, y: (int(round((x - x0) * ppm)), int(round((y1 - y) * ppm)))
    for k in range(1, len(trajectory)):
        colour = (0, 140, 255) if active[k] else (0, 160, 0)
        cv2.line(img, px(*trajectory[k - 1, :2]), px(*trajectory[k, :2]), colour, 2, cv2.LINE_AA)
    if len(trajectory):
        cv2.circle(img, px(*trajectory[0, :2]), 5, (0, 120, 0), -1)
    cv2.drawMarker(img, px(*goal), (200, 80, 0), cv2.MARKER_STAR, 16, 2)
    cv2.putText(img, title, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(str(path), img)
