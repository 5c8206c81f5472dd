"""The solver runs on CUDA (when present) and in float64, agreeing with the float32 CPU solve."""
import pytest
import torch

from solvers.dynamics import Unicycle3D
from solvers.hji import HJISolver


def _agree(a, b):
    return float(((a.values.cpu() <= 0) == (b.values.cpu() <= 0)).double().mean())


@pytest.fixture(scope="module")
def cpu_result(small_room):
    grid, _, g = small_room
    return HJISolver(Unicycle3D(), grid).solve(g)


def test_float64_agrees_with_float32(small_room, cpu_result):
    grid, _, g = small_room
    r = HJISolver(Unicycle3D(), grid.to(dtype=torch.float64)).solve(g.double())
    assert r.values.dtype == torch.float64
    assert _agree(r, cpu_result) >= 0.999


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_agrees_with_cpu(small_room, cpu_result):
    grid, _, g = small_room
    r = HJISolver(Unicycle3D(), grid.to(device="cuda")).solve(g)
    assert r.values.is_cuda
    assert _agree(r, cpu_result) >= 0.999
    assert float((r.values.cpu() - cpu_result.values).abs().max()) < 1e-3
