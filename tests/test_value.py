"""ValueGrid queries and a worst-case-disturbance rollout of the safe controller it induces."""
import math

import torch

from solvers.dynamics import Unicycle3D
from solvers.grid import Grid
from solvers.hji import HJISolver, ValueGrid


def test_gradient_is_exact_on_linear_data_and_consistent_with_control():
    g = Grid([-1, -1, -math.pi], [1, 1, math.pi], (21, 21, 16), dtype=torch.float64)
    x, y, _ = g.states.unbind(-1)
    vg = ValueGrid(g, 0.5 * x - 2.0 * y + 0.3)
    s = torch.tensor([[0.13, -0.42, 1.0], [-0.9, 0.9, -3.0]], dtype=torch.float64)
    torch.testing.assert_close(vg.gradient(s), torch.tensor([[0.5, -2.0, 0.0]] * 2, dtype=torch.float64))
    dyn = Unicycle3D()
    torch.testing.assert_close(vg.optimal_control(s, dyn), dyn.optimal_control(s, vg.gradient(s)))
    # outside: value is -inf, the gradient is the one at the nearest point of the domain
    far = torch.tensor([[3.0, 0.0, 0.0]], dtype=torch.float64)
    assert torch.isneginf(vg.value(far)).all()
    torch.testing.assert_close(vg.gradient(far), torch.tensor([[0.5, -2.0, 0.0]], dtype=torch.float64))
    assert torch.isnan(vg.gradient(torch.tensor([[float("nan"), 0.0, 0.0]], dtype=torch.float64))).all()


def test_safe_controller_survives_worst_case_disturbance(small_room):
    """From states with V > 0.1, the value's optimal control against the value's optimal disturbance
    (the worst case of the game) never reaches the failure set."""
    grid, _, g = small_room
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    result = HJISolver(dyn, grid).solve(g)
    vg = ValueGrid(grid, result.values)
    margin = ValueGrid(grid, g[..., None].expand(grid.shape).contiguous())
    gen = torch.Generator().manual_seed(0)
    candidates = torch.rand(4000, 3, generator=gen) * torch.tensor([7.6, 7.6, 2 * math.pi]) - torch.tensor(
        [3.8, 3.8, math.pi])
    s = candidates[vg.value(candidates) > 0.1][:64]
    assert len(s) == 64
    dt, worst = 0.02, float("inf")
    for _ in range(300):                                   # 6 s, longer than the tube takes to form
        p = vg.gradient(s)
        s = s + dt * dyn.dynamics(s, dyn.optimal_control(s, p), dyn.optimal_disturbance(s, p))
        s[:, 2] = torch.remainder(s[:, 2] + math.pi, 2 * math.pi) - math.pi
        worst = min(worst, float(margin.value(s).min()))
    assert worst > 0, worst
