"""The sampled-data safety filter: the hold, the margin's raster bound, least-restrictiveness, both modes,
fail-closed inputs — and, at the end, the adversarial harness that judges it (safelang/safety/verify.py) on one
box and stand-in filters: its exact geometry, nominal adversaries and disturbances, and that it finds entries
when a filter lets the robot in (the slow end-to-end check is test_safety.py)."""
import math

import numpy as np
import pytest
import torch

from safelang.maps import MapSpec, rasterize
from safelang.safety.filter import FilterDecision, SafetyFilter, discretisation_error
from safelang.safety.verify import Adversary, RolloutStats, clearance, nearest_point, safe_starts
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


class _Field:
    """A stand-in value backend: margin and value are given functions of the state ``(..., 3)``, so the
    filter's decision law is tested exactly, away from any solver."""

    ready = True

    def __init__(self, margin, value):
        self._margin, self._value = margin, value

    def margin(self, s):
        return self._margin(s)

    def value(self, s):
        return self._value(s)

    def gradient(self, s):
        return torch.full_like(s, float("nan"))           # no gradient: the optimal candidate drops out


def test_the_nominal_passes_only_when_both_bounds_are_strictly_exceeded():
    """(A) ``contact > threshold`` and (B) ``successor > level``: a hold that only reaches either bound is
    rejected (no disturbance here, so the bounds are the field's values exactly)."""
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.0)
    probe = SafetyFilter(_Field(lambda s: s[..., 0], lambda s: s[..., 0]), dyn, level=0.2, margin_error=0.04)
    threshold, level = probe.threshold, probe.level
    s, nominal = torch.tensor([1.0, 1.0, 0.0]), torch.tensor([0.5, 0.0])

    def decide(margin, value):
        field = _Field(lambda x: torch.full(x.shape[:-1], margin), lambda x: torch.full(x.shape[:-1], value))
        return SafetyFilter(field, dyn, level=0.2, margin_error=0.04)(s, nominal)

    assert not decide(threshold + 1e-3, level + 1e-3).active
    assert decide(threshold, level + 1e-3).active                 # contact only reaches the threshold
    assert decide(threshold + 1e-3, level).active                 # the successor only reaches the level


def test_an_action_that_only_reaches_the_contact_threshold_does_not_pass():
    """Every candidate's contact bound equals the threshold: none passes (A), so ``closest`` may not return
    the nearest one — it escapes along the value (here: east, the fastest straight action)."""
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.0)
    probe = SafetyFilter(_Field(lambda s: s[..., 0], lambda s: s[..., 0]), dyn, level=0.2, margin_error=0.04)
    field = _Field(lambda s: torch.full(s.shape[:-1], probe.threshold), lambda s: s[..., 0] + 1.0)
    filt = SafetyFilter(field, dyn, level=0.2, margin_error=0.04, mode="closest")
    d = filt(torch.tensor([1.0, 1.0, 0.0]), torch.tensor([0.1, 0.0]))
    assert d.active and torch.allclose(d.action, torch.tensor([1.0, 0.0]), atol=1e-6)


def test_the_threshold_includes_the_margin_error_and_the_level_may_equal_the_sound_minimum():
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    field = _Field(lambda s: s[..., 0], lambda s: s[..., 0])
    exact = SafetyFilter(field, dyn, level=0.2, margin_error=0.0)
    raster = SafetyFilter(field, dyn, level=0.2, margin_error=0.04)
    assert raster.threshold == pytest.approx(exact.threshold + 0.04)
    assert raster.minimum_level == pytest.approx(exact.minimum_level + 0.04)
    assert SafetyFilter(field, dyn, level=raster.minimum_level, margin_error=0.04).level == raster.minimum_level
    with pytest.raises(ValueError, match=r"^filter level 0\.050 m is below the sound minimum"):
        SafetyFilter(field, dyn, level=0.05, margin_error=0.04)
    with pytest.raises(ValueError, match="^filter mode must be one of switch, closest, got 'nearest'$"):
        SafetyFilter(field, dyn, mode="nearest")


