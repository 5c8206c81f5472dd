"""The solver's update logic on a tiny grid (fast enough to run for every mutant of solvers/hji/solver.py):
which strategy each change takes, what it returns, and that every strategy lands on the cold solve."""
import math

import pytest
import torch

from solvers.dynamics import Unicycle3D
from solvers.grid import Grid, signed_distance
from solvers.hji import HJISolver, SolveResult

DYN = Unicycle3D(0.1, 1.0, 1.0, 0.1)


def _occupancy(extra=None):
    occ = torch.zeros(31, 31, dtype=torch.bool)
    occ[:, :1] = occ[:, -1:] = occ[:1] = occ[-1:] = True      # walls
    occ[5:9, 5:9] = True                                       # a box
    if extra is not None:
        occ[extra] = True
    return occ.numpy()


@pytest.fixture(scope="module")
def tiny():
    grid = Grid([-3.0, -3.0, -math.pi], [3.0, 3.0, math.pi], (31, 31, 12))
    g_old = signed_distance(_occupancy(), grid)
    g_new = signed_distance(_occupancy((slice(20, 23), slice(20, 23))), grid)
    solver = HJISolver(DYN, grid)
    return grid, solver, g_old, g_new, solver.solve(g_old), solver.solve(g_new)


def _agree(a, b):
    return float(((a <= 0) == (b <= 0)).double().mean())


def test_a_cold_solve_converges_to_a_tube_that_contains_the_failure_set(tiny):
    grid, solver, g_old, _, cold, _ = tiny
    assert cold.strategy == "cold" and cold.converged and cold.iterations > 0 and cold.window is None
    assert math.isclose(cold.tau, cold.iterations * solver.dt, rel_tol=1e-6)
    g3 = g_old[..., None].expand(grid.shape)
    assert torch.equal(cold.margin, g3.contiguous())
    assert (cold.values <= g3 + 1e-6).all()                           # V ≤ g: never safer than the margin
    assert ((g3 <= 0) <= (cold.values <= 0)).all()                     # the failure set is in the tube
    assert (cold.values <= 0).sum() > (g3 <= 0).sum()                  # the disturbance grows it


def test_the_same_margin_is_unchanged_at_no_cost(tiny):
    _, solver, g_old, _, cold, _ = tiny
    again = solver.solve(g_old, init=cold)
    assert again.strategy == "unchanged" and again.iterations == 0 and again.tau == 0.0 and again.converged
    assert torch.equal(again.values, cold.values) and again.window is None
    nudged = solver.solve(g_old + 1e-8, init=cold)                     # below change_tol: no change either way
    assert nudged.strategy == "unchanged"
    assert solver.solve(g_old - 1e-8, init=cold).strategy == "unchanged"


def test_a_grown_set_is_a_local_update_that_matches_the_cold_solve(tiny):
    grid, solver, g_old, g_new, cold, cold_new = tiny
    local = solver.solve(g_new, init=cold)
    assert local.strategy == "local" and local.window is not None and local.converged
    (x0, x1), (y0, y1), (t0, t1) = local.window
    assert 0 < x0 < 20 and 23 <= x1 <= 31 and 0 < y0 < 20 and 23 <= y1 <= 31 and (t0, t1) == (0, 12)
    assert local.iterations < cold_new.iterations
    assert _agree(local.values, cold_new.values) >= 0.995
    band = torch.minimum(local.values.abs(), cold_new.values.abs()) < 0.2     # where the filter reads it
    assert float((local.values - cold_new.values).abs()[band].max()) < 0.05
    assert torch.equal(local.values[:x0], cold.values[:x0])            # outside the window: frozen


def test_without_local_a_grown_set_is_a_full_warm_start(tiny):
    grid, _, g_old, g_new, cold, cold_new = tiny
    warm = HJISolver(DYN, grid, local=False).solve(g_new, init=cold)
    assert warm.strategy == "warm" and warm.window is None and warm.converged
    assert _agree(warm.values, cold_new.values) >= 0.995 and warm.iterations < cold_new.iterations
    plain = HJISolver(DYN, grid).solve(g_new, init=cold.values)        # a plain tensor: min(init, g) warm start
    assert plain.strategy == "warm" and _agree(plain.values, cold_new.values) >= 0.995


def test_a_shrunk_set_is_solved_cold(tiny):
    _, solver, g_old, g_new, cold, cold_new = tiny
    removal = solver.solve(g_old, init=cold_new)
    assert removal.strategy == "cold" and "shrank" in removal.note
    assert torch.allclose(removal.values, cold.values, atol=1e-5)


def test_a_horizon_integrates_exactly_that_long(tiny):
    grid, solver, g_old, _, cold, _ = tiny
    short = solver.solve(g_old, horizon=0.3)
    assert math.isclose(short.tau, 0.3, abs_tol=1e-9) and short.iterations == math.ceil(0.3 / solver.dt - 1e-9)
    assert (g_old[..., None] <= 0).sum() < (short.values <= 0).sum() < (cold.values <= 0).sum()   # in between
    capped = HJISolver(DYN, grid, max_tau=0.2).solve(g_old)
    assert not capped.converged and math.isclose(capped.tau, 0.2, abs_tol=1e-9)


def test_margins_are_broadcast_capped_and_checked(tiny):
    grid, _, g_old, _, cold, _ = tiny
    solver = HJISolver(DYN, grid, margin_cap=0.6)
    g = solver.prepare_margin(g_old)
    assert g.shape == grid.shape and float(g.max()) == pytest.approx(0.6) and g.is_contiguous()
    assert torch.equal(g[..., 5], torch.as_tensor(g_old).clamp(max=0.6))
    r = solver.solve(g_old)
    assert float(r.values.max()) <= 0.6 + 1e-6 and _agree(r.values, cold.values) >= 0.995
    bad = torch.as_tensor(g_old).clone()
    bad[3, 3] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        solver.solve(bad)
    with pytest.raises(ValueError, match="do not match"):
        solver.solve(g_old, init=SolveResult(cold.values[:5], 0, 0.0, True, 0.0, cold.margin[:5]))
    with pytest.raises(ValueError, match="states"):
        HJISolver(DYN, Grid([0, 0], [1, 1], (5, 5), periodic_dims=()))

