"""Run outputs: trajectory.csv (streamed), results.json (atomic, also when interrupted), TensorBoard
events, plot.png and the resolved config.yaml — one folder per run."""
from __future__ import annotations

import csv
import json
import logging
import math
import os
import queue
import threading
from pathlib import Path

import cv2
import numpy as np

log = logging.getLogger(__name__)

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
    """Streams one run's outputs into ``folder``. TensorBoard images are encoded on a thread of their own
    (a PNG costs the control loop 10-20 ms a frame); :meth:`close` writes those still queued."""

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
            self._images: queue.Queue = queue.Queue()
            self._encoder = threading.Thread(target=self._encode, daemon=True, name="tensorboard-images")
            self._encoder.start()

    def step(self, step: int, row: dict) -> None:
        self._csv.writerow([row[c] if not isinstance(row[c], bool) else int(row[c]) for c in TRAJECTORY_COLUMNS])
        self._csv_file.flush()
        if self.tb is not None:
            for key in ("plan_time_s", "filter_time_s", "step_compute_s", "V", "speed", "value_staleness_s"):
                value = row.get(key)
                if value is not None and math.isfinite(value):
                    self.tb.add_scalar(f"step/{key}", value, step)
            self.tb.add_scalar("step/filter_active", float(row["filter_active"]), step)
            if "deadline_missed" in row:    # the step's compute overran the control period (results.json `deadline`)
                self.tb.add_scalar("step/deadline_missed", float(row["deadline_missed"]), step)

    def scalar(self, tag: str, value: float, step: int) -> None:
        if self.tb is not None and value is not None:
            self.tb.add_scalar(tag, value, step)

    def image(self, tag: str, bgr: np.ndarray, step: int) -> None:
        """Queue the BGR image ``(H, W, 3)`` ``bgr`` (copied) for TensorBoard at ``step``."""
        if self.tb is not None:
            self._images.put((tag, bgr[..., ::-1].copy(), step))

    def _encode(self) -> None:
        while (item := self._images.get()) is not None:
            try:
                self.tb.add_image(item[0], item[1], item[2], dataformats="HWC")
            except Exception as e:          # an image lost is logged; the run goes on
                log.error("TensorBoard image %s at step %d not written: %s", item[0], item[2], e)

    def results(self, results: dict) -> None:
        write_json(self.folder / "results.json", results)

    def close(self) -> None:
        self._csv_file.close()
        if self.tb is not None:
            self._images.put(None)
            self._encoder.join()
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
             active: np.ndarray, goal, title: str) -> None:
    """plot.png: ground truth (physical grey, semantic pink; ``None`` where unknown), the inferred failure set
    F̂ (red outline, its cells off the known obstacles filled light red), the BRT slice at the final heading
    (blue), the trajectory (green; orange where the filter acted), start and goal; axes in metres, a 1 m
    scale bar and a legend. ``title`` carries the run's key metrics."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    empty = np.zeros(spec.shape, bool)
    physical = empty if truth_physical is None else truth_physical
    layers = [(brt_slice if brt_slice is not None else empty) & ~physical, truth_semantic if truth_semantic is not None
              else empty, inferred & ~physical, physical]
    colours = [(0.63, 0.78, 0.94), (0.98, 0.67, 0.78), (0.96, 0.59, 0.59), (0.35, 0.35, 0.35)]
    rgb = np.ones((*spec.shape, 3))
    for mask, colour in zip(layers, colours):
        rgb[mask] = colour
    x0, x1, y0, y1 = spec.extent
    fig, ax = plt.subplots(figsize=(max(4.0, 0.9 * (x1 - x0)), max(3.0, 0.9 * (y1 - y0)) + 0.8), dpi=100)
    ax.imshow(np.transpose(rgb, (1, 0, 2)), origin="lower", extent=(x0, x1, y0, y1), interpolation="nearest")
    ax.contour(np.linspace(x0, x1, spec.shape[0]), np.linspace(y0, y1, spec.shape[1]), inferred.T.astype(float),
               levels=[0.5], colors=[(0.85, 0.1, 0.1)], linewidths=1.2)
    traj = np.asarray(trajectory, dtype=float).reshape(-1, 2)
    for k in range(1, len(traj)):
        ax.plot(traj[k - 1:k + 1, 0], traj[k - 1:k + 1, 1], color="darkorange" if active[k] else "green", lw=2)
    if len(traj):
        ax.plot(*traj[0], "o", color="darkgreen", ms=7)
    if goal is not None:
        ax.plot(*goal, "*", color="navy", ms=14)
    bar_y = y0 + 0.25
    ax.plot([x1 - 1.3, x1 - 0.3], [bar_y, bar_y], color="black", lw=3)
    ax.text(x1 - 0.8, bar_y + 0.1, "1 m", ha="center", va="bottom", fontsize=8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title, fontsize=9)
    handles = [Patch(color=colours[3], label="physical F*"), Patch(color=colours[1], label="semantic F*"),
               Patch(facecolor=colours[2], edgecolor=(0.85, 0.1, 0.1), label="inferred F̂"),
               Patch(color=colours[0], label="BRT slice (final θ)"), Line2D([], [], color="green", lw=2, label="trajectory"),
               Line2D([], [], color="darkorange", lw=2, label="filter active"),
               Line2D([], [], marker="o", color="darkgreen", ls="", label="start")]
    if goal is not None:
        handles.append(Line2D([], [], marker="*", color="navy", ls="", ms=10, label="goal"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=4, fontsize=7, frameon=False)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
