"""The planner's cost-to-go over (x, y, θ) (solvers.heading_geodesic): straight-line costs where every heading is
allowed, the turn priced, and in a corridor that certifies only east- and west-facing states a robot facing
away from the goal pays the way to where it can turn — which a position-only cost-to-go cannot see. Following
the cost down leads to the goal through certified states only."""
import math

import numpy as np
import pytest
import torch

from solvers.grid import Grid
from solvers.heading_geodesic import BIG, HeadingCostMap, heading_cost_to_go, primitives

H, N = 0.1, 12
SPACING = (H, H, 2 * math.pi / N)


def _goal(shape, i, j):
    g = torch.zeros(shape, dtype=torch.bool)
    g[i, j] = True
    return g


def test_in_the_open_the_cost_is_the_distance_plus_the_turn():
    W, Hh = 60, 30
    cert = torch.ones(W, Hh, N, dtype=torch.bool)
    J = heading_cost_to_go(cert, _goal((W, Hh), 50, 15), SPACING, 0.0, v_min=0.0, v_max=0.5, w_max=1.0)
    assert J[10, 15, 0] == pytest.approx(4.0, abs=1e-4)                # facing the goal: 40 cells
    turn_in_place = 0.5 * math.pi / 1.0                                              # π rad at 1 rad/s, at 0.5 m/s
    assert 4.0 < J[10, 15, N // 2] <= 4.0 + turn_in_place + 1e-4                      # facing away
    assert torch.all(J[10, 15] >= J[10, 15, 0] - 1e-5)
    assert float(J[50, 15].max()) == 0.0                                              # the goal, any heading


def test_a_corridor_that_certifies_only_east_and_west_makes_the_wrong_heading_pay_the_way_to_the_turn():
    W, Hh = 60, 21
    cert = torch.zeros(W, Hh, N, dtype=torch.bool)
    cert[:12] = True                                         # a square at the west end: every heading
    theta = torch.arange(N) * SPACING[2]
    east_west = (torch.cos(theta).abs() > 0.8)               # ±37° of east or west
    cert[12:, 9:12] = east_west                              # a corridor three cells high, to the goal's end
    goal = _goal((W, Hh), 55, 10)
    J = heading_cost_to_go(cert, goal, SPACING, 0.0, v_min=0.0, v_max=0.5, w_max=1.0)
    east, west = float(J[30, 10, 0]), float(J[30, 10, N // 2])
    assert abs(east - 2.5) < 1e-3                                                    # straight on: 25 cells
    assert west >= east + 2 * (3.0 - 1.2) - 0.2          # back to the square (x = 1.2 m) and out again
    assert float(J[30, 10, 3]) == BIG                    # facing north: not certified
    flat = float(np.hypot(2.5, 0.0))
    assert west > 2 * flat                               # what a position-only cost-to-go (2.5 m) misses


def test_following_the_cost_down_reaches_the_goal_through_certified_states():
    """And the planner's view of it: wrong headings cost extra where a right one exists."""
    rng = np.random.default_rng(3)
    W, Hh = 40, 30
    cert = torch.ones(W, Hh, N, dtype=torch.bool)
    for _ in range(12):                                  # random blocks, some only for some headings
        i, j = rng.integers(0, W - 6), rng.integers(0, Hh - 6)
        k = rng.integers(0, N)
        cert[i:i + 5, j:j + 5, :] = False if rng.random() < 0.5 else cert[i:i + 5, j:j + 5, :] & (torch.arange(N) != k)
    cert[2:5, 2:5] = True
    cert[34:38, 24:28] = True
    goal = _goal((W, Hh), 36, 26)
    v_min, v_max, w_max = 0.0, 0.5, 1.0
    J = heading_cost_to_go(cert, goal, SPACING, 0.0, v_min, v_max, w_max)
    grid = Grid((0.0, 0.0, 0.0), ((W - 1) * H, (Hh - 1) * H, 2 * math.pi), (W, Hh, N))
    cost = HeadingCostMap(J, grid, (3.6, 2.6))
    state = torch.tensor([0.3, 0.3, 0.0])
    assert cost.finite(state[None]).item()
    here = torch.tensor([[2.0, 1.5, a] for a in np.linspace(0, 2 * math.pi, N, endpoint=False)])
    excess = cost.excess(here)
    assert float(excess.min()) == pytest.approx(0.0, abs=1e-4) and float(excess.max()) > 0.1
    moves = primitives(N, H, v_min, v_max, w_max)
    for _ in range(400):
        i, j, k = (int(round(float(state[0]) / H)), int(round(float(state[1]) / H)),
                   int(round(float(state[2]) / SPACING[2])) % N)
        assert cert[i, j, k], (i, j, k)                  # never an uncertified node
        if goal[i, j]:
            break
        best = None
        for v, w, t, c in moves:                         # the primitive the cost says is best
            th = float(state[2])
            if abs(w) < 1e-12:
                nxt = state + torch.tensor([v * t * math.cos(th), v * t * math.sin(th), 0.0])
            else:
                nxt = state + torch.tensor([v / w * (math.sin(th + w * t) - math.sin(th)),
                                            -v / w * (math.cos(th + w * t) - math.cos(th)), w * t])
            total = c + float(grid.interpolate(J, nxt[None]))
            if best is None or total < best[0]:
                best = (total, nxt)
        state = best[1]
        state[2] = state[2] % (2 * math.pi)
    else:
        raise AssertionError("the descent did not reach the goal")


def test_a_certified_path_leaves_only_from_where_the_one_way_corridor_is_entered_aligned():
    """``leaves`` (the loop's stall check): a corridor that certifies west-facing states only, to a goal beyond
    its east end — no certified path to the goal leaves from the west square or the corridor; one does from the
    east square, and with the corridor east-facing from both."""
    W, Hh = 50, 21
    theta = torch.arange(N) * SPACING[2]
    grid = Grid((0.0, 0.0, 0.0), ((W - 1) * H, (Hh - 1) * H, 2 * math.pi), (W, Hh, N))

    def route(facing):
        cert = torch.zeros(W, Hh, N, dtype=torch.bool)
        cert[:12] = True                                      # the west square: every heading
        cert[12:45, 9:12] = facing                            # the corridor
        cert[45:] = True                                      # the east square, with the goal
        return HeadingCostMap(heading_cost_to_go(cert, _goal((W, Hh), 48, 10), SPACING, 0.0, 0.0, 0.5, 1.0),
                              grid, (4.8, 1.0))

    west_only, east_only = route(torch.cos(theta) < -0.8), route(torch.cos(theta) > 0.8)
    for xy in ((0.6, 1.0), (3.0, 1.0)):
        assert not west_only.leaves(xy, 0.0) and east_only.leaves(xy, 0.0)
    assert west_only.leaves((4.7, 1.0), 0.0) and west_only.leaves((4.7, 1.8), 0.0)
    assert not west_only.leaves((3.0, 1.6), 0.0) and west_only.leaves((4.3, 1.0), 0.25)  # the radius reaches it
