"""End-to-end episodes (small grids): the methods, determinism, the run folder, faults inside an episode."""
import json

import numpy as np
import pytest
import torch

from safelang.config import compose as compose_config
from safelang.run import run
from tests.episode_settings import FAST


def compose(*overrides):
    return compose_config(*FAST, *overrides)


# the hallway episode several tests read: the rug said 1 s into the run (a late command), TensorBoard on
HALLWAY = ["config=sim_hallway", "method=safe_lang", "commands=[{t: 1.0, text: 'Avoid the rug'}]",
           "output.tensorboard=true"]


@pytest.fixture(scope="module")
def hallway_safe_lang(tmp_path_factory):
    out = tmp_path_factory.mktemp("hallway_safe_lang")
    return run(compose(*HALLWAY), out), out


@pytest.mark.parametrize("scene", ["sim_hallway", "sim_home_gym"])
def test_safe_lang_reaches_the_goal_and_abides(scene, hallway_safe_lang, tmp_path):
    results = hallway_safe_lang[0] if scene == "sim_hallway" else run(compose(f"config={scene}"), tmp_path)
    assert results["complete"] and results["reached_goal"], results
    assert results["abides"] and not results["collided"]
    assert results["filter_active_frac"] < 1        # least restrictive (a planner that knows the tube may not need it)
    assert results["iou"] > 0.3 and len(results["brt_update_s"]) >= 2
    if scene == "sim_hallway":                      # said late: respected from when it was said
        assert results["commands"] == [{"t": 1.0, "text": "Avoid the rug"}]
        assert abs(results["constraints"][0]["added_t"] - 1.0) < 1e-6


def test_plan_slam_drives_over_the_semantic_constraint(tmp_path):
    results = run(compose("config=sim_hallway", "method=plan_slam"), tmp_path)
    assert not results["abides"] and not results["collided"]
    assert results["filter_active_frac"] is None and results["iou"] is None


def test_same_seed_same_results_under_the_fixed_clock(hallway_safe_lang, tmp_path):
    """The first 5 s again (the rug seen, two value updates): the same steps, detections and updates."""
    first, out = hallway_safe_lang
    again = run(compose(*HALLWAY, "sim.max_time=5.0"), tmp_path)

    def updates(r):                          # wall-clock times differ run to run; everything else may not
        return [{k: v for k, v in u.items() if k != "compute_s"} for u in r["value_updates"]
                if (u["published_t"] or np.inf) < 5]

    assert len(updates(again)) >= 2 and updates(again) == updates(first)
    said = [[(c["query"], c["added_t"]) for c in r["constraints"]] for r in (again, first)]
    assert said[0] == said[1]
    # the executed trajectories match; V(s) may differ slightly: float32 reductions depend on memory alignment,
    # and the sampled-data correction (stopping at 1 mm per sweep) can then end one sweep apart — never enough
    # to flip a decision
    a = np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)[:len(a)]
    assert len(a) == 50
    np.testing.assert_array_equal(np.delete(a, 8, axis=1), np.delete(b, 8, axis=1))
    np.testing.assert_allclose(a[:, 8], b[:, 8], atol=2e-3)


def test_run_folder_holds_every_output(hallway_safe_lang):
    results, out = hallway_safe_lang
    import cv2

    assert json.loads((out / "results.json").read_text()) == json.loads(json.dumps(results))
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header == "t,x,y,theta,v_nom,w_nom,v,w,V,filter_active"
    assert cv2.imread(str(out / "plot.png")) is not None
    assert "scene: hallway" in (out / "config.yaml").read_text()
    assert isinstance(results["setup_s"], float) and isinstance(results["wall_s"], float)      # recorded, not judged
    assert results["device"].startswith("cuda" if torch.cuda.is_available() else "cpu")        # device=auto
    simulated = results["steps"] * 0.1
    assert results["real_time_factor"] == pytest.approx(simulated / results["wall_s"], rel=1e-6)
    split = results["timing_s"]
    assert set(split) == {"render", "perception", "value_updates", "planner", "filter", "physics", "other"}
    assert sum(split.values()) == pytest.approx(results["wall_s"], rel=1e-6)
    assert all(split[k] > 0 for k in ("render", "perception", "value_updates", "planner", "filter", "physics"))