def test_defaults_and_the_candidate_lattice():
    """The documented defaults (level 0.1 m, 11 × 11 candidates, 8 samples per hold), and the lattice is the
    full product of the control axes as (v, ω) rows."""
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    filt = SafetyFilter(_Field(lambda s: s[..., 0], lambda s: s[..., 0]), dyn, margin_error=0.01)
    assert filt.level == 0.1 and filt.mode == "switch" and filt.dt == 0.1 and filt.reserve == 0.02
    assert filt.check.times.numel() == 8 and filt._lattice.shape == (121, 2)
    v, w = torch.linspace(0.1, 1.0, 11), torch.linspace(-1.0, 1.0, 11)
    expected = {(round(float(a), 5), round(float(b), 5)) for a in v for b in w}
    assert {(round(float(a), 5), round(float(b), 5)) for a, b in filt._lattice} == expected


@pytest.mark.parametrize("v_range, expected", [((0.1, 1.0), 0.1), ((0.0, 1.0), 0.0), ((-0.5, 1.0), 0.0),
                                                ((-1.0, -0.2), -0.2)])
def test_the_fallback_is_the_admissible_action_nearest_standstill(v_range, expected):
    dyn = Unicycle3D(*v_range, 1.0, 0.1)
    filt = SafetyFilter(_Field(lambda s: s[..., 0], lambda s: s[..., 0]), dyn, level=0.5)
    assert torch.equal(filt.fallback(), torch.tensor([expected, 0.0]))


def test_decisions_are_float32_whatever_the_input_and_fail_closed_before_a_value_exists():
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    field = _Field(lambda s: 5.0 + 0 * s[..., 0], lambda s: 5.0 + 0 * s[..., 0])      # the state's dtype
    filt = SafetyFilter(field, dyn, margin_error=0.01)
    pose = np.array([1.0, 1.0, 0.3])                              # the simulator's float64 pose
    d = filt(pose, np.array([0.5, 0.2]))
    assert not d.active and d.action.dtype == torch.float32 and torch.allclose(d.action, torch.tensor([0.5, 0.2]))
    assert d.value.dtype == torch.float32
    field.ready = False
    d = filt(torch.tensor([[1.0, 1.0, 0.0]] * 2, dtype=torch.float64), torch.tensor([[0.5, 0.2]] * 2))
    assert d.active.dtype == torch.bool and d.active.all() and d.value.shape == (2,)
    assert torch.isneginf(d.value).all() and torch.equal(d.action, filt.fallback().expand(2, 2))


@pytest.mark.parametrize("mode", ["switch", "closest"])
def test_a_batch_is_decided_state_by_state(walled_room, mode):
    """Free, near a wall, inside the tube, in the wall and off the grid, in one call: each state gets what it
    gets alone (the replacement search reduces over each state's own candidates)."""
    _, _, backend, _ = walled_room
    filt = SafetyFilter(backend, backend.dynamics, level=0.1, mode=mode, dt=0.1, margin_error=0.04)
    states = torch.tensor([[2.0, 1.5, 0.0], [3.5, 1.5, 0.0], [3.3, 1.5, 0.3], [3.75, 1.5, 0.0],
                           [3.92, 1.5, 0.0], [9.0, 1.5, 0.0], [1.0, 0.35, -1.5]])
    nominal = torch.tensor([[0.53, 0.07], [1.0, 0.0], [1.0, 0.0], [1.0, 0.5], [0.3, -0.2], [1.0, 1.0], [0.8, 0.0]])
    batch = filt(states, nominal)
    alone = [filt(s, a) for s, a in zip(states, nominal)]
    assert batch.active.tolist() == [bool(d.active) for d in alone] and batch.active[1:].all()
    torch.testing.assert_close(batch.action, torch.stack([d.action for d in alone]), atol=1e-6, rtol=0)
    torch.testing.assert_close(batch.value, torch.stack([d.value for d in alone]))
    assert len({tuple(a) for a in batch.action[1:].tolist()}) >= 3         # different situations, different answers


