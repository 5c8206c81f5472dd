"""Where the closed loop's wall time goes: seconds of wall time per simulated second, split by phase.

    python benchmarks/loop.py --json out.json [--scenes sim_hallway,sim_home_gym]
                              [--methods plan_slam,plan_lang,safe_slam,safe_lang] [--backends grid,neural]
                              [--seed 0] [override ...]

Each run's results.json carries ``timing_s`` (render, perception, value updates, planner, filter, physics,
other: the loop's thread, start-up excluded) and ``real_time_factor``; TensorBoard shows the same split under
``timing/``. Methods without a filter have no value updates, so their backend column is run once. Extra
arguments are Hydra overrides for every run (e.g. ``latency.clock=measured``).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from safelang.config import compose  # noqa: E402
from safelang.run import run  # noqa: E402
from safelang.runtime.loop import TIMED  # noqa: E402

PHASES = (*TIMED, "other")


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "loop")
    ap.add_argument("--scenes", default="sim_hallway,sim_home_gym")
    ap.add_argument("--methods", default="plan_slam,plan_lang,safe_slam,safe_lang")
    ap.add_argument("--backends", default="grid,neural")
    ap.add_argument("--seed", type=int, default=0)
    args, overrides = ap.parse_known_args(argv)
    rows = []
    print("scene | method | backend | sim s | wall s | × real time | " + " | ".join(f"{p} s/s" for p in PHASES))
    print("--- | --- | --- | --- | --- | --- | " + " | ".join("---" for _ in PHASES))
    for scene in args.scenes.split(","):
        for method in args.methods.split(","):
            filtered = compose(f"method={method}")["method"]["filtered"]
            for backend in (args.backends.split(",") if filtered else ["–"]):
                extra = [f"brt={backend}"] if filtered else []
                cfg = compose(f"config={scene}", f"method={method}", f"seed={args.seed}", "output.progress=false",
                              *extra, *overrides)
                r = run(cfg, args.out / f"{scene}_{method}_{backend}")
                sim_s = r["steps"] * cfg["sim"]["dt"]
                row = {"scene": scene, "method": method, "backend": backend, "sim_s": sim_s, "wall_s": r["wall_s"],
                       "real_time_factor": r["real_time_factor"], "setup_s": r["setup_s"],
                       "per_sim_s": {p: r["timing_s"][p] / sim_s for p in PHASES}}
                rows.append(row)
                print(f"{scene} | {method} | {backend} | {sim_s:.1f} | {r['wall_s']:.1f} | {r['real_time_factor']:.2f} | "
                      + " | ".join(f"{row['per_sim_s'][p]:.3f}" for p in PHASES), flush=True)
                if args.json:
                    args.json.parent.mkdir(parents=True, exist_ok=True)
                    args.json.write_text(json.dumps(rows, indent=2))
    return rows


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
