"""The solver's update logic on a tiny grid (fast enough to run for every mutant of solvers/hji/solver.py):
which strategy each change takes, what it returns, and that every strategy lands on the cold solve."""
import math

import pytest
import torch

from solvers.dynamics import Unicycle3D
from solvers.grid import Grid, signed_distance
from solvers.hji import HJISolver, SolveResult, integrate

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
    checks = cold.tau / solver.settings.check_every                  # convergence is tested every 0.5 s of τ
    assert cold.tau > 2 * solver.settings.check_every and checks - math.floor(checks) < solver.dt / 0.5
    g3 = g_old[..., None].expand(grid.shape)
    assert torch.equal(cold.margin, g3.contiguous())
    assert (cold.values <= g3 + 1e-6).all()                           # V ≤ g: never safer than the margin
    assert ((g3 <= 0) <= (cold.values <= 0)).all()                     # the failure set is in the tube
    assert (cold.values <= 0).sum() > (g3 <= 0).sum()                  # the disturbance grows it


def test_the_same_margin_is_unchanged_at_no_cost(tiny):
    _, solver, g_old, _, cold, _ = tiny
    again = solver.solve(g_old, init=cold)
    assert again.strategy == "unchanged" and again.iterations == 0 and again.tau == 0.0 and again.converged
    assert again.note == "the margin did not change" and again.margin is cold.margin
    assert torch.equal(again.values, cold.values) and again.window is None
    nudged = solver.solve(g_old + 1e-8, init=cold)                     # below change_tol: no change either way
    assert nudged.strategy == "unchanged"
    assert solver.solve(g_old - 1e-8, init=cold).strategy == "unchanged"


def test_a_grown_set_is_a_local_update_that_matches_the_cold_solve(tiny):
    grid, solver, g_old, g_new, cold, cold_new = tiny
    local = solver.solve(g_new, init=cold)
    assert local.strategy == "local" and local.window is not None and local.converged
    assert local.note.startswith("the failure set grew: local update") and torch.equal(local.margin, cold_new.margin)
    (x0, x1), (y0, y1), (t0, t1) = local.window
    assert 0 < x0 < 20 and 23 <= x1 <= 31 and 0 < y0 < 20 and 23 <= y1 <= 31 and (t0, t1) == (0, 12)
    assert local.iterations < cold_new.iterations
    assert _agree(local.values, cold_new.values) == 1.0
    band = torch.minimum(local.values.abs(), cold_new.values.abs()) < 0.2     # where the filter reads it
    assert float((local.values - cold_new.values).abs()[band].max()) < 0.015  # without growth: 0.02
    grew = (solver.prepare_margin(g_new) - cold.margin) < -1e-6
    assert solver._bounding_window(grew).bounds[0] == (10, 27) and (x1, y1) == (31, 31)   # it had to grow
    assert torch.equal(local.values[:x0], cold.values[:x0])            # outside the window: frozen


def test_without_local_a_grown_set_is_a_full_warm_start(tiny):
    grid, _, g_old, g_new, cold, cold_new = tiny
    warm = HJISolver(DYN, grid, local=False).solve(g_new, init=cold)
    assert warm.strategy == "warm" and warm.window is None and warm.converged
    assert warm.note.startswith("the failure set grew: warm start from min(V_old, g_new)")
    assert _agree(warm.values, cold_new.values) >= 0.995 and warm.iterations < cold_new.iterations
    plain = HJISolver(DYN, grid).solve(g_new, init=cold.values.double())   # a plain tensor: min(init, g) warm start
    assert plain.strategy == "warm" and _agree(plain.values, cold_new.values) >= 0.995
    assert plain.values.dtype == grid.dtype


def test_a_shrunk_set_is_solved_cold(tiny):
    _, solver, g_old, g_new, cold, cold_new = tiny
    removal = solver.solve(g_old, init=cold_new)
    assert removal.strategy == "cold" and removal.note.startswith("the failure set shrank")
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
    assert solver.prepare_margin(torch.as_tensor(g_old).double().numpy()).dtype == grid.dtype
    for poison in (float("nan"), float("inf")):
        bad = torch.as_tensor(g_old).clone()
        bad[3, 3] = poison
        with pytest.raises(ValueError, match="^the margin has NaN or infinite entries"):
            solver.solve(bad)
    with pytest.raises(ValueError, match="do not match"):
        solver.solve(g_old, init=SolveResult(cold.values[:5], 0, 0.0, True, 0.0, cold.margin[:5]))
    with pytest.raises(ValueError, match="^tol must be positive, got 0"):
        HJISolver(DYN, grid, tol=0)
    with pytest.raises(ValueError, match="states"):
        HJISolver(DYN, Grid([0, 0], [1, 1], (5, 5), periodic_dims=()))



