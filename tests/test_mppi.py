"""MPPI: reaching goals, going around walls, bounds, batching and determinism."""

import math

import numpy as np
import pytest
import torch

from solvers.costs import (ControlEffort, CostSum, GoalDistance, MapCollision, PlanContext, TerminalGoal,
                           bilinear_lookup, build_cost, cost_map)
from solvers.dynamics import Unicycle3D
from solvers.mppi import MPPI, savgol_coefficients

DYN = Unicycle3D(0.0, 1.0, 1.0, 0.0)
RES, ORIGIN = 0.1, (0.0, 0.0)


def drive(planner, state, steps, dt=0.1):
    """Closed loop on the planner's own (Euler) model; returns states (steps+1, 3) and actions (steps, 2)."""
    states, actions = [torch.as_tensor(state, dtype=torch.float32)], []
    for _ in range(steps):
        a = planner.command(states[-1])
        actions.append(a)
        states.append(DYN.rollout(states[-1], a[None], dt)[-1])
    return torch.stack(states), torch.stack(actions)


def wall_map():
    """8 × 8 m at 0.1 m; a 3 m wall across x ∈ [3.5, 4.0], y ∈ [2.5, 5.5], right on the straight line."""
    occ = np.zeros((80, 80), np.float32)
    occ[35:40, 25:55] = 1.0
    return occ


def test_free_space_reaches_a_goal_5m_away():
    goal = (6.0, 4.0)
    planner = MPPI(DYN, CostSum([GoalDistance(goal)]), num_samples=512, horizon=20, noise_sigma=(0.5, 1.0),
                   seed=0)
    states, actions = drive(planner, (1.0, 4.0, 0.0), 90)
    distance = (states[:, :2] - torch.tensor(goal)).norm(dim=-1)
    assert float(distance.min()) < 0.2            # reached (a closed loop stops at its goal tolerance)
    assert int(distance.argmin()) < 80            # at a good fraction of v_max
    assert ((actions >= planner.u_min) & (actions <= planner.u_max)).all()


def test_goes_around_a_wall_without_entering_it():
    occ = wall_map()
    goal = (6.0, 4.0)
    cost = build_cost({"goal": {"weight": 1.0}, "collision": {"weight": 1e4}},
                      goal=goal, occupancy=occ, origin=ORIGIN, resolution=RES)
    planner = MPPI(DYN, cost, num_samples=1024, horizon=30, noise_sigma=(0.5, 1.0), seed=1)
    states, actions = drive(planner, (2.0, 4.0, 0.0), 200)
    occupied = bilinear_lookup(torch.as_tensor(occ), ORIGIN, RES, states[:, :2])
    assert float(occupied.max()) < 0.5, "entered the obstacle"
    assert float((states[:, :2] - torch.tensor(goal)).norm(dim=-1).min()) < 0.3, "did not get around"
    assert ((actions >= planner.u_min) & (actions <= planner.u_max)).all()


def test_goal_and_map_come_with_each_call_and_nothing_is_mutated():
    """One planner, its terms without goal or map: the context of each call decides where it drives and
    what it avoids; the same context gives the same command as terms built with that goal and map."""
    occ = wall_map()
    cost = build_cost({"goal": {"weight": 1.0}, "collision": {"weight": 1e4}})
    make = lambda c: MPPI(DYN, c, num_samples=512, horizon=20, noise_sigma=(0.5, 1.0), seed=3)
    planner = make(cost)
    s = torch.tensor([4.0, 4.0, 0.0])
    free = cost_map(np.zeros_like(occ))
    first = {g: make(cost).command(s, PlanContext(goal=g, occupancy=free, origin=ORIGIN, resolution=RES))
             for g in ((7.0, 4.0), (1.0, 4.0), (4.0, 7.0), (4.0, 1.0))}
    assert first[(7.0, 4.0)][0] > 2 * first[(1.0, 4.0)][0]          # ahead: fast; behind: slow, turning first
    assert first[(4.0, 7.0)][1] > 0.05 > -0.05 > first[(4.0, 1.0)][1]   # left goal turns left, right goal right
    walled = PlanContext(goal=(6.0, 4.0), occupancy=cost_map(occ), origin=ORIGIN, resolution=RES)
    fixed = build_cost({"goal": {"weight": 1.0}, "collision": {"weight": 1e4}}, goal=(6.0, 4.0), occupancy=occ,
                       origin=ORIGIN, resolution=RES)
    start = torch.tensor([2.0, 4.0, 0.0])
    assert torch.equal(planner.command(start, walled), make(fixed).command(start))
    assert all(getattr(t, "goal", None) is None and getattr(t, "occupancy", None) is None for t in cost.terms)
    with pytest.raises(ValueError, match="PlanContext"):
        make(cost).command(start)                                   # no goal anywhere: a clear error


