"""MPPI benchmark: this planner vs pytorch_mppi on the same unicycle navigation problem.

    python benchmarks/mppi.py --json out.json [--samples 1024,4096,16384] [--repeats 30]

8 × 8 m room as an 80 × 80 occupancy grid at 0.1 m with a wall between start and goal; cost = Σ_t distance
to goal + 1e4 · occupancy (bilinear), the same for both tools; T = 30, dt = 0.1, Σ = diag(0.5², 0.8²),
noise mean (0.3, 0), λ = 1, γ = λ, v ∈ [0, 1], |ω| ≤ 1; torch.set_num_threads(2). Reports the median time
per ``command()`` after warm-up (ours eager and torch.compile'd, compile excluded), B = 16 robots ×
K = 1024 in one call (ours), and — so that quality is not
traded for speed — the mean distance to the goal and the collisions over a short closed-loop rollout.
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

from solvers.costs import CostSum, GoalDistance, MapCollision, bilinear_lookup  # noqa: E402
from solvers.dynamics import Unicycle3D  # noqa: E402
from solvers.mppi import MPPI  # noqa: E402

DT, T, RES, ORIGIN = 0.1, 30, 0.1, (0.0, 0.0)
START, GOAL = (2.0, 4.0, 0.0), (6.0, 4.0)
SIGMA, MU = (0.5, 0.8), (0.3, 0.0)
DYN = Unicycle3D(0.0, 1.0, 1.0, 0.0)


def occupancy() -> np.ndarray:
    occ = np.zeros((80, 80), np.float32)
    occ[:, :2] = occ[:, -2:] = occ[:2, :] = occ[-2:, :] = 1.0       # walls
    occ[35:40, 15:65] = 1.0                                          # the wall between start and goal
    return occ


def ours(K: int, seed: int = 0, compile: bool = False, device: str | torch.device | None = None) -> MPPI:
    occ = occupancy()
    cost = CostSum([GoalDistance(GOAL), MapCollision(occ, ORIGIN, RES, weight=1e4)])
    return MPPI(DYN, cost, num_samples=K, horizon=T, dt=DT, noise_sigma=SIGMA, noise_mu=MU, temperature=1.0,
                control_cost=1.0, seed=seed, compile=compile, device=device)          # γ = λ, as pytorch_mppi


def reference(K: int):
    from pytorch_mppi import MPPI as ReferenceMPPI

    occ = torch.as_tensor(occupancy())
    goal = torch.tensor(GOAL)

    def dynamics(s, a):
        th = s[:, 2]
        return torch.stack([s[:, 0] + a[:, 0] * torch.cos(th) * DT, s[:, 1] + a[:, 0] * torch.sin(th) * DT,
                            th + a[:, 1] * DT], 1)

    def running_cost(s, a):
        return (s[:, :2] - goal).norm(dim=-1) + 1e4 * bilinear_lookup(occ, ORIGIN, RES, s[:, :2])

    torch.manual_seed(0)
    return ReferenceMPPI(dynamics, running_cost, 3, torch.diag(torch.tensor(SIGMA) ** 2), num_samples=K,
                         horizon=T, lambda_=1.0, noise_mu=torch.tensor(MU), u_min=torch.tensor([0.0, -1.0]),
                         u_max=torch.tensor([1.0, 1.0]))


def time_commands(planner, state, repeats: int) -> float:
    for _ in range(3):
        planner.command(state)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        planner.command(state)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def closed_loop(planner, steps: int) -> dict:
    occ = torch.as_tensor(occupancy())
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
    ap.add_argument("--repeats", type=int, default=30)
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
    rows = []
    for K in (int(k) for k in args.samples.split(",")):
        row = {"K": K, "ours_ms": 1e3 * time_commands(ours(K), state, args.repeats),
               "ours_compiled_ms": 1e3 * time_commands(ours(K, compile=True), state, args.repeats)}
        if have_ref:
            row["pytorch_mppi_ms"] = 1e3 * time_commands(reference(K), state, args.repeats)
            row["speedup"] = row["pytorch_mppi_ms"] / row["ours_ms"]
            row["speedup_compiled"] = row["pytorch_mppi_ms"] / row["ours_compiled_ms"]
        rows.append(row)
    states16 = state.expand(16, 3).contiguous()
    batch = {"B": 16, "K": 1024, "ours_ms": 1e3 * time_commands(ours(1024), states16, args.repeats),
             "ours_compiled_ms": 1e3 * time_commands(ours(1024, compile=True), states16, args.repeats)}
    quality = {"ours": closed_loop(ours(1024), args.rollout_steps),
               "ours (compiled)": closed_loop(ours(1024, compile=True), args.rollout_steps)}
    if have_ref:
        quality["pytorch_mppi"] = closed_loop(reference(1024), args.rollout_steps)
    nan = float("nan")
    print("K | ours ms/command | ours compiled | pytorch_mppi | speed-up | speed-up compiled")
    print("--- | --- | --- | --- | --- | ---")
    for r in rows:
        print(f"{r['K']} | {r['ours_ms']:.2f} | {r['ours_compiled_ms']:.2f} | {r.get('pytorch_mppi_ms', nan):.2f} | "
              f"{r.get('speedup', nan):.1f} | {r.get('speedup_compiled', nan):.1f}")
    print(f"\nB=16 robots × K=1024 in one call (ours): {batch['ours_ms']:.2f} ms, compiled {batch['ours_compiled_ms']:.2f} ms")
    print(f"\nclosed loop, K=1024, {args.rollout_steps} steps: tool | mean distance to goal [m] | final [m] | collisions")
    for name, q in quality.items():
        print(f"{name} | {q['mean_distance_to_goal']:.3f} | {q['final_distance']:.3f} | {q['collisions']}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"threads": args.threads, "torch": torch.__version__, "T": T,
                                         "rows": rows, "batch": batch, "closed_loop": quality}, indent=2))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