def test_the_local_window_is_the_changed_cells_plus_the_halo(tiny):
    """The box around the grown cells, widened by ``local_halo`` metres per side (``ceil(halo / spacing)``
    cells), θ whole (periodic); a face closer to the grid's edge than the stencil's ghost cells snaps onto
    it; a compiled solver widens each extent to a multiple of 8 cells where the grid has room."""
    from solvers.hji.integrate import Window

    grid, solver, *_ = tiny
    mask = torch.zeros(grid.shape, dtype=torch.bool)
    mask[12:15, 15:17, 3] = True
    assert solver._bounding_window(mask) == Window(((11, 16), (14, 18), (0, 12)))          # halo 0.2 m: 1 cell
    wide = HJISolver(DYN, grid, local_halo=0.5)                                           # ceil(2.5) = 3 cells
    assert wide._bounding_window(mask) == Window(((9, 18), (12, 20), (0, 12)))
    edge = torch.zeros_like(mask)
    edge[2:4, 27:29, 0] = True                              # 1 cell from x = 0, 1 from y = 31 after the halo: snapped
    assert solver._ghost == 2 and solver._bounding_window(edge) == Window(((0, 5), (26, 31), (0, 12)))
    compiled = HJISolver(DYN, grid, compile=True)._bounding_window(mask)                  # nothing compiles here
    assert [b - a for a, b in compiled.bounds[:2]] == [8, 8] and compiled.bounds[0][0] <= 11 < 16 <= compiled.bounds[0][1]


def test_a_window_face_moves_out_only_where_values_near_it_changed_in_the_band(tiny):
    """``_grow``: a face moves out by ``max(2 · rim, grow_fraction · width)`` cells when some cell within
    ``rim = ghost + 1`` of it changed by more than ``edge_tol`` (10 · tol unless set) where ``|V| < band``;
    faces on the grid's edge and the periodic θ never move."""
    from solvers.hji.integrate import Window

    grid, solver, *_ = tiny
    rim = solver._ghost + 1
    window = Window(((10, 20), (10, 20), (0, 12)))
    reference = torch.zeros(10, 10, 12)

    def grown(change, where, s=solver, ref=reference, w=window):
        values = ref.clone()
        values[where] += change
        return s._grow(w, values, ref).bounds

    step = max(2 * rim, math.ceil(0.25 * 10))                                           # 6 cells
    assert grown(0.05, (0, 5, 3)) == ((10 - step, 20), (10, 20), (0, 12))             # low x face
    assert grown(0.05, (rim - 1, 5, 3)) == ((10 - step, 20), (10, 20), (0, 12))       # the rim's deepest cell
    assert grown(0.05, (rim, 5, 3)) == window.bounds                                   # deeper: no face moves
    assert grown(0.05, (5, 9, 3)) == ((10, 20), (10, 20 + step), (0, 12))             # high y face
    assert grown(0.05, (5, 10 - rim, 3)) == ((10, 20), (10, 20 + step), (0, 12))
    assert grown(0.05, (5, 9 - rim, 3)) == window.bounds
    assert grown(0.0105, (0, 5, 3)) != window.bounds and grown(0.0095, (0, 5, 3)) == window.bounds   # 10 · tol
    assert grown(torch.tensor(0.01).item(), (0, 5, 3)) == window.bounds               # not more than edge_tol
    loose = HJISolver(DYN, grid, edge_tol=0.05)
    assert grown(0.03, (0, 5, 3), s=loose) == window.bounds and grown(0.06, (0, 5, 3), s=loose) != window.bounds
    far = torch.full((10, 10, 12), 0.5)                                                 # outside the band
    assert grown(0.05, (0, 5, 3), ref=far) == window.bounds
    assert grown(0.05, (0, 5, 3), s=HJISolver(DYN, grid, convergence="global"), ref=far) != window.bounds
    edge_band = torch.full((10, 10, 12), 0.2)                                           # |V| = band is outside
    assert grown(0.05, (0, 5, 3), ref=edge_band) == window.bounds
    wide = Window(((2, 30), (10, 20), (0, 12)))                                          # 28 cells: 0.25 · 28 → 7
    ref_wide = torch.zeros(28, 10, 12)
    assert grown(0.05, (27, 5, 3), ref=ref_wide, w=wide) == ((2, 31), (10, 20), (0, 12))
    assert grown(0.05, (0, 5, 3), ref=ref_wide, w=Window(((0, 28), (10, 20), (0, 12)))) == ((0, 28), (10, 20), (0, 12))
    assert grown(0.05, (0, 5, 3), w=Window(((7, 17), (10, 20), (0, 12)))) == ((0, 17), (10, 20), (0, 12))  # 1: snapped
    big = Grid([-6.0, -6.0, -math.pi], [6.0, 6.0, math.pi], (61, 61, 12))
    assert grown(0.05, (0, 5, 3), s=HJISolver(DYN, big), ref=torch.zeros(30, 10, 12),
                 w=Window(((10, 40), (10, 20), (0, 12)))) == ((2, 40), (10, 20), (0, 12))             # 0.25 · 30 → 8
    compiled = HJISolver(DYN, big, compile=True)
    assert all((b - a) % 8 == 0 for a, b in grown(0.05, (0, 5, 3), s=compiled, w=window)[:2])
    assert HJISolver(DYN, grid)._grow(Window(((10, 20), (10, 20), (0, 12))), reference + 0.05, reference).bounds == \
        ((10 - step, 20 + step), (10 - step, 20 + step), (0, 12))                      # every face, θ whole


