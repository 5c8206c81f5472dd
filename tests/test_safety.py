"""Safety as deployed: the sampled-data filter under adversarial rollouts at the real control period, against
the exact footprints; a level below the sound minimum lets the same rollouts in. (The filter's parts are
tested in test_filter.py, the backends' in test_backends.py.)"""

import numpy as np
import pytest
import torch

from safelang import experiments as ex
from safelang.config import compose
from safelang.safety.verify import DISTURBANCES, NOMINALS, Adversary, safe_starts

FAST = ["brt.theta_cells=24", "output.tensorboard=false"]


@pytest.fixture(scope="module", params=["sim_home_gym", "household"])
def true_value(request):
    cfg = compose(f"config={request.param}", *FAST)
    backend, scene, footprints, _ = ex.true_failure_backend(cfg)
    return cfg, backend, scene, footprints


@pytest.mark.parametrize("mode", ["switch", "closest"])
def test_filter_never_enters_the_failure_set_at_the_real_control_period(true_value, mode):
    """20 cases × 12 rollouts per config and mode, at the config's own 10 Hz hold, from states the filter calls
    safe — including states on the edge of the safe set — and against four disturbances (one knows the action)."""
    cfg, backend, scene, footprints = true_value
    cfg = {**cfg, "filter": {**cfg["filter"], "mode": mode}}
    filt = ex.make_filter(cfg, backend)
    assert filt.dt == cfg["sim"]["dt"] == 0.1
    radius = ex.robot_radius(cfg)
    starts = safe_starts(filt, footprints, radius, (0.0, 0.0), scene.size, 12, seed=7)
    edge = safe_starts(filt, footprints, radius, (0.0, 0.0), scene.size, 400, seed=8)
    v = backend.value(edge.float())
    starts = torch.cat([starts[:6], edge[torch.argsort(v)[:6]]])        # six of them barely above the level
    adversary = Adversary(filt, footprints, radius, seed=3)
    total, entries, active = 0, 0, []
    for (nominal, disturbance), stats in adversary.run_cases(starts, NOMINALS, DISTURBANCES, steps=40).items():
        total += stats.rollouts
        entries += stats.entries
        active.append(stats.active_share)
        assert stats.worst_clearance > 0, (nominal, disturbance, stats)
    assert total == 12 * len(NOMINALS) * len(DISTURBANCES) == 240 and entries == 0
    assert 0.05 < float(np.mean(active)) < 0.95           # the filter was tested, and did not just stop the robot


def test_a_level_below_the_sound_minimum_lets_the_same_rollouts_in(true_value):
    """The rollouts can fail: the same harness with the level forced just below the tube's boundary (3 cm; at 0
    the household's conservative published value happens to hold for these starts) and the contact test off
    (the sampled continuous-time law, the filter before "Safety as deployed") finds entries."""
    cfg, backend, scene, footprints = true_value
    filt = ex.make_filter(cfg, backend)
    filt.level, filt.threshold = -0.03, float("-inf")
    radius = ex.robot_radius(cfg)
    starts = safe_starts(filt, footprints, radius, (0.0, 0.0), scene.size, 24, seed=7)
    stats = Adversary(filt, footprints, radius).run(starts, "toward", "value", steps=40)
    assert stats.entries > 0 and stats.worst_clearance < 0
