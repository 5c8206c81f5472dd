"""What makes a value update fast, checked for what it must not change: translation-shifted interpolation
stencils equal the direct ones (edges included), the correction's active-set sweeps reach the plain Jacobi
fixed point, and a warm update that stops on a settled limit cycle publishes the tube a settled cold solve
does (the issue's sign-agreement criterion, on the hallway with the rug)."""
import math

import torch

from safelang import experiments as ex
from safelang.config import compose
from safelang.maps import MapSpec, rasterize
from safelang.safety.backends.base import HoldGame
from safelang.sim import load_scene
from solvers.grid import Grid, signed_distance
from solvers.hji.sampled import PROPAGATE, HeldActionGame, ShiftedStencils, sampled_data_value


def _as_sets(index, weight):
    order = index.argsort(-1)
    return index.gather(-1, order), weight.gather(-1, order)


def test_shifted_stencils_are_the_direct_stencils_everywhere_edges_included():
    grid = Grid((0.05, 0.05, -math.pi), (1.95, 1.45, math.pi - 2 * math.pi / 12), (20, 15, 12))
    torch.manual_seed(0)
    k, q = 12, 5
    ref = grid.states[grid.shape[0] // 2, grid.shape[1] // 2]                          # (12, 3)
    offsets = torch.randn(k, q, 3) * torch.tensor([0.12, 0.12, 0.2])
    stencils = ShiftedStencils(grid, grid, ref[:, None, :] + offsets)
    nodes = torch.arange(math.prod(grid.shape))
    index, weight, inside = stencils(nodes)
    states = grid.states.reshape(-1, 3)
    points = states[:, None, :] + offsets[nodes % 12]
    want_index, want_weight, want_inside = grid.stencil(points)
    assert torch.equal(inside, want_inside.reshape(inside.shape))
    got_i, got_w = _as_sets(index[inside], weight[inside])
    want_i, want_w = _as_sets(want_index.reshape(index.shape)[inside], want_weight.reshape(weight.shape)[inside])
    assert torch.equal(got_i, want_i)
    torch.testing.assert_close(got_w, want_w, atol=1e-5, rtol=0)
    assert (~inside).any() and inside.any()            # the edge rows were exercised
    assert stencils.reach[2] >= 1 and all(r >= 1 for r in stencils.reach)


def _jacobi(values, game: HeldActionGame, nodes, threshold, level, tol=1e-6):
    """The correction's fixed point by plain full sweeps (no active set, no propagation threshold)."""
    w = values.reshape(-1).clone()
    index, weight, inside = game.successors(nodes)
    cap = game.contact(nodes) - threshold + level
    floor = float(values.min())
    for _ in range(2000):
        succ = torch.where(inside, (w[index] * weight).sum(-1), torch.tensor(float("-inf")))
        best = torch.minimum(succ.reshape(len(nodes), game.actions, -1).amin(-1), cap).amax(-1)
        new = torch.minimum(w[nodes], best).clamp(min=floor)
        change = float((w[nodes] - new).max())
        w[nodes] = new
        if change < tol:
            return w.reshape(values.shape)
    raise AssertionError("no fixed point")


def test_the_active_set_correction_stops_between_the_fixed_point_and_v_and_is_consistent(walled_room):
    """On the walled room's value: the sweeps (active set, propagation threshold) stop between the greatest
    fixed point ≤ V (plain full sweeps to 1e-6) and V, lower nodes, and leave every band node consistent with
    its successors to within (1 + PROPAGATE)·tol — what a fixed point to ``tol`` means for the filter."""
    cfg, spec, backend, walls = walled_room
    values = backend.result.values
    game = HoldGame(backend.grid, backend.dynamics, backend.hold)
    played = game.game(backend.result.margin)
    tol, level, threshold = 1e-3, backend.level, backend.hold.threshold
    fast = sampled_data_value(values, backend.grid, played, threshold, level, (0.0, level + 0.3), tol=tol)
    v0 = values.reshape(-1)
    nodes = torch.nonzero((v0 > 0) & (v0 <= level + 0.3)).squeeze(-1)
    fixed = _jacobi(values, played, nodes, threshold, level)
    assert fast.converged and fast.lowered > 0
    assert (fast.values >= fixed - 1e-6).all() and (fast.values <= values + 1e-7).all()
    w = fast.values.reshape(-1)
    index, weight, inside = played.successors(nodes)
    succ = torch.where(inside, (w[index] * weight).sum(-1), torch.tensor(float("-inf")))
    best = torch.minimum(succ.reshape(len(nodes), played.actions, -1).amin(-1),
                         played.contact(nodes) - threshold + level).amax(-1).clamp(min=float(values.min()))
    assert float((w[nodes] - best).max()) <= (1 + PROPAGATE) * tol + 1e-6


def test_a_warm_update_publishes_the_tube_of_a_settled_cold_solve():
    """Hallway, the floor plan then the rug (the default run's constraint): the published value of the warm
    update (it stops once the limit cycle's lower envelope settles, or publishes that envelope at max_tau)
    agrees in sign with that of a cold solve run to τ = 40 s on ≥ 99.9 % of the nodes with |V| < 0.2."""
    cfg = compose("brt.cache=null", "brt.settings.compile=false")
    scene = load_scene(cfg["scene"])
    spec = MapSpec.covering((0.0, 0.0), scene.size, cfg["map"]["resolution"])
    radius = ex.robot_radius(cfg)
    floor = signed_distance(rasterize(list(scene.physical), spec), spec.solver_grid(int(cfg["brt"]["theta_cells"])),
                            robot_radius=radius)
    full = signed_distance(rasterize(list(scene.physical) + list(scene.semantic), spec),
                           spec.solver_grid(int(cfg["brt"]["theta_cells"])), robot_radius=radius)
    warm = ex.make_backend(cfg, spec)
    warm.publish(warm.compute(floor))
    update = warm.compute(full)
    assert update.strategy == "local"
    settled = ex.make_backend(compose("brt.cache=null", "brt.settings.compile=false", "brt.settings.max_tau=40",
                                      "brt.settings.tol=2e-4"), spec).compute(full)
    near = settled.values.abs() < 0.2
    agree = ((update.values <= 0) == (settled.values <= 0))[near].float().mean()
    assert float(agree) >= 0.999
