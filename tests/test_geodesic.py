"""The planner's cost-to-go: path lengths around obstacles, unreachable goals, and an MPPI that leaves a dead
end the Euclidean cost keeps it in."""
import math

import numpy as np
import pytest
import torch

from solvers.costs import CostSum, GoalCostToGo, GoalDistance, MapCollision, PlanContext, cost_map
from solvers.dynamics import Unicycle3D
from solvers.geodesic import cost_to_go, reachable
from solvers.mppi import MPPI

RES = 0.1


def _trap() -> np.ndarray:
    """An 8 × 6 m room (0.1 m cells) with a U-shaped trap open towards the start, the goal behind it."""
    occ = np.zeros((80, 60), bool)
    occ[:, :2] = occ[:, -2:] = occ[:2] = occ[-2:] = True
    occ[45:48, 15:45] = True          # the trap's back wall, between start and goal
    occ[30:48, 15:18] = True          # its sides, open towards -x
    occ[30:48, 42:45] = True
    return occ


def test_path_lengths_go_around_walls_and_are_infinite_where_nothing_reaches():
    occ = _trap()
    goal = (7.0, 3.0)
    d = cost_to_go(occ, goal, (0.0, 0.0), RES)
    assert d[70, 30] == 0.0 and np.isinf(d[occ]).all()
    xs, ys = (np.arange(80) + 0.5) * RES, (np.arange(60) + 0.5) * RES
    euclid = np.hypot(xs[:, None] - 7.05, ys[None, :] - 3.05)
    free = np.isfinite(d)
    assert (d[free] >= euclid[free] - 1e-4).all()                     # never shorter than the straight line
    assert (d[free] <= 1.09 * euclid[free] + 2 * RES)[euclid[free] < 0.8].all()   # chamfer: ≤ 8 % longer
    inside = d[40, 30]                                                 # in the trap, the goal 3 m straight ahead
    assert inside > euclid[40, 30] + 2.0                               # must leave the trap and go round
    for i, j in [(10, 30), (40, 30), (60, 5)]:                        # it falls along a free path
        nbrs = [d[i + a, j + b] for a in (-1, 0, 1) for b in (-1, 0, 1) if (a, b) != (0, 0)]
        assert min(nbrs) < d[i, j]
    closed = occ.copy()
    closed[60:63, 20:41] = closed[60:78, 20:23] = closed[60:78, 38:41] = closed[75:78, 20:41] = True   # a box round the goal
    d_closed = cost_to_go(closed, goal, (0.0, 0.0), RES)
    assert not reachable(d_closed, (1.0, 3.0), (0.0, 0.0), RES, search=0.2)
    assert reachable(d_closed, (7.0, 3.1), (0.0, 0.0), RES) and reachable(d, (1.0, 3.0), (0.0, 0.0), RES)


def _drive(cost, context, steps=160):
    dyn = Unicycle3D(0.0, 1.0, 1.5, 0.0)
    planner = MPPI(dyn, cost, num_samples=512, horizon=30, dt=0.1, noise_sigma=(0.5, 1.0), seed=0)
    s = torch.tensor([3.6, 3.0, 0.0])
    for _ in range(steps):
        a = planner.command(s, context)
        s = dyn.hold(s, a, torch.tensor([0.1]))[0]
        if math.hypot(s[0] - 7.0, s[1] - 3.0) < 0.3:
            return True, s
    return False, s


def test_mppi_with_the_cost_to_go_leaves_a_dead_end_the_euclidean_cost_keeps_it_in():
    occ = _trap()
    occ_map = cost_map(occ)
    context = PlanContext(goal=(7.0, 3.0), occupancy=occ_map, cost_to_go=torch.from_numpy(cost_to_go(occ, (7.0, 3.0),
                          (0.0, 0.0), RES)), resolution=RES)
    collision = MapCollision(weight=1e4)
    reached, _ = _drive(CostSum([GoalCostToGo(weight=1.0), collision]), context)
    assert reached
    stuck, s = _drive(CostSum([GoalDistance(weight=1.0), collision]), context)
    assert not stuck and 3.0 < float(s[0]) < 4.8 and 1.8 < float(s[1]) < 4.2     # still in the trap
    euclidean = GoalCostToGo(weight=1.0)                               # no map in the context: Euclidean
    states = torch.rand(4, 31, 3) * 5
    assert torch.allclose(euclidean(states, None, PlanContext(goal=(7.0, 3.0))),
                          GoalDistance(weight=1.0)(states, None, PlanContext(goal=(7.0, 3.0))))


def test_value_blocked_cells_are_those_safe_in_fewer_than_half_the_headings():
    from safelang.experiments import value_blocked

    values = torch.full((3, 2, 8), 1.0)
    values[0, 0, :6] = 0.05            # 2 of 8 headings above the level: blocked
    values[1, 0, :4] = 0.05            # exactly half: a corridor one may drive along, kept
    values[2, 1, :] = float("nan")     # unknown is unsafe
    values[2, 0, :5] = 0.1             # at the level is not above it: 3 of 8 → blocked
    blocked = value_blocked(values, level=0.1)
    assert blocked.tolist() == [[True, False], [False, False], [True, True]]


