"""Safety as deployed: the sampled-data filter under adversarial rollouts at the real control period, the
discretisation bound it relies on, the exact hold, fail-closed queries, and the interim failure set."""
import math

import numpy as np
import pytest
import torch

from safelang import experiments as ex
from safelang.config import ConfigError, compose, validate
from safelang.maps import MapSpec, rasterize
from safelang.safety.filter import SafetyFilter, discretisation_error
from safelang.safety.verify import DISTURBANCES, NOMINALS, Adversary, clearance, safe_starts
from safelang.sim.scenes import Box
from solvers.dynamics import Unicycle3D
from solvers.grid import signed_distance

FAST = ["brt.theta_cells=24", "output.tensorboard=false"]


@pytest.fixture(scope="module", params=["sim_home_gym", "household"])
def true_value(request):
    cfg = compose(f"config={request.param}", *FAST)
    backend, scene, footprints, _ = ex.true_failure_backend(cfg)
    return cfg, backend, scene, footprints


@pytest.mark.parametrize("mode", ["switch", "closest"])
def test_filter_never_enters_the_failure_set_at_the_real_control_period(true_value, mode):
    """12 cases × 12 rollouts per config and mode, at the config's own 10 Hz hold, from states the filter calls
    safe — including states on the edge of the safe set — and against four disturbances (one knows the action)."""
    cfg, backend, scene, footprints = true_value
    cfg = {**cfg, "filter": {**cfg["filter"], "mode": mode}}
    filt = ex.make_filter(cfg, backend)
    assert filt.dt == cfg["sim"]["dt"] == 0.1
    radius = ex.robot_radius(cfg)
    starts = safe_starts(filt, footprints, radius, (0.0, 0.0), scene.size, 12, seed=7)
    edge = safe_starts(filt, footprints, radius, (0.0, 0.0), scene.size, 400, seed=8)
    v = backend.value(edge.float())
    starts = torch.cat([starts[:6], edge[torch.argsort(v)[:6]]])        # six of them barely above the level
    adversary = Adversary(filt, footprints, radius, seed=3)
    total, entries, active = 0, 0, []
    for nominal in NOMINALS:
        for disturbance in DISTURBANCES:
            stats = adversary.run(starts, nominal, disturbance, steps=40)
            total += stats.rollouts
            entries += stats.entries
            active.append(stats.active_share)
            assert stats.worst_clearance > 0, (nominal, disturbance, stats)
    assert total == 144 and entries == 0
    assert 0.05 < float(np.mean(active)) < 0.95           # the filter was tested, and did not just stop the robot


def test_a_level_below_the_sound_minimum_lets_the_same_rollouts_in(true_value):
    """The rollouts can fail: the same harness with the level forced to 0 finds entries."""
    cfg, backend, scene, footprints = true_value
    filt = ex.make_filter(cfg, backend)
    filt.level = 0.0
    radius = ex.robot_radius(cfg)
    starts = safe_starts(filt, footprints, radius, (0.0, 0.0), scene.size, 24, seed=7)
    stats = Adversary(filt, footprints, radius).run(starts, "toward", "value", steps=40)
    assert stats.entries > 0 and stats.worst_clearance < 0


def test_configs_below_the_sound_level_are_rejected():
    cfg = compose("config=sim_hallway", "filter.level=0.05")
    with pytest.raises(ConfigError, match=r"filter.level=0.05: below the sound minimum 0.07"):
        validate(cfg)
    validate(compose("config=sim_hallway"))
    coarse = compose("config=sim_hallway", "map.resolution=0.2")        # coarser cells need a larger level
    assert ex.filter_minimum_level(coarse) > ex.filter_minimum_level(compose("config=sim_hallway"))
    with pytest.raises(ConfigError, match="robot.radius"):
        validate(compose("config=sim_hallway", "robot.radius=0.01", "map.resolution=0.2"))


@pytest.mark.parametrize("resolution", [0.05, 0.1, 0.2])
def test_raster_margin_never_overstates_the_exact_clearance_by_more_than_the_bound(resolution):
    rng = np.random.default_rng(int(resolution * 100))
    radius = 0.18
    spec = MapSpec.covering((0.0, 0.0), (6.0, 5.0), resolution)
    grid = spec.solver_grid(4, dtype=torch.float64)
    boxes = [Box(f"b{i}", tuple(rng.uniform([1, 1], [5, 4])), tuple(rng.uniform(0.15, 1.2, 2)), 0.1,
                 yaw=float(rng.uniform(-math.pi, math.pi))) for i in range(5)]
    occupied = rasterize(boxes, spec)
    # every point of every footprint lies in a marked cell
    for b in boxes:
        local = rng.uniform(-0.5, 0.5, (4000, 2)) * np.array(b.size)
        c, s = math.cos(b.yaw), math.sin(b.yaw)
        pts = local @ np.array([[c, s], [-s, c]]) + np.array(b.center)
        ij = np.floor((pts - np.array(spec.origin)) / resolution).astype(int)
        assert occupied[ij[:, 0], ij[:, 1]].all()
    from safelang.safety.backends import MarginQuery

    g = MarginQuery(grid, signed_distance(occupied, grid, robot_radius=radius, outside_is_failure=False))
    xy = rng.uniform([0.3, 0.3], [5.7, 4.7], (20000, 2))
    exact = clearance(xy, boxes, radius)
    interpolated = g(torch.tensor(np.c_[xy, np.zeros(len(xy))])).numpy()
    near = exact > -0.05                                   # where the filter reasons: outside and around
    bound = discretisation_error(resolution, radius)
    assert (interpolated[near] - exact[near]).max() <= bound + 1e-9


