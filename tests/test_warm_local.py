"""Warm starts and local updates reproduce cold solves; a shrinking failure set is re-solved cold."""
import numpy as np
import pytest
import torch

from benchmarks.rooms import NEW_BOX, WALL_BOX, add_box, grid_bounds, room
from solvers.dynamics import Unicycle3D
from solvers.grid import Grid, signed_distance
from solvers.hji import HJISolver

DYN = Unicycle3D(0.1, 1.0, 1.0, 0.1)


def agreement(a, b):
    return float(((a.values <= 0) == (b.values <= 0)).double().mean())


@pytest.fixture(scope="module")
def base(small_room):
    grid, occ, g = small_room
    return grid, occ, g, HJISolver(DYN, grid).solve(g)


def test_warm_start_after_adding_a_constraint_matches_cold_in_fewer_iterations():
    """On the 61×61×36 room (on coarser grids the new box's tube takes as long to form as the room's)."""
    grid = Grid(*grid_bounds(36), (61, 61, 36))
    occ = room(61)
    before = HJISolver(DYN, grid).solve(signed_distance(occ, grid))
    g_new = signed_distance(add_box(occ, NEW_BOX), grid)
    cold = HJISolver(DYN, grid).solve(g_new)
    warm = HJISolver(DYN, grid, local=False).solve(g_new, init=before)
    assert warm.strategy == "warm" and warm.converged
    assert agreement(warm, cold) >= 0.999
    assert warm.iterations < cold.iterations
    # the plain-tensor form is the same full-grid warm start (up to the sub-tolerance margin differences the
    # result form ignores)
    warm_tensor = HJISolver(DYN, grid).solve(g_new, init=before.values)
    assert warm_tensor.strategy == "warm"
    assert agreement(warm_tensor, cold) >= 0.999
    assert float((warm_tensor.values - warm.values).abs().max()) < 1e-4


@pytest.mark.parametrize("box", [NEW_BOX, WALL_BOX], ids=["middle", "touching-wall"])
def test_local_update_matches_full_solve(base, box):
    grid, occ, _, before = base
    g_new = signed_distance(add_box(occ, box), grid)
    cold = HJISolver(DYN, grid).solve(g_new)
    local = HJISolver(DYN, grid).solve(g_new, init=before)
    assert local.strategy == "local" and local.converged
    assert agreement(local, cold) >= 0.999
    # the update stayed local: a window smaller than the grid, and values far away untouched
    cells = np.prod([b - a for a, b in local.window])
    assert cells < 0.75 * np.prod(grid.shape)
    outside = torch.ones(grid.shape, dtype=torch.bool)
    outside[tuple(slice(a, b) for a, b in local.window)] = False
    assert torch.equal(local.values[outside], before.values[outside])
    # the new obstacle's tube is in the result
    assert (local.values <= 0).sum() > (before.values <= 0).sum()


def test_removing_a_constraint_is_resolved_cold(base):
    grid, occ, g, before = base
    with_box = HJISolver(DYN, grid).solve(signed_distance(add_box(occ, NEW_BOX), grid))
    # Given the previous result the solver sees that the margin grew somewhere and re-solves cold. (A plain
    # warm start from the lower values is not reliable: values recover only along trajectories that leave
    # the stale region, and the convergence test may stop before they have.)
    fixed = HJISolver(DYN, grid).solve(g, init=with_box)
    assert fixed.strategy == "cold" and "shrank" in fixed.note
    assert torch.equal(fixed.values, before.values)


def test_unchanged_margin_costs_nothing(base):
    grid, _, g, before = base
    again = HJISolver(DYN, grid).solve(g, init=before)
    assert again.strategy == "unchanged" and again.iterations == 0
    assert torch.equal(again.values, before.values)


def test_margin_cap_gives_min_of_value_and_cap(base):
    grid, _, g, before = base
    capped = HJISolver(DYN, grid, margin_cap=0.5).solve(g)
    assert capped.converged
    assert agreement(capped, before) >= 0.999
    # exact for the PDE; the discretisation smears the kink at the cap over a stencil, so on this coarse
    # grid (cap = 2.5 cells) values on the band differ by up to a fraction of a cell
    band = before.values.abs() < 0.2
    assert float((capped.values[band] - before.values[band]).abs().max()) < 0.25 * grid.spacing[0]
    assert float(capped.values.max()) <= 0.5


def test_bad_margins_are_rejected(small_room):
    grid, _, g = small_room
    solver = HJISolver(DYN, grid)
    bad = g.clone()
    bad[3, 3] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        solver.solve(bad)
    with pytest.raises(ValueError, match="fits neither"):
        solver.solve(torch.zeros(5, 5))
    with pytest.raises(ValueError, match="unknown derivative scheme"):
        HJISolver(DYN, grid, scheme="weno7")
    with pytest.raises(ValueError, match="convergence"):
        HJISolver(DYN, grid, convergence="sometimes")


def test_a_local_window_grows_until_the_new_tube_fits(base, monkeypatch):
    """The new box's tube reaches past the first window (the changed cells plus the halo), so the window must
    grow to match the full solve where the filter reads the value (|V| < 0.3 m). Frozen at its first size it
    still agrees in sign (which is why sign agreement alone did not notice) but is 7× further off there."""
    grid, occ, _, before = base
    g_new = signed_distance(add_box(occ, NEW_BOX), grid)
    cold = HJISolver(DYN, grid).solve(g_new)
    solver = HJISolver(DYN, grid)
    first = solver._bounding_window(solver.prepare_margin(g_new) < before.margin - solver.settings.change_tol)
    local = solver.solve(g_new, init=before)
    band = cold.values.abs() < 0.3
    error = lambda r: float((r.values - cold.values).abs()[band].max())
    assert local.strategy == "local" and error(local) < 0.02
    assert np.prod([b - a for a, b in local.window]) > np.prod([b - a for a, b in first.bounds])
    monkeypatch.setattr(HJISolver, "_grow", lambda self, window, *rest: window)
    frozen = HJISolver(DYN, grid).solve(g_new, init=before)
    assert error(frozen) > 0.03
