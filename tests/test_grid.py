"""Grid layout, interpolation, and signed-distance margins against analytic shapes."""
import math

import numpy as np
import pytest
import torch

from solvers.grid import Grid, broadcast_margin, signed_distance
from solvers.hji import ValueGrid


def test_node_layout_matches_documentation():
    g = Grid([-1, 0, -math.pi], [1, 2, math.pi], (5, 3, 4))
    torch.testing.assert_close(g.coordinates(0), torch.tensor([-1.0, -0.5, 0.0, 0.5, 1.0]))
    torch.testing.assert_close(g.coordinates(2), torch.tensor([-math.pi, -math.pi / 2, 0.0, math.pi / 2]))
    assert g.spacing == pytest.approx((0.5, 1.0, math.pi / 2))
    assert g.states.shape == (5, 3, 4, 3)
    idx = g.nearest_index(g.states)
    expected = torch.stack(torch.meshgrid(*[torch.arange(n) for n in g.shape], indexing="ij"), -1)
    assert torch.equal(idx, expected)


def test_interpolation_is_exact_on_multilinear_functions():
    g = Grid([-2, -1, -math.pi], [2, 3, math.pi], (9, 7, 12), dtype=torch.float64)
    gen = torch.Generator().manual_seed(0)
    c = torch.randn(8, generator=gen, dtype=torch.float64)

    def f(s):
        x, y, t = s.unbind(-1)
        return c[0] + c[1] * x + c[2] * y + c[3] * t + c[4] * x * y + c[5] * x * t + c[6] * y * t + c[7] * x * y * t

    values = f(g.states)
    lo = torch.tensor([-2, -1, -math.pi], dtype=torch.float64)
    hi = torch.tensor([2, 3, math.pi - g.spacing[2]], dtype=torch.float64)   # θ inside the non-wrapping cells
    s = lo + (hi - lo) * torch.rand(500, 3, generator=gen, dtype=torch.float64)
    torch.testing.assert_close(g.interpolate(values, s), f(s), atol=1e-10, rtol=0)
    # trailing channels are interpolated independently
    stacked = torch.stack([values, 2 * values], -1)
    torch.testing.assert_close(g.interpolate(stacked, s), torch.stack([f(s), 2 * f(s)], -1), atol=1e-10, rtol=0)


def test_interpolation_wraps_the_periodic_dimension():
    g = Grid([0, 0, -math.pi], [1, 1, math.pi], (2, 2, 8), dtype=torch.float64)
    values = torch.randn(g.shape, dtype=torch.float64)
    s = torch.tensor([[0.3, 0.6, 0.4]], dtype=torch.float64)
    for k in (-2, -1, 1, 3):
        shifted = s.clone()
        shifted[0, 2] += 2 * math.pi * k
        torch.testing.assert_close(g.interpolate(values, shifted), g.interpolate(values, s))
    # in the last cell, θ blends node n-1 with node 0
    last = torch.tensor([[0.0, 0.0, math.pi - g.spacing[2] / 4]], dtype=torch.float64)
    expected = 0.75 * values[0, 0, 0] + 0.25 * values[0, 0, -1]
    torch.testing.assert_close(g.interpolate(values, last)[0], expected)


@pytest.mark.parametrize("dtype,atol", [(torch.float64, 1e-12), (torch.float32, 2e-5)])
@pytest.mark.parametrize("shape,periodic", [((13, 9, 8), (2,)), ((13, 9, 8), ()), ((13, 9), ())])
def test_interpolation_equals_the_stencils_weighted_sum(shape, periodic, dtype, atol):
    """The one-kernel look-up (2D and 3D grids) gives the stencil's sum at every kind of state: inside, on
    nodes and edges, wrapped, outside, NaN and infinite."""
    n = len(shape)
    g = Grid([0, -1, -math.pi][:n], [3, 1, math.pi][:n], shape, periodic_dims=periodic, dtype=dtype)
    gen = torch.Generator().manual_seed(1)
    values = torch.randn(*shape, 2, generator=gen, dtype=dtype)
    s = torch.rand(4000, n, generator=gen, dtype=dtype) * 5 - 1.5
    s[:20] = g.states.reshape(-1, n)[torch.randperm(math.prod(shape), generator=gen)[:20]]     # nodes
    s[20:30, 0], s[30:40, 1] = g.hi[0], g.lo[1]                                               # edges
    s[40:50, 0], s[50:60, -1], s[60:70, -1] = float("nan"), float("inf"), -float("inf")
    index, weight, inside = g.stencil(s)
    expected = torch.where(inside[:, None], (values.reshape(-1, 2)[index] * weight[..., None]).sum(1),
                           torch.tensor(-5.0, dtype=dtype))
    assert 0.1 < inside.double().mean() < 0.9
    torch.testing.assert_close(g.interpolate(values, s, outside=-5.0), expected, atol=atol, rtol=0)


