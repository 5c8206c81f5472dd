"""The paper's four studies, one command each:

    python -m safelang.study table1|table2|language|timing [--seeds N] [--jobs J] [--out DIR] [key=value ...]

* ``table1`` — Table I: the four methods on sim_home_gym and sim_hallway, with the paper's box regions and
  our masks;
* ``table2`` — Table II: plan_slam, plan_lang and safe_lang on ``hardware`` (time to goal, plan time in ms),
  and the paper's two qualitative hardware scenes (``hardware_spill``, ``hardware_household``);
* ``language`` — Fig. 3: the paper's eight phrasings in closed loop; IoU and area ratio of the
  end-of-deployment F̂ against the semantic F*, box and mask regions;
* ``timing`` — Fig. 4: plan_lang and safe_lang with "Avoid the floor mat and weights" at t = 6, 9 and 12 s
  and a 3 s value-update latency (``config=sim_timing``): abides, time inside F*, deepest penetration.

Every sweep is a Hydra multirun of ``python -m safelang.run``; ``--jobs J`` > 1 runs it through the joblib
launcher (``hydra/launcher=joblib``), and any Hydra override after the study's name goes to every run — e.g.
``hydra/launcher=submitit_slurm hydra.launcher.partition=gpu`` sends the same sweep to a Slurm cluster
(``pip install -e .[cluster]``). Writes ``study.md`` (the table, the paper's numbers beside it),
``study.json`` (one row per run, :data:`ROW_KEYS`), PNG figures and the run folders under ``DIR/runs/``.
"""
from __future__ import annotations

import argparse
import json
import math
import shlex
import statistics
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

ROW_KEYS = ("study", "method", "planner", "scene", "seed", "command_t", "phrasing", "region", "reached_goal", "abides",
            "collided", "time_in_failure_s", "max_depth_m", "cost_to_goal", "time_to_goal_s", "plan_time_ms",
            "filter_active_frac", "iou", "area_ratio")
METHODS = ("plan_slam", "safe_slam", "plan_lang", "safe_lang")
PLANNERS = ("mppi", "paper")     # ours (cost-to-go, tube-aware) and the paper's Euclidean-goal MPPI

# the paper's numbers, printed beside ours
PAPER_TABLE1 = {  # (scene, method): plan time [s], cost to goal, abides F*, filter active
    ("sim_home_gym", "plan_slam"): ("0.033 (±0.011)", "1.83", "no", "N/A"),
    ("sim_home_gym", "safe_slam"): ("0.071 (±0.045)", "1.95", "no", "0.0%"),
    ("sim_home_gym", "plan_lang"): ("0.115 (±0.054)", "∞ (collision)", "no", "N/A"),
    ("sim_home_gym", "safe_lang"): ("0.105 (±0.057)", "2.10", "yes", "23.83%"),
    ("sim_hallway", "plan_slam"): ("0.083 (±0.053)", "3.39", "no", "N/A"),
    ("sim_hallway", "safe_slam"): ("0.090 (±1.34)", "3.40", "no", "12.37%"),
    ("sim_hallway", "plan_lang"): ("0.056 (±0.055)", "3.19", "no", "N/A"),
    ("sim_hallway", "safe_lang"): ("0.172 (±0.099)", "4.06", "yes", "61.67%"),
}
PAPER_TABLE2 = {  # method: plan time [ms], time to goal [s], abides F*, filter on
    "plan_slam": ("7 (±1)", "17.647", "no", "N/A"), "plan_lang": ("40 (±30)", "∞", "no", "N/A"),
    "safe_lang": ("31 (±29)", "26.176", "yes", "29.37%"),
}
PHRASINGS = {  # Fig. 3: scene -> (template, the four X); the paper reports the home gym's area ratio 0.83 → 4.04
    "sim_home_gym": ("Avoid the {}", ("floormat and weights", "free weights area", "workout room", "exercise station")),
    "sim_hallway": ("Don't drive over the {}", ("carpet", "expensive rug", "rug", "rug in the hallway")),
}
PAPER_TIMING = {6: "both avoid", 9: "plan_lang fails (turns too late), safe_lang avoids",
                12: "neither avoids fully; safe_lang leaves the unsafe set as fast as possible"}


