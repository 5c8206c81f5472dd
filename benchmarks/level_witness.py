"""Does the derived level's witness hold? The sound level (``brake_level``) is derived so that, wherever the
next tick's prediction of the state at which its command starts to act has ``V`` above the level for its executed
velocity, the brake (the fallback command) passes test (A) there — its hold and its brake tail (test (B) holds
every place that prediction can land: ``HoldCheck.successor_box``, tested on its own). This samples such
predictions on a config's true F* value — the executed velocity at each ``--speeds`` with any turn rate, ``V``
within ``--band`` above that velocity's level — and counts the states whose brake fails (A): on its hold alone,
and with its brake tail.

    python benchmarks/level_witness.py [--configs hardware,sim_home_gym,sim_hallway] [--speeds 0,0.25,0.5]
                                       [--samples 200000] [--json benchmarks/results/level_witness.json]

Each config runs with the Kobuki base (``base=kobuki``) at its ``filter.level: auto`` and at the bare minimum (the
level at rest), where only the derivation itself stands between the brake and a failed test.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from safelang import experiments as ex  # noqa: E402
from safelang.config import compose  # noqa: E402
from safelang.safety.verify import brake_witness  # noqa: E402


def witness(cfg, speeds: list[float], samples: int, band: float, seed: int = 0) -> list[dict]:
    """The brake's (A) at the next tick from states just above the level of each executed speed, on the
    config's true F* value."""
    backend, _, _, _ = ex.true_failure_backend(cfg)
    flt = ex.make_filter(cfg, backend)
    rows = []
    for speed in speeds:
        stats = brake_witness(flt, samples, band, torch.Generator().manual_seed(seed), speed=speed)
        level = max(flt.level, float(flt.check.level_at(torch.tensor([speed, 0.0])))) if flt.check.ramped else flt.level
        rows.append({"speed_mps": speed, "level_m": level, **asdict(stats), "worst_slack_cm": 100 * stats.worst_slack})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", default="hardware,sim_home_gym,sim_hallway")
    ap.add_argument("--speeds", default="0,0.25,0.5", help="executed speeds [m/s] where the next command acts")
    ap.add_argument("--samples", type=int, default=200_000)
    ap.add_argument("--band", type=float, default=0.06, help="m above the level the sampled states' V lies within")
    ap.add_argument("--json", type=Path, default=Path("benchmarks/results/level_witness.json"))
    args = ap.parse_args()
    speeds = [float(v) for v in args.speeds.split(",")]
    rows = []
    for name in args.configs.split(","):
        minimum = ex.filter_minimum_level(compose(f"config={name}", "base=kobuki"))
        for floor, level in (("auto", "auto"), ("minimum", str(math.ceil(minimum * 1e6) / 1e6))):
            t = time.perf_counter()
            cfg = compose(f"config={name}", "base=kobuki", f"filter.level={level}")
            rows += [{"config": name, "floor": floor, **row} for row in witness(cfg, speeds, args.samples, args.band)]
            print(f"{name}, {floor}: {time.perf_counter() - t:.0f} s", flush=True)
    print("\nconfig | floor | speed m/s | level m (turn 0) | states near it | brake fails (A): hold | with its tail | "
          "worst slack cm")
    print("--- | --- | --- | --- | --- | --- | --- | ---")
    for r in rows:
        print(f"{r['config']} | {r['floor']} | {r['speed_mps']:g} | {r['level_m']:.3f} | {r['states']} | "
              f"{r['hold_fails']} | {r['tail_fails']} | {r['worst_slack_cm']:.1f}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"samples": args.samples, "band_m": args.band, "rows": rows}, indent=1))


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
