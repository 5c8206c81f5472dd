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


# --- one `device` key for the whole stack ------------------------------------------------------------------
CUDA = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def test_auto_picks_cuda_only_when_present_and_cuda_without_it_is_a_config_error():
    from safelang import experiments as ex
    from safelang.config import ConfigError, compose, validate

    assert ex.device(compose()).type == ("cuda" if torch.cuda.is_available() else "cpu")
    assert ex.device(compose("device=cpu")) == torch.device("cpu")
    with pytest.raises(ConfigError, match="device='gpu'"):
        validate(compose("device=gpu"))
    if not torch.cuda.is_available():
        with pytest.raises(ConfigError, match="no CUDA device"):
            validate(compose("device=cuda"))


@pytest.mark.parametrize("name", DEVICES)
def test_every_part_computes_on_the_configured_device_and_answers_on_the_callers(name, walled_room):
    """Planner, grid and neural backends, detector on ``device``; the filter's CPU states get CPU answers."""
    from safelang import experiments as ex
    from safelang.config import compose
    from safelang.maps import MapSpec

    cfg = compose("config=sim_hallway", f"device={name}", "brt.theta_cells=12", "planner.num_samples=64")
    dev = torch.device(name).type
    spec = MapSpec.covering((0.0, 0.0), (2.0, 1.5), 0.1)
    margin = torch.full(spec.shape, 0.5)
    margin[:3] = -0.1
    planner = ex.make_planner(cfg)
    action = planner.command(torch.tensor([1.0, 0.7, 0.0]), ex.plan_context((1.8, 0.7), margin.numpy() < 0, spec, 0.1))
    assert action.device.type == dev and torch.isfinite(action).all()
    grid_backend = ex.make_backend(cfg, spec)
    assert grid_backend.update(margin).ok and grid_backend.values.device.type == dev
    neural = ex.make_backend(compose("config=sim_hallway", f"device={name}", "brt=neural", "brt.theta_cells=12",
                                     "brt.training.steps=20", "brt.training.pretrain_steps=5",
                                     "brt.training.batch=256", "brt.calibration.samples=64",
                                     "brt.sampled_data.band=0.1"), spec)
    assert neural.update(margin).ok and next(neural.model.parameters()).device.type == dev
    s = torch.tensor([[1.5, 0.7, 0.0], [0.1, 0.7, 0.0], [9.0, 9.0, 0.0]])
    for backend in (grid_backend, neural):
        for query in (backend.value, backend.margin, backend.gradient, backend.safe_control):
            assert query(s).device.type == "cpu"
        v = backend.value(s)
        assert v[1] <= 0 and v[2] == float("-inf")        # in the failure set; off the grid
    assert grid_backend.value(s)[0] > -0.1
    assert ex.make_detector(cfg).embedder.device.type == dev


@CUDA
def test_the_default_episode_runs_on_cuda(tmp_path):
    from safelang.config import compose
    from safelang.run import run

    results = run(compose("config=sim_hallway", "device=cuda", "output.progress=false"), tmp_path)
    assert results["device"].startswith("cuda") and results["complete"]
    assert results["reached_goal"] and results["abides"] and not results["collided"]
