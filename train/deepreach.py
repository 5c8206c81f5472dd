"""DeepReach-style self-supervised training of :class:`models.neural_value.NeuralValue`, and online
fine-tuning from previous weights.

Loss = mean |HJI-VI residual| on states and τ sampled from a curriculum ``τ ∈ [0, τ_max · progress]``
+ ``boundary_weight`` · mean |V(0, s) − g(s)|; the first ``pretrain_steps`` train the boundary alone.
Fine-tuning continues from the previous weights *and optimiser* on the new margin, sampling a share of
states densely around the changed region, under an iteration / wall-time budget.

A library (no I/O beyond an optional TensorBoard ``writer``); its CLI is :mod:`safelang.pretrain`.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import torch
from torch import Tensor

from models.neural_value import NeuralValue, hji_residual
from solvers.dynamics import ControlAffineDynamics


@dataclass
class TrainSettings:
    steps: int = 2000
    pretrain_steps: int = 200
    curriculum_fraction: float = 0.5      # share of the post-pretraining steps (or of the seconds budget) over
                                          # which τ grows to τ_max; 0: the whole horizon at once (fine-tuning)
    batch: int = 4096
    lr: float = 1e-3
    boundary_weight: float = 1.0
    seconds: float | None = None          # wall-time budget (None: run all steps)
    focus: tuple[float, float, float, float] | None = None     # (x0, x1, y0, y1) to sample densely
    focus_fraction: float = 0.5
    band: float | None = 0.6              # also sample near the failure boundary, 0 ≤ g < band [m] ...
    band_fraction: float = 0.5            # ... for this share of the batch (where the tube grows)
    seed: int = 0


@dataclass
class TrainHistory:
    steps: int = 0
    seconds: float = 0.0
    loss: list[float] = field(default_factory=list)
    agreement: list[tuple[int, float, float]] = field(default_factory=list)   # (step, seconds, sign agreement)


def sample_states(n: int, lo: Sequence[float], hi: Sequence[float], gen: torch.Generator,
                  focus=None, focus_fraction: float = 0.5, device: torch.device | str | None = None) -> Tensor:
    """``(n, 3)`` states uniform on the (x, y) box × [-π, π); a share drawn from the ``focus`` box. Drawn
    with the CPU generator ``gen`` (the same states on every device), then moved to ``device``."""
    u = torch.rand(n, 3, generator=gen)
    lo_t = torch.tensor([lo[0], lo[1], -torch.pi])
    hi_t = torch.tensor([hi[0], hi[1], torch.pi])
    s = lo_t + u * (hi_t - lo_t)
    if focus is not None:
        k = int(n * focus_fraction)
        x0, x1, y0, y1 = focus
        s[:k, 0] = x0 + u[:k, 0] * (x1 - x0)
        s[:k, 1] = y0 + u[:k, 1] * (y1 - y0)
    return s.to(device) if device is not None else s


def near_boundary(s: Tensor, margin, band: float, fraction: float, lo, hi, gen: torch.Generator) -> Tensor:
    """Replace the last ``fraction`` of ``s`` by states with ``0 ≤ g(s) < band`` (rejection sampling from
    the box): the HJI residual is non-zero only where the tube grows, next to the failure set."""
    k = int(len(s) * fraction)
    if k == 0:
        return s
    with torch.no_grad():
        pool = sample_states(8 * k, lo, hi, gen, device=s.device)
        g = margin(pool)
        near = pool[(g >= 0) & (g < band)][:k]
    if len(near):
        s = s.clone()
        s[len(s) - len(near):] = near
    return s


def sign_agreement(model: NeuralValue, states: Tensor, reference: Tensor) -> float:
    """Share of ``states`` where ``V_θ ≤ 0`` agrees with ``reference ≤ 0``."""
    with torch.no_grad():
        v = model(torch.full(states.shape[:-1], model.tau_max, device=states.device), states)
    return float(((v <= 0) == (reference <= 0)).float().mean())


def train(model: NeuralValue, dynamics: ControlAffineDynamics, margin: Callable[[Tensor], Tensor],
          settings: TrainSettings, optimizer: torch.optim.Optimizer | None = None,
          reference: tuple[Tensor, Tensor] | None = None, writer=None, log_every: int = 100,
          pretrain: bool = True) -> tuple[torch.optim.Optimizer, TrainHistory]:
    """Train ``model`` on ``margin`` (its ``margin`` attribute is set to it). ``reference`` = (states,
    values) of a grid solution to log sign agreement against; ``writer`` a TensorBoard SummaryWriter.
    Returns the optimiser (pass it back to fine-tune) and the history."""
    model.margin = margin
    opt = optimizer or torch.optim.Adam(model.parameters(), lr=settings.lr)
    gen = torch.Generator().manual_seed(settings.seed)
    lo, hi, device = model.lo.tolist(), model.hi.tolist(), model.lo.device
    history, start = TrainHistory(), time.perf_counter()
    pre = settings.pretrain_steps if pretrain else 0
    ramp = max(1, int((settings.steps - pre) * settings.curriculum_fraction))
    for step in range(settings.steps):
        s = sample_states(settings.batch, lo, hi, gen, settings.focus, settings.focus_fraction, device)
        if settings.band is not None:
            s = near_boundary(s, margin, settings.band, settings.band_fraction, lo, hi, gen)
        zero = torch.zeros(settings.batch, device=device)
        boundary = (model(zero, s) - margin(s)).abs().mean()
        if step < pre:
            loss = boundary
        else:
            if settings.curriculum_fraction <= 0:
                progress = 1.0
            elif settings.seconds is not None:          # a time budget: the curriculum follows the clock
                progress = min(1.0, (time.perf_counter() - start) / (settings.curriculum_fraction * settings.seconds))
            else:
                progress = min(1.0, (step - pre + 1) / ramp)
            tau = torch.rand(settings.batch, generator=gen).to(device) * model.tau_max * progress
            residual = hji_residual(model, dynamics, margin, tau, s).abs().mean()
            loss = residual + settings.boundary_weight * boundary
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        history.loss.append(float(loss.detach()))
        history.steps = step + 1
        history.seconds = time.perf_counter() - start
        if writer is not None and step % 10 == 0:
            writer.add_scalar("train/loss", float(loss.detach()), step)
        if reference is not None and (step % log_every == 0 or step == settings.steps - 1):
            agree = sign_agreement(model, *reference)
            history.agreement.append((step, history.seconds, agree))
            if writer is not None:
                writer.add_scalar("train/sign_agreement", agree, step)
        if settings.seconds is not None and history.seconds >= settings.seconds:
            break
    return opt, history


def fine_tune(model: NeuralValue, optimizer: torch.optim.Optimizer, dynamics: ControlAffineDynamics,
              margin: Callable[[Tensor], Tensor], settings: TrainSettings, **kwargs):
    """Continue training a *copy* of ``model`` (and of its optimiser state) on a new margin, without
    boundary pretraining; returns ``(model, optimizer, history)`` — the caller publishes atomically."""
    from dataclasses import replace

    new = copy.deepcopy(model)
    opt = torch.optim.Adam(new.parameters(), lr=settings.lr)
    opt.load_state_dict(optimizer.state_dict())
    settings = replace(settings, curriculum_fraction=0.0)        # the model already spans the horizon
    opt, history = train(new, dynamics, margin, settings, optimizer=opt, pretrain=False, **kwargs)
    return new, opt, history
