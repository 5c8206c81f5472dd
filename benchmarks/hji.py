"""Grid HJI solver benchmark: this solver vs hj_reachability on the unicycle room of the solver issue.

    python benchmarks/hji.py --json out.json [--grids 81x81x40,101x101x64] [--repeats 3]

Unicycle v∈[0.1, 1], |ω| ≤ 1, d_max = 0.1; 8 × 8 m room with walls and two obstacles; WENO3 + TVD-RK3
for both tools (and ours with TVD-RK2, ``eager+rk2``, the grid backend's setting: the steady tube does not
depend on the order); both stop when max|ΔV| < 1e-3 on the band |V| < 0.2 between 0.5 s chunks with no sign flip.
Timed, median of ``--repeats`` after one warm-up (JIT / torch.compile time reported separately):
cold solve; warm start after adding a 1 × 1 m box (hj_reachability and ours from min(V_old, g_new) over
the whole grid); our local update; the removal of the box again (a lifted constraint: the failure set
shrinks, so the update is a cold re-solve — exact by construction — checked against the first cold solve). Variants of ours: ``eager``, ``compiled`` (torch.compile'd step) and
``compiled+cap`` (also margin_cap = 0.5 m, exact below the cap). Prints a table, writes JSON.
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

import numpy as np  # noqa: E402
import torch  # noqa: E402

from benchmarks.rooms import NEW_BOX, HJReachabilityUnicycle, add_box, grid_bounds, room  # noqa: E402
from solvers.dynamics import Unicycle3D  # noqa: E402
from solvers.grid import Grid, signed_distance  # noqa: E402
from solvers.hji import HJISolver  # noqa: E402

VARIANTS = {"eager": {}, "eager+rk2": {"time_order": 2}, "compiled": {"compile": True},
            "compiled+cap": {"compile": True, "margin_cap": 0.5}}


def median_time(fn, repeats):
    out = [fn() for _ in range(repeats)]
    return statistics.median(r[1] for r in out), out[-1][0]


def sign_agreement(a, b):
    return float(((np.asarray(a) <= 0) == (np.asarray(b) <= 0)).mean())


def bench_grid(shape, repeats, variants, with_anchor):
    grid = Grid(*grid_bounds(shape[2]), shape)
    occ = room(shape[0])
    g_old = signed_distance(occ, grid)
    g_new = signed_distance(add_box(occ, NEW_BOX), grid)
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    row = {"grid": "x".join(map(str, shape))}
    if with_anchor:
        hj = HJReachabilityUnicycle(shape, accuracy="high")
        g3_old = np.broadcast_to(g_old.numpy()[..., None], shape)
        g3_new = np.broadcast_to(g_new.numpy()[..., None], shape)
        hj.solve(g3_old)                     # warm-up: JIT
        cold_s, (hv_old, _, conv, _, compile_s) = median_time(
            lambda: (r := hj.solve(g3_old), r[3]), repeats)
        warm_s, (hv_new, tau_w, conv_w, _, _) = median_time(
            lambda: (r := hj.solve(g3_new, init=hv_old), r[3]), repeats)
        _, (hv_new_cold, _, _, _, _) = median_time(lambda: (r := hj.solve(g3_new), r[3]), 1)
        row["hj_reachability"] = {"compile_s": compile_s, "cold_s": cold_s, "warm_s": warm_s,
                                  "cold_converged": bool(conv), "warm_converged": bool(conv_w),
                                  "warm_vs_cold_sign_agreement": sign_agreement(hv_new, hv_new_cold)}
    for name in variants:
        settings = VARIANTS[name]
        t0 = time.perf_counter()
        warmup = HJISolver(dyn, grid, **settings)
        first = warmup.solve(g_old)
        warmup.solve(g_new, init=first)          # compiles the local windows' shapes too
        first_call_s = time.perf_counter() - t0
        solver = warmup
        cold_s, cold = median_time(lambda: (r := solver.solve(g_old), r.seconds), repeats)
        warm_solver = HJISolver(dyn, grid, **{**settings, "local": False})
        warm_solver.solve(g_new, init=cold)
        warm_s, warm = median_time(lambda: (r := warm_solver.solve(g_new, init=cold), r.seconds), repeats)
        local_s, local = median_time(lambda: (r := solver.solve(g_new, init=cold), r.seconds), repeats)
        new_cold = solver.solve(g_new)
        removal_s, removal = median_time(lambda: (r := solver.solve(g_old, init=local), r.seconds), repeats)
        entry = {"first_call_s": first_call_s, "cold_s": cold_s, "cold_iterations": cold.iterations,
                 "cold_tau": cold.tau, "cold_converged": cold.converged, "warm_s": warm_s,
                 "warm_iterations": warm.iterations, "local_s": local_s, "local_iterations": local.iterations,
                 "local_window": local.window,
                 "local_window_fraction": float(np.prod([b - a for a, b in local.window]) / np.prod(shape)),
                 "local_vs_cold_sign_agreement": sign_agreement(local.values, new_cold.values),
                 "warm_vs_cold_sign_agreement": sign_agreement(warm.values, new_cold.values),
                 "removal_s": removal_s, "removal_strategy": removal.strategy,
                 "removal_vs_cold_sign_agreement": sign_agreement(removal.values, cold.values),
                 "removal_vs_cold_max_abs": float((removal.values - cold.values).abs().max())}
        if with_anchor:
            entry["sign_agreement_vs_hj_cold"] = sign_agreement(cold.values, hv_old)
            entry["sign_agreement_vs_hj_after_box"] = sign_agreement(local.values, hv_new_cold)
            entry["cold_speedup_vs_hj"] = row["hj_reachability"]["cold_s"] / cold_s
            entry["local_speedup_vs_hj_warm"] = row["hj_reachability"]["warm_s"] / local_s
        row[name] = entry
    return row


def print_table(rows):
    head = ("grid", "tool", "compile/1st s", "cold s", "warm s", "local s", "cold ×hj", "local ×hj warm",
            "sign vs hj", "local win %", "removal s", "removal vs cold sign")
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    for row in rows:
        hj = row.get("hj_reachability")
        if hj:
            print(f"{row['grid']} | hj_reachability | {hj['compile_s']:.1f} | {hj['cold_s']:.2f} | {hj['warm_s']:.2f}"
                  f" | – | 1.0 | – | – | – | – | –")
        for name in VARIANTS:
            e = row.get(name)
            if not e:
                continue
            cold_x = f"{e['cold_speedup_vs_hj']:.1f}" if hj else "–"
            local_x = f"{e['local_speedup_vs_hj_warm']:.1f}" if hj else "–"
            sign = f"{100 * e['sign_agreement_vs_hj_cold']:.3f} %" if hj else "–"
            print(f"{row['grid']} | ours {name} | {e['first_call_s']:.1f} | {e['cold_s']:.2f} | {e['warm_s']:.2f} | "
                  f"{e['local_s']:.3f} | {cold_x} | {local_x} | {sign} | {100 * e['local_window_fraction']:.0f} | "
                  f"{e['removal_s']:.2f} ({e['removal_strategy']}) | {100 * e['removal_vs_cold_sign_agreement']:.3f} %")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=None, help="write results here")
    ap.add_argument("--grids", default="81x81x40,101x101x64")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-anchor", action="store_true", help="skip hj_reachability")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    with_anchor = not args.no_anchor
    if with_anchor:
        try:
            import hj_reachability  # noqa: F401
        except ImportError:
            print("hj_reachability is not installed (pip install -e .[bench]); timing ours only")
            with_anchor = False
    variants = [v for v in args.variants.split(",") if v]
    unknown = set(variants) - set(VARIANTS)
    if unknown:
        ap.error(f"unknown variants {sorted(unknown)}; choose from {sorted(VARIANTS)}")
    rows = []
    for spec in args.grids.split(","):
        shape = tuple(int(n) for n in spec.lower().split("x"))
        rows.append(bench_grid(shape, args.repeats, variants, with_anchor))
        if args.json:                       # partial results survive an interrupted run
            write(args.json, rows, args)
    print_table(rows)
    if args.json:
        write(args.json, rows, args)
        print(f"wrote {args.json}")


def write(path: Path, rows, args):
    meta = {"torch": torch.__version__, "threads": args.threads, "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(), "repeats": args.repeats}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))
    tmp.replace(path)


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
