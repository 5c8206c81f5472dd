"""The unicycle BRT against hj_reachability on the same grid, scheme order (WENO3 + TVD-RK3) and
convergence rule. Documented tolerance: both stop once values change by < tol = 1e-3 per 0.5 s on the band
|V| < 0.2 m, so there their values may differ by a few tol: we require ≥ 99.5 % sign agreement and
|ΔV| ≤ 5·tol on the band. Off the band neither has converged (the interior keeps eroding under the
schemes' dissipation), so there we only require |ΔV| ≤ 0.05 m."""
import numpy as np
import pytest

from benchmarks.rooms import HJReachabilityUnicycle, grid_bounds, room
from solvers.dynamics import Unicycle3D
from solvers.grid import Grid, signed_distance
from solvers.hji import HJISolver

pytestmark = pytest.mark.anchor
SHAPE = (41, 41, 24)


@pytest.fixture(scope="module")
def anchor():
    pytest.importorskip("hj_reachability")
    return HJReachabilityUnicycle(SHAPE, accuracy="high")


@pytest.mark.parametrize("layout", ["room", "office"])
def test_unicycle_brt_agrees_with_hj_reachability(anchor, layout):
    grid = Grid(*grid_bounds(SHAPE[2]), SHAPE)
    g = signed_distance(room(SHAPE[0], layout), grid)
    ours = HJISolver(Unicycle3D(0.1, 1.0, 1.0, 0.1), grid, scheme="weno3", time_order=3).solve(g)
    theirs, tau, converged, _, _ = anchor.solve(np.broadcast_to(g.numpy()[..., None], SHAPE))
    assert ours.converged and converged
    v = ours.values.numpy()
    agreement = ((v <= 0) == (theirs <= 0)).mean()
    assert agreement >= 0.995, agreement
    band = np.minimum(np.abs(v), np.abs(theirs)) < 0.2
    assert np.abs(v - theirs)[band].max() <= 5e-3
    assert np.abs(v - theirs).max() <= 0.05
    assert (v <= 0).mean() > (g.numpy() <= 0).mean()     # the tube is strictly bigger than the failure set
