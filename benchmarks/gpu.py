"""CPU beside GPU: the same HJI solves, MPPI commands and neural training steps on each device.

    python benchmarks/gpu.py --json out.json [--devices cpu,cuda] [--mppi 1024,4096,16384,65536]
                             [--neural-steps 3] [--repeats 5] [--threads 2]

- HJI: the benchmark room (benchmarks/rooms.py) on an 81 × 81 × 40 grid, WENO3 + TVD-RK3, eager: a cold
  solve and the local update after a 0.5 m box appears (median of ``--repeats``), and the sign agreement of
  each device's cold solve with the CPU's.
- MPPI: benchmarks/mppi.py's problem (T = 30) at each K: the median ``command()`` time after warm-up.
- Neural: DeepReach's recipe — a 3 × 512 SIREN (ω = 30), 65 536 states per step, the HJI-VI residual
  loss with its double backward — training steps per second (after one warm-up step).

Devices default to the CPU and, when present, CUDA; GPU timings synchronise before reading the clock.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from benchmarks.mppi import START, ours  # noqa: E402
from benchmarks.rooms import NEW_BOX, add_box, grid_bounds, room  # noqa: E402
from models.neural_value import MarginField, NeuralValue  # noqa: E402
from solvers.dynamics import Unicycle3D  # noqa: E402
from solvers.grid import Grid, signed_distance  # noqa: E402
from solvers.hji import HJISolver  # noqa: E402
from train.deepreach import TrainSettings, train  # noqa: E402

HJI_SHAPE = (81, 81, 40)


def timed(fn, device: torch.device, repeats: int) -> tuple[float, object]:
    """Median wall seconds of ``fn()`` over ``repeats`` calls (synchronising a GPU), and the last result."""
    times, out = [], None
    for _ in range(repeats):
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        t0 = time.perf_counter()
        out = fn()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def bench_hji(device: torch.device, repeats: int, reference=None) -> dict:
    grid = Grid(*grid_bounds(HJI_SHAPE[2]), HJI_SHAPE, device=device)
    occ = room(HJI_SHAPE[0])
    g_old, g_new = signed_distance(occ, grid), signed_distance(add_box(occ, NEW_BOX), grid)
    solver = HJISolver(Unicycle3D(0.1, 1.0, 1.0, 0.1), grid)
    first = solver.solve(g_old)                                  # warm-up
    cold_s, cold = timed(lambda: solver.solve(g_old), device, repeats)
    solver.solve(g_new, init=first)
    local_s, local = timed(lambda: solver.solve(g_new, init=cold), device, repeats)
    out = {"cold_s": cold_s, "local_s": local_s, "local_strategy": local.strategy, "values": cold.values.cpu()}
    if reference is not None:
        out["sign_agreement_vs_cpu"] = float(((out["values"] <= 0) == (reference <= 0)).double().mean())
    return out


def bench_mppi(device: torch.device, samples: list[int], repeats: int) -> dict:
    out = {}
    state = torch.tensor(START)
    for k in samples:
        planner = ours(k, device=device)
        planner.command(state)                                   # warm-up
        out[k], _ = timed(lambda: planner.command(state), device, max(repeats, 5))
    return out


def bench_neural(device: torch.device, steps: int) -> float:
    """DeepReach training steps per second on ``device``."""
    grid = Grid(*grid_bounds(HJI_SHAPE[2]), HJI_SHAPE, device=device)
    margin = MarginField(grid, signed_distance(room(HJI_SHAPE[0]), grid))
    model = NeuralValue(list(grid.lo[:2]), list(grid.hi[:2]), tau_max=3.0, hidden=512, layers=3, omega=30.0).to(device)
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    settings = TrainSettings(steps=1, pretrain_steps=0, batch=65536, curriculum_fraction=0.0)
    opt, _ = train(model, dyn, margin, settings)                 # warm-up (and the optimiser's state)
    seconds, _ = timed(lambda: train(model, dyn, margin, TrainSettings(**{**vars(settings), "steps": steps}),
                                     optimizer=opt, pretrain=False), device, 1)
    return steps / seconds


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--devices", default="cpu,cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--mppi", default="1024,4096,16384,65536")
    ap.add_argument("--neural-steps", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    devices = [torch.device(d) for d in args.devices.split(",")]
    samples = [int(k) for k in args.mppi.split(",")]
    rows, reference = {}, None
    for device in devices:
        hji = bench_hji(device, args.repeats, reference)
        reference = hji.pop("values") if reference is None else reference
        hji.pop("values", None)
        rows[str(device)] = {"hji": hji, "mppi_s": bench_mppi(device, samples, args.repeats),
                             "neural_steps_per_s": bench_neural(device, args.neural_steps)}
        print(f"{device}: done", flush=True)
    names = list(rows)
    print("\nmeasure | " + " | ".join(names))
    print("--- | " + " | ".join("---" for _ in names))
    print(f"HJI cold solve {'×'.join(map(str, HJI_SHAPE))} (s) | " + " | ".join(f"{rows[n]['hji']['cold_s']:.3f}" for n in names))
    print("HJI local update, +box (s) | " + " | ".join(f"{rows[n]['hji']['local_s']:.3f}" for n in names))
    print("HJI sign agreement vs CPU | " + " | ".join(f"{rows[n]['hji'].get('sign_agreement_vs_cpu', 1.0):.4f}" for n in names))
    for k in samples:
        print(f"MPPI command, K = {k}, T = 30 (ms) | " + " | ".join(f"{1e3 * rows[n]['mppi_s'][k]:.1f}" for n in names))
    print("neural training, 3×512 SIREN, 65 536 points (steps/s) | "
          + " | ".join(f"{rows[n]['neural_steps_per_s']:.2f}" for n in names))
    if args.json:
        meta = {"torch": torch.__version__, "threads": args.threads, "cpu": platform.processor() or platform.machine(),
                "cores": os.cpu_count(), "cuda": torch.cuda.get_device_name() if torch.cuda.is_available() else None}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2, default=str))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
