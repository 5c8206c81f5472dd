"""Safety as deployed: adversarial rollouts of the filter over the experiment configs, judged exactly.

    python benchmarks/safety.py [--configs sim_home_gym,sim_hallway,household,hardware] [--modes switch,closest]
                                [--backends grid,neural] [--rollouts 24] [--steps 60] [--json out.json] [override ...]

For each config the value function of the *true* failure set F* (walls, furniture and every semantic object,
rasterised conservatively, inflated by the robot radius) is solved with that config's own settings, and the
filter runs at the config's own control period (zero-order hold). Every case — nominal adversary × disturbance
(safelang/safety/verify.py) — starts ``--rollouts`` robots from states the filter calls safe. An *entry* is a
rollout whose disc overlapped a footprint of F* at any integration sub-step (exact geometry, `Box.distance`).
Extra arguments are Hydra overrides applied to every config (e.g. ``filter.level=0.12``).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

from safelang import experiments as ex  # noqa: E402
from safelang.config import compose  # noqa: E402
from safelang.safety.verify import DISTURBANCES, NOMINALS, Adversary, safe_starts  # noqa: E402


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", default="sim_home_gym,sim_hallway,household,hardware")
    ap.add_argument("--modes", default="switch,closest")
    ap.add_argument("--backends", default="grid,neural")
    ap.add_argument("--rollouts", type=int, default=24, help="rollouts per case")
    ap.add_argument("--steps", type=int, default=60, help="control periods per rollout")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    args, overrides = ap.parse_known_args(argv)
    torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
    rows = []
    for ci, name in enumerate(args.configs.split(",")):
        for backend_name in args.backends.split(","):
            cfg = compose(f"config={name}", f"brt={backend_name}", f"seed={args.seed}", *overrides)
            backend, scene, footprints, solve_s = ex.true_failure_backend(cfg)
            for mode in args.modes.split(","):
                cfg["filter"]["mode"] = mode
                filt = ex.make_filter(cfg, backend)
                starts = safe_starts(filt, footprints, ex.robot_radius(cfg), (0.0, 0.0), scene.size, args.rollouts,
                                     seed=args.seed + 1000 * ci)
                adversary = Adversary(filt, footprints, ex.robot_radius(cfg), seed=args.seed)
                for nominal in NOMINALS:
                    for disturbance in DISTURBANCES:
                        start = time.perf_counter()
                        stats = adversary.run(starts, nominal, disturbance, args.steps)
                        rows.append({"config": name, "backend": backend_name, "mode": mode, "nominal": nominal,
                                     "disturbance": disturbance, "dt": cfg["sim"]["dt"], "level": filt.level,
                                     "minimum_level": filt.minimum_level, "solve_s": solve_s,
                                     "rollouts": stats.rollouts, "entries": stats.entries,
                                     "worst_clearance_m": stats.worst_clearance, "active_share": stats.active_share,
                                     "seconds": time.perf_counter() - start})
                        r = rows[-1]
                        print(f"{name} | {backend_name} | {mode} | {nominal} | {disturbance} | {r['rollouts']} | "
                              f"{r['entries']} | {100 * r['worst_clearance_m']:.1f} | {100 * r['active_share']:.1f}%",
                              flush=True)
                        if args.json:
                            args.json.parent.mkdir(parents=True, exist_ok=True)
                            args.json.write_text(json.dumps(rows, indent=2))
    summarize(rows)
    if args.json:
        print(f"wrote {args.json}")
    return rows


def summarize(rows: list[dict]) -> None:
    """The per-config table (all cases together) and the per-backend totals."""
    print("\nconfig | backend | mode | dt s | level (min) m | rollouts | entries into F* | worst clearance cm "
          "(case) | filter active")
    print("--- | --- | --- | --- | --- | --- | --- | --- | ---")
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["config"], r["backend"], r["mode"]), []).append(r)
    for (config, backend, mode), rs in groups.items():
        worst = min(rs, key=lambda r: r["worst_clearance_m"])
        n = sum(r["rollouts"] for r in rs)
        active = sum(r["active_share"] * r["rollouts"] for r in rs) / n
        print(f"{config} | {backend} | {mode} | {rs[0]['dt']} | {rs[0]['level']:.3f} ({rs[0]['minimum_level']:.3f}) | "
              f"{n} | {sum(r['entries'] for r in rs)} | {100 * worst['worst_clearance_m']:.1f} "
              f"({worst['nominal']}, {worst['disturbance']}) | {100 * active:.1f}%")
    print("\nbackend | mode | rollouts | entries into F* | worst clearance cm")
    print("--- | --- | --- | --- | ---")
    totals: dict[tuple, list[dict]] = {}
    for r in rows:
        totals.setdefault((r["backend"], r["mode"]), []).append(r)
    for (backend, mode), rs in totals.items():
        print(f"{backend} | {mode} | {sum(r['rollouts'] for r in rs)} | {sum(r['entries'] for r in rs)} | "
              f"{100 * min(r['worst_clearance_m'] for r in rs):.1f}")


if __name__ == "__main__":
    main()
