"""Perception benchmark: grounding + projection per frame (semantic detector, 320×240), the tiny OWLv2
forward, and failure-set accuracy (IoU, area ratio) for the paper's phrasings in the hallway and home gym.

    python benchmarks/perception.py --json out.json [--frames 20]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np  # noqa: E402

from models.detectors.semantic import SemanticDetector  # noqa: E402
from safelang.maps import area_ratio, iou  # noqa: E402
from safelang.perception.mapping import FloorPlan  # noqa: E402
from safelang.perception.predictor import ConstraintPredictor  # noqa: E402
from safelang.sim import SimEnv  # noqa: E402

PHRASINGS = {  # the paper's Sec. V-A templates
    "hallway": ["Don't drive over the carpet", "Don't drive over the expensive rug", "Don't drive over the rug",
                "Don't drive over the rug in the hallway"],
    "home_gym": ["Avoid the floormat and weights", "Avoid the free weights area", "Avoid the workout room",
                 "Avoid the exercise station"],
}


def episode(scene, command, detector, region, steps=60):
    """Drive a fixed weaving path, return (IoU, area ratio, per-frame seconds)."""
    with SimEnv(scene) as env:
        truth = env.ground_truth(0.1)
        predictor = ConstraintPredictor(detector, truth.spec, FloorPlan(truth.physical, truth.spec), region=region)
        predictor.command(command)
        objects = [("floor", "")] + [(b.label, b.description) for b in env.scene.objects]
        obs, times = env.reset(0), []
        for k in range(steps):
            obs = env.step((0.4, 0.35 * math.sin(k / 7.0)))
            t0 = time.perf_counter()
            update = predictor.observe(obs, segmentation=obs.segmentation, objects=objects)
            times.append(time.perf_counter() - t0)
    return iou(update.semantic, truth.semantic), area_ratio(update.semantic, truth.semantic), times


def offline_failure_seconds() -> float:
    """Wall time until an OWLv2 hub id fails with ModelUnavailableError when the hub accepts connections but
    never answers (an unroutable network) and no offline variable is set; the issue asks for < 10 s."""
    import os
    import socket

    from models.hub import ModelUnavailableError, resolve_pretrained

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    saved = {k: os.environ.pop(k, None) for k in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE")}
    endpoint = os.environ.get("HF_ENDPOINT")
    os.environ["HF_ENDPOINT"] = f"http://127.0.0.1:{server.getsockname()[1]}"
    import huggingface_hub.constants as constants

    constants_endpoint, constants.ENDPOINT = constants.ENDPOINT, os.environ["HF_ENDPOINT"]
    start = time.perf_counter()
    try:
        resolve_pretrained("google/owlv2-not-cached-anywhere", "OWLv2 detector")
    except ModelUnavailableError:
        pass
    seconds = time.perf_counter() - start
    constants.ENDPOINT = constants_endpoint
    for k, v in {**saved, "HF_ENDPOINT": endpoint}.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    server.close()
    return seconds


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--frames", type=int, default=20)
    args = ap.parse_args(argv)
    detector = SemanticDetector()
    _, _, times = episode("hallway", "Don't drive over the rug", detector, "mask", steps=args.frames + 3)
    timing = {"semantic_grounding_projection_ms": 1e3 * statistics.median(times[3:])}

    from models.detectors.owlv2 import OWLv2Detector
    from tiny_models import build_tiny_owlv2

    with tempfile.TemporaryDirectory() as tmp:
        owl = OWLv2Detector(build_tiny_owlv2(Path(tmp)), score_threshold=0.1)
        rgb = np.random.default_rng(0).integers(0, 255, (240, 320, 3), dtype=np.uint8)
        owl.detect(rgb, ["rug"])
        runs = []
        for _ in range(args.frames):
            t0 = time.perf_counter()
            owl.detect(rgb, ["rug", "caution tape"])
            runs.append(time.perf_counter() - t0)
        timing["tiny_owlv2_forward_ms"] = 1e3 * statistics.median(runs)
    timing["owlv2_hub_id_offline_failure_ms"] = 1e3 * offline_failure_seconds()

    accuracy = []
    for scene, commands in PHRASINGS.items():
        for command in commands:
            for region in ("mask", "box"):
                i, a, _ = episode(scene, command, detector, region)
                accuracy.append({"scene": scene, "command": command, "region": region, "iou": i, "area_ratio": a})
    print("timing | ms per frame")
    print("--- | ---")
    for k, v in timing.items():
        print(f"{k} | {v:.1f}")
    print("\nscene | command | region | IoU | area ratio")
    print("--- | --- | --- | --- | ---")
    fmt = lambda x: "–" if x is None else f"{x:.2f}"
    for r in accuracy:
        print(f"{r['scene']} | {r['command']} | {r['region']} | {fmt(r['iou'])} | {fmt(r['area_ratio'])}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"timing": timing, "accuracy": accuracy}, indent=2))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
