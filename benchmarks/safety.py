"""Safety as deployed: adversarial rollouts of the filter over the experiment configs, judged exactly — on the
ideal robot and on an imperfect base (actuation delay, acceleration limits, pose error).

    python benchmarks/safety.py [--configs sim_home_gym,sim_hallway,household,hardware] [--backends grid,neural]
                                [--worlds none,delay,accel,pose,all,delay2,accel2,pose2,all2,unaware]
                                [--rollouts 16] [--all-rollouts 128] [--steps 60] [--base kobuki]
                                [--jobs 1] [--json out.json] [override ...]

For each config the value function of the *true* failure set F* (walls, furniture and every semantic object,
rasterised conservatively, inflated by the robot radius) is solved with that config's own settings on the
``--base`` (default: the Kobuki, ``base=kobuki``: its speeds, and a level derived for its imperfections), and
the filter runs at the config's own control period. Each *world* is the base the robots really have: ``none``
(the ideal robot), each imperfection alone (``delay``, ``accel``, ``pose``) or ``all`` at the configured
bounds, with the filter told exactly those (at the configured level); the same robots at twice the bounds, the
filter still told the configured ones (``…2``: where it breaks); and ``unaware`` (all at the bounds, the filter
built for the ideal robot at its own level — what the project had before). Every world runs every nominal adversary × every
disturbance (safelang/safety/verify.py, ``delayed`` the delay-aware one) from ``--rollouts`` starts the filter
calls safe (``--all-rollouts`` of them in ``all``, the world the guarantee is for), as one batch. An *entry* is a rollout whose disc overlapped a footprint of F* at any integration
sub-step (exact geometry, `Box.distance`). Extra arguments are Hydra overrides applied to every config.
``--jobs J`` runs the configs in ``J`` processes (the cores shared among them); ``--json`` is rewritten after
every row (one process) or every config (several), so an interrupted run keeps what it measured.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402

from safelang import experiments as ex  # noqa: E402
from safelang.config import compose  # noqa: E402
from safelang.safety.imperfections import Imperfections  # noqa: E402
from safelang.safety.verify import DISTURBANCES, NOMINALS, Adversary, safe_starts  # noqa: E402

WORLDS = ("none", "delay", "accel", "pose", "all", "delay2", "accel2", "pose2", "all2", "unaware")


def world(name: str, bounds: Imperfections) -> Imperfections:
    """The base a world's robots have, from the configured ``bounds``."""
    scale = 2.0 if name.endswith("2") else 1.0
    kind = name.rstrip("2")
    if kind == "none":
        return Imperfections()
    if kind in ("all", "unaware"):
        return bounds.scaled(scale)
    b = bounds.scaled(scale)
    return {"delay": Imperfections(delay_s=b.delay_s), "accel": Imperfections(accel_limits=b.accel_limits),
            "pose": Imperfections(pose_error_m=b.pose_error_m, heading_error_rad=b.heading_error_rad,
                                  pose_jitter_m=b.pose_jitter_m, heading_jitter_rad=b.heading_jitter_rad)}[kind]


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", default="sim_home_gym,sim_hallway,household,hardware")
    ap.add_argument("--backends", default="grid,neural")
    ap.add_argument("--worlds", default=",".join(WORLDS))
    ap.add_argument("--base", default="kobuki", help="the base the filter is configured for (base=…)")
    ap.add_argument("--rollouts", type=int, default=16, help="starts per case")
    ap.add_argument("--all-rollouts", type=int, default=128,
                    help="starts per case in the world the guarantee is for (all imperfections at the bounds)")
    ap.add_argument("--steps", type=int, default=60, help="control periods per rollout")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="processes, each running whole configs")
    ap.add_argument("--json", type=Path)
    args, overrides = ap.parse_known_args(argv)
    if args.jobs < 1:
        ap.error("--jobs must be >= 1")
    for wname in args.worlds.split(","):
        if wname not in WORLDS:
            ap.error(f"unknown world {wname!r}; choose from {', '.join(WORLDS)}")
    configs = args.configs.split(",")
    jobs = min(args.jobs, len(configs))
    threads = max(1, min(2, torch.get_num_threads() // jobs))    # OMP_NUM_THREADS is respected, as before
    rows, begun = [], time.perf_counter()
    if jobs == 1:
        torch.set_num_threads(threads)
        for ci, name in enumerate(configs):
            run_config(ci, name, args, overrides, rows, args.json)
    else:
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = [pool.submit(_worker, ci, name, args, overrides, threads) for ci, name in enumerate(configs)]
            for future in as_completed(futures):
                rows.extend(future.result())
                write(args.json, rows)
        order = {name: i for i, name in enumerate(configs)}
        rows.sort(key=lambda r: order[r["config"]])          # stable: each config's rows keep their order
    write(args.json, rows)
    summarize(rows, time.perf_counter() - begun)
    if args.json:
        print(f"wrote {args.json}")
    return rows


def _worker(ci: int, name: str, args: argparse.Namespace, overrides: list[str], threads: int) -> list[dict]:
    torch.set_num_threads(threads)
    return run_config(ci, name, args, overrides, [])


def write(path: Path | None, rows: list[dict]) -> None:
    if path:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(rows, indent=2))


def run_config(ci: int, name: str, args: argparse.Namespace, overrides: list[str], rows: list[dict],
               out: Path | None = None) -> list[dict]:
    """Every backend × world of config ``name`` (the ``ci``-th: its starts' seed); appends to ``rows``
    (rewritten to ``out`` after each world) and returns it."""
    for backend_name in args.backends.split(","):
        cfg = compose(f"config={name}", f"brt={backend_name}", f"base={args.base}", f"seed={args.seed}", *overrides)
        backend, scene, footprints, solve_s = ex.true_failure_backend(cfg)
        aware = ex.make_filter(cfg, backend)
        bounds = aware.imperfections
        many = safe_starts(aware, footprints, ex.robot_radius(cfg), (0.0, 0.0), scene.size,
                           max(args.rollouts, args.all_rollouts), seed=args.seed + 1000 * ci)
        for wname in args.worlds.split(","):
            # the filter is told the world's imperfections at the configured bounds, at the configured level
            # (sound for each: every part's minimum is below the whole's); ``unaware``: the ideal robot's
            # filter at the ideal robot's level
            told = Imperfections() if wname == "unaware" else world(wname.rstrip("2"), bounds)
            level = "auto" if wname == "unaware" else aware.level
            filt = ex.make_filter({**cfg, "filter": {**cfg["filter"], "level": level},
                                   "robot": {**cfg["robot"], **asdict(told)}}, backend)
            adversary = Adversary(filt, footprints, ex.robot_radius(cfg), seed=args.seed, world=world(wname, bounds))
            start = time.perf_counter()
            starts = many[:args.all_rollouts if wname == "all" else args.rollouts]
            stats = adversary.run_cases(starts, NOMINALS, DISTURBANCES, args.steps)
            seconds = time.perf_counter() - start
            for (nominal, disturbance), s in stats.items():
                rows.append({"config": name, "backend": backend_name, "world": wname, "mode": filt.mode,
                             "nominal": nominal, "disturbance": disturbance, "dt": cfg["sim"]["dt"],
                             "level": filt.level, "minimum_level": filt.minimum_level, "solve_s": solve_s,
                             "rollouts": s.rollouts, "entries": s.entries, "worst_clearance_m": s.worst_clearance,
                             "active_share": s.active_share, "seconds": seconds / len(stats)})
            group = [r for r in rows if (r["config"], r["backend"], r["world"]) == (name, backend_name, wname)]
            print(f"{name} | {backend_name} | {wname} | {sum(r['rollouts'] for r in group)} | "
                  f"{sum(r['entries'] for r in group)} | "
                  f"{100 * min(r['worst_clearance_m'] for r in group):.1f} | {seconds:.0f} s", flush=True)
            write(out, rows)
    return rows


def summarize(rows: list[dict], seconds: float) -> None:
    """Per config × world (both backends together) and the totals per world."""
    print(f"\n{sum(r['rollouts'] for r in rows)} rollouts in {seconds / 60:.1f} min")
    print("\nconfig | world | level (min) m | rollouts | entries into F* | worst clearance cm (case) | filter active")
    print("--- | --- | --- | --- | --- | --- | ---")
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["config"], r["world"]), []).append(r)
    for (config, wname), rs in groups.items():
        worst = min(rs, key=lambda r: r["worst_clearance_m"])
        n = sum(r["rollouts"] for r in rs)
        active = sum(r["active_share"] * r["rollouts"] for r in rs) / n
        print(f"{config} | {wname} | {rs[0]['level']:.3f} ({rs[0]['minimum_level']:.3f}) | {n} | "
              f"{sum(r['entries'] for r in rs)} | {100 * worst['worst_clearance_m']:.1f} "
              f"({worst['backend']}, {worst['nominal']}, {worst['disturbance']}) | {100 * active:.1f}%")
    print("\nworld | backend | rollouts | entries into F* | worst clearance cm")
    print("--- | --- | --- | --- | ---")
    totals: dict[tuple, list[dict]] = {}
    for r in rows:
        totals.setdefault((r["world"], r["backend"]), []).append(r)
    for (wname, backend), rs in totals.items():
        print(f"{wname} | {backend} | {sum(r['rollouts'] for r in rs)} | {sum(r['entries'] for r in rs)} | "
              f"{100 * min(r['worst_clearance_m'] for r in rs):.1f}")


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