def test_tensorboard_events_are_real(hallway_safe_lang, tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    results, out = hallway_safe_lang
    acc = EventAccumulator(str(out))
    acc.Reload()
    scalars, images = set(acc.Tags()["scalars"]), set(acc.Tags()["images"])
    assert {"step/plan_time_s", "step/V", "step/filter_active", "step/value_staleness_s"} <= scalars
    assert {"update/detector_s", "update/changed_cells", "update/brt_s", "update/brt_iterations"} <= scalars
    assert {"camera/detections", "map/failure_set", "map/brt_slice"} <= images
    steps = results["steps"]
    assert len(acc.Scalars("step/plan_time_s")) == steps and acc.Scalars("update/brt_s")[0].value > 0
    missed = acc.Scalars("step/deadline_missed")                        # 1 where the step overran its period
    assert len(missed) == steps and sum(e.value for e in missed) == results["deadline"]["missed"]
    profiled = tmp_path / "profiled"
    run(compose("config=sim_hallway", "method=plan_slam", "output.profile=true", "sim.max_time=0.5"), profiled)
    assert list(profiled.rglob("*.pt.trace.json*")), "output.profile writes a torch.profiler trace"


def test_failed_or_nan_value_updates_keep_the_last_valid_one(tmp_path, monkeypatch, caplog):
    from safelang.safety.backends import GridBackend

    calls = {"n": 0}
    original = GridBackend.compute

    def flaky(self, margin):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("solver crashed")
        result = original(self, margin)
        if calls["n"] == 3:
            result.values = result.values.clone()
            result.values[0, 0, 0] = float("nan")
        return result

    monkeypatch.setattr(GridBackend, "compute", flaky)
    results = run(compose("config=sim_hallway", "method=safe_lang", "sim.max_time=6.0"), tmp_path)
    assert calls["n"] >= 3
    assert any("solver crashed" in e for e in results["errors"])
    assert any("NaN" in e for e in results["errors"])
    assert results["complete"] and results["abides"]


def test_detector_exceptions_are_logged_and_the_episode_goes_on(tmp_path, monkeypatch, caplog):
    from models.detectors.semantic import SemanticDetector

    def broken(self, *a, **k):
        raise RuntimeError("camera driver hiccup")

    monkeypatch.setattr(SemanticDetector, "detect", broken)
    results = run(compose("config=sim_hallway", "method=safe_lang", "sim.max_time=3.0"), tmp_path)
    assert results["complete"] and results["steps"] == 30
    assert "detector failed" in caplog.text


def test_an_interrupted_run_leaves_partial_results(tmp_path, monkeypatch):
    from safelang.sim.env import SimEnv

    real_step, count = SimEnv.step, {"n": 0}

    def step(self, action):
        count["n"] += 1
        if count["n"] == 25:
            raise KeyboardInterrupt
        return real_step(self, action)

    monkeypatch.setattr(SimEnv, "step", step)
    with pytest.raises(KeyboardInterrupt):
        run(compose("config=sim_hallway", "method=plan_slam"), tmp_path)
    partial = json.loads((tmp_path / "results.json").read_text())
    assert partial["status"] == "interrupted" and not partial["complete"] and partial["steps"] == 25
    assert len((tmp_path / "trajectory.csv").read_text().splitlines()) == 26


def test_neural_backend_runs_an_episode(tmp_path):
    results = run(compose("config=sim_hallway", "brt=neural", "brt.training.steps=60", "brt.training.pretrain_steps=15",
                          "brt.finetune.steps=10", "brt.calibration.samples=256", "sim.max_time=3.0"), tmp_path)
    assert results["complete"] and results["steps"] == 30
    assert len(results["brt_update_s"]) >= 1 and not results["errors"]
    assert {"results.json", "trajectory.csv", "plot.png", "config.yaml"} <= {p.name for p in tmp_path.iterdir()}


def test_the_filter_alone_enforces_language_constraints_for_a_blind_planner(tmp_path):
    """safe_lang with a planner that only knows the mapped obstacles: the filter keeps it off the rug."""
    # the config's own grid and sample count: with a planner pushing into the rug, the coarser test grid's
    # more conservative tube leaves the robot circling in the lower corridor until the time runs out. The
    # Euclidean goal cost: a blind planner's cost-to-go leads through the rug and pins the robot against the
    # least-restrictive filter (a deadlock the paper's method avoids by planning on the inferred F̂)
    results = run(compose("config=sim_hallway", "method=safe_lang", "method.planner_map=slam", "brt.theta_cells=36",
                          "planner.num_samples=1024", "~planner.cost.cost_to_go", "+planner.cost.goal={weight:1.0}"),
                  tmp_path)
    assert results["reached_goal"] and results["abides"] and not results["collided"]
    assert results["filter_active_frac"] > 0.2


def test_a_lifted_rug_is_crossed_and_the_goal_reached_sooner(hallway_safe_lang, tmp_path):
    cfg = compose("config=sim_hallway", "method=safe_lang")
    cfg["commands"] = [{"t": 0.0, "text": "Avoid the rug"}, {"t": 1.0, "text": "You can drive over the rug now"}]
    results = run(cfg, tmp_path)
    avoided, _ = hallway_safe_lang
    assert results["reached_goal"] and results["abides"] and not results["collided"]
    assert results["time_to_goal_s"] < avoided["time_to_goal_s"] - 1.0
    [rug] = results["constraints"]
    assert rug["query"] == "rug" and rug["added_t"] == 0.0 and abs(rug["removed_t"] - 1.0) < 1e-6
    assert any(u["strategy"] == "cold" and u["requested_t"] >= 1.0 for u in results["value_updates"])
    import csv

    rows = list(csv.DictReader((tmp_path / "trajectory.csv").open()))
    on_rug = [r for r in rows if abs(float(r["x"]) - 4.5) < 1.5 and abs(float(r["y"]) - 2.0) < 0.8]
    assert on_rug and min(float(r["t"]) for r in on_rug) > 1.0        # across the rug, once it was lifted


def test_a_distance_constraint_keeps_its_clearance_and_a_closed_last_stretch_is_waited_beside(tmp_path):
    """The robot's disc stays 0.5 m from the weights all episode. The weights grown by 0.5 m leave the goal in a
    pocket the 2D maps hold open but the value certifies only facing north or south, through a channel no
    certified (x, y, θ) path turns into: the robot comes no closer for ``planner.stall_s``, the goal is called
    unreachable ("stalled") and it holds at the place with room nearest the goal — it never drives back west
    (before the stall check it looped by the pocket and then drove back towards the start)."""
    cfg = compose("config=sim_home_gym", "method=safe_lang", "sim.max_time=18", "planner.heading_cells=12",
                  "planner.stall_s=4")
    cfg["commands"] = [{"t": 0.0, "text": "Keep at least half a metre from the weights"}]
    results = run(cfg, tmp_path)
    [weights] = results["constraints"]
    assert weights["query"] == "weights" and weights["distance_m"] == 0.5
    assert 0.5 <= weights["min_clearance_m"] < 1.5 and results["abides"] and not results["collided"]
    change, *later = results["goal_reachability_changes"]
    assert change["reason"] == "stalled" and not results["goal_reachable"] and not results["reached_goal"]
    assert all(c["reason"] == "stalled" and not c["goal_reachable"] for c in later)    # or waits elsewhere
    wait, goal = np.array(results["waiting_at"]), np.array([6.3, 3.0])
    rows = np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1)
    after = rows[rows[:, 0] >= change["t"], 1:3]
    assert np.linalg.norm(wait - goal) < 2.5                          # beside the pocket
    assert np.linalg.norm(after - goal, axis=1).max() < np.linalg.norm(wait - goal) + 0.5   # never back west
    assert np.linalg.norm(after[-10:] - wait, axis=1).max() < 0.6          # holding: circles within tolerance


def test_the_planner_does_not_enter_a_passage_it_cannot_turn_round_in(tmp_path):
    """The lab with the value 3.5 s late: the robot meets the tape's tube beside a passage the filter certifies
    only for east/west headings. A position-only cost-to-go drove it in facing north-west, where it could only
    turn west and drove 1.5 m back before it could turn round (48 s to the goal); the (x, y, θ) cost-to-go
    prices that (23 s on the 0.24 m floor of 2026-12-18, 37 s on the 0.19 m floor of 2026-12-19, where the Kobuki
    slowed near the tape; the config now runs the Kobuki on 5 cm cells with a 0.09 m floor). At the config's own
    settings: with the tests' lighter ones the robot happens to go round the other way."""
    results = run(compose_config("config=hardware", "latency.brt=3.5", "output.tensorboard=false",
                                 "output.progress=false"), tmp_path)
    assert results["reached_goal"] and results["abides"] and results["time_to_goal_s"] < 44
    x = np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1)[:, 1]
    assert (np.maximum.accumulate(x) - x).max() < 0.5                  # it never drives back the way it came