def test_batched_call_equals_single_robot_calls_with_the_same_seeds():
    goal = torch.tensor([[5.0, 5.0], [1.0, 6.0], [6.0, 1.0]])
    starts = torch.tensor([[1.0, 1.0, 0.0], [2.0, 2.0, 1.0], [4.0, 4.0, -2.0]])
    batched = MPPI(DYN, GoalDistance(goal), num_samples=256, horizon=15, seed=10)
    singles = [MPPI(DYN, GoalDistance(goal[b]), num_samples=256, horizon=15, seed=10 + b) for b in range(3)]
    for _ in range(3):
        a = batched.command(starts)
        for b in range(3):
            torch.testing.assert_close(a[b], singles[b].command(starts[b]), atol=1e-6, rtol=1e-5)
        starts = DYN.rollout(starts, a[:, None], 0.1)[:, -1]


def test_same_seed_gives_identical_actions_and_reset_restarts():
    make = lambda: MPPI(DYN, GoalDistance((3.0, 3.0)), num_samples=128, horizon=10, seed=5)
    p1, p2 = make(), make()
    s = torch.tensor([0.5, 0.5, 0.3])
    first = [p1.command(s) for _ in range(4)]
    assert all(torch.equal(a, p2.command(s)) for a in first)
    p1.reset()
    assert torch.equal(p1.command(s), first[0])
    assert not torch.equal(make().command(s), MPPI(DYN, GoalDistance((3.0, 3.0)), num_samples=128, horizon=10,
                                                  seed=6).command(s))


def test_any_callable_cost_and_clamped_controls_reach_it():
    seen = {}

    def cost(states, actions):
        seen["shape"] = states.shape, actions.shape
        v, w = actions[..., 0], actions[..., 1]
        seen["bounded"] = bool(((v >= 0) & (v <= 1) & (w.abs() <= 1)).all())
        return -states[..., -1, 0]                    # go as far +x as possible

    planner = MPPI(DYN, cost, num_samples=256, horizon=8, noise_sigma=(2.0, 2.0), temperature=0.05)
    for _ in range(10):                               # the nominal sequence moves towards full speed
        a = planner.command(torch.zeros(2, 3))
        assert seen["shape"] == ((2, 256, 9, 3), (2, 256, 8, 2)) and seen["bounded"]
    assert a.shape == (2, 2) and (a[:, 0] > 0.6).all()


def test_smoothing_and_cost_terms():
    c = savgol_coefficients(5, 2)
    assert c.sum() == pytest.approx(1.0)
    assert np.allclose(c @ np.arange(5.0) ** 2, 4.0)       # exact on quadratics: the value at the centre
    planner = MPPI(DYN, GoalDistance((3.0, 0.0)), num_samples=64, horizon=12, smoothing=5)
    assert planner.command(torch.zeros(3)).shape == (2,)
    with pytest.raises(ValueError, match="odd window"):
        MPPI(DYN, GoalDistance((3.0, 0.0)), smoothing=4)
    s = torch.zeros(1, 2, 4, 3)
    s[..., 0] = torch.arange(4.0)
    a = torch.ones(1, 2, 3, 2)
    assert torch.allclose(GoalDistance((3.0, 0.0))(s, a), torch.tensor([[3.0, 3.0]]))
    assert torch.allclose(TerminalGoal((3.0, 0.0))(s, a), torch.zeros(1, 2))
    assert torch.allclose(ControlEffort((0.5, 1.0))(s, a), torch.full((1, 2), 4.5))
    occ = torch.zeros(4, 4)
    occ[1, 2] = 1.0
    hit = bilinear_lookup(occ, (0.0, 0.0), 1.0, torch.tensor([[1.5, 2.5], [1.0, 2.5], [9.0, 0.0]]))
    assert hit.tolist() == [1.0, 0.5, 1.0]                       # centre, half way to a free cell, off-map
    with pytest.raises(ValueError, match="unknown cost term"):
        build_cost({"speed": {}})
    assert isinstance(MapCollision(occ.numpy(), (0, 0), 1.0)(s, a), torch.Tensor)