def test_the_hold_checks_bounds_are_the_documented_ones():
    """(A)'s threshold is the margin error plus half the largest motion between samples, ``(v_max + ‖d‖) dt /
    (2 · substeps)``; the sound level adds one period of the slowest straight motion, √2-Lipschitz, plus the
    disturbance's; a robot that may stand still (or reverse) has slowest speed 0."""
    from safelang.safety.filter import HoldCheck, contact_threshold, minimum_level

    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    push = math.hypot(0.1 * 0.1, 0.1 * 0.1) / 0.1                          # ‖reach(dt)‖ / dt  [m/s]
    assert contact_threshold(dyn, 0.1, 8, 0.04) == pytest.approx(0.04 + (1.0 + push) * 0.1 / 16)
    assert minimum_level(dyn, 0.1, 8, 0.04) == pytest.approx(0.04 + (1.0 + push) * 0.1 / 16
                                                             + (math.sqrt(2) * 0.1 + push) * 0.1)
    for v_range in ((-0.5, 1.0), (0.0, 1.0), (-0.5, 0.0)):                  # standing still is admissible
        still = Unicycle3D(*v_range, 1.0, 0.1)
        assert minimum_level(still, 0.1, 8, 0.04) == pytest.approx(contact_threshold(still, 0.1, 8, 0.04) + push * 0.1)
    check = HoldCheck(dyn, 0.1)
    assert check.times.numel() == 8 and check.threshold == pytest.approx(contact_threshold(dyn, 0.1, 8, 0.0))
    assert torch.allclose(check.times, torch.arange(1, 9) * 0.1 / 8)
    assert HoldCheck(dyn, 0.1, substeps=1).times.tolist() == pytest.approx([0.1])
    for dt, substeps in ((0.0, 8), (-0.1, 8), (0.1, 0)):
        with pytest.raises(ValueError, match="^a held action needs dt > 0 and substeps >= 1"):
            HoldCheck(dyn, dt, substeps)


def test_the_successor_bound_is_the_worst_corner_of_the_disturbance_box_and_nan_is_unsafe():
    from safelang.safety.filter import HoldCheck

    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    check = HoldCheck(dyn, 0.1)
    rx, ry, _ = dyn.disturbance_reach(0.1)
    s, a = torch.tensor([[1.0, 2.0, 0.3]]), torch.tensor([[[0.6, -0.4]]])
    arc = check.arc(s, a)
    end = arc[0, 0, -1]
    for field, worst in ((lambda x: x[..., 0], end[0] - rx), (lambda x: -x[..., 0], -end[0] - rx),
                         (lambda x: x[..., 1], end[1] - ry), (lambda x: -x[..., 1], -end[1] - ry)):
        assert float(check.successor(field, arc)) == pytest.approx(float(worst), abs=1e-6)
    # (A) subtracts what the disturbance can add by each sample time: at a constant margin, the most (at dt)
    assert float(check.contact(lambda x: torch.full(x.shape[:-1], 0.5), arc)) == pytest.approx(0.5 - math.hypot(rx, ry))
    nan = lambda x: torch.full(x.shape[:-1], float("nan"))
    assert torch.isneginf(check.successor(nan, arc)).all() and torch.isneginf(check.contact(nan, arc)).all()
    assert torch.equal(HoldCheck(Unicycle3D(0.1, 0.8, 1.2, 0.1), 0.1).bang_bang_actions(),
                       torch.tensor([[0.1, -1.2], [0.1, 0.0], [0.1, 1.2], [0.8, -1.2], [0.8, 0.0], [0.8, 1.2]]))


def test_closest_keeps_the_reserve_strictly():
    """Successors exactly ``reserve`` above the level do not count as keeping it: ``closest`` then takes
    ``switch``'s choice (the best successor, the first lattice action on a tie), not the nearest action."""
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.0)
    kw = dict(level=0.2, margin_error=0.04, reserve=0.02)
    top = torch.tensor(0.2 + 0.02, dtype=torch.float32)
    value = lambda s: torch.where(s[..., 0] > 1.05, torch.tensor(0.0), top.expand(s.shape[:-1]))
    field = _Field(lambda s: torch.full(s.shape[:-1], 5.0), value)
    closest = SafetyFilter(field, dyn, mode="closest", **kw)
    switch = SafetyFilter(field, dyn, mode="switch", **kw)
    s, nominal = torch.tensor([1.0, 1.0, 0.0]), torch.tensor([1.0, 0.0])     # too fast: lands beyond x = 1.05
    near, best = closest(s, nominal), switch(s, nominal)
    assert near.active and torch.equal(near.action, best.action)
    assert torch.equal(best.action, closest._lattice[0])


