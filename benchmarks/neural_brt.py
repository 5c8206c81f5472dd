"""Neural (DeepReach-style) BRT vs the grid solution on the solver benchmark's room.

    python benchmarks/neural_brt.py --json out.json [--grid 81x81x40] [--steps 2000] [--finetune-seconds 20]

1. Pretrain (boundary + τ curriculum) on the room, logging sign agreement and IoU of {V ≤ 0} with the grid
   solution against wall time.
2. Add the 1 × 1 m box: fine-tune from the old weights and optimiser vs train from scratch, both against
   the new grid solution, as agreement vs seconds. Reports the goal ratio: the seconds fine-tuning needs to
   reach the agreement from-scratch reaches at its end, over from-scratch's seconds (goal ≤ 1/5).
3. As deployed (``--deployed sim_home_gym,sim_hallway,hardware``; ``--deployed ''`` skips it): each config's
   neural and grid backends (its own settings, the filter's hold) on the floor plan, then on the floor plan
   plus every semantic object of the scene (a new constraint): update seconds against the configured
   budget, the sign agreement of the published (verified) neural value and of the raw network with the grid
   backend's published value, and the verification figures — the nodes checked against the held-action game
   (N), how many it lowered, whether it converged (a fixed point is what certifies the filter: ε = 0 on the
   grid's nodes, no confidence level needed, β = 0) — and the calibrated shift δ of the raw network (its
   false-safe rate ε̂ over its rollouts), which ``calibration.shift: auto`` does not subtract from verified
   values.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from benchmarks.rooms import NEW_BOX, add_box, grid_bounds, room  # noqa: E402
from models.neural_value import MarginField, NeuralValue  # noqa: E402
from solvers.dynamics import Unicycle3D  # noqa: E402
from solvers.grid import Grid, signed_distance  # noqa: E402
from solvers.hji import HJISolver  # noqa: E402
from train.deepreach import TrainSettings, fine_tune, train  # noqa: E402


def iou_unsafe(model, states, reference):
    with torch.no_grad():
        v = model(torch.full(states.shape[:-1], model.tau_max), states)
    a, b = v <= 0, reference <= 0
    return float((a & b).sum() / (a | b).sum().clamp(min=1))


def curve(history):
    return [{"step": s, "seconds": t, "sign_agreement": a} for s, t, a in history.agreement]


def seconds_to_reach(history, target):
    for _, t, a in history.agreement:
        if a >= target:
            return t
    return None


def deployed(config: str) -> list[dict]:
    """Section 3 for one config: rows for the floor plan and the new constraint."""
    from safelang import experiments as ex
    from safelang.config import compose
    from safelang.maps import MapSpec, rasterize
    from safelang.sim import load_scene

    rows = []
    cfg_n = compose(f"config={config}", "brt=neural")
    cfg_g = compose(f"config={config}", "brt=grid")
    scene = load_scene(cfg_n["scene"])
    spec = MapSpec.covering((0.0, 0.0), scene.size, cfg_n["map"]["resolution"])
    neural, grid = ex.make_backend(cfg_n, spec), ex.make_backend(cfg_g, spec)
    radius = ex.robot_radius(cfg_n)
    for phase, footprints in (("floor plan", scene.physical), ("+ semantic objects", scene.physical + scene.semantic)):
        n_report = neural.update(signed_distance(rasterize(footprints, spec), neural.grid, robot_radius=radius))
        g_report = grid.update(signed_distance(rasterize(footprints, spec), grid.grid, robot_radius=radius))
        if not (n_report.ok and g_report.ok):
            raise RuntimeError(f"{config} {phase}: update failed: {n_report.error or g_report.error}")
        r = neural.result
        states = neural.grid.states.reshape(-1, 3)
        with torch.no_grad():
            raw = torch.cat([r.model(torch.full((len(c),), r.model.tau_max), c) for c in states.split(65536)])
        raw = torch.minimum(raw.reshape(neural.grid.shape), r.margin[..., None] if r.margin.ndim == 2 else r.margin)
        ref = grid.value(states).reshape(neural.grid.shape)        # the grid's value at the network's nodes
        corr = r.correction
        rows.append({"config": config, "phase": phase, "neural_update_s": n_report.seconds,
                     "grid_update_s": g_report.seconds, "strategy": n_report.strategy,
                     "budget_s": cfg_n["brt"]["finetune"]["seconds"] if r.strategy == "fine-tune" else None,
                     "sign_agreement_published": float(((neural.values <= 0) == (ref <= 0)).double().mean()),
                     "sign_agreement_raw": float(((raw <= 0) == (ref <= 0)).double().mean()),
                     "verified_nodes": corr.band_nodes, "lowered_nodes": corr.lowered,
                     "verification_converged": corr.converged, "delta": r.calibration.delta,
                     "calibration_false_safe": r.calibration.false_safe_rate,
                     "calibration_samples": cfg_n["brt"]["calibration"]["samples"]})
        print(f"{config} | {phase} | {n_report.seconds:.1f} ({rows[-1]['budget_s'] or '–'}) | {g_report.seconds:.1f} | "
              f"{rows[-1]['sign_agreement_published']:.4f} | {rows[-1]['sign_agreement_raw']:.4f} | "
              f"{corr.band_nodes} / {corr.lowered} / {'yes' if corr.converged else 'NO'} | "
              f"{r.calibration.delta:.3f} ({100 * r.calibration.false_safe_rate:.1f}% of "
              f"{rows[-1]['calibration_samples']})", flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--grid", default="81x81x40")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--finetune-seconds", type=float, default=20.0)
    ap.add_argument("--hidden", type=int, default=64)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--batch", type=int, default=2048)
    ap.add_argument("--tau-max", type=float, default=2.5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--deployed", default="sim_home_gym,sim_hallway,hardware")
    ap.add_argument("--skip-room", action="store_true", help="only section 3")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    rows = {"grid": args.grid}
    if not args.skip_room:
        rows.update(room_study(args))
    if args.deployed:
        print("\nconfig | phase | neural update s (budget) | grid update s | sign agreement, published | raw network "
              "| verified N / lowered / fixed point | δ (ε̂ of samples)")
        print("--- | --- | --- | --- | --- | --- | --- | ---")
        rows["deployed"] = [row for config in args.deployed.split(",") for row in deployed(config)]
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=2))
        print(f"wrote {args.json}")


def room_study(args) -> dict:
    """Sections 1 and 2 on the solver benchmark's room."""
    shape = tuple(int(n) for n in args.grid.split("x"))
    grid = Grid(*grid_bounds(shape[2]), shape)
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    occ = room(shape[0])
    g_old, g_new = signed_distance(occ, grid), signed_distance(add_box(occ, NEW_BOX), grid)
    solver = HJISolver(dyn, grid, margin_cap=0.5)
    ref_old, ref_new = solver.solve(g_old).values, solver.solve(g_new).values
    states = grid.states.reshape(-1, 3)
    eval_idx = torch.randperm(len(states), generator=torch.Generator().manual_seed(0))[:20000]
    ev_states = states[eval_idx]
    lo, hi = grid.lo, grid.hi
    settings = TrainSettings(steps=args.steps, pretrain_steps=200, batch=args.batch, lr=args.lr)

    torch.manual_seed(0)
    model = NeuralValue(lo, hi, tau_max=args.tau_max, hidden=args.hidden)
    opt, pre = train(model, dyn, MarginField(grid, g_old), settings, reference=(ev_states, ref_old.reshape(-1)[eval_idx]))
    pre_row = {"seconds": pre.seconds, "steps": pre.steps, "sign_agreement": pre.agreement[-1][2],
               "iou_unsafe": iou_unsafe(model, ev_states, ref_old.reshape(-1)[eval_idx]), "curve": curve(pre)}

    ft_settings = TrainSettings(steps=10 ** 6, pretrain_steps=0, batch=args.batch, lr=args.lr,
                                seconds=args.finetune_seconds, focus=(-1.2, 1.2, 0.8, 3.2), focus_fraction=0.5)
    reference_new = (ev_states, ref_new.reshape(-1)[eval_idx])
    tuned, _, ft = fine_tune(model, opt, dyn, MarginField(grid, g_new), ft_settings, reference=reference_new, log_every=25)
    torch.manual_seed(1)
    scratch_model = NeuralValue(lo, hi, tau_max=args.tau_max, hidden=args.hidden)
    scratch_settings = TrainSettings(steps=10 ** 6, pretrain_steps=200, batch=args.batch, lr=args.lr,
                                     seconds=args.finetune_seconds)
    _, scratch = train(scratch_model, dyn, MarginField(grid, g_new), scratch_settings, reference=reference_new, log_every=25)
    target = scratch.agreement[-1][2]
    t_ft = seconds_to_reach(ft, target)
    rows = {"pretrain": pre_row,
            "finetune": {"final_sign_agreement": ft.agreement[-1][2], "iou_unsafe": iou_unsafe(tuned, *reference_new),
                         "curve": curve(ft)},
            "scratch": {"final_sign_agreement": target, "iou_unsafe": iou_unsafe(scratch_model, *reference_new),
                        "curve": curve(scratch)},
            "finetune_seconds_to_scratch_final": t_ft, "scratch_seconds": scratch.seconds,
            "ratio": None if t_ft is None else t_ft / scratch.seconds}
    print(f"grid {args.grid}; network 3×{args.hidden} SIREN; batch {args.batch}")
    print("phase | seconds | steps | sign agreement | IoU {V≤0}")
    print("--- | --- | --- | --- | ---")
    print(f"pretrain (room) | {pre.seconds:.1f} | {pre.steps} | {pre_row['sign_agreement']:.4f} | {pre_row['iou_unsafe']:.3f}")
    print(f"+box, fine-tune from old weights | {ft.seconds:.1f} | {ft.steps} | {ft.agreement[-1][2]:.4f} | {rows['finetune']['iou_unsafe']:.3f}")
    print(f"+box, from scratch | {scratch.seconds:.1f} | {scratch.steps} | {target:.4f} | {rows['scratch']['iou_unsafe']:.3f}")
    print("\nagreement vs seconds (fine-tune | scratch):")
    for a, b in zip(ft.agreement[::4], scratch.agreement[::4]):
        print(f"  {a[1]:6.1f}s {a[2]:.4f} | {b[1]:6.1f}s {b[2]:.4f}")
    print(f"\nfine-tuning reaches from-scratch's final agreement ({target:.4f}, after {scratch.seconds:.1f} s) in "
          f"{'never' if t_ft is None else f'{t_ft:.1f} s'} -> ratio {rows['ratio'] if rows['ratio'] is None else round(rows['ratio'], 3)} (goal ≤ 0.2)")
    return rows


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
