"""Look at a scene: ``python -m safelang.sim.show SCENE [--out scene.png] [--camera default|d435]``.

Writes one PNG: the robot's RGB, depth and segmentation views at the scene's start pose, and a top-down
map with the ground-truth failure set F* (physical obstacles dark, semantic constraints red), the start
pose, the camera's field of view and the goal.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import cv2
import numpy as np

from safelang.env import GroundTruth, Observation
from safelang.sim.env import SimEnv
from safelang.sim.robot import ROBOT_RADIUS
from safelang.sim.scenes import available_scenes

PALETTE = np.array([[200, 200, 200]] + [[int(c) for c in cv2.applyColorMap(np.uint8([[i * 37 % 255]]),
                                                                          cv2.COLORMAP_HSV)[0, 0]]
                                         for i in range(1, 64)], dtype=np.uint8)


def depth_image(depth: np.ndarray) -> np.ndarray:
    """BGR colour image of a depth map (near = warm; no return = black)."""
    valid = depth > 0
    scale = np.percentile(depth[valid], 99) if valid.any() else 1.0
    img = cv2.applyColorMap(np.uint8(255 - np.clip(depth / scale, 0, 1) * 255), cv2.COLORMAP_JET)
    img[~valid] = 0
    return img


def segmentation_image(seg: np.ndarray, names: list[str]) -> np.ndarray:
    """BGR image of a segmentation (index into ``names``; -1 black) with a legend of the objects seen."""
    img = np.where(seg[..., None] >= 0, PALETTE[np.clip(seg, 0, len(PALETTE) - 1)], 0).astype(np.uint8)
    for row, k in enumerate(k for k in np.unique(seg) if k >= 0):
        y = 14 + 14 * row
        cv2.rectangle(img, (4, y - 9), (14, y + 1), PALETTE[k].tolist(), -1)
        cv2.putText(img, names[k], (18, y), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def top_down(truth: GroundTruth, pixels_per_metre: float = 60.0) -> tuple[np.ndarray, callable]:
    """BGR top-down image of F* (x right, y up) and the world → pixel function used to draw on it."""
    img = np.full((*truth.spec.shape, 3), 245, np.uint8)       # [ix, iy] state order ...
    img[truth.semantic] = (60, 60, 220)
    img[truth.physical] = (70, 70, 70)
    img = np.flipud(img.transpose(1, 0, 2))                     # ... to image order (rows = -y), only here
    scale = pixels_per_metre * truth.spec.resolution
    img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    x0, x1, y0, y1 = truth.spec.extent

    def to_px(x: float, y: float) -> tuple[int, int]:
        return int(round((x - x0) * pixels_per_metre)), int(round((y1 - y) * pixels_per_metre))

    return np.ascontiguousarray(img), to_px


def draw_pose(img: np.ndarray, to_px, pose, colour, radius_m: float, ppm: float = 60.0) -> None:
    x, y, th = pose
    cv2.circle(img, to_px(x, y), int(radius_m * ppm), colour, 2, cv2.LINE_AA)
    cv2.line(img, to_px(x, y), to_px(x + 0.35 * math.cos(th), y + 0.35 * math.sin(th)), colour, 2, cv2.LINE_AA)


def scene_sheet(env: SimEnv, obs: Observation) -> np.ndarray:
    """The contact sheet of :func:`main` as a BGR image."""
    truth = env.ground_truth()
    views = [obs.rgb[..., ::-1], depth_image(obs.depth), segmentation_image(obs.segmentation, env.object_names)]
    views = [cv2.resize(v, (320, int(320 * v.shape[0] / v.shape[1]))) for v in views]
    column = np.vstack(views)
    topdown, to_px = top_down(truth)
    # the camera's horizontal field of view on the floor plan
    hfov = 2 * math.atan(env.camera.width / 2 / env.camera.fx)
    x, y, th = obs.pose
    for s in (-1, 1):
        a = th + s * hfov / 2 + env.pan
        cv2.line(topdown, to_px(x, y), to_px(x + 3 * math.cos(a), y + 3 * math.sin(a)), (0, 160, 0), 1, cv2.LINE_AA)
    draw_pose(topdown, to_px, obs.pose, (0, 150, 0), env.radius)
    cv2.drawMarker(topdown, to_px(*env.scene.goal), (200, 80, 0), cv2.MARKER_STAR, 18, 2)
    cv2.putText(topdown, f"{env.scene.name}: F* = physical (grey) + semantic (red)", (8, 18),
                cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    h = max(column.shape[0], topdown.shape[0])
    pad = lambda im: cv2.copyMakeBorder(im, 0, h - im.shape[0], 0, 0, cv2.BORDER_CONSTANT, value=(255, 255, 255))
    return np.hstack([pad(column), pad(topdown)])


def main(argv=None) -> Path:
    ap = argparse.ArgumentParser(description="Write a PNG of a scene: robot views and the top-down F*.")
    ap.add_argument("scene", choices=available_scenes())
    ap.add_argument("--out", type=Path, default=None, help="PNG path (default: SCENE.png)")
    ap.add_argument("--camera", default="default")
    ap.add_argument("--radius", type=float, default=ROBOT_RADIUS, help="the robot's disc [m]")
    args = ap.parse_args(argv)
    out = args.out or Path(f"{args.scene}.png")
    with SimEnv(args.scene, camera=args.camera, radius=args.radius) as env:
        sheet = scene_sheet(env, env.reset(0))
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), sheet):
        raise OSError(f"could not write {out}")
    print(f"wrote {out}")
    return out


if __name__ == "__main__":
    main()
