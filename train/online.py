"""Online updates of the neural value function: train from scratch, or fine-tune the previous weights on a
new failure margin with a share of the batch around what changed; and the rollout calibration of the level
shift ``δ`` the deployed value may subtract.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import torch
from torch import Tensor

from models.neural_value import MarginField, NeuralValue
from solvers.dynamics import ControlAffineDynamics
from solvers.grid import Grid
from train.deepreach import TrainHistory, TrainSettings, fine_tune, sample_states, train


def changed_focus(grid: Grid, before: Tensor | None, after: Tensor, pad: float = 0.5):
    """The box ``(x0, x1, y0, y1)`` [m] around the ``(x, y)`` nodes whose margin changed from ``before`` to
    ``after`` (``(nx, ny)`` or grid-shaped), grown by ``pad``; ``None`` when nothing (or everything: no
    ``before``) is known to have changed."""
    if before is None:
        return None
    changed = before != after
    if changed.ndim == 3:
        changed = changed.any(-1)
    if not changed.any():
        return None
    i, j = torch.nonzero(changed, as_tuple=True)
    xs, ys = grid.coordinates(0), grid.coordinates(1)
    return (float(xs[i.min()]) - pad, float(xs[i.max()]) + pad, float(ys[j.min()]) - pad, float(ys[j.max()]) + pad)


def online_update(model: NeuralValue, optimizer: torch.optim.Optimizer | None, dynamics: ControlAffineDynamics,
                  grid: Grid, margin: Tensor, before: Tensor | None, training: TrainSettings, finetune: dict,
                  from_scratch: bool) -> tuple[NeuralValue, torch.optim.Optimizer, TrainHistory]:
    """The network for the grid ``margin``: ``from_scratch`` trains ``model`` itself with ``training``;
    otherwise a copy of it continues (from ``optimizer``'s state when given) for ``finetune['steps']`` steps
    or ``finetune['seconds']``, ``finetune['focus_fraction']`` of each batch around the cells that differ
    from ``before``. Returns ``(model, optimizer, history)``; the input model is untouched when fine-tuning,
    so the published one stays valid while this runs."""
    field = MarginField(grid, margin)
    if from_scratch:
        optimizer, history = train(model, dynamics, field, training)
        return model, optimizer, history
    if optimizer is None:                       # pretrained weights, no optimiser state yet
        optimizer = torch.optim.Adam(model.parameters(), lr=training.lr)
    settings = replace(training, steps=int(finetune["steps"]), seconds=finetune.get("seconds"),
                       focus=changed_focus(grid, before, margin),
                       focus_fraction=float(finetune.get("focus_fraction", 0.5)))
    return fine_tune(model, optimizer, dynamics, field, settings)


@dataclass
class Calibration:
    """The level shift ``delta`` [m] and what it was chosen from: the share of states called safe (``V > δ``)
    whose rollout still reached the failure set (``false_safe_rate``), and the share of sampled states
    whose rollout did (``unsafe_rate``)."""

    delta: float
    false_safe_rate: float
    unsafe_rate: float


def calibrate_shift(model: NeuralValue, dynamics: ControlAffineDynamics, margin: Callable[[Tensor], Tensor],
                    samples: int, horizon: float, false_safe_bound: float, dt: float = 0.05,
                    seed: int = 0) -> Calibration:
    """``samples`` uniform states on the model's box; each is rolled out for ``horizon`` s (Euler, ``dt``) under
    the network's safe control against its own worst-case disturbance, and ``δ`` is the smallest shift for
    which at most ``false_safe_bound`` of the states with ``V_θ > δ`` reach ``{g ≤ 0}``."""
    gen = torch.Generator().manual_seed(int(seed))
    s = sample_states(int(samples), model.lo.tolist(), model.hi.tolist(), gen, device=model.lo.device)
    tau = torch.full((len(s),), model.tau_max, device=s.device)
    with torch.no_grad():
        v0 = model(tau, s)
    pose, worst = s.clone(), margin(s)
    for _ in range(int(round(float(horizon) / dt))):
        _, _, p = model.value_and_gradient(tau, pose)
        pose = pose + dt * dynamics.dynamics(pose, dynamics.optimal_control(pose, p), dynamics.optimal_disturbance(pose, p))
        worst = torch.minimum(worst, margin(pose))
    unsafe = worst <= 0

    def false_safe(delta: float) -> float:
        called_safe = v0 > delta
        return float((unsafe & called_safe).sum()) / max(1, int(called_safe.sum()))

    delta = 0.0
    for candidate in torch.sort(v0[unsafe]).values.tolist() + [float("inf")]:
        delta = max(candidate, 0.0)
        if false_safe(delta) <= float(false_safe_bound):
            break
    return Calibration(delta, false_safe(delta), float(unsafe.float().mean()))