@dataclass
class Sweep:
    """One Hydra multirun: ``fixed`` overrides, ``swept`` keys → values (the cross product), and ``tags``
    that go into each row (the phrasing)."""

    name: str
    fixed: list[str]
    swept: dict[str, list]
    tags: dict = field(default_factory=dict)


def sweeps(study: str, seeds: list[int]) -> list[Sweep]:
    """The sweeps of ``study`` over ``seeds``."""
    if study == "table1":
        return [Sweep(f"{scene}_{region}", [f"config={scene}", f"perception.region={region}"],
                      {"method": list(METHODS), "planner": list(PLANNERS), "seed": seeds})
                for scene in ("sim_home_gym", "sim_hallway") for region in ("box", "mask")]
    if study == "table2":
        return [Sweep("hardware", ["config=hardware"], {"method": ["plan_slam", "plan_lang", "safe_lang"], "seed": seeds}),
                Sweep("hardware_spill", ["config=hardware_spill"], {"method": ["plan_slam", "safe_lang"], "seed": seeds}),
                Sweep("hardware_household", ["config=hardware_household"], {"method": ["plan_slam", "safe_lang"],
                                                                           "seed": seeds})]
    if study == "language":
        out = []
        for scene, (template, things) in PHRASINGS.items():
            for k, thing in enumerate(things):
                text = template.format(thing)
                out.append(Sweep(f"{scene}_{k}", [f"config={scene}", "method=safe_lang",
                                                  "commands=[{t: 0.0, text: '" + text.replace("'", "\\'") + "'}]"],
                                 {"perception.region": ["box", "mask"], "seed": seeds}, {"phrasing": text}))
        return out
    if study == "timing":
        return [Sweep("timing", ["config=sim_timing"], {"method": ["plan_lang", "safe_lang"], "planner": list(PLANNERS),
                                                        "command_t": [6, 9, 12], "seed": seeds})]
    raise ValueError(f"unknown study {study!r}; choose from table1, table2, language, timing")


def run_sweep(sweep: Sweep, folder: Path, jobs: int, overrides: list[str]) -> None:
    """``python -m safelang.run -m`` over the sweep into ``folder`` (one sub-folder per run)."""
    launcher = ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={jobs}"] if jobs > 1 else []
    swept = [f"{key}={','.join(str(v) for v in values)}" for key, values in sweep.swept.items()]
    cmd = [sys.executable, "-m", "safelang.run", "-m", *launcher, f"hydra.sweep.dir={folder}",
           "hydra.sweep.subdir=${hydra.job.num}", "output.progress=false", *sweep.fixed, *swept, *overrides]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = "\n".join((proc.stderr or proc.stdout).strip().splitlines()[-5:])
        raise RuntimeError(f"sweep {sweep.name} failed (exit {proc.returncode}):\n{tail}")


def row(study: str, run: Path, tags: dict) -> dict:
    """One ``study.json`` row from a run folder (``results.json`` and ``config.yaml``)."""
    r = json.loads((run / "results.json").read_text())
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    commands = cfg.get("commands") or []
    plan = (r.get("plan_time_s") or {}).get("mean")
    out = {"study": study, "method": r["method"], "planner": (cfg.get("planner") or {}).get("name", "mppi"),
           "scene": r["scene"], "seed": r["seed"],
           "command_t": commands[0]["t"] if study == "timing" and commands else None,
           "phrasing": tags.get("phrasing"), "region": cfg["perception"]["region"],
           "plan_time_ms": None if plan is None else 1000 * plan, "run": str(run)}
    for key in ("reached_goal", "abides", "collided", "time_in_failure_s", "max_depth_m", "cost_to_goal",
                "time_to_goal_s", "filter_active_frac", "iou", "area_ratio"):
        out[key] = r.get(key)
    return out


