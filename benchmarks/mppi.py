"""MPPI benchmark: this planner vs pytorch_mppi on the same unicycle navigation problems.

    python benchmarks/mppi.py --json out.json [--samples 1024,4096,16384] [--repeats 7] [--calls 20]

8 × 8 m rooms as 80 × 80 occupancy grids at 0.1 m: ``wall`` (a wall between start and goal), ``scattered`` (14
seeded boxes between them) — the two the planner was tuned on — and ``random:SEED`` pillar maps it was not;
cost = Σ_t distance to goal + 1e4 · occupancy, looked up bilinearly or in the containing cell (``--lookups``),
the same form for both tools; T = 30, dt = 0.1, Σ = diag(0.5², 0.8²), noise mean (0.3, 0), λ = 1, γ = λ, v ∈ [0, 1],
|ω| ≤ 1; torch.set_num_threads(2). Timing: per map and K, ``--repeats`` rounds, each round timing
``--calls`` ``command()`` calls of every tool in turn (ours eager, ours torch.compile'd — compile excluded —
and pytorch_mppi), so load on the machine hits all tools alike; a tool's time is the median over rounds of
its per-round median, the speed-up the median of the per-round ratios (its minimum is printed too). Also
B = 16 robots × K = 1024 in one call (ours), and — so that quality is not traded for speed — the mean and
final distance to the goal and the collisions over a closed-loop rollout on each map.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from solvers.costs import LOOKUPS, CostSum, GoalDistance, MapCollision, bilinear_lookup  # noqa: E402
from solvers.dynamics import Unicycle3D  # noqa: E402
from solvers.mppi import MPPI  # noqa: E402

DT, T, RES, ORIGIN = 0.1, 30, 0.1, (0.0, 0.0)
START, GOAL = (2.0, 4.0, 0.0), (6.0, 4.0)
SIGMA, MU = (0.5, 0.8), (0.3, 0.0)
DYN = Unicycle3D(0.0, 1.0, 1.0, 0.0)


def occupancy(name: str = "wall") -> np.ndarray:
    """The ``(80, 80)`` occupancy of map ``name``, cells of 0.1 m, state order: ``wall``, ``scattered`` (14 boxes,
    seed 3: the maps the planner was tuned on) or ``random:SEED`` (18 seeded pillars of 0.2–0.6 m, never tuned on)."""
    occ = np.zeros((80, 80), np.float32)
    occ[:, :2] = occ[:, -2:] = occ[:2, :] = occ[-2:, :] = 1.0       # walls
    if name == "wall":
        occ[35:40, 15:65] = 1.0                                      # the wall between start and goal
        return occ
    if name == "scattered":
        rng, count, sizes = np.random.default_rng(3), 14, (0.3, 0.8)
    elif name.startswith("random:") and name[7:].isdigit():
        rng, count, sizes = np.random.default_rng(int(name[7:])), 18, (0.2, 0.6)
    else:
        raise ValueError(f"unknown map {name!r}: wall, scattered or random:SEED")
    placed = 0
    while placed < count:
        (cx, cy), (w, h) = rng.uniform(1.0, 7.0, 2), rng.uniform(*sizes, 2)
        if min(np.hypot(cx - START[0], cy - START[1]), np.hypot(cx - GOAL[0], cy - GOAL[1])) < 0.9:
            continue                                                 # keep start and goal free
        i0, i1 = int((cx - w / 2) / RES), int(np.ceil((cx + w / 2) / RES))
        j0, j1 = int((cy - h / 2) / RES), int(np.ceil((cy + h / 2) / RES))
        occ[i0:i1, j0:j1] = 1.0
        placed += 1
    return occ


MAPS = ("wall", "scattered", "random:11", "random:12", "random:13")


def ours(K: int, seed: int = 0, compile: bool = False, device: str | torch.device | None = None,
         map_name: str = "wall", lookup: str = "bilinear") -> MPPI:
    cost = CostSum([GoalDistance(GOAL), MapCollision(occupancy(map_name), ORIGIN, RES, weight=1e4, lookup=lookup)])
    return MPPI(DYN, cost, num_samples=K, horizon=T, dt=DT, noise_sigma=SIGMA, noise_mu=MU, temperature=1.0,
                control_cost=1.0, seed=seed, compile=compile, device=device)          # γ = λ, as pytorch_mppi


def reference(K: int, map_name: str = "wall", lookup: str = "bilinear"):
    """pytorch_mppi on the same problem, its running cost with the same map look-up as ours."""
    from pytorch_mppi import MPPI as ReferenceMPPI

    occ = torch.as_tensor(occupancy(map_name))
    goal = torch.tensor(GOAL)

    def dynamics(s, a):
        th = s[:, 2]
        return torch.stack([s[:, 0] + a[:, 0] * torch.cos(th) * DT, s[:, 1] + a[:, 0] * torch.sin(th) * DT,
                            th + a[:, 1] * DT], 1)

    def running_cost(s, a):
        return (s[:, :2] - goal).norm(dim=-1) + 1e4 * LOOKUPS[lookup](occ, ORIGIN, RES, s[:, :2])

    torch.manual_seed(0)
    return ReferenceMPPI(dynamics, running_cost, 3, torch.diag(torch.tensor(SIGMA) ** 2), num_samples=K,
                         horizon=T, lambda_=1.0, noise_mu=torch.tensor(MU), u_min=torch.tensor([0.0, -1.0]),
                         u_max=torch.tensor([1.0, 1.0]))


def time_commands(planner, state, calls: int, warmup: int = 3) -> float:
    """Median seconds of ``calls`` ``command(state)`` calls after ``warmup`` untimed ones."""
    for _ in range(warmup):
        planner.command(state)
    times = []
    for _ in range(calls):
        t0 = time.perf_counter()
        planner.command(state)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def interleaved(planners: dict, state, repeats: int, calls: int) -> dict[str, list[float]]:
    """Per-round medians [s] of every planner, the planners timed in turn within each round."""
    for planner in planners.values():
        for _ in range(3):                                           # warm-up (and compilation)
            planner.command(state)
    rounds: dict[str, list[float]] = {name: [] for name in planners}
    for _ in range(repeats):
        for name, planner in planners.items():
            rounds[name].append(time_commands(planner, state, calls, warmup=1))
    return rounds


def closed_loop(planner, steps: int, map_name: str = "wall") -> dict:
    occ = torch.as_tensor(occupancy(map_name))
    s = torch.tensor(START)
    dist, hits = [], 0
    for _ in range(steps):
        a = planner.command(s).reshape(-1)[:2].to(torch.float32)
        s = DYN.rollout(s, a[None], DT)[-1]
        dist.append(float((s[:2] - torch.tensor(GOAL)).norm()))
        hits += int(float(bilinear_lookup(occ, ORIGIN, RES, s[None, :2])[0]) > 0.5)
    return {"mean_distance_to_goal": float(np.mean(dist)), "final_distance": dist[-1], "collisions": hits}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--samples", default="1024,4096,16384")
    ap.add_argument("--maps", default=",".join(MAPS), help="wall, scattered, random:SEED (comma-separated)")
    ap.add_argument("--lookups", default="bilinear,nearest", help="the map look-up in both tools' cost")
    ap.add_argument("--repeats", type=int, default=7, help="interleaved rounds (the issue asks for >= 5)")
    ap.add_argument("--calls", type=int, default=20, help="timed command() calls per tool and round")
    ap.add_argument("--rollout-steps", type=int, default=100)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        import pytorch_mppi  # noqa: F401
        have_ref = True
    except ImportError:
        print("pytorch_mppi is not installed (pip install -e .[bench]); timing ours only")
        have_ref = False
    state = torch.tensor(START)
    rows, quality = [], {}
    for map_name in args.maps.split(","):
        for lookup in args.lookups.split(","):
            for K in (int(k) for k in args.samples.split(",")):
                planners = {"ours": ours(K, map_name=map_name, lookup=lookup),
                            "ours_compiled": ours(K, compile=True, map_name=map_name, lookup=lookup)}
                if have_ref:
                    planners["pytorch_mppi"] = reference(K, map_name, lookup)
                rounds = interleaved(planners, state, args.repeats, args.calls)
                row = {"map": map_name, "lookup": lookup, "K": K, "rounds": rounds}
                row.update({f"{name}_ms": 1e3 * statistics.median(r) for name, r in rounds.items()})
                if have_ref:
                    for name, key in (("ours", "speedup"), ("ours_compiled", "speedup_compiled")):
                        ratios = [ref / t for ref, t in zip(rounds["pytorch_mppi"], rounds[name])]
                        row[key], row[key + "_min"] = statistics.median(ratios), min(ratios)
                rows.append(row)
        quality[map_name] = {"ours": closed_loop(ours(1024, map_name=map_name), args.rollout_steps, map_name),
                             "ours (compiled)": closed_loop(ours(1024, compile=True, map_name=map_name),
                                                            args.rollout_steps, map_name)}
        if have_ref:
            quality[map_name]["pytorch_mppi"] = closed_loop(reference(1024, map_name), args.rollout_steps, map_name)
    states16 = state.expand(16, 3).contiguous()
    batch = {"B": 16, "K": 1024, "ours_ms": 1e3 * time_commands(ours(1024), states16, args.calls),
             "ours_compiled_ms": 1e3 * time_commands(ours(1024, compile=True), states16, args.calls)}
    nan = float("nan")
    print(f"median of {args.repeats} interleaved rounds x {args.calls} calls; speed-up = median (min) of the rounds' ratios")
    print("map | look-up | K | ours ms/command | ours compiled | pytorch_mppi | speed-up | speed-up compiled")
    print("--- | --- | --- | --- | --- | --- | --- | ---")
    for r in rows:
        print(f"{r['map']} | {r['lookup']} | {r['K']} | {r['ours_ms']:.2f} | {r['ours_compiled_ms']:.2f} | "
              f"{r.get('pytorch_mppi_ms', nan):.2f} | {r.get('speedup', nan):.1f} ({r.get('speedup_min', nan):.1f}) | "
              f"{r.get('speedup_compiled', nan):.1f} ({r.get('speedup_compiled_min', nan):.1f})")
    print(f"\nB=16 robots × K=1024 in one call (ours): {batch['ours_ms']:.2f} ms, compiled {batch['ours_compiled_ms']:.2f} ms")
    print(f"\nclosed loop, K=1024, {args.rollout_steps} steps: map | tool | mean distance to goal [m] | final [m] | collisions")
    print("--- | --- | --- | --- | ---")
    for map_name, tools in quality.items():
        for name, q in tools.items():
            print(f"{map_name} | {name} | {q['mean_distance_to_goal']:.3f} | {q['final_distance']:.3f} | {q['collisions']}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"threads": args.threads, "torch": torch.__version__, "T": T,
                                         "repeats": args.repeats, "calls": args.calls, "rows": rows,
                                         "batch": batch, "closed_loop": quality}, indent=2))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
