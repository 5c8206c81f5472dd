"""The best-effort exit: from inside a box of the failure set, the filtered robot (nominal: drive on, deeper)
leaves within 25 % of the unicycle's shortest exit time, computed independently by brute force over
sequences of extreme and middle actions held at the control period (up to two switches)."""
import itertools
import math

import numpy as np
import pytest
import torch

from safelang.safety.filter import SafetyFilter, minimum_level
from safelang.sim.scenes import Box
from solvers.dynamics import Unicycle3D

DT, R = 0.1, 0.2
MAT = Box("mat", (0.0, 0.0), (1.8, 1.4), 0.01)


class ExactBox:
    """A backend whose margin and value are the exact clearance to ``MAT`` (no tube: ``V = g``)."""

    ready = True

    def margin(self, s):
        xy = torch.as_tensor(s)[..., :2].double().numpy()
        return torch.from_numpy(MAT.signed_distance(xy) - R).to(torch.as_tensor(s).dtype)

    value = margin

    def gradient(self, s):
        return torch.zeros_like(torch.as_tensor(s))


def _out(xy: np.ndarray) -> np.ndarray:
    return MAT.distance(xy) >= R                                  # the disc no longer overlaps the box


def shortest_exit(dyn: Unicycle3D, s0, horizon: int = 32) -> float:
    """Brute force: every sequence a1^n1 a2^n2 a3^rest of the actions {slowest, middle, fastest speed} ×
    {full left, straight, full right} held for DT (n2 a multiple of 3), exit time (the first period end with the disc
    out of the box) minimised."""
    lo, hi = dyn.control_lo.tolist(), dyn.control_hi.tolist()
    actions = [(v, w) for v in (lo[0], (lo[0] + hi[0]) / 2, hi[0]) for w in (lo[1], 0.0, hi[1])]
    triples = torch.tensor([t for t in itertools.product(range(len(actions)), repeat=3) if t[0] != t[1] and t[1] != t[2]])
    n1, n2 = torch.meshgrid(torch.arange(horizon + 1), torch.arange(0, horizon + 1, 3), indexing="ij")
    keep = n1 + n2 <= horizon
    n1, n2 = n1[keep], n2[keep]
    h = torch.arange(horizon)
    which = (h >= n1[:, None]).long() + (h >= (n1 + n2)[:, None]).long()                # (N, H): segment 0, 1, 2
    idx = triples[:, None, :].expand(-1, len(n1), -1).gather(2, which[None].expand(len(triples), -1, -1))
    idx = idx.reshape(-1, horizon)
    plan = torch.tensor(actions, dtype=torch.float64)[idx]                         # (S, H, 2)
    x = torch.tensor(s0, dtype=torch.float64).expand(len(plan), 3)
    best = math.inf
    for h in range(horizon):
        x = dyn.hold(x, plan[:, h], torch.tensor([DT], dtype=torch.float64))[:, 0]
        if _out(x[:, :2].numpy()).any():
            best = (h + 1) * DT
            break
    return best


def filtered_exit(flt: SafetyFilter, s0, nominal, limit: int = 100) -> float:
    s = torch.tensor(s0, dtype=torch.float32)
    for h in range(limit):
        a = flt(s, nominal).action
        s = flt.dynamics.hold(s, a, torch.tensor([DT]))[0]
        if _out(s[:2].double().numpy()):
            return (h + 1) * DT
    return math.inf


@pytest.mark.parametrize("limits", [(0.1, 1.0, 1.0), (0.0, 0.5, 1.0)], ids=["sim", "hardware"])
def test_inside_a_box_the_filter_leaves_within_a_quarter_of_the_shortest_exit(limits):
    v_min, v_max, w_max = limits
    dyn = Unicycle3D(v_min, v_max, w_max, 0.1)
    flt = SafetyFilter(ExactBox(), dyn, level=minimum_level(dyn, DT, 8, 0.0) + 0.01, dt=DT)
    nominal = torch.tensor([v_max, 0.0])                           # the planner drives on, deeper in
    ratios = []
    for x, y, th in [(0.05, 0.02, 0.0), (0.3, -0.2, 2.5), (0.6, 0.1, math.pi), (-0.2, -0.4, 1.57)]:
        best, got = shortest_exit(dyn, (x, y, th)), filtered_exit(flt, (x, y, th), nominal)
        assert math.isfinite(best) and got <= 1.25 * best + 1e-9, (x, y, th, got, best)
        ratios.append(got / best)
    print(f"exit time / shortest: {', '.join(f'{r:.2f}' for r in ratios)}")


def test_a_filter_that_leaves_at_the_slowest_speed_would_fail_the_bound():
    """The bound above can fail: turning in place to face the nearest edge at the slowest speed (a greedy
    one-step choice) is slower than the shortest exit from a state facing the far side at speed."""
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    s0 = (0.6, 0.1, 0.0)                         # 0.3 m from the east edge, facing it
    best = shortest_exit(dyn, s0)
    slow = torch.tensor(s0, dtype=torch.float64)
    t = 0.0
    while not _out(slow[:2].numpy()[None])[0]:
        slow = dyn.hold(slow, torch.tensor([0.1, 0.0], dtype=torch.float64), torch.tensor([DT], dtype=torch.float64))[0]
        t += DT
    assert t > 1.25 * best