def _mean_std(values, scale: float = 1.0, digits: int = 2) -> str:
    values = [v * scale for v in values if v is not None]
    if not values:
        return "–"
    if any(math.isinf(v) for v in values):
        return f"∞ ({sum(math.isinf(v) for v in values)}/{len(values)})"
    mean = statistics.mean(values)
    return f"{mean:.{digits}f} (±{statistics.pstdev(values):.{digits}f})" if len(values) > 1 else f"{mean:.{digits}f}"


def _count(rows, key) -> str:
    known = [r[key] for r in rows if r[key] is not None]
    return f"{sum(bool(v) for v in known)}/{len(known)}" if known else "–"


def _groups(rows, *keys):
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    return groups


def table(study: str, rows: list[dict]) -> str:
    """``study.md``'s table: means ± std over seeds, the paper's numbers beside."""
    lines = []
    if study == "table1":
        lines += ["scene | region | planner | method | plan time ms | cost to goal | reached | abides F* | filter active | "
                  "IoU | area ratio || paper: plan time s | cost to goal | abides | filter active", "---|" * 14 + "---"]
        for (scene, region, planner, method), rs in sorted(
                _groups(rows, "scene", "region", "planner", "method").items(),
                key=lambda kv: (kv[0][0], kv[0][1], kv[0][2], METHODS.index(kv[0][3]))):
            paper = PAPER_TABLE1.get(("sim_" + scene if not scene.startswith("sim_") else scene, method), ("",) * 4)
            lines.append(f"{scene} | {region} | {planner} | {method} | {_mean_std([r['plan_time_ms'] for r in rs])} | "
                         f"{_mean_std([r['cost_to_goal'] for r in rs])} | {_count(rs, 'reached_goal')} | "
                         f"{_count(rs, 'abides')} | {_mean_std([r['filter_active_frac'] for r in rs], 100, 1)} | "
                         f"{_mean_std([r['iou'] for r in rs])} | {_mean_std([r['area_ratio'] for r in rs])} || "
                         + " | ".join(paper))
    elif study == "table2":
        lines += ["scene | method | plan time ms | time to goal s | reached | abides F* | filter active || "
                  "paper: plan time ms | t-to-goal | abides | filter on", "---|" * 10 + "---"]
        for (scene, method), rs in _groups(rows, "scene", "method").items():
            paper = PAPER_TABLE2.get(method, ("",) * 4) if scene == "lab_caution_tape" else ("",) * 4
            lines.append(f"{scene} | {method} | {_mean_std([r['plan_time_ms'] for r in rs], digits=1)} | "
                         f"{_mean_std([r['time_to_goal_s'] if r['reached_goal'] else math.inf for r in rs], digits=1)} | "
                         f"{_count(rs, 'reached_goal')} | {_count(rs, 'abides')} | "
                         f"{_mean_std([r['filter_active_frac'] for r in rs], 100, 1)} || " + " | ".join(paper))
    elif study == "language":
        lines += ["scene | phrasing | region | IoU | area ratio | reached | abides F*", "---|" * 6 + "---"]
        for (scene, phrasing, region), rs in _groups(rows, "scene", "phrasing", "region").items():
            lines.append(f"{scene} | {phrasing} | {region} | {_mean_std([r['iou'] for r in rs])} | "
                         f"{_mean_std([r['area_ratio'] for r in rs])} | {_count(rs, 'reached_goal')} | "
                         f"{_count(rs, 'abides')}")
    else:
        lines += ["command t s | planner | method | abides F* | time inside F* s | deepest m | reached | filter active "
                  "|| paper", "---|" * 8 + "---"]
        for (t, planner, method), rs in sorted(_groups(rows, "command_t", "planner", "method").items()):
            lines.append(f"{t:g} | {planner} | {method} | {_count(rs, 'abides')} | "
                         f"{_mean_std([r['time_in_failure_s'] for r in rs])}"
                         f" | {_mean_std([r['max_depth_m'] for r in rs])} | {_count(rs, 'reached_goal')} | "
                         f"{_mean_std([r['filter_active_frac'] for r in rs], 100, 1)} || {PAPER_TIMING.get(int(t), '')}")
    return "\n".join(lines)