def test_nan_costs_lose_and_never_reach_the_action():
    """Samples whose cost is NaN get zero weight: a cost that is NaN for every fast rollout yields a slow,
    finite action."""
    goal = GoalDistance((6.0, 0.0))
    nan_when_fast = lambda s, a: torch.where((a[..., 0] > 0.5).any(-1), torch.nan, goal(s, a))
    planner = MPPI(DYN, nan_when_fast, num_samples=512, horizon=10, noise_sigma=(0.5, 0.5), seed=4)
    for _ in range(5):
        a = planner.command(torch.zeros(3))
    assert torch.isfinite(a).all() and float(a[0]) <= 0.5 + 1e-6
    assert torch.isfinite(planner.last_costs).all()


def test_noise_mean_shifts_the_update_when_costs_do_not_discriminate():
    """With a constant cost the weights are uniform and the update is the mean of the (clipped) noise, so a
    noise mean of +0.4 rad/s on ω turns the robot left; zero mean does not."""
    flat = lambda s, a: torch.zeros(a.shape[:-2])
    shifted = MPPI(DYN, flat, num_samples=4096, horizon=5, noise_sigma=(0.2, 0.2), noise_mu=(0.0, 0.4),
                   control_cost=0.0, seed=2)
    centred = MPPI(DYN, flat, num_samples=4096, horizon=5, noise_sigma=(0.2, 0.2), control_cost=0.0, seed=2)
    assert abs(float(shifted.command(torch.zeros(3))[1]) - 0.4) < 0.03
    assert abs(float(centred.command(torch.zeros(3))[1])) < 0.03


def test_the_control_cost_tilts_the_update_toward_zero_by_gamma_over_lambda():
    """With a constant cost, MPPI's control cost ``γ Σ_t uᵀ Σ⁻¹ ε_t`` reweights Gaussian noise so that its
    weighted mean is ``−(γ/λ) u``: a nominal u = 0.5 becomes 0.5 (1 − γ/λ) (exponential tilting)."""
    flat = lambda s, a: torch.zeros(a.shape[:-2])
    for gamma in (0.0, 0.1):
        planner = MPPI(DYN, flat, num_samples=4096, horizon=5, noise_sigma=(0.2, 0.2), temperature=1.0,
                       control_cost=gamma, seed=3)
        planner.U = torch.full((1, 5, 2), 0.5)
        action = planner.command(torch.zeros(3))
        torch.testing.assert_close(action, torch.full((2,), 0.5 * (1 - gamma)), atol=0.015, rtol=0)


def test_compiled_mppi_plans_like_eager():
    cost = build_cost({"goal": {"weight": 1.0}, "collision": {"weight": 1e4}}, goal=(6.0, 4.0), occupancy=wall_map(),
                      origin=ORIGIN, resolution=RES)
    make = lambda compile: MPPI(DYN, cost, num_samples=256, horizon=8, noise_sigma=(0.5, 1.0), seed=9, compile=compile)
    eager, compiled = make(False), make(True)
    s = torch.tensor([2.0, 4.0, 0.0])
    for _ in range(3):
        torch.testing.assert_close(compiled.command(s), eager.command(s), atol=1e-5, rtol=1e-4)


