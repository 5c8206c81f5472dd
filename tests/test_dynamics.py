"""Unicycle3D / Integrator2D against brute-force max-min over dense control x disturbance grids."""
import pytest
import torch

from solvers.dynamics import ControlAffineDynamics, Integrator2D, Unicycle3D


def dense_box(lo, hi, n):
    axes = [torch.linspace(float(l), float(h), n, dtype=torch.float64) for l, h in zip(lo, hi)]
    return torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(axes))


def brute_force(dyn, s, p, n=21):
    """max_a min_d p·f over dense grids (which contain the box corners): (H, f per (a, d))."""
    A = dense_box(dyn.control_lo, dyn.control_hi, n)                       # (Na, m)
    D = dense_box(dyn.dist_lo, dyn.dist_hi, 11)                            # (Nd, k)
    S = s[:, None, None, :].expand(-1, len(A), len(D), -1)
    f = dyn.dynamics(S, A[None, :, None, :].expand(len(s), -1, len(D), -1),
                     D[None, None, :, :].expand(len(s), len(A), -1, -1))
    pf = (p[:, None, None, :] * f).sum(-1)                                  # (B, Na, Nd)
    return pf.min(-1).values.max(-1).values, f, A, D


def random_states_and_costates(dyn, seed, n=64):
    gen = torch.Generator().manual_seed(seed)
    s = (torch.rand(n, dyn.state_dim, generator=gen, dtype=torch.float64) - 0.5) * 8
    return s, torch.randn(n, dyn.state_dim, generator=gen, dtype=torch.float64)


SYSTEMS = [Unicycle3D(0.1, 1.0, 1.0, 0.1), Unicycle3D(0.0, 0.5, 0.8, 0.05), Unicycle3D(-0.3, 1.0, 1.5, 0.2),
           Integrator2D(1.0, 0.3), Integrator2D(0.2, 0.5)]


@pytest.mark.parametrize("dyn", SYSTEMS, ids=repr)
def test_hamiltonian_matches_brute_force(dyn):
    s, p = random_states_and_costates(dyn, 0)
    h_ref, _, _, _ = brute_force(dyn, s, p)
    torch.testing.assert_close(dyn.hamiltonian(s, p), h_ref, atol=1e-12, rtol=0)
    # the generic affine formula of the base class agrees with each closed form
    torch.testing.assert_close(ControlAffineDynamics.hamiltonian(dyn, s, p), h_ref, atol=1e-12, rtol=0)
    # and the grid-bound version used by the solver
    torch.testing.assert_close(dyn.hamiltonian_on(s)(p), h_ref, atol=1e-12, rtol=0)


@pytest.mark.parametrize("dyn", SYSTEMS, ids=repr)
def test_optimal_control_and_disturbance_attain_the_saddle(dyn):
    s, p = random_states_and_costates(dyn, 1)
    a, d = dyn.optimal_control(s, p), dyn.optimal_disturbance(s, p)
    assert ((a >= dyn.control_lo) & (a <= dyn.control_hi)).all()
    assert ((d >= dyn.dist_lo) & (d <= dyn.dist_hi)).all()
    h = dyn.hamiltonian(s, p)
    torch.testing.assert_close((p * dyn.dynamics(s, a, d)).sum(-1), h, atol=1e-12, rtol=0)
    # a* is a best response: no dense control does better against its own worst disturbance
    _, f, A, D = brute_force(dyn, s, p)
    pf = (p[:, None, None, :] * f).sum(-1)
    assert (pf.min(-1).values.max(-1).values <= h + 1e-12).all()
    # d* is a best response to a*: no dense disturbance lowers p·f(s, a*, d)
    alt = dyn.dynamics(s[:, None].expand(-1, len(D), -1), a[:, None].expand(-1, len(D), -1), D[None].expand(len(s), -1, -1))
    assert ((p[:, None] * alt).sum(-1) >= h[:, None] - 1e-12).all()


@pytest.mark.parametrize("dyn", SYSTEMS, ids=repr)
def test_dissipation_bound_dominates_partials(dyn):
    s, p = random_states_and_costates(dyn, 2, n=32)
    _, f, _, _ = brute_force(dyn, s, p)
    bound = dyn.dissipation_bound(s)
    torch.testing.assert_close(bound, f.abs().amax(dim=(1, 2)), atol=1e-12, rtol=0)
    torch.testing.assert_close(bound, ControlAffineDynamics.dissipation_bound(dyn, s), atol=1e-12, rtol=0)


def test_batched_shapes_are_kept():
    dyn = Unicycle3D()
    s, p = torch.zeros(4, 5, 3), torch.ones(4, 5, 3)
    assert dyn.hamiltonian(s, p).shape == (4, 5)
    assert dyn.optimal_control(s, p).shape == (4, 5, 2)
    assert dyn.optimal_disturbance(s, p).shape == (4, 5, 2)
    assert dyn.dynamics(s, torch.zeros(4, 5, 2), torch.zeros(4, 5, 2)).shape == (4, 5, 3)


def test_bad_bounds_are_rejected():
    with pytest.raises(ValueError, match="lo <= hi"):
        Unicycle3D(v_min=1.0, v_max=0.5)
    with pytest.raises(ValueError, match="non-negative"):
        Integrator2D(u_max=1.0, d_max=-0.1)