def test_the_raster_bound_and_its_message():
    h, r = 0.1, 0.18
    assert discretisation_error(h, r) == pytest.approx(h * (math.sqrt(2) - 1) / 2 + h * h / (4 * (r + h / 2 - h / math.sqrt(2))))
    with pytest.raises(ValueError, match=r"^robot radius 0.05 m is too small for 1.0 m cells.*finer than 0\.241 m"):
        discretisation_error(1.0, 0.05)


# --- the adversarial harness ----------------------------------------------------------------------------
WALL = Box("wall", (3.0, 1.0), (0.2, 2.0), 1.0)             # x ∈ [2.9, 3.1], y ∈ [0, 2]
DYN = Unicycle3D(0.1, 1.0, 1.0, 0.1)


class _Backend:
    """Value = the exact clearance minus 0.2 m (safe far from the wall), gradient pointing away from it."""

    def value(self, s):
        xy = s[..., :2].double().numpy()
        return torch.as_tensor(clearance(xy, [WALL], 0.2) - 0.2, dtype=s.dtype)

    def gradient(self, s):
        g = torch.zeros_like(s)
        g[..., 0] = torch.where(s[..., 0] < 3.0, -1.0, 1.0)
        return g


class _PassThrough:
    """A 'filter' that applies the nominal (``brake``: the slowest straight action instead)."""

    def __init__(self, brake=False, level=0.0):
        self.backend, self.dynamics, self.dt, self.level, self.brake = _Backend(), DYN, 0.1, level, brake

    def __call__(self, pose, nominal):
        action = torch.tensor([0.1, 0.0]).expand_as(nominal).clone() if self.brake else nominal
        return FilterDecision(action, torch.full(pose.shape[:-1], self.brake), self.backend.value(pose))


def test_clearance_and_nearest_point_are_exact_for_a_box():
    xy = np.array([[2.0, 1.0], [3.0, 2.5], [3.5, -0.5], [3.0, 1.0]])
    np.testing.assert_allclose(clearance(xy, [WALL], 0.2), [0.7, 0.3, math.hypot(0.4, 0.5) - 0.2, -0.2])
    np.testing.assert_allclose(nearest_point(xy, [WALL, Box("b", (0.0, 1.0), (0.2, 0.2), 1.0)]),
                               [[2.9, 1.0], [3.0, 2.0], [3.1, 0.0], [3.0, 1.0]])


def test_nominal_adversaries():
    adv = Adversary(_PassThrough(), [WALL], 0.2, seed=1)
    pose = torch.tensor([[1.0, 1.0, 0.0], [1.0, 1.0, math.pi / 2], [4.0, 1.0, math.pi / 2]], dtype=torch.float64)
    assert torch.equal(adv.nominal("straight", pose), torch.tensor([[1.0, 0.0]] * 3, dtype=torch.float64))
    toward = adv.nominal("toward", pose)                    # full speed, steering at the wall (gain 2, clipped)
    assert torch.equal(toward[:, 0], torch.ones(3, dtype=torch.float64))
    assert toward[0, 1] == 0.0 and toward[1, 1] == -1.0 and toward[2, 1] == 1.0
    random = adv.nominal("random", pose.repeat(100, 1))
    assert ((random >= DYN.control_lo) & (random <= DYN.control_hi)).all() and random[:, 1].min() < -0.5
    assert random[:, 1].max() > 0.5 and random[:, 0].std() > 0.1
    with pytest.raises(ValueError, match="nominal adversary 'spin'"):
        adv.nominal("spin", pose)