def test_the_hold_is_the_exact_arc():
    from safelang.sim.env import unicycle_step

    dyn = Unicycle3D(0.0, 1.0, 1.0, 0.1)
    rng = np.random.default_rng(0)
    s = torch.tensor(rng.uniform([-2, -2, -math.pi], [2, 2, math.pi], (50, 3)))
    a = torch.tensor(rng.uniform([0, -1], [1, 1], (50, 2)))
    a[:10, 1] = 0.0
    a[10:20, 1] = 1e-10
    out = dyn.hold(s, a, torch.tensor([0.05, 0.1], dtype=torch.float64))
    for i in range(50):
        for k, t in enumerate((0.05, 0.1)):
            ref = unicycle_step(s[i].numpy().copy(), float(a[i, 0]), float(a[i, 1]), np.zeros(2), t)
            np.testing.assert_allclose(out[i, k, :2].numpy(), ref[:2], atol=1e-12)
            assert abs(math.remainder(float(out[i, k, 2]) - ref[2], 2 * math.pi)) < 1e-12


def _room_backend(level=0.1):
    cfg = compose("config=sim_hallway", *FAST)
    spec = MapSpec.covering((0.0, 0.0), (4.0, 3.0), 0.1)
    backend = ex.make_backend(cfg, spec)
    walls = [Box("w", (2.0, 0.05), (4.0, 0.1), 1.0), Box("e", (2.0, 2.95), (4.0, 0.1), 1.0),
             Box("s", (0.05, 1.5), (0.1, 3.0), 1.0), Box("n", (3.95, 1.5), (0.1, 3.0), 1.0)]
    backend.update(signed_distance(rasterize(walls, spec), backend.grid, robot_radius=0.18))
    return cfg, spec, backend, walls


def test_certified_nominal_actions_pass_unchanged_in_both_modes():
    cfg, spec, backend, _ = _room_backend()
    for mode in ("switch", "closest"):
        filt = SafetyFilter(backend, backend.dynamics, level=0.1, mode=mode, dt=0.1, margin_error=0.04)
        nominal = torch.tensor([0.53, 0.07])
        d = filt(torch.tensor([2.0, 1.5, 0.0]), nominal)
        assert not d.active and torch.equal(d.action, nominal)
        d = filt(torch.tensor([3.5, 1.5, 0.0]), nominal)                # 0.3 m from the wall ahead
        assert d.active and not torch.equal(d.action, nominal)
        d = filt(torch.tensor([2.0, 1.5, 0.0]), torch.tensor([5.0, -3.0]))     # out of the box: judged clipped
        assert not d.active and torch.equal(d.action, torch.tensor([1.0, -1.0]))


def test_off_grid_and_nan_states_get_the_fail_closed_action():
    _, _, backend, _ = _room_backend()
    filt = SafetyFilter(backend, backend.dynamics, level=0.1, dt=0.1, margin_error=0.04)
    states = torch.tensor([[9.0, 1.5, 0.0], [float("nan"), 1.5, 0.0], [2.0, 1.5, float("nan")]])
    d = filt(states, torch.tensor([[1.0, 1.0]] * 3))
    assert d.active.all() and torch.isneginf(d.value).all()
    assert torch.equal(d.action, filt.fallback().expand(3, 2))


def test_a_pending_constraint_is_respected_before_its_value_arrives():
    """expect(g_new): V = min(V_old, g_new) inside the new box; a removal keeps the old constraint until the
    removal's value is published; publishing the expected margin clears it."""
    cfg, spec, backend, walls = _room_backend()
    old = backend.result
    filt = SafetyFilter(backend, backend.dynamics, level=0.1, dt=0.1, margin_error=0.04)
    inside = torch.tensor([2.0, 1.5, 0.0])
    before = filt(torch.tensor([1.5, 1.5, 0.0]), torch.tensor([1.0, 0.0]))
    assert not before.active
    box = Box("new", (2.0, 1.5), (0.4, 0.4), 0.1)
    new_margin = signed_distance(rasterize(walls + [box], spec), backend.grid, robot_radius=0.18)
    backend.expect(new_margin)
    assert float(backend.value(inside)) < 0 and float(backend.margin(inside)) < 0
    after = filt(torch.tensor([1.5, 1.5, 0.0]), torch.tensor([1.0, 0.0]))   # heading straight at it
    assert after.active
    backend.update(new_margin)
    assert backend._expected is None and float(backend.value(inside)) < 0
    # a removal: until its value is published the removed box is still avoided
    backend.expect(old.margin[..., 0])
    assert float(backend.value(inside)) < 0
    backend.update(old.margin[..., 0])
    assert float(backend.value(inside)) > 0.1 and backend._expected is None
