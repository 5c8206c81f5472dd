"""Short closed-loop episodes of the set-ups the other tests do not drive: the adversarial disturbance, depth
mapping, box regions, the hardware config, a collision that ends the episode, commands read from stdin."""
import io

import pytest

from safelang import experiments as ex
from safelang.config import compose as compose_config
from safelang.run import run
from safelang.runtime.loop import Episode
from tests.episode_settings import FAST


def compose(*overrides):
    return compose_config(*FAST, *overrides)


def test_the_filter_keeps_the_robot_out_under_the_values_worst_disturbance(tmp_path):
    """A planner blind to the tube, so the filter has to act. (The uniform disturbance is the simulator's own:
    tests/test_sim.py.)"""
    results = run(compose("config=sim_hallway", "sim.disturbance=adversarial", "sim.max_time=5",
                          "planner.avoid_value_unsafe=false"), tmp_path)
    assert results["complete"] and not results["collided"] and results["filter_active_frac"] > 0
    assert all(c["min_clearance_m"] > 0 for c in results["constraints"])     # every named constraint kept


def test_depth_mapping_builds_the_walls_from_the_camera(tmp_path):
    results = run(compose("config=sim_hallway", "method=safe_slam", "perception.mapping=depth", "sim.max_time=3"),
                  tmp_path)
    assert results["complete"] and not results["collided"]
    assert results["inferred_failure"]["cells"] > 50 and results["inferred_failure"]["semantic_cells"] == 0


def test_box_regions_in_the_loop_cover_the_rug(tmp_path):
    """The paper's box regions: the detection's whole box is projected (within box_tau_dist), so F̂ covers
    floor beside the rug too (region=mask and box compared on the same frames: tests/test_perception.py)."""
    box = run(compose("config=sim_hallway", "perception.region=box", "sim.max_time=3"), tmp_path)
    assert box["complete"] and not box["collided"] and box["abides"]
    assert box["inferred_failure"]["semantic_cells"] > 0 and box["area_ratio"] > 0.3     # 3 s: part of it seen
    assert box["iou"] < box["area_ratio"]              # IoU = |F̂|/|F*| exactly when F̂ ⊆ F*: here some lies beside


def test_the_hardware_config_runs_with_its_camera_speeds_and_level(tmp_path):
    """On the tests' 10 cm map (the config's own is 5 cm: 0.069 m at rest, level 0.09 m)."""
    results = run(compose("config=hardware", "sim.max_time=3"), tmp_path)
    assert results["complete"] and not results["collided"]
    level = results["filter_level"]
    assert level["level_m"] == 0.12 and level["minimum_m"] == pytest.approx(0.0915, abs=1e-3) and results["steps"] == 30
    assert level["at_top_speed_m"] == pytest.approx(0.335, abs=1e-3)
    assert level["base"] == {"delay_s": 0.1, "pose_error_m": 0.02, "heading_error_rad": 0.03, "accel_limits": [1.0, 3.0],
                             "pose_jitter_m": None, "heading_jitter_rad": None}


def test_a_collision_ends_the_episode_when_asked(tmp_path):
    """plan_slam without its collision cost drives straight at the goal, through a box in the way."""
    scene = tmp_path / "blocked.yaml"
    scene.write_text("name: blocked\nroom: {size: [5, 3]}\nfurniture:\n  - {name: crate, label: crate, center: [2.5, 1.5], "
                     "size: [0.6, 1.2], height: 0.5}\nstart: [0.8, 1.5, 0]\ngoal: [4.2, 1.5]\n")
    euclidean = ["~planner.cost.cost_to_go", "+planner.cost.goal={weight:1.0}"]       # the cost-to-go goes round
    results = run(compose(f"scene={scene}", "method=plan_slam", "planner.cost.collision.weight=0", "sim.max_time=10",
                          *euclidean), tmp_path / "run")
    assert results["collided"] and results["complete"] and not results["reached_goal"]
    assert results["steps"] < 100                                     # it stopped at the crate
    go_on = run(compose(f"scene={scene}", "method=plan_slam", "planner.cost.collision.weight=0", "sim.max_time=10",
                        "sim.stop_on_collision=false", *euclidean), tmp_path / "on")
    assert go_on["collided"] and go_on["steps"] > results["steps"]


