"""Upwind derivative schemes: order of accuracy, upwinding, and agreement with hj_reachability."""
import math

import numpy as np
import pytest
import torch

from solvers.hji.derivatives import SCHEMES, pad_extrapolate, pad_periodic

# Observed orders in the max norm: WENO3's nonlinear weights drop it to second order at extrema of the
# derivative (a known property of WENO3 with ε = 1e-6), the others reach their design order.
ORDERS = {"upwind1": 1, "eno2": 2, "weno3": 2, "weno5": 5}


def periodic_error(name, n):
    fn, w = SCHEMES[name]
    x = torch.arange(n, dtype=torch.float64) * (2 * math.pi / n)
    u = torch.sin(x) + 0.3 * torch.cos(2 * x)
    exact = torch.cos(x) - 0.6 * torch.sin(2 * x)
    left, right = fn(pad_periodic(u, 0, w), 0, 2 * math.pi / n)
    return max(float((left - exact).abs().max()), float((right - exact).abs().max()))


@pytest.mark.parametrize("name", sorted(SCHEMES))
def test_order_of_accuracy_on_smooth_periodic_data(name):
    e1, e2 = periodic_error(name, 64), periodic_error(name, 128)
    observed = math.log2(e1 / e2)
    assert observed >= ORDERS[name] - 0.3, observed


@pytest.mark.parametrize("name", sorted(SCHEMES))
def test_one_sided_derivatives_of_a_kink(name):
    """|x|: the left derivative is -1 at the kink and +1 to its right, the right derivative mirrors it."""
    fn, w = SCHEMES[name]
    x = torch.linspace(-1, 1, 41, dtype=torch.float64)
    left, right = fn(pad_extrapolate(x.abs(), 0, w, w), 0, 0.05)
    assert left[20] == pytest.approx(-1) and right[20] == pytest.approx(1)
    torch.testing.assert_close(left[:20], -torch.ones(20, dtype=torch.float64))
    torch.testing.assert_close(right[21:], torch.ones(20, dtype=torch.float64))


def test_schemes_act_along_the_requested_dimension():
    fn, w = SCHEMES["weno5"]
    u = torch.randn(9, 10, 11, dtype=torch.float64)
    for d in range(3):
        left, right = fn(pad_periodic(u, d, w), d, 0.1)
        moved = u.movedim(d, 0)
        l0, r0 = fn(pad_periodic(moved, 0, w), 0, 0.1)
        torch.testing.assert_close(left, l0.movedim(0, d))
        torch.testing.assert_close(right, r0.movedim(0, d))


@pytest.mark.anchor
@pytest.mark.parametrize("name,ref", [("upwind1", "first_order"), ("eno2", "ENO2"), ("weno3", "WENO3"),
                                      ("weno5", "WENO5")])
def test_matches_hj_reachability(name, ref):
    upwind = pytest.importorskip("hj_reachability.finite_differences.upwind_first")
    bc = pytest.importorskip("hj_reachability.boundary_conditions")
    gen = np.random.default_rng(0)
    u = np.concatenate([np.abs(np.linspace(-1, 1, 30)), gen.normal(size=30)])   # a kink and noise
    ours_fn, w = SCHEMES[name]
    t = torch.as_tensor(u)
    for ours_bc, their_bc in [(lambda v: pad_periodic(v, 0, w), bc.periodic),
                              (lambda v: pad_extrapolate(v, 0, w, w), bc.extrapolate_away_from_zero)]:
        ours = ours_fn(ours_bc(t), 0, 0.1)
        theirs = getattr(upwind, ref)(u, 0.1, their_bc)
        for a, b in zip(ours, theirs):
            np.testing.assert_allclose(a.numpy(), np.asarray(b, dtype=np.float64), rtol=1e-5, atol=1e-5)
