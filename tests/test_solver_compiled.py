"""The solver with ``compile=True`` (torch.compile of the RK step; slow to compile, so not in the tiny-grid
file the mutation run uses)."""
import math

import torch

from solvers.dynamics import Unicycle3D
from solvers.grid import Grid, signed_distance
from solvers.hji import HJISolver


def test_the_compiled_step_integrates_like_the_eager_one():
    """The same iterations and values to float rounding; and the step really went through dynamo."""
    from torch._dynamo.utils import counters

    grid = Grid([-2.0, -2.0, -math.pi], [2.0, 2.0, math.pi], (21, 21, 8))
    occ = torch.zeros(21, 21, dtype=torch.bool)
    occ[8:12, 8:12] = True
    g = signed_distance(occ.numpy(), grid)
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    eager = HJISolver(dyn, grid).solve(g, horizon=0.5)
    counters.clear()
    compiled = HJISolver(dyn, grid, compile=True).solve(g, horizon=0.5)
    assert counters["stats"]["unique_graphs"] > 0
    assert compiled.iterations == eager.iterations and math.isclose(compiled.tau, eager.tau)
    torch.testing.assert_close(compiled.values, eager.values, atol=1e-5, rtol=0)