def reference_bilinear(grid: np.ndarray, origin, res: float, xy: np.ndarray, outside: float) -> np.ndarray:
    """Float64 bilinear interpolation between cell centres, ``outside`` beyond the map (and for NaN)."""
    padded = np.pad(grid.astype(np.float64), 1, constant_values=outside)
    out = np.full(len(xy), outside)
    for n, (x, y) in enumerate(xy.astype(np.float64)):
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        fx, fy = (x - origin[0]) / res + 0.5, (y - origin[1]) / res + 0.5    # padded index of the centres
        if not (0 <= fx < padded.shape[0] - 1 and 0 <= fy < padded.shape[1] - 1):
            continue
        i, j = int(fx), int(fy)
        tx, ty = fx - i, fy - j
        out[n] = ((1 - tx) * (1 - ty) * padded[i, j] + tx * (1 - ty) * padded[i + 1, j]
                  + (1 - tx) * ty * padded[i, j + 1] + tx * ty * padded[i + 1, j + 1])
    return out


def test_bilinear_lookup_matches_a_float64_reference_on_and_off_the_map_eager_and_compiled():
    rng = np.random.default_rng(0)
    grid = rng.uniform(0.0, 1.0, (7, 5)).astype(np.float32)
    origin, res = (-0.4, 1.2), 0.3
    xy = np.concatenate([rng.uniform(-1.5, 3.5, (400, 2)),                     # in, near and beyond every edge
                         [[np.nan, 1.5], [0.2, np.nan], [np.inf, 1.5], [0.2, -np.inf], [1e30, 1.5], [-1e30, -1e30]]])
    want = reference_bilinear(grid, origin, res, xy, outside=0.7)
    t = torch.as_tensor(xy, dtype=torch.float32)
    got = bilinear_lookup(torch.as_tensor(grid), origin, res, t, outside=0.7)
    np.testing.assert_allclose(got.numpy(), want, atol=2e-6)
    compiled = torch.compile(lambda p: bilinear_lookup(torch.as_tensor(grid), origin, res, p, outside=0.7))
    np.testing.assert_allclose(compiled(t).numpy(), want, atol=2e-6)
    channel_first = t.T.contiguous().T                                          # the rollout's layout
    assert torch.equal(bilinear_lookup(torch.as_tensor(grid), origin, res, channel_first, outside=0.7), got)


def test_the_closed_form_rollout_is_the_euler_loop_in_channel_first_memory():
    from solvers.dynamics import ControlAffineDynamics, wrap_angle

    g = torch.Generator().manual_seed(1)
    s0 = torch.randn(4, 6, 3, generator=g) * 3
    actions = torch.rand(4, 6, 11, 2, generator=g) * torch.tensor([1.0, 2.0]) - torch.tensor([0.0, 1.0])
    states = DYN.rollout(s0, actions, 0.1)
    loop = ControlAffineDynamics.rollout(DYN, s0, actions, 0.1)
    torch.testing.assert_close(states[..., :2], loop[..., :2], atol=2e-6, rtol=0)
    torch.testing.assert_close(states[..., 2], wrap_angle(loop[..., 2]), atol=2e-6, rtol=0)
    assert states.shape == (4, 6, 12, 3) and states[..., 2].abs().max() <= np.pi
    assert states.stride(-1) == 4 * 6 * 12                                   # component planes are contiguous


@pytest.mark.parametrize("sigma", [(0.5, 0.8), [[0.25, 0.12], [0.12, 0.64]]], ids=["diagonal", "correlated"])
def test_noise_has_the_configured_mean_and_covariance(sigma):
    planner = MPPI(DYN, GoalDistance((3.0, 0.0)), num_samples=4096, horizon=25, noise_sigma=sigma,
                   noise_mu=(0.3, -0.1), seed=5)
    noise = planner._sample(2)                                                 # (B, m, K, T)
    assert noise.shape == (2, 2, 4096, 25)
    flat = noise.permute(0, 2, 3, 1).reshape(-1, 2).double()
    cov = torch.as_tensor(sigma, dtype=torch.float64)
    cov = torch.diag(cov.square()) if cov.ndim == 1 else cov
    torch.testing.assert_close(flat.mean(0), torch.tensor([0.3, -0.1], dtype=torch.float64), atol=5e-3, rtol=0)
    torch.testing.assert_close(torch.cov(flat.T), cov, atol=3e-3, rtol=0.02)           # ≈ 6 standard errors
    assert not torch.equal(noise[0], noise[1])                                 # each robot its own stream


