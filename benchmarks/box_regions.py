"""Why the paper's box regions close the hallway's passages, by the numbers: drive the robot straight at the
rug (the hallway's start line, stopping short of it) and project the rug's detections frame by frame, for
several τ_dist and both regions. Prints per setting the area ratio |F̂|/|F*| of the union over frames, the
overshoot (the farthest inferred cell centre from the rug's footprint), and the narrowest free width left
beside the rug to the north and south walls, next to the width a robot needs to pass at the filter's level
(2 × (radius + level)).

    python benchmarks/box_regions.py [--config sim_hallway] [--tau 1.5 2 2.5 3 4] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from safelang import experiments as ex  # noqa: E402
from safelang.config import compose  # noqa: E402
from safelang.maps import rasterize  # noqa: E402
from safelang.perception.mapping import FloorPlan  # noqa: E402
from safelang.perception.predictor import ConstraintPredictor  # noqa: E402


def drive_and_project(cfg, region: str, tau: float, speed: float = 0.5, stop_short: float = 0.5) -> dict:
    env = ex.make_env(cfg)
    detector = ex.make_detector(cfg)
    env.reset(cfg["seed"])
    scene = env.scene
    (rug, *_) = scene.semantic
    predictor = ConstraintPredictor(detector, env.spec, FloorPlan(env.floor_plan(), env.spec), region=region, tau_dist=tau)
    for c in cfg["commands"]:
        predictor.command(c["text"], 0.0)
    near_edge = min(rug.corners()[:, 0])
    every = max(1, int(round(cfg["perception"]["period"] / cfg["sim"]["dt"])))
    step = 0
    while env.pose[0] < near_edge - env.radius - stop_short:
        if step % every == 0:
            obs = env.render()
            predictor.observe(obs, segmentation=obs.segmentation, objects=env.objects)
        env.step(np.array([speed, 0.0]))
        step += 1
    obs = env.render()
    predictor.observe(obs, segmentation=obs.segmentation, objects=env.objects)
    env.close()
    spec, semantic = env.spec, predictor.semantic
    truth = rasterize([rug], spec)
    centres = spec.cell_centers()[semantic]
    overshoot = float(rug.distance(centres).max()) if len(centres) else 0.0
    physical = rasterize(scene.physical, spec)
    north, south = narrowest_gaps(semantic | physical, rug, spec)
    true_north, true_south = narrowest_gaps(truth | physical, rug, spec)
    return {"region": region, "tau_dist": tau, "area_ratio": float(semantic.sum() / truth.sum()),
            "overshoot_m": overshoot, "north_gap_m": north, "south_gap_m": south,
            "true_gap_m": min(true_north, true_south)}


def narrowest_gaps(occupied: np.ndarray, rug, spec) -> tuple[float, float]:
    """The narrowest free run of cells [m] north and south of the rug, over the columns the rug spans."""
    corners = rug.corners()
    centres = spec.cell_centers()
    ys = centres[0, :, 1]
    out = []
    for sel in (ys > corners[:, 1].max(), ys < corners[:, 1].min()):
        widths = []
        for i in range(spec.shape[0]):
            if not corners[:, 0].min() <= centres[i, 0, 0] <= corners[:, 0].max():
                continue
            run = best = 0
            for free in ~occupied[i][sel]:
                run = run + 1 if free else 0
                best = max(best, run)
            widths.append(best * spec.resolution)
        out.append(min(widths))
    return out[0], out[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="sim_hallway")
    ap.add_argument("--tau", type=float, nargs="+", default=[1.5, 2.0, 2.5, 3.0, 4.0])
    ap.add_argument("--json", default="benchmarks/results/box_regions.json")
    args = ap.parse_args()
    cfg = compose(f"config={args.config}")
    need = 2 * (ex.robot_radius(cfg) + ex.filter_level(cfg))
    rows = [drive_and_project(cfg, region, tau) for region in ("box", "mask") for tau in args.tau]
    print(f"{args.config}: the robot needs {need:.2f} m of free width to pass at the filter's level "
          f"(2 x (radius {ex.robot_radius(cfg):.2f} + level {ex.filter_level(cfg):.2f}))\n")
    print("region | τ_dist m | area ratio | overshoot m | north gap m | south gap m | true gap m")
    print("--- | --- | --- | --- | --- | --- | ---")
    for r in rows:
        print(f"{r['region']} | {r['tau_dist']:g} | {r['area_ratio']:.2f} | {r['overshoot_m']:.2f} | "
              f"{r['north_gap_m']:.2f} | {r['south_gap_m']:.2f} | {r['true_gap_m']:.2f}")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps({"config": args.config, "need_m": need, "rows": rows}, indent=1))


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
