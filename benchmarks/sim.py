"""Simulator benchmark: render time per frame (RGB + depth + segmentation) and step time.

    python benchmarks/sim.py --json out.json [--frames 30] [--scene hallway]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MUJOCO_GL", "egl")

from safelang.sim import SimEnv  # noqa: E402


def timed(fn, n):
    fn()
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--scene", default="hallway")
    args = ap.parse_args(argv)
    rows = []
    for camera in ("default", "d435"):
        with SimEnv(args.scene, camera=camera, render=False) as env:
            env.reset(0)
            render_s = timed(env.render, args.frames)
            step_s = timed(lambda: env.step((0.3, 0.05)), args.frames * 10)
            env.render_every_step = True
            step_render_s = timed(lambda: env.step((0.3, 0.05)), args.frames)
            rows.append({"camera": camera, "resolution": f"{env.camera.width}x{env.camera.height}",
                         "render_ms": 1e3 * render_s, "step_ms": 1e3 * step_s, "step_render_ms": 1e3 * step_render_s})
    print(f"scene {args.scene}, MUJOCO_GL={os.environ['MUJOCO_GL']}, median of {args.frames}")
    print("camera | resolution | render RGB+depth+seg ms | step (no render) ms | step + render ms")
    print("--- | --- | --- | --- | ---")
    for r in rows:
        print(f"{r['camera']} | {r['resolution']} | {r['render_ms']:.1f} | {r['step_ms']:.3f} | {r['step_render_ms']:.1f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"scene": args.scene, "gl": os.environ["MUJOCO_GL"], "rows": rows}, indent=2))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