def test_the_value_term_prices_rollouts_below_the_filter_level_and_steers_headings():
    """``value``: Σ_t max(0, level − V(s_t)); zero without a value; with a value that is safe only for headings
    within 0.3 rad of east, MPPI driving north-east keeps its heading in that cone."""
    from solvers.costs import SafetyValue

    term = SafetyValue(weight=2.0)
    s = torch.zeros(1, 2, 4, 3)
    s[0, 1, 1:, 2] = 1.0                                               # the second rollout turns to 1 rad
    a = torch.zeros(1, 2, 3, 2)
    cone = lambda states: 0.3 - states[..., 2].abs()                   # V > 0 within ±0.3 rad of east
    ctx = PlanContext(value=cone, value_level=0.1)
    torch.testing.assert_close(term(s, a, ctx), torch.tensor([[0.0, 2.0 * 3 * 0.8]]))
    assert torch.equal(term(s, a, PlanContext()), torch.zeros(1, 2)) and torch.equal(term(s, a), torch.zeros(1, 2))
    nan = lambda states: torch.full(states.shape[:-1], float("nan"))
    assert torch.isinf(term(s, a, PlanContext(value=nan, value_level=0.1))).all()      # NaN is unsafe
    goal = (3.0, 3.0)
    for weight, within in ((1e4, True), (0.0, False)):
        planner = MPPI(DYN, CostSum([GoalDistance(goal), SafetyValue(weight)]), num_samples=512, horizon=15,
                       noise_sigma=(0.5, 1.0), seed=2)
        state, headings = torch.zeros(3), []
        for _ in range(30):
            act = planner.command(state, PlanContext(value=cone, value_level=0.1))
            state = DYN.rollout(state, act[None], 0.1)[-1]
            headings.append(float(state[2]))
        assert (max(abs(h) for h in headings) < 0.3 + 0.05) == within


def test_the_nearest_cell_lookup_is_the_containing_cell_and_fails_closed_off_the_map():
    """The look-up a grid user writes first (benchmarks/mppi.py's second cost form): each position gets its
    containing cell's value; beyond the map and at NaN, ``outside``; MapCollision(lookup=...) selects it."""
    from solvers.costs import MapCollision, nearest_lookup

    rng = np.random.default_rng(0)
    grid = torch.as_tensor(rng.random((7, 5)), dtype=torch.float32)
    xy = torch.as_tensor(rng.uniform(-0.2, 0.9, (500, 2)), dtype=torch.float32)
    got = nearest_lookup(grid, (0.1, -0.1), 0.1, xy, outside=3.0)
    for (x, y), v in zip(xy.tolist(), got.tolist()):
        i, j = math.floor((x - 0.1) / 0.1), math.floor((y + 0.1) / 0.1)
        want = float(grid[i, j]) if 0 <= i < 7 and 0 <= j < 5 else 3.0
        assert v == pytest.approx(want, abs=1e-6)
    assert float(nearest_lookup(grid, (0.0, 0.0), 0.1, torch.tensor([[float("nan"), 0.2]]))[0]) == 1.0
    states = torch.tensor([[[0.0, 0.0, 0.0], [0.15, 0.25, 0.0]]])
    cost = MapCollision(grid, (0.0, 0.0), 0.1, weight=1.0, lookup="nearest")(states, torch.zeros(1, 1, 2))
    assert float(cost[0]) == pytest.approx(float(grid[1, 2]))
    with pytest.raises(ValueError, match="lookup"):
        MapCollision(grid, lookup="cubic")
