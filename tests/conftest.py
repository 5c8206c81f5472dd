import os
import sys
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")          # tests never reach a model hub
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.rooms import grid_bounds, room  # noqa: E402
from solvers.grid import Grid, signed_distance  # noqa: E402

# at most two intra-op threads a process; under pytest-xdist (setup.cfg runs one worker per core, up to 4)
# the workers share the cores between them
WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
torch.set_num_threads(max(1, min(2, (os.cpu_count() or 1) // WORKERS)))


# the suite's episodes run the eager HJI step: compiling each scene's grid would cost ~10 s a shape;
# tests/test_solver_compiled.py checks the compiled step against the eager one
os.environ.setdefault("SAFELANG_COMPILE", "false")


@pytest.fixture(scope="session", autouse=True)
def value_cache(tmp_path_factory):
    """A fresh value cache per test session (shared by its tests and their subprocesses): never the user's,
    and never one carried over from another session (a mutation run's sessions must each solve)."""
    path = tmp_path_factory.mktemp("value-cache")
    old = os.environ.get("SAFELANG_CACHE")
    os.environ["SAFELANG_CACHE"] = str(path)
    yield path
    if old is None:
        os.environ.pop("SAFELANG_CACHE", None)
    else:
        os.environ["SAFELANG_CACHE"] = old


@pytest.fixture(scope="session")
def small_room():
    """The benchmark room at 0.2 m cells: (grid, occupancy, margin) for fast solver tests."""
    lo, hi = grid_bounds(24)
    grid = Grid(lo, hi, (41, 41, 24))
    occ = room(41)
    return grid, occ, signed_distance(occ, grid)


@pytest.fixture
def walled_room():
    """A 4 × 3 m walled room's grid value at 0.1 m cells, as the hallway config builds it:
    ``(cfg, spec, backend, walls)``."""
    from safelang import experiments as ex
    from safelang.config import compose
    from safelang.maps import MapSpec, rasterize
    from safelang.sim.scenes import Box

    cfg = compose("config=sim_hallway", "brt.theta_cells=16", "output.tensorboard=false")
    spec = MapSpec.covering((0.0, 0.0), (4.0, 3.0), 0.1)
    backend = ex.make_backend(cfg, spec)
    walls = [Box("w", (2.0, 0.05), (4.0, 0.1), 1.0), Box("e", (2.0, 2.95), (4.0, 0.1), 1.0),
             Box("s", (0.05, 1.5), (0.1, 3.0), 1.0), Box("n", (3.95, 1.5), (0.1, 3.0), 1.0)]
    backend.update(signed_distance(rasterize(walls, spec), backend.grid, robot_radius=0.18))
    return cfg, spec, backend, walls


def pytest_report_header(config):
    return f"torch {torch.__version__}, {torch.get_num_threads()} threads, cuda={torch.cuda.is_available()}"


# the longest files (each a minute or more of episodes, ROS processes or study workers), collected first so that
# pytest-xdist's file-by-file scheduling starts them first instead of leaving one running alone at the end
LONGEST_FIRST = ("test_closed_loop.py", "test_ros.py", "test_ros2.py", "test_study.py", "test_faults.py", "test_update_speed.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))        # stable: file order kept otherwise
