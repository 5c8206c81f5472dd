"""Does the derived level's witness hold? The sound level (``brake_level``) is derived so that, wherever the
true state at which the next command starts to act has ``V`` above the level for its executed velocity, the brake
(the fallback command) passes test (A) at the next tick — its hold and its brake tail. This samples such states on
a config's true F* value — the executed velocity at the top speed with any turn rate, ``V`` within ``--band``
above that velocity's level — puts the next tick's prediction ``E(D)`` off toward the failure set (down the
margin's gradient) at each heading offset ``±q``, and counts the states whose brake fails (A): on its hold alone,
and with its brake tail.

    python benchmarks/level_witness.py [--configs hardware,sim_home_gym,sim_hallway] [--samples 200000]
                                       [--json benchmarks/results/level_witness.json]

Each config runs with the Kobuki base (``base=kobuki``) at its ``filter.level: auto`` and at the bare minimum.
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


def witness(cfg, samples: int, band: float, seed: int = 0) -> dict:
    """The brake's (A) at the next tick from states just above the level, on the config's true F* value."""
    backend, _, _, _ = ex.true_failure_backend(cfg)
    flt = ex.make_filter(cfg, backend)
    stats = brake_witness(flt, samples, band, torch.Generator().manual_seed(seed))
    return {"level_m": flt.level, "minimum_m": flt.minimum_level, **asdict(stats),
            "worst_slack_cm": 100 * stats.worst_slack, "tail_periods": flt.check.tail_periods}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", default="hardware,sim_home_gym,sim_hallway")
    ap.add_argument("--samples", type=int, default=200_000)
    ap.add_argument("--band", type=float, default=0.06, help="m above the level the sampled states' V lies within")
    ap.add_argument("--json", type=Path, default=Path("benchmarks/results/level_witness.json"))
    args = ap.parse_args()
    rows = []
    for name in args.configs.split(","):
        base = compose(f"config={name}", "base=kobuki")
        for which, level in (("auto", "auto"), ("minimum", f"{math.ceil(ex.filter_minimum_level(base) * 1e6) / 1e6}")):
            t = time.perf_counter()
            row = witness(compose(f"config={name}", "base=kobuki", f"filter.level={level}"), args.samples, args.band)
            rows.append({"config": name, "level": which, **row, "seconds": time.perf_counter() - t})
            print(rows[-1], flush=True)
    print("\nconfig | level | level m | states near it | brake fails (A): hold | with its tail | worst slack cm")
    print("--- | --- | --- | --- | --- | --- | ---")
    for r in rows:
        print(f"{r['config']} | {r['level']} | {r['level_m']:.3f} | {r['states']} | {r['hold_fails']} | "
              f"{r['tail_fails']} | {r['worst_slack_cm']:.1f}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"samples": args.samples, "band_m": args.band, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
