"""The studies: their sweeps, the launchers they run through, and one small study end to end."""
import json
import math

import pytest
import yaml

from safelang import study
from safelang.config import ConfigError, compose, validate
from tests.episode_settings import FAST


@pytest.mark.parametrize("launcher,target", [("joblib", "hydra_plugins.hydra_joblib_launcher"),
                                             ("submitit_slurm", "hydra_plugins.hydra_submitit_launcher"),
                                             ("submitit_local", "hydra_plugins.hydra_submitit_launcher")])
def test_the_launcher_configs_compose(launcher, target):
    from pathlib import Path

    from hydra import compose as hydra_compose, initialize_config_dir

    configs = Path(study.__file__).resolve().parents[1] / "configs"
    with initialize_config_dir(config_dir=str(configs), version_base="1.3"):
        cfg = hydra_compose("main", overrides=[f"hydra/launcher={launcher}", "config=sim_timing", "command_t=9"],
                            return_hydra_config=True)
    assert cfg.hydra.launcher._target_.startswith(target)
    assert cfg.commands[0].t == 9


def test_every_study_sweeps_what_the_paper_varies():
    seeds = [0, 1]
    size = lambda s: math.prod(len(v) for v in s.swept.values())
    assert sum(map(size, study.sweeps("table1", seeds))) == 2 * 2 * 4 * 2 * 2       # scenes × regions × methods × planners × seeds
    assert sum(map(size, study.sweeps("language", seeds))) == 8 * 2 * 2             # phrasings × regions × seeds
    assert sum(map(size, study.sweeps("timing", seeds))) == 2 * 2 * 3 * 2           # methods × planners × times × seeds
    assert {s.fixed[0] for s in study.sweeps("table2", seeds)} == {"config=hardware", "config=hardware_spill",
                                                                   "config=hardware_household"}
    for s in study.sweeps("language", seeds):                                      # the override parses
        cfg = compose(*s.fixed)
        assert cfg["commands"] == [{"t": 0.0, "text": s.tags["phrasing"]}]
    with pytest.raises(ValueError, match="unknown study"):
        study.sweeps("table3", seeds)


def test_a_study_runs_through_the_joblib_launcher_and_writes_its_outputs(tmp_path, monkeypatch):
    tiny = [study.Sweep("tiny", ["config=sim_hallway", "sim.max_time=1.0", *FAST],
                        {"method": ["plan_lang", "safe_lang"], "seed": [0]})]
    monkeypatch.setattr(study, "sweeps", lambda name, seeds: tiny)
    rows = study.main(["table1", "--seeds", "1", "--jobs", "2", "--out", str(tmp_path)])
    assert sorted(r["method"] for r in rows) == ["plan_lang", "safe_lang"]
    saved = json.loads((tmp_path / "study.json").read_text())
    assert [set(r) - {"run"} for r in saved] == [set(study.ROW_KEYS)] * 2
    assert all(r["region"] == "mask" and r["plan_time_ms"] > 0 for r in saved)
    text = (tmp_path / "study.md").read_text()
    assert "| plan_lang |" in text and "0.056 (±0.055)" in text and "table1.png" in text      # the paper beside
    assert (tmp_path / "table1.png").stat().st_size > 10_000
    cfg = yaml.safe_load((tmp_path / "runs" / "tiny" / "0" / "config.yaml").read_text())
    assert cfg["sim"]["max_time"] == 1.0


