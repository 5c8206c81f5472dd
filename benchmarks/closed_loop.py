"""The paper's Table I: the four methods on the simulated scenes, several seeds, next to the paper's numbers
(in-process and sequential, for timing comparisons; ``python -m safelang.study table1`` is the study with both
region modes, parallel runs and figures).

    python benchmarks/closed_loop.py --json out.json [--seeds 0,1,2] [--scenes sim_home_gym,sim_hallway,hardware]
                                     [--methods plan_slam,safe_slam,plan_lang,safe_lang] [override ...]

Extra arguments are Hydra overrides applied to every run (e.g. ``brt.settings.compile=true``; ``base=kobuki``:
the imperfect base on every scene, ``base=ideal`` none, also on ``hardware``). ``--versus KEY=VALUE`` runs every
cell twice, with that override and with the extra arguments, and prints what changes (``A → B``):

    python benchmarks/closed_loop.py --seeds 0 --scenes sim_home_gym,sim_hallway,hardware --versus base=ideal base=kobuki
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from safelang.config import compose  # noqa: E402
from safelang.run import run  # noqa: E402
from safelang.study import PAPER_TABLE1 as PAPER  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "table")
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--scenes", default="sim_home_gym,sim_hallway")
    ap.add_argument("--methods", default="plan_slam,safe_slam,plan_lang,safe_lang")
    ap.add_argument("--versus", default=None, help="KEY=VALUE: also run every cell with this override, side by side")
    args, overrides = ap.parse_known_args(argv)

    def save(data) -> None:                     # after every row: an interrupted run keeps what it measured
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(data, indent=2))

    if args.versus is not None:
        before = table(args, [args.versus], "versus", lambda rows: save({"versus": args.versus, "before": rows}))
        after = table(args, overrides, "", lambda rows: save({"versus": args.versus, "before": before, "after": rows}))
        print_versus(before, after)
        return
    print_rows(table(args, overrides, "", save))
    if args.json:
        print(f"wrote {args.json}")


def print_versus(before: list[dict], after: list[dict]) -> None:
    """The cells side by side: reached, time to goal, abides and filter active, ``A → B``."""
    def active(r):
        return "N/A" if r["filter_active"] is None else f"{100 * r['filter_active']:.1f}%"

    def ttg(r):
        return "–" if r["time_to_goal_s"] is None else f"{r['time_to_goal_s']:.1f}"

    print("scene | method | reached (A → B) | time to goal s | abides F* | filter active")
    print("--- | --- | --- | --- | --- | ---")
    for a, b in zip(before, after):
        n = a["seeds"]
        print(f"{a['scene']} | {a['method']} | {a['reached_goal']}/{n} → {b['reached_goal']}/{n} | {ttg(a)} → {ttg(b)} | "
              f"{a['abides']}/{n} → {b['abides']}/{n} | {active(a)} → {active(b)}")


def table(args, overrides: list[str], tag: str, save) -> list[dict]:
    """One row per scene and method over ``args.seeds`` with ``overrides`` (runs under ``args.out``), handing
    the rows so far to ``save`` after each."""
    rows = []
    for scene in args.scenes.split(","):
        for method in args.methods.split(","):
            runs = []
            for seed in (int(s) for s in args.seeds.split(",")):
                cfg = compose(f"config={scene}", f"method={method}", f"seed={seed}", "output.progress=false",
                              *overrides)
                runs.append(run(cfg, args.out / f"{scene}_{method}_s{seed}{'_' + tag if tag else ''}"))
            plan = [r["plan_time_s"]["mean"] for r in runs]
            active = [r["filter_active_frac"] for r in runs if r["filter_active_frac"] is not None]
            rows.append({
                "scene": scene, "method": method, "seeds": len(runs),
                "plan_time_s": statistics.mean(plan), "plan_time_std_s": statistics.mean(r["plan_time_s"]["std"] for r in runs),
                "cost_to_goal": statistics.mean(r["cost_to_goal"] for r in runs),
                "reached_goal": sum(r["reached_goal"] for r in runs), "abides": sum(r["abides"] for r in runs),
                "collided": sum(r["collided"] for r in runs),
                "time_to_goal_s": statistics.mean(times) if (times := [r["time_to_goal_s"] for r in runs
                                                                        if r["time_to_goal_s"] is not None]) else None,
                "filter_active": statistics.mean(active) if active else None,
                "iou": statistics.mean(r["iou"] for r in runs) if runs[0]["iou"] is not None else None,
                "brt_update_s_median": statistics.median(s for r in runs for s in r["brt_update_s"]) if any(r["brt_update_s"] for r in runs) else None})
            save(rows)
    return rows


def print_rows(rows: list[dict]) -> None:
    print("scene | method | plan time s (±std) | cost to goal | reached | time to goal s | abides F* | collided | "
          "filter active | IoU || paper: plan time | cost to goal | abides | filter active")
    print("--- | --- | --- | --- | --- | --- | --- | --- | --- | --- || --- | --- | --- | ---")
    for r in rows:
        n = r["seeds"]
        fa = "N/A" if r["filter_active"] is None else f"{100 * r['filter_active']:.1f}%"
        iou = "–" if r["iou"] is None else f"{r['iou']:.2f}"
        ttg = "–" if r["time_to_goal_s"] is None else f"{r['time_to_goal_s']:.1f}"
        paper = PAPER.get((r["scene"], r["method"]), ("",) * 4)
        print(f"{r['scene']} | {r['method']} | {r['plan_time_s']:.4f} (±{r['plan_time_std_s']:.4f}) | {r['cost_to_goal']:.2f} | "
              f"{r['reached_goal']}/{n} | {ttg} | {r['abides']}/{n} | {r['collided']}/{n} | {fa} | {iou} || " + " | ".join(paper))


if __name__ == "__main__":
    from safelang.publish import measured_on

    print(measured_on(), flush=True)
    main()