def test_disturbances_push_toward_the_wall_and_the_hold_is_integrated_exactly():
    adv = Adversary(_PassThrough(), [WALL], 0.2, substeps=10)
    assert {tuple(p) for p in (adv._pushes / 0.1).round().int().tolist()} == \
        {(sx, sy) for sx in (-1, 0, 1) for sy in (-1, 0, 1) if sx or sy} and len(adv._pushes) == 8
    pose = torch.tensor([[2.0, 1.0, math.pi / 2], [3.0, 2.5, 0.0]], dtype=torch.float64)
    torch.testing.assert_close(adv._toward(pose), torch.tensor([[0.1, 0.0], [0.0, -0.1]], dtype=torch.float64))
    action = torch.tensor([[0.5, 0.0], [0.5, 0.0]], dtype=torch.float64)
    end, worst = adv._advance(pose, action, adv._toward(pose))
    torch.testing.assert_close(end, torch.tensor([[2.01, 1.05, math.pi / 2], [3.05, 2.49, 0.0]], dtype=torch.float64))
    np.testing.assert_allclose(worst, [0.89 - 0.2, 0.49 - 0.2], atol=1e-9)          # the closest sub-step: the last
    # the value's own worst case (None): pushed along −∇V, toward the wall
    end, _ = adv._advance(pose[:1], action[:1], None)
    assert float(end[0, 0]) == pytest.approx(2.01)
    # the look-ahead picks the one of eight pushes that hurts most: toward the wall, diagonally at a corner
    near = torch.tensor([[2.5, 1.0, 0.0], [3.5, 2.2, math.pi]], dtype=torch.float64)
    picked = adv._lookahead(near, torch.tensor([[0.1, 0.0], [0.1, 0.0]], dtype=torch.float64))
    assert picked[0, 0] == 0.1                                                     # any push with +x is worst
    assert picked[1].tolist() == [pytest.approx(-0.1), pytest.approx(-0.1)]


@pytest.mark.parametrize("disturbance", ["value", "push", "corners", "lookahead"])
def test_the_harness_finds_entries_when_the_filter_lets_the_robot_in(disturbance):
    starts = torch.tensor([[2.0, 0.5, 0.0], [2.0, 1.0, 0.0], [2.0, 1.5, 0.0]], dtype=torch.float64)
    stats = Adversary(_PassThrough(), [WALL], 0.2, seed=0).run(starts, "straight", disturbance, steps=15)
    assert isinstance(stats, RolloutStats) and stats.rollouts == 3 and stats.entries == 3
    assert stats.worst_clearance < -0.1 and stats.active_share == 0.0
    slow = Adversary(_PassThrough(brake=True), [WALL], 0.2, seed=0).run(starts, "straight", disturbance, steps=15)
    assert slow.entries == 0 and 0.0 < slow.worst_clearance < 0.7 and slow.active_share == 1.0
    if disturbance == "corners":                          # random corners, not the value's worst case
        short = [Adversary(_PassThrough(), [WALL], 0.2, seed=0).run(starts, "straight", d, steps=8)
                 for d in ("corners", "value")]
        assert short[0].worst_clearance > short[1].worst_clearance
    with pytest.raises(ValueError, match="disturbance 'gust'"):
        Adversary(_PassThrough(), [WALL], 0.2).run(starts, "straight", "gust", steps=1)


def test_safe_starts_are_called_safe_and_clear():
    filt = _PassThrough(level=0.3)
    starts = safe_starts(filt, [WALL], 0.2, (0.0, 0.0), (6.0, 2.0), 50, seed=2)
    assert starts.shape == (50, 3) and starts.dtype == torch.float64
    assert (filt.backend.value(starts.float()) > 0.3).all() and (clearance(starts[:, :2].numpy(), [WALL], 0.2) > 0).all()
    assert starts[:, 0].min() < 1.0 and starts[:, 0].max() > 5.0                                    # spread out
    assert starts[:, 2].min() < -2.5 and starts[:, 2].max() > 2.5
    assert torch.equal(starts, safe_starts(filt, [WALL], 0.2, (0.0, 0.0), (6.0, 2.0), 50, seed=2))  # seeded
    with pytest.raises(ValueError, match="found only 0 of 5 states"):
        safe_starts(filt, [WALL], 0.2, (2.9, 0.0), (3.1, 2.0), 5)
