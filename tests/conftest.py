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

torch.set_num_threads(max(1, min(2, torch.get_num_threads())))


@pytest.fixture(scope="session")
def small_room():
    """The benchmark room at 0.2 m cells: (grid, occupancy, margin) for fast solver tests."""
    lo, hi = grid_bounds(24)
    grid = Grid(lo, hi, (41, 41, 24))
    occ = room(41)
    return grid, occ, signed_distance(occ, grid)


def pytest_report_header(config):
    return f"torch {torch.__version__}, {torch.get_num_threads()} threads, cuda={torch.cuda.is_available()}"