def test_the_planner_routes_around_value_blocked_cells_and_a_full_block_is_no_path():
    """A gap the published value closes: with its cells blocked the cost-to-go goes the long way round,
    and blocking every way makes the goal unreachable in that map (the loop then plans in F̂ alone)."""
    from safelang.experiments import goal_reachable, plan_context
    from safelang.maps import MapSpec

    occ = np.zeros((60, 40), bool)
    occ[:, :1] = occ[:, -1:] = occ[:1] = occ[-1:] = True
    occ[28:32, 8:40] = True                              # a wall with a 0.7 m gap at its south end
    spec = MapSpec(origin=(0.0, 0.0), resolution=RES, shape=occ.shape)
    goal, start = (5.0, 2.0), (1.0, 2.0, 0.0)
    open_ = plan_context(goal, occ, spec, 0.1)
    gap = np.zeros_like(occ)
    gap[26:34, :9] = True                                # the value closes the gap
    closed = plan_context(goal, occ, spec, 0.1, blocked=gap)
    i, j = 10, 20                                        # (1.05, 2.05) m
    assert np.isfinite(float(open_.cost_to_go[i, j])) and np.isinf(float(closed.cost_to_go[i, j]))
    assert goal_reachable(open_, start, 0.1) and not goal_reachable(closed, start, 0.1)
    side = gap.copy()
    side[26:34, :3] = False                              # a way through stays open along the south wall
    detour = plan_context(goal, occ, spec, 0.1, blocked=side)
    assert goal_reachable(detour, start, 0.1)
    assert float(detour.cost_to_go[i, j]) > float(open_.cost_to_go[i, j])
    assert bool((detour.occupancy.numpy() >= side).all())     # blocked cells are in the planner's map, not inflated
    assert float(detour.occupancy.sum()) == float(open_.occupancy.sum()) + float((side & (open_.occupancy.numpy() == 0)).sum())


def test_path_length_and_the_reachable_place_nearest_an_unreachable_goal():
    """Where no safe path reaches the goal the planner waits at the reachable cell nearest to it: here the
    goal is walled off, so the place is on the robot's side of the wall, right in front of the goal."""
    from safelang.experiments import nearest_reachable, path_length, plan_context
    from safelang.maps import MapSpec

    occ = np.zeros((60, 40), bool)
    occ[:, :1] = occ[:, -1:] = occ[:1] = occ[-1:] = True
    occ[28:32, :] = True                                 # a wall across the room: the goal is out of reach
    spec = MapSpec(origin=(0.0, 0.0), resolution=RES, shape=occ.shape)
    start = (1.0, 2.0, 0.0)
    context = plan_context((5.0, 2.0), occ, spec, 0.1)
    assert math.isinf(path_length(context, start, 0.1))
    wait = nearest_reachable(context, occ, spec, 0.1, start)
    assert wait is not None and 2.5 < wait[0] < 2.8 and abs(wait[1] - 2.0) < 0.11
    there = plan_context(wait, occ, spec, 0.1)
    assert 1.4 < path_length(there, start, 0.1) < 1.9             # a path there, about 1.6 m long
    occ[:, :] = True                                             # boxed in: wait where it is
    assert nearest_reachable(context, occ, spec, 0.1, start) == pytest.approx((1.05, 2.05))


def test_where_a_stalled_robot_waits_and_how_it_holds_there():
    """After a stall (the loop's stall check) the robot waits at the cell nearest its target along the path with
    every heading certified 0.5 m around — not in the partly certified strip beside the goal — holds there with
    a stop or the tightest circle, and never holds inside the planner's obstacles."""
    from safelang.experiments import free_at, hold_action, loiter_place, plan_context
    from safelang.maps import MapSpec

    occ = np.zeros((60, 40), bool)
    occ[:, :1] = occ[:, -1:] = occ[:1] = occ[-1:] = True
    spec = MapSpec(origin=(0.0, 0.0), resolution=RES, shape=occ.shape)
    context = plan_context((5.5, 2.0), occ, spec, 0.1)
    shares = np.ones(occ.shape)
    shares[40:] = 0.25                                       # the last 2 m: certified in a quarter of the headings
    place = loiter_place(context, shares)
    assert place is not None and 3.4 < place[0] < 3.55 and abs(place[1] - 2.0) < 0.3   # 0.5 m short of the strip
    assert loiter_place(context, np.full(occ.shape, 0.9)) is None                     # nowhere with room
    assert free_at(context, place) and not free_at(context, (0.05, 2.0)) and not free_at(context, (7.0, 2.0))
    cfg = {"robot": {"v_min": 0.1, "v_max": 1.0, "w_max": 1.0}}
    v, w = hold_action(cfg)
    s = np.array([*place, 0.0])
    path = []
    for _ in range(100):                                     # 10 s of the held action
        s = s + 0.1 * np.array([v * math.cos(s[2]), v * math.sin(s[2]), w])
        path.append(s[:2].copy())
    assert v == 0.1 and np.linalg.norm(np.array(path) - place, axis=1).max() < 2 * 0.1 / 1.0 + 0.02
    assert hold_action({"robot": {"v_min": 0.0, "v_max": 0.5, "w_max": 1.0}}) == (0.0, 0.0)