def test_value_grid_reports_outside_and_nan_as_unsafe():
    g = Grid([-1, -1, -math.pi], [1, 1, math.pi], (11, 11, 8))
    vg = ValueGrid(g, torch.ones(g.shape))        # safe everywhere on the grid
    s = torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 3.0], [1.01, 0.0, 0.0], [0.0, -1.2, 0.0],
                      [float("nan"), 0.0, 0.0], [0.0, 0.0, float("inf")], [0.0, 0.0, 100.0]])
    v = vg.value(s)
    assert v[0] == 1 and v[1] == 1 and v[6] == 1            # boundary nodes are inside; θ wraps
    assert torch.isneginf(v[2:6]).all()
    assert vg.unsafe(s).tolist() == [False, False, True, True, True, True, False]


def _disk_and_box_margin(n, radius=0.0):
    g = Grid([-3, -3, -math.pi], [3, 3, math.pi], (n, n, 4), dtype=torch.float64)
    X, Y = (c.numpy() for c in torch.meshgrid(g.coordinates(0), g.coordinates(1), indexing="ij"))
    disk_c, disk_r = np.array([-1.0, 0.5]), 0.8
    box_c, box_h = np.array([1.2, -0.6]), np.array([0.6, 0.9])
    occ = (np.hypot(X - disk_c[0], Y - disk_c[1]) <= disk_r) | (
        (np.abs(X - box_c[0]) <= box_h[0]) & (np.abs(Y - box_c[1]) <= box_h[1]))
    d_disk = np.hypot(X - disk_c[0], Y - disk_c[1]) - disk_r
    qx, qy = np.abs(X - box_c[0]) - box_h[0], np.abs(Y - box_c[1]) - box_h[1]
    d_box = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)
    return g, occ, np.minimum(d_disk, d_box) - radius


@pytest.mark.parametrize("n", [61, 121])
@pytest.mark.parametrize("radius", [0.0, 0.18])
def test_signed_distance_matches_analytic_disk_and_box(n, radius):
    g, occ, exact = _disk_and_box_margin(n, radius)
    sd = signed_distance(occ, g, robot_radius=radius, outside_is_failure=False).numpy()
    h = g.spacing[0]
    assert np.abs(sd - exact).max() <= h
    assert (np.sign(sd[np.abs(exact) > h]) == np.sign(exact[np.abs(exact) > h])).all()


def test_outside_counts_as_failure_by_default():
    g = Grid([0, 0, -math.pi], [2, 2, math.pi], (21, 21, 4))
    sd = signed_distance(np.zeros((21, 21), bool), g)
    assert sd[0, 10] == 0 and sd[10, 20] == 0                       # on the domain edge
    assert sd[10, 10] == pytest.approx(1.0)                          # 1 m from every edge
    assert signed_distance(np.zeros((21, 21), bool), g, outside_is_failure=False).min() > 1.0


def test_margin_input_errors():
    g = Grid([0, 0, -math.pi], [2, 1, math.pi], (21, 21, 4))
    with pytest.raises(ValueError, match="square cells"):
        signed_distance(np.zeros((21, 21), bool), g)
    g = Grid([0, 0, -math.pi], [2, 2, math.pi], (21, 21, 4))
    with pytest.raises(ValueError, match="does not match"):
        signed_distance(np.zeros((20, 21), bool), g)
    assert broadcast_margin(torch.zeros(21, 21), g).shape == g.shape
    with pytest.raises(ValueError, match="fits neither"):
        broadcast_margin(torch.zeros(21, 4), g)


