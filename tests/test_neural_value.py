"""The DeepReach-style neural value: shapes and periodicity, the HJI-VI loss on exact and perturbed
analytic solutions, training reduces the loss, and the neural backend's calibration."""
import math

import pytest
import torch

from models.neural_value import MarginField, NeuralValue, hji_residual
from solvers.dynamics import Integrator2D, Unicycle3D
from solvers.grid import Grid
from train.deepreach import TrainSettings, fine_tune, train

R = 0.5


def square_margin(s):
    return s[..., :2].abs().amax(-1) - R


def test_shapes_and_periodicity_in_theta():
    model = NeuralValue([0, 0], [4, 3], tau_max=2.0)
    model.margin = square_margin
    s = torch.rand(7, 5, 3) * torch.tensor([4.0, 3.0, 2 * math.pi])
    tau = torch.rand(7, 5)
    assert model(tau, s).shape == (7, 5)
    v, d_tau, d_s = model.value_and_gradient(tau, s)
    assert d_tau.shape == (7, 5) and d_s.shape == (7, 5, 3)
    assert model.value(s).shape == (7, 5) and model.gradient(s).shape == (7, 5, 3)
    wrapped = s.clone()
    wrapped[..., 2] += 2 * math.pi
    torch.testing.assert_close(model(tau, wrapped), model(tau, s), atol=1e-4, rtol=1e-4)
    assert torch.isneginf(model.value(torch.tensor([[float("nan"), 1.0, 0.0]]))).all()
    assert model.safe_control(s, Unicycle3D()).shape == (7, 5, 2)


@pytest.mark.parametrize("u,d", [(1.0, 0.5), (0.2, 0.5)])
def test_loss_is_zero_for_the_exact_solution_and_positive_when_perturbed(u, d):
    dyn = Integrator2D(u, d)
    k = max(0.0, d - u)

    def exact(tau, s):                      # V(τ, s) = max(‖s‖∞ − kτ, 0) − r  (k = 0: V = g)
        return (s.abs().amax(-1) - k * tau).clamp(min=0) - R

    gen = torch.Generator().manual_seed(0)
    s = (torch.rand(4000, 2, generator=gen) - 0.5) * 4
    s = s[(s.abs().amax(-1) - k * 1.0 - 0.05).abs() > 0.05]      # off the kinks of ‖·‖∞ and the clamp
    s = s[(s[:, 0].abs() - s[:, 1].abs()).abs() > 0.02]
    tau = torch.rand(len(s), generator=gen)
    residual = hji_residual(exact, dyn, square_margin, tau, s, create_graph=False)
    assert float(residual.detach().abs().max()) < 1e-6
    perturbed = lambda tau, s: exact(tau, s) + 0.1 * torch.sin(3 * s[..., 0]) * tau
    assert float(hji_residual(perturbed, dyn, square_margin, tau, s, create_graph=False).detach().abs().mean()) > 1e-2


def test_a_few_hundred_iterations_reduce_the_loss():
    grid = Grid([0, 0, -math.pi], [4, 4, math.pi], (41, 41, 8))
    xy = grid.states[..., :2]
    margin = MarginField(grid, (xy - 2.0).abs().amax(-1)[..., 0] - 0.5)
    torch.manual_seed(0)
    model = NeuralValue([0, 0], [4, 4], tau_max=1.5)
    settings = TrainSettings(steps=300, pretrain_steps=50, batch=512, lr=1e-3)
    opt, history = train(model, Unicycle3D(), margin, settings)
    after_pretrain = sum(history.loss[60:80]) / 20
    assert sum(history.loss[-20:]) / 20 < after_pretrain
    # fine-tuning works on a copy and leaves the published model untouched
    before = [p.clone() for p in model.parameters()]
    tuned, _, more = fine_tune(model, opt, Unicycle3D(), margin, TrainSettings(steps=20, batch=256))
    assert more.steps == 20 and all(torch.equal(a, b) for a, b in zip(before, model.parameters()))
    assert any(not torch.equal(a, b) for a, b in zip(before, tuned.parameters()))


def test_neural_backend_trains_calibrates_and_fine_tunes():
    from safelang.safety.backends import NeuralBackend
    from solvers.grid import signed_distance

    grid = Grid([0.05, 0.05, -math.pi], [3.95, 3.95, math.pi], (40, 40, 12))
    occ = torch.zeros(40, 40, dtype=torch.bool)
    occ[:, :2] = occ[:, -2:] = occ[:2] = occ[-2:] = True
    backend = NeuralBackend(Unicycle3D(), grid, dict(hidden=32, tau_max=1.5),
                            dict(steps=150, pretrain_steps=30, batch=512), dict(steps=30, seconds=None),
                            dict(samples=256, horizon=1.0, false_safe_bound=0.05))
    assert not backend.ready and torch.isneginf(backend.value(torch.tensor([2.0, 2.0, 0.0])))
    report = backend.update(signed_distance(occ.numpy(), grid, robot_radius=0.18))
    assert report.ok and backend.ready and backend.result.strategy == "train"
    assert backend.delta >= 0 and backend.result.calibration.false_safe_rate <= 0.05
    assert float(backend.value(torch.tensor([2.0, 2.0, 0.0]))) > 0            # the middle of the room is safe
    assert torch.isneginf(backend.value(torch.tensor([9.0, 2.0, 0.0])))        # off the grid
    occ[18:22, 18:22] = True
    report = backend.update(signed_distance(occ.numpy(), grid, robot_radius=0.18))
    assert report.ok and report.iterations == 30 and backend.result.strategy == "fine-tune"
    assert float(backend.value(torch.tensor([2.0, 2.0, 0.0]))) < 0            # now inside the new obstacle


