"""Closed-form reachable tubes of the planar integrator ``ṡ = a + d`` with box control and disturbance.

Failure set: the square ``‖s‖∞ ≤ r``, margin ``g = ‖s‖∞ − r``.
* ``u_max ≥ d_max``: the control cancels any disturbance, so the tube is the failure set, ``V = g``.
* ``d_max > u_max``: per axis the disturbance wins at rate ``k = d_max − u_max``, so
  ``V(τ, s) = max(‖s‖∞ − kτ, 0) − r`` and the tube is the square of half-side ``r + kτ``.
"""
import pytest
import torch

from solvers.dynamics import Integrator2D
from solvers.grid import Grid
from solvers.hji import HJISolver

R = 0.52                     # keeps the analytic zero level sets between nodes (spacing 0.05)


@pytest.fixture(scope="module")
def plane():
    grid = Grid([-2, -2], [2, 2], (81, 81), dtype=torch.float64)
    norm = grid.states.abs().amax(-1)
    return grid, norm, norm - R


@pytest.mark.parametrize("scheme", ["upwind1", "weno3", "weno5"])
def test_control_stronger_than_disturbance_keeps_the_failure_set(plane, scheme):
    grid, _, g = plane
    result = HJISolver(Integrator2D(u_max=1.0, d_max=0.5), grid, scheme=scheme, convergence="global").solve(g)
    assert result.converged
    assert torch.equal(result.values <= 0, g <= 0)
    assert float((result.values - g).abs().max()) < 1e-9


@pytest.mark.parametrize("scheme,tol,typical,cells", [("upwind1", 0.17, 0.02, 3), ("weno3", 0.07, 1e-3, 1),
                                                     ("weno5", 0.05, 1e-3, 1)])
def test_disturbance_stronger_grows_the_tube_at_the_known_rate(plane, scheme, tol, typical, cells):
    """The tube's sign is right ``cells`` cells away from the analytic boundary (first order rounds the
    square's corners off), its edge on the axis is within one cell of ``r + kτ``."""
    grid, norm, g = plane
    k = 0.5 - 0.2
    solver = HJISolver(Integrator2D(u_max=0.2, d_max=0.5), grid, scheme=scheme)
    h = grid.spacing[0]
    x = grid.coordinates(0)
    for tau in (0.5, 1.0, 1.5):
        result = solver.solve(g, horizon=tau)
        assert result.tau == pytest.approx(tau)
        exact = (norm - k * tau).clamp(min=0) - R
        far = exact.abs() > cells * h
        assert torch.equal((result.values <= 0)[far], (exact <= 0)[far])
        # the boundary on the x axis sits within one cell of r + kτ
        crossing = float(x[result.values[:, 40] <= 0].max())
        assert abs(crossing - (R + k * tau)) <= h
        # values, away from the grid boundary (whose extrapolated ghost cells are not the analytic solution):
        # the kinks along the diagonals are smeared by the scheme's dissipation, elsewhere close
        error = (result.values - exact).abs()[10:-10, 10:-10]
        assert float(error.max()) < tol
        assert float(error.median()) < typical