def test_a_study_runs_through_a_real_slurm_scheduler(tmp_path, monkeypatch):
    """A single-node Slurm (Debian's slurm-wlm and munge, as root; `.ci/run` installs them) runs a small
    study through the submitit launcher — the command a cluster user runs, with the cluster's partition."""
    import importlib.util
    import os
    from pathlib import Path

    path = Path(study.__file__).resolve().parents[1] / "benchmarks" / "slurm_node.py"
    spec = importlib.util.spec_from_file_location("slurm_node", path)
    node = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(node)
    why = "not root" if os.geteuid() != 0 else ", ".join(node.missing())
    if why:
        if os.environ.get("SAFELANG_REQUIRE_SLURM"):
            pytest.fail(f"Slurm is required here (SAFELANG_REQUIRE_SLURM) but cannot run: {why}")
        pytest.skip(f"no local Slurm: {why} (apt-get install slurm-wlm munge, as root)")
    env = node.up(tmp_path / "slurm")
    try:
        monkeypatch.setenv("SLURM_CONF", env["SLURM_CONF"])
        tiny = [study.Sweep("tiny", ["config=sim_hallway", "sim.max_time=1.0", *FAST],
                            {"method": ["plan_slam", "plan_lang"], "seed": [0]})]
        monkeypatch.setattr(study, "sweeps", lambda name, seeds: tiny)
        rows = study.main(["table1", "--seeds", "1", "--out", str(tmp_path / "study"), "hydra/launcher=submitit_slurm",
                           "hydra.launcher.partition=debug", "hydra.launcher.cpus_per_task=1",
                           "hydra.launcher.mem_gb=2", "hydra.launcher.timeout_min=10"])
    finally:
        node.down(tmp_path / "slurm")
    assert sorted(r["method"] for r in rows) == ["plan_lang", "plan_slam"]
    jobs = list((tmp_path / "study" / "runs" / "tiny" / ".submitit").glob("*_*/*_log.out"))
    assert len(jobs) == 2, jobs                                     # one Slurm array task per run
    assert "Launching batch job" in (tmp_path / "slurm" / "slurmd.log").read_text()


def test_the_docs_tables_and_the_readme_summary_are_written_by_the_study_command(tmp_path):
    docs = tmp_path / "docs"
    docs.mkdir()
    page, readme = docs / "studies.md", tmp_path / "README.md"
    page.write_text("intro\n<!-- study:timing -->\nstale table\n<!-- /study:timing -->\noutro\n")
    readme.write_text("top\n<!-- study:timing -->\nstale summary\n<!-- /study:timing -->\nend\n")
    picture = tmp_path / "timing.png"
    picture.write_bytes(b"png")
    rows = [{"command_t": 6.0, "planner": p, "method": "safe_lang", "abides": True, "time_in_failure_s": 0.0,
             "max_depth_m": 0.0, "reached_goal": True, "filter_active_frac": 0.5} for p in ("mppi", "paper")]
    study.write_docs(page, "timing", rows, study.table("timing", rows), [picture], "python -m safelang.study timing")
    text, summary = page.read_text(), readme.read_text()
    assert "stale table" not in text and "| paper |" in text and text.startswith("intro") and text.endswith("outro\n")
    assert "`python -m safelang.study timing` — " in text and (docs / "study_timing.png").exists()
    assert "stale summary" not in summary and "| mppi |" in summary and "| paper |" not in summary   # ours only
    with pytest.raises(SystemExit, match="no <!-- study:table1 -->"):
        study.write_docs(page, "table1", rows, "x", [], "cmd")


def test_the_papers_planner_is_a_config_option_beside_ours():
    ours, paper = compose("planner=mppi"), compose("planner=paper")
    assert "cost_to_go" in ours["planner"]["cost"] and ours["planner"]["avoid_value_unsafe"]
    assert set(paper["planner"]["cost"]) == {"goal", "collision"} and not paper["planner"]["avoid_value_unsafe"]
    assert {ours["planner"]["name"], paper["planner"]["name"]} == {"mppi", "paper"}


def test_the_papers_planner_keeps_the_robots_centre_out_of_the_obstacles_not_its_disc():
    """planner=paper penalises the robot's position in the obstacle zone (obstacle_radius 0); ours keeps the
    centre a robot radius away. The filter and the judge use the disc either way (ex.robot_radius)."""
    import numpy as np

    from safelang import experiments as ex
    from safelang.maps import MapSpec

    ours, paper = compose("planner=mppi"), compose("planner=paper")
    assert ex.planner_radius(ours) == ex.robot_radius(ours) > 0.1 and ex.planner_radius(paper) == 0.0
    assert ex.robot_radius(paper) == ex.robot_radius(ours)
    spec = MapSpec.covering((0.0, 0.0), (2.0, 2.0), 0.1)
    occupied = np.zeros(spec.shape, dtype=bool)
    occupied[10, 10] = True
    blocked = {name: ex.plan_context((0.5, 0.5), occupied, spec, ex.planner_radius(cfg)).occupancy.numpy() > 0
               for name, cfg in (("ours", ours), ("paper", paper))}
    assert np.array_equal(blocked["paper"], occupied)
    cells = np.argwhere(blocked["ours"])
    assert blocked["ours"].sum() > 9 and np.hypot(*(cells - 10).T).max() * 0.1 <= ex.robot_radius(ours) + 0.05
    with pytest.raises(ConfigError, match="obstacle_radius"):
        validate(compose("planner.obstacle_radius=-0.1"))