def test_signed_distance_is_bit_reproducible_whatever_the_buffer_alignment():
    """The same occupancy gives the same margin to the last bit (a value-cache key hashes its bytes): OpenCV's
    IPP transform differed in the last bit with the input buffer's alignment."""
    grid = Grid([0.05, 0.05], [8.95, 3.95], (90, 40), periodic_dims=())
    occ = np.zeros((90, 40), bool)
    occ[:, :1] = occ[:, -1:] = occ[:1] = occ[-1:] = True
    occ[60:72, 1:8] = occ[15:22, 30:36] = occ[80:85, 30:35] = True
    margins = []
    for offset in range(16):
        buf = np.zeros(occ.size + 64, bool)
        view = buf[offset:offset + occ.size].reshape(occ.shape)
        view[:] = occ
        margins.append(signed_distance(view, grid, robot_radius=0.18))
    assert all(torch.equal(m, margins[0]) for m in margins)


@pytest.mark.parametrize("offset", [(0.13, -0.07, 0.3), (-0.3, 0.21, -1.0), (0.225, 0.0, 0.0), (0.0, 0.0, 2 * math.pi)])
def test_shifting_the_whole_grid_is_interpolating_at_the_shifted_nodes(offset):
    """``Grid.shifted``: the values at every node moved by one offset equal ``interpolate`` there — the heading
    wraps (a full turn is the values themselves), a node moved past the x or y edge is ``outside``."""
    grid = Grid((0.0, 0.0, -math.pi), (2.0, 1.0, math.pi), (21, 11, 12), dtype=torch.float64)
    values = torch.randn(21, 11, 12, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    shifted = grid.shifted(values, offset)
    reference = grid.interpolate(values, grid.states + torch.tensor(offset, dtype=torch.float64), outside=-math.inf)
    inside = torch.isfinite(reference)
    assert torch.equal(torch.isfinite(shifted), inside) and inside.any()
    assert inside.all() == (offset[:2] == (0.0, 0.0))
    torch.testing.assert_close(shifted[inside], reference[inside], rtol=0, atol=1e-12)


def test_sub_cell_margins_measure_to_the_sub_cells_not_the_cells_they_lie_in():
    """A wall whose face lies 2 mm past a 5 cm cell boundary: on the map's cells the margin loses the whole
    cell beyond it; cut into 5x5 sub-cells it loses at most a sub-cell (1 cm), and it never overstates the
    exact clearance."""
    h, k, face = 0.05, 5, 1.002
    grid = Grid([h / 2, h / 2], [2 - h / 2, 1 - h / 2], (40, 20), periodic_dims=())

    def raster(cell):                    # the cells of side `cell` the wall x <= face overlaps (conservative)
        n = round(2 / cell)
        left = np.arange(n) * cell
        return np.repeat((left < face - 1e-12)[:, None], round(1 / cell), axis=1)

    exact = grid.coordinates(0).numpy()[:, None] - face                  # distance to the face, per node column
    coarse = signed_distance(raster(h), grid, outside_is_failure=False).numpy()
    fine = signed_distance(raster(h / k), grid, outside_is_failure=False, subcells=k).numpy()
    free = exact[:, 0] > 0
    assert (fine[free] <= exact[free] + 1e-6).all() and (coarse[free] <= exact[free] + 1e-6).all()
    assert np.abs(fine[free] - exact[free]).max() <= h / k + 1e-6
    assert (exact[free] - coarse[free]).min() >= h - 0.002 - 1e-6         # the next cell, all of it
    assert np.array_equal(signed_distance(raster(h), grid, subcells=1), signed_distance(raster(h), grid))
    with pytest.raises(ValueError, match="odd"):
        signed_distance(raster(h / 2), grid, subcells=2)
    with pytest.raises(ValueError, match="sub-cells"):
        signed_distance(raster(h), grid, subcells=5)
