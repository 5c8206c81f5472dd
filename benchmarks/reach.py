"""Does the planner get there whenever it can? safe_lang over scenes × phrasings × region modes × seeds.

    python benchmarks/reach.py --json out.json [--seeds 0,1] [--regions mask,box] [override ...]

Each run's results.json says whether the robot reached the goal and whether a safe path existed at the end
(``goal_reachable``: a path from the robot to the goal through the cells of the final F̂'s complement, inflated
by the robot radius, that the published value does not rule out in every heading). The table counts, per scene, the
runs with a path that reached (the target is all of them), the runs without one (the command walled the goal
off: nothing to reach), and those that abided. Extra arguments are Hydra overrides for every run.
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

PHRASINGS = {
    "sim_home_gym": ["Avoid the free weights area", "Avoid the exercise station", "stay away from the gym equipment",
                     "keep away from the dumbbells", "Keep at least half a metre from the weights"],
    "sim_hallway": ["Avoid the rug", "don't drive on the carpet", "keep off the red rug please",
                    "stay 30 cm away from the rug", "please steer clear of the expensive rug"],
}


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "reach")
    ap.add_argument("--scenes", default=",".join(PHRASINGS))
    ap.add_argument("--regions", default="mask,box")
    ap.add_argument("--seeds", default="0,1")
    args, overrides = ap.parse_known_args(argv)
    rows = []
    print("scene | region | seed | command | path exists | reached | time to goal s | abides")
    print("--- | --- | --- | --- | --- | --- | --- | ---")
    for scene in args.scenes.split(","):
        for region in args.regions.split(","):
            for seed in (int(s) for s in args.seeds.split(",")):
                for k, text in enumerate(PHRASINGS[scene]):
                    cfg = compose(f"config={scene}", f"perception.region={region}", f"seed={seed}",
                                  f"commands=[{{t: 0.0, text: {json.dumps(text)}}}]", "output.progress=false",
                                  "output.tensorboard=false", *overrides)
                    r = run(cfg, args.out / f"{scene}_{region}_s{seed}_{k}")
                    row = {"scene": scene, "region": region, "seed": seed, "command": text,
                           "goal_reachable": r["goal_reachable"], "reached_goal": r["reached_goal"],
                           "time_to_goal_s": r["time_to_goal_s"], "abides": r["abides"]}
                    rows.append(row)
                    t = "–" if row["time_to_goal_s"] is None else f"{row['time_to_goal_s']:.1f}"
                    print(f"{scene} | {region} | {seed} | {text} | {row['goal_reachable']} | {row['reached_goal']} | "
                          f"{t} | {row['abides']}", flush=True)
                    if args.json:
                        args.json.parent.mkdir(parents=True, exist_ok=True)
                        args.json.write_text(json.dumps(rows, indent=2))
    print("\nscene | runs | with a path | reached of those | without a path | abided")
    print("--- | --- | --- | --- | --- | ---")
    for scene in args.scenes.split(","):
        mine = [r for r in rows if r["scene"] == scene]
        path = [r for r in mine if r["goal_reachable"]]
        print(f"{scene} | {len(mine)} | {len(path)} | {sum(r['reached_goal'] for r in path)} | "
              f"{len(mine) - len(path)} | {sum(r['abides'] for r in mine)}")
    return rows


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