def test_neural_backend_starts_from_a_checkpoint(tmp_path):
    from safelang.safety.backends import NeuralBackend
    from solvers.grid import signed_distance

    grid = Grid([0.05, 0.05, -math.pi], [3.95, 3.95, math.pi], (40, 40, 8))
    occ = torch.zeros(40, 40, dtype=torch.bool)
    occ[:, :2] = occ[:, -2:] = occ[:2] = occ[-2:] = True
    margin = signed_distance(occ.numpy(), grid, robot_radius=0.18)
    make = lambda **kw: NeuralBackend(Unicycle3D(), grid, dict(hidden=16, tau_max=1.0), dict(steps=40, pretrain_steps=10,
                                      batch=256), dict(steps=7, seconds=None), dict(samples=64, horizon=0.5,
                                      false_safe_bound=0.5), **kw)
    first = make()
    first.update(margin)
    torch.save(first.result.model.state_dict(), tmp_path / "v.pt")
    resumed = make(checkpoint=str(tmp_path / "v.pt"))
    report = resumed.update(margin)
    assert report.ok and report.iterations == 7                     # fine-tuned, not trained from scratch


def test_pretrain_cli_writes_a_checkpoint_the_backend_starts_from(tmp_path):
    import subprocess
    import sys

    from safelang.config import compose
    from safelang import experiments as ex

    out = tmp_path / "pretrain"
    args = ["brt=neural", "config=sim_hallway", "brt.training.steps=12", "brt.training.pretrain_steps=4",
            "brt.training.batch=256", "brt.network.hidden=16", f"hydra.run.dir={out}"]
    proc = subprocess.run([sys.executable, "-m", "safelang.pretrain", *args], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "trained 12 steps" in proc.stdout and (out / "neural_value.pt").is_file()
    assert any(p.name.startswith("events.out.tfevents") for p in out.iterdir())
    cfg = compose("brt=neural", "config=sim_hallway", "brt.network.hidden=16", f"brt.checkpoint={out / 'neural_value.pt'}")
    env = ex.make_env(cfg)
    backend = ex.make_backend(cfg, env.spec)
    env.close()
    assert backend.pretrained
    assert all(torch.equal(a, b) for a, b in zip(backend.model.state_dict().values(),
                                                 torch.load(out / "neural_value.pt").values()))
    grid = subprocess.run([sys.executable, "-m", "safelang.pretrain", "brt=grid", f"hydra.run.dir={tmp_path / 'g'}"],
                          capture_output=True, text=True, timeout=120)
    assert grid.returncode == 2 and "error: brt=neural is needed" in grid.stderr


class _Overconfident(torch.nn.Module):
    """A stand-in value ``V = g + 0.5`` for the failure set ``{x <= 0}``: it calls states near the wall safe
    that its own safe controller (∇V = (1, 0, 0): slowest speed, full turn) cannot keep out of it."""

    tau_max = 1.0

    def __init__(self):
        super().__init__()
        self.register_buffer("lo", torch.tensor([-0.5, 0.0]))
        self.register_buffer("hi", torch.tensor([2.5, 3.0]))

    def forward(self, tau, s):
        return s[..., 0] + 0.5

    def value_and_gradient(self, tau, s, create_graph=False):
        grad = torch.zeros_like(s)
        grad[..., 0] = 1.0
        return self(tau, s), None, grad


def test_the_calibrated_shift_bounds_the_false_safe_rate_of_independent_rollouts():
    """δ from calibrate_shift, checked on fresh states with a finer integration of the same closed loop: among
    states with V > δ at most the bound (plus sampling slack) reach the failure set. Skipping the rollouts or
    shortening them gives a δ that fails this check."""
    from train.online import calibrate_shift

    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    model = _Overconfident()
    margin = lambda s: s[..., 0]
    cal = calibrate_shift(model, dyn, margin, samples=4000, horizon=1.5, false_safe_bound=0.05, dt=0.05, seed=0)
    assert 0.0 < cal.delta < 0.5 + 1e-6 and cal.false_safe_rate <= 0.05 and 0 < cal.unsafe_rate < 1
    gen = torch.Generator().manual_seed(123)
    s = torch.tensor([-0.5, 0.0, -math.pi]) + torch.rand(20000, 3, generator=gen) * torch.tensor([3.0, 3.0, 2 * math.pi])
    v0 = model(None, s)
    pose, worst = s.clone(), margin(s)
    for _ in range(300):                                                # 1.5 s at 5 ms
        _, _, p = model.value_and_gradient(None, pose)
        pose = pose + 0.005 * dyn.dynamics(pose, dyn.optimal_control(pose, p), dyn.optimal_disturbance(pose, p))
        worst = torch.minimum(worst, margin(pose))
    called_safe = v0 > cal.delta
    rate = float(((worst <= 0) & called_safe).sum() / called_safe.sum())
    assert rate <= 0.05 + 0.01
    lazy = calibrate_shift(model, dyn, margin, samples=4000, horizon=0.0, false_safe_bound=0.05, seed=0)
    called_safe = v0 > lazy.delta                                       # no rollouts: the shift is too small
    assert float(((worst <= 0) & called_safe).sum() / called_safe.sum()) > 0.05 + 0.01