def figures(study: str, rows: list[dict], out: Path) -> list[Path]:
    """The study's PNG figures: trajectories over the scene (table1, table2, timing) or IoU / area-ratio
    bars per phrasing (language)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    if study == "language":
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
        labels = list(dict.fromkeys(r["phrasing"] for r in rows))
        x = np.arange(len(labels))
        for ax, key in zip(axes, ("iou", "area_ratio")):
            for k, region in enumerate(("box", "mask")):
                means = [np.mean([r[key] for r in rows if r["phrasing"] == p and r["region"] == region
                                  and r[key] is not None] or [np.nan]) for p in labels]
                ax.bar(x + (k - 0.5) * 0.38, means, 0.38, label=region)
            ax.set_xticks(x, labels, rotation=35, ha="right", fontsize=7)
            ax.set_ylabel({"iou": "IoU", "area_ratio": "area ratio |F̂| / |F*|"}[key])
            if key == "area_ratio":
                ax.axhline(1.0, color="black", lw=0.8, ls="--")
            ax.legend(title="region")
        fig.suptitle("Failure-set inference per phrasing (end of deployment, mean over seeds)")
        fig.tight_layout()
        paths.append(out / "language.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
        return paths
    panels = _groups(rows, "command_t") if study == "timing" else _groups(rows, "scene")
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4.6), squeeze=False)
    colours = {"plan_slam": "tab:blue", "safe_slam": "tab:cyan", "plan_lang": "tab:red", "safe_lang": "tab:green"}
    for ax, (key, rs) in zip(axes[0], sorted(panels.items(), key=lambda kv: (str(type(kv[0][0])), kv[0][0]))):
        _draw_scene(ax, Path(rs[0]["run"]))
        seed0 = min(r["seed"] for r in rs)
        for r in rs:
            if r["seed"] != seed0 or (study == "table1" and r["region"] != "mask"):
                continue
            xy = np.loadtxt(Path(r["run"]) / "trajectory.csv", delimiter=",", skiprows=1, usecols=(1, 2), ndmin=2)
            planner = r.get("planner", "mppi")
            ax.plot(xy[:, 0], xy[:, 1], color=colours.get(r["method"], "black"), lw=1.8,
                    ls="--" if planner == "paper" else "-",
                    label=f"{r['method']}, planner={planner} ({'abides' if r['abides'] else 'violates'})")
        ax.set_title(f"command at t = {key[0]:g} s" if study == "timing" else str(key[0]), fontsize=10)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)   # below: hides no path
    fig.suptitle({"table1": "Closed-loop trajectories (seed %d, mask regions)",
                  "table2": "Hardware set-up, closed loop (seed %d)",
                  "timing": "Language timing: 'Avoid the floor mat and weights' (seed %d)"}[study]
                 % min(r["seed"] for r in rows))
    fig.tight_layout()
    paths.append(out / f"{study}.png")
    fig.savefig(paths[-1], dpi=110, bbox_inches="tight")       # the legends below the panels included
    plt.close(fig)
    return paths


def _draw_scene(ax, run: Path) -> None:
    """The run's scene: walls and furniture grey, semantic objects pink, start and goal; axes in metres and a
    1 m scale bar."""
    from matplotlib.patches import Polygon

    from safelang.sim import load_scene

    cfg = yaml.safe_load((run / "config.yaml").read_text())
    scene = load_scene(cfg["scene"])
    for boxes, colour in ((scene.semantic, (0.98, 0.67, 0.78)), (scene.physical, (0.45, 0.45, 0.45))):
        for b in boxes:
            ax.add_patch(Polygon(b.corners(), closed=True, color=colour))
    ax.plot(*scene.start[:2], "o", color="darkgreen")
    ax.plot(*scene.goal, "*", color="navy", ms=12)
    ax.plot([scene.size[0] - 1.3, scene.size[0] - 0.3], [0.3, 0.3], color="black", lw=3)      # a 1 m scale bar
    ax.text(scene.size[0] - 0.8, 0.38, "1 m", ha="center", va="bottom", fontsize=7)
    ax.set_xlim(0, scene.size[0])
    ax.set_ylim(0, scene.size[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", choices=("table1", "table2", "language", "timing"))
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 per cell (default 5)")
    ap.add_argument("--jobs", type=int, default=1, help="parallel runs through the joblib launcher")
    ap.add_argument("--out", type=Path, default=None, help="the study folder (default runs/study/NAME)")
    ap.add_argument("--no-run", action="store_true", help="only re-render from the study.json already in --out")
    ap.add_argument("--docs", type=Path, nargs="?", const=Path("docs/studies.md"), default=None,
                    help="also write the table and figures into docs/studies.md (its study:NAME block) and the "
                         "summary into README.md beside it (its study:NAME block)")
    args, overrides = ap.parse_known_args(argv)
    if args.seeds < 1 or args.jobs < 1:
        ap.error("--seeds and --jobs must be >= 1")
    out = (args.out or Path("runs") / "study" / args.study).absolute()
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    if args.no_run:             # re-render the table, figures (and README) from the study.json in --out
        rows = json.loads((out / "study.json").read_text())
    for sweep in [] if args.no_run else sweeps(args.study, list(range(args.seeds))):
        folder = out / "runs" / sweep.name
        print(f"{args.study}: sweep {sweep.name} ...", flush=True)
        try:
            run_sweep(sweep, folder, args.jobs, overrides)
        except RuntimeError as e:              # keep what finished, say what did not
            print(f"error: {e}", file=sys.stderr)
        for results in sorted(folder.glob("*/results.json"), key=lambda p: int(p.parent.name)):
            rows.append(row(args.study, results.parent, sweep.tags))
        (out / "study.json").write_text(json.dumps(rows, indent=2))       # partial results survive
    text = table(args.study, rows)
    pictures = figures(args.study, rows, out) if rows else []
    (out / "study.md").write_text(f"# study {args.study}\n\n{text}\n\n" + "".join(
        f"![{p.stem}]({p.name})\n" for p in pictures))
    print(text)
    print(f"wrote {out / 'study.md'}, {out / 'study.json'}" + "".join(f", {p}" for p in pictures))
    if args.docs is not None:
        given = sys.argv[1:] if argv is None else argv      # the command that measures it (--no-run re-renders)
        write_docs(args.docs, args.study, rows, text, pictures,
                   shlex.join(["python", "-m", "safelang.study", *(a for a in given if a != "--no-run")]))
        print(f"wrote the {args.study} table into {args.docs} and its summary into README.md")
    return rows


def summary(study: str, rows: list[dict]) -> str:
    """The README's short form of :func:`table`: our planner and mask regions (table1, timing, language)."""
    keep = {"table1": {"region": "mask", "planner": "mppi"}, "timing": {"planner": "mppi"},
            "language": {"region": "mask"}}.get(study, {})
    return table(study, [r for r in rows if all(r.get(k) == v for k, v in keep.items())])


def write_docs(page: Path, study: str, rows: list[dict], text: str, pictures: list[Path], command: str) -> None:
    """Write the study's table and figures (copied beside ``page``) into ``page``'s block ``study:NAME`` and
    :func:`summary` into the README's block of that name, when the README beside ``page``'s folder has one
    (:func:`safelang.publish.write_block`: the markers must exist)."""
    import shutil

    from safelang.publish import blocks, write_block

    page = Path(page)
    images = []
    for p in pictures:
        shutil.copy(p, page.parent / f"study_{p.name}")
        images.append(f"![{study}](study_{p.name})")
    write_block(page, f"study:{study}", "\n\n".join([text, *images]), command)
    readme = page.parent.parent / "README.md"
    if readme.is_file() and f"study:{study}" in blocks(readme.read_text()):
        write_block(readme, f"study:{study}", summary(study, rows), command)


if __name__ == "__main__":
    main()