def test_changes_below_change_tol_are_no_change_and_the_warm_start_is_min_of_old_and_new(tiny):
    """A grown margin with rounding-level noise elsewhere: the noise is ignored (the old margin stays there),
    the grown cells take the new margin, and the update starts from ``min(V_old, g_new)``."""
    grid, solver, g_old, g_new, cold, _ = tiny
    noisy = torch.as_tensor(g_new).clone()
    noisy[2:4, 2:4] += 5e-7                                        # below change_tol = 1e-6, above g_old there
    values, g, window, strategy, note = solver._plan_update(cold, solver.prepare_margin(noisy))
    assert strategy == "local"
    assert torch.equal(g[2:4, 2:4], cold.margin[2:4, 2:4])
    assert torch.equal(g[20:23, 20:23], solver.prepare_margin(g_new)[20:23, 20:23])
    assert torch.equal(values, torch.minimum(cold.values, g))


def test_an_unconverged_solve_returns_the_lower_envelope_of_its_last_seconds(tiny):
    """Given up at max_tau, each node gets its lowest value over the steps of the last ``envelope`` seconds
    (the conservative side of a limit cycle); ``envelope=0`` is the last step; a converged solve is untouched."""
    grid, _, g_old, _, cold, _ = tiny
    plain = HJISolver(DYN, grid, time_order=1)
    n = 9
    steps = [plain.solve(g_old, horizon=k * plain.dt).values for k in range(1, n + 1)]
    gave_up = HJISolver(DYN, grid, time_order=1, max_tau=n * plain.dt, envelope=3.5 * plain.dt).solve(g_old)
    assert not gave_up.converged and gave_up.iterations == n
    torch.testing.assert_close(gave_up.values, torch.stack(steps[-4:]).amin(0), atol=1e-6, rtol=0)   # steps 6..9
    assert (gave_up.values < steps[-1] - 1e-6).any()                       # not just the last step
    last = HJISolver(DYN, grid, time_order=1, max_tau=n * plain.dt, envelope=0.0).solve(g_old)
    torch.testing.assert_close(last.values, steps[-1], atol=1e-6, rtol=0)
    assert torch.equal(HJISolver(DYN, grid, envelope=0.0).solve(g_old).values, cold.values)   # converged: as before
    with pytest.raises(ValueError, match="envelope"):
        HJISolver(DYN, grid, envelope=-1.0)


def test_a_settled_limit_cycle_stops_the_solve_with_its_lower_envelope(tiny, monkeypatch):
    """A scheme that alternates between two states forever never passes the step-to-step test; once the lower
    envelopes of two successive ``envelope``-long spans of τ agree, the solve stops, converged, and publishes
    the envelope (each node's lower value of the cycle), long before max_tau."""
    grid, _, g_old, _, _, _ = tiny
    solver = HJISolver(DYN, grid, max_tau=30.0, envelope=4 * HJISolver(DYN, grid).dt)
    g = solver.prepare_margin(g_old)
    a, b = g.clamp(max=0.15), g.clamp(max=0.15) - 0.01 * (g.abs() < 0.2)      # the cycle's two states
    calls = {"n": 0}

    def alternate(work, margin, dt):
        calls["n"] += 1
        return (a if calls["n"] % 2 else b).clone()

    monkeypatch.setattr(integrate.WindowIntegrator, "step", lambda self, work, margin, dt: alternate(work, margin, dt))
    result = solver.solve(g_old)
    assert result.converged and result.tau < 4 * solver.settings.envelope + 1e-6
    assert torch.equal(result.values, torch.minimum(a, b))
