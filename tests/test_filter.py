"""The sampled-data safety filter: the hold, the margin's raster bound, least-restrictiveness, both modes,
fail-closed inputs."""
import math

import numpy as np
import pytest
import torch

from safelang.maps import MapSpec, rasterize
from safelang.safety.filter import SafetyFilter, discretisation_error
from safelang.safety.verify import clearance
from safelang.sim.scenes import Box
from solvers.dynamics import Unicycle3D
from solvers.grid import signed_distance


def test_filter_fails_closed_without_a_value_function():
    from safelang.safety.backends import GridBackend
    from safelang.safety.filter import SafetyFilter
    from solvers.dynamics import Unicycle3D
    from solvers.grid import Grid

    dyn = Unicycle3D(0.0, 0.5, 1.0, 0.1)
    backend = GridBackend(dyn, Grid([0, 0, -math.pi], [1, 1, math.pi], (5, 5, 4)))
    decision = SafetyFilter(backend, dyn)(torch.tensor([0.5, 0.5, 0.0]), torch.tensor([0.5, 0.3]))
    assert decision.active and torch.equal(decision.action, torch.tensor([0.0, 0.0]))
    backend.update(torch.ones(5, 5))
    off_grid = SafetyFilter(backend, dyn)(torch.tensor([3.0, 0.5, 0.0]), torch.tensor([0.5, 0.3]))
    assert off_grid.active and torch.isneginf(off_grid.value)
    inside = SafetyFilter(backend, dyn, level=0.1)(torch.tensor([0.5, 0.5, 0.0]), torch.tensor([0.5, 0.3]))
    assert not inside.active and torch.equal(inside.action, torch.tensor([0.5, 0.3]))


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


def test_certified_nominal_actions_pass_unchanged_in_both_modes(walled_room):
    cfg, spec, backend, _ = walled_room
    for mode in ("switch", "closest"):
        filt = SafetyFilter(backend, backend.dynamics, level=0.1, mode=mode, dt=0.1, margin_error=0.04)
        nominal = torch.tensor([0.53, 0.07])
        d = filt(torch.tensor([2.0, 1.5, 0.0]), nominal)
        assert not d.active and torch.equal(d.action, nominal)
        d = filt(torch.tensor([3.5, 1.5, 0.0]), nominal)                # 0.3 m from the wall ahead
        assert d.active and not torch.equal(d.action, nominal)
        d = filt(torch.tensor([2.0, 1.5, 0.0]), torch.tensor([5.0, -3.0]))     # out of the box: judged clipped
        assert not d.active and torch.equal(d.action, torch.tensor([1.0, -1.0]))


def test_off_grid_and_nan_states_get_the_fail_closed_action(walled_room):
    _, _, backend, _ = walled_room
    filt = SafetyFilter(backend, backend.dynamics, level=0.1, dt=0.1, margin_error=0.04)
    states = torch.tensor([[9.0, 1.5, 0.0], [float("nan"), 1.5, 0.0], [2.0, 1.5, float("nan")]])
    d = filt(states, torch.tensor([[1.0, 1.0]] * 3))
    assert d.active.all() and torch.isneginf(d.value).all()
    assert torch.equal(d.action, filt.fallback().expand(3, 2))


def test_closest_mode_takes_the_certified_action_nearest_the_nominal(walled_room):
    """A rejected nominal: ``closest`` returns, of the lattice actions that pass the contact test and keep
    the successor ``reserve`` above the level, the one nearest the nominal; ``switch`` the best successor."""
    _, _, backend, _ = walled_room
    kw = dict(level=0.1, dt=0.1, margin_error=0.04, candidates=11)
    closest = SafetyFilter(backend, backend.dynamics, mode="closest", **kw)
    switch = SafetyFilter(backend, backend.dynamics, mode="switch", **kw)
    s, nominal = torch.tensor([3.3, 1.5, 0.3]), torch.tensor([1.0, 0.0])           # fast, 0.4 m from the east wall
    near, best = closest(s, nominal), switch(s, nominal)
    assert near.active and best.active and not torch.equal(near.action, best.action)
    contact, successor = closest.certify(s[None], closest._lattice[None])
    ok = (contact[0] > closest.threshold) & (successor[0] > closest.level + closest.reserve)
    assert ok.any() and not ok.all()
    span = backend.dynamics.control_hi - backend.dynamics.control_lo
    gap = lambda a: (((a - nominal) / span) ** 2).sum(-1)          # the filter's distance, per unit of range
    assert float(gap(near.action)) <= float(gap(closest._lattice)[ok].min()) + 1e-6
    assert float(gap(best.action)) > float(gap(near.action))
    # the replacement is itself certified: contact-free and above the level at its successor
    contact, successor = closest.certify(s[None], near.action[None, None])
    assert float(contact) > closest.threshold and float(successor) > closest.level