def test_commands_typed_on_stdin_are_given_in_realtime(tmp_path):
    cfg = compose("config=sim_hallway", "method=plan_lang", "latency.clock=realtime", "commands=[]", "sim.max_time=2")
    episode = Episode(cfg, tmp_path, ex.assemble(cfg))
    episode.command_stream = io.StringIO("Avoid the rug\n\n")
    results = episode.run()
    assert [c["text"] for c in results["commands"]] == ["Avoid the rug"]
    assert [c["query"] for c in results["constraints"]] == ["rug"]


def test_the_planner_plans_around_the_cells_the_published_value_rules_out(tmp_path):
    """After a value is published the filtered planner's map is F̂ plus the cells the value rules out in most
    headings and its context carries the value for the ``value`` term; goal_reachable judges F̂ plus the cells
    ruled out in every heading; a block that leaves no path falls back to that."""
    import numpy as np
    import torch

    cfg = compose("config=sim_hallway", "commands=[]")
    episode = Episode(cfg, tmp_path, ex.assemble(cfg))
    try:
        episode.env.reset(0)
        episode.initial_value()
        blocked = ex.value_blocked(episode.backend.values, episode.filter.level)
        fhat = ex.inflated(episode.failure, episode.spec, episode.radius) > 0
        assert (blocked & ~fhat).any()                           # the tube adds cells near the walls
        planned = episode.plan_context.occupancy.numpy() > 0
        assert (planned == (fhat | blocked)).all()
        closed = ex.value_blocked(episode.backend.values, episode.filter.level, safe_fraction=1e-9)
        assert (closed <= blocked).all() and (closed & ~fhat).any()
        assert ((episode.reach_context.occupancy.numpy() > 0) == (fhat | closed)).all()
        state = torch.tensor([[*episode.env.pose]], dtype=torch.float32)
        assert episode.plan_context.value is not None and episode.plan_context.value_level == episode.filter.level
        assert torch.equal(episode.plan_context.value(state), episode.backend.value(state))
        episode._safe_headings = np.full(blocked.shape, 0.25)   # nothing left: plan in the reach context
        fallback = episode._plan(episode._physical)
        assert (fallback.context.occupancy == fallback.reach.occupancy).all() and fallback.context.value is not None
        off_cfg = compose("config=sim_hallway", "commands=[]", "planner.avoid_value_unsafe=false")
        off = Episode(off_cfg, tmp_path / "off", ex.assemble(off_cfg))
        off.env.reset(0)
        off.initial_value()
        assert off.plan_context is off.reach_context and off.plan_context.value is None
        off.env.close()
    finally:
        episode.env.close()


def test_a_real_bases_planner_reads_the_value_where_the_filter_will_move_the_robot(tmp_path):
    """With the Kobuki (pose error, delay) the planner's ``value`` term reads the published value at its worst
    over the corners those imperfections add to test (B)'s box (``ex.spread_values``), no higher than the
    backend's: it plans where the filter lets the robot move, not into a place every command's box leaves (the
    hallway's gap below the rug). The ideal robot's planner reads the backend's own (the test above)."""
    import torch

    cfg = compose("config=sim_hallway", "base=kobuki", "commands=[]", "map.resolution=0.1", "brt.theta_cells=16",
                  "output.tensorboard=false")
    episode = Episode(cfg, tmp_path, ex.assemble(cfg))
    try:
        episode.env.reset(0)
        episode.initial_value()
        backend, grid = episode.backend, episode.backend.grid
        spread = ex.spread_values(episode.filter.check, grid, backend.values)
        states = torch.rand(3000, 3, dtype=torch.float64) * torch.tensor([9.0, 4.0, 6.2]) + torch.tensor([0, 0, -3.1])
        ours, theirs = episode.plan_context.value(states), backend.value(states)
        expected = torch.minimum(theirs, grid.interpolate(spread, states.to(spread), outside=float("-inf")).to(theirs))
        assert torch.equal(ours, expected)
        assert (ours <= theirs).all() and (ours < theirs - 0.02).any()
    finally:
        episode.env.close()
