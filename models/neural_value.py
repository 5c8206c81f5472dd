"""A DeepReach-style neural value function V_θ(τ, s) (Bansal & Tomlin 2021): a SIREN on normalised inputs.

``V(τ, s) = g(s) + scale · net(τ/τ_max, x̂, ŷ, cos θ, sin θ)`` — the network learns a residual on the
failure margin, heading enters as (cos θ, sin θ) so the value wraps, and everything is batched torch with
autograd gradients. The margin ``g`` is any callable ``g(s) -> (...)`` (e.g. the failure-set map sampled by
interpolation, :class:`MarginField`).
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import torch
from torch import Tensor, nn

from solvers.dynamics import ControlAffineDynamics
from solvers.grid import Grid


class Sine(nn.Module):
    def __init__(self, omega: float) -> None:
        super().__init__()
        self.omega = omega

    def forward(self, x: Tensor) -> Tensor:
        return torch.sin(self.omega * x)


def siren(inputs: int, hidden: int, layers: int, omega: float = 30.0) -> nn.Sequential:
    """SIREN MLP with DeepReach's initialisation: U(±1/n) first layer, U(±√(6/n)/ω) after, linear output."""
    mods, width = [], inputs
    for k in range(layers):
        lin = nn.Linear(width, hidden)
        bound = 1.0 / width if k == 0 else math.sqrt(6.0 / width) / omega
        nn.init.uniform_(lin.weight, -bound, bound)
        mods += [lin, Sine(omega)]
        width = hidden
    out = nn.Linear(width, 1)
    nn.init.uniform_(out.weight, -math.sqrt(6.0 / width) / omega, math.sqrt(6.0 / width) / omega)
    nn.init.zeros_(out.bias)
    return nn.Sequential(*mods, out)


class MarginField:
    """The failure margin ``g`` [m] as a callable of states, from a grid margin (e.g.
    :func:`solvers.grid.signed_distance`), multilinearly interpolated (so autograd gives its gradient);
    off the grid it is the nearest boundary value minus the distance to the grid (outside is failure)."""

    def __init__(self, grid: Grid, margin: Tensor) -> None:
        m = margin if margin.ndim == grid.ndim else margin[..., None].expand(grid.shape)
        self.grid, self.margin = grid, m.contiguous()

    def __call__(self, s: Tensor) -> Tensor:
        snapped = self.grid.snap(s)
        g = self.grid.interpolate(self.margin.to(s.dtype), snapped)
        return g - (s[..., :2] - snapped[..., :2]).norm(dim=-1)


class NeuralValue(nn.Module):
    """``V_θ(τ, s)`` for the unicycle state ``(x, y, θ)`` on the box ``lo..hi`` (x, y) [m].

    Args:
        lo, hi: the (x, y) extent used to normalise positions to [-1, 1].
        tau_max: the horizon [s] that τ is normalised by; ``value(s)`` is ``V(tau_max, s)``.
        hidden, layers, omega: SIREN width, depth and frequency (a CPU-sized default).
        scale: output scale of the residual [m].
    """

    def __init__(self, lo: Sequence[float], hi: Sequence[float], tau_max: float = 3.0, hidden: int = 64,
                 layers: int = 3, omega: float = 10.0, scale: float = 0.5) -> None:
        super().__init__()
        self.register_buffer("lo", torch.tensor(lo[:2], dtype=torch.float32))
        self.register_buffer("hi", torch.tensor(hi[:2], dtype=torch.float32))
        self.tau_max, self.scale = float(tau_max), float(scale)
        self.net = siren(5, hidden, layers, omega)
        self.margin: Callable[[Tensor], Tensor] | None = None

    def features(self, tau: Tensor, s: Tensor) -> Tensor:
        xy = 2 * (s[..., :2] - self.lo) / (self.hi - self.lo) - 1
        return torch.cat([(tau / self.tau_max)[..., None], xy, torch.cos(s[..., 2:3]), torch.sin(s[..., 2:3])], -1)

    def forward(self, tau: Tensor, s: Tensor) -> Tensor:
        """``V(τ, s)`` ``(...)`` for τ ``(...)`` [s] and states ``(..., 3)``."""
        if self.margin is None:
            raise RuntimeError("set .margin (a callable g(s)) before evaluating the value")
        return self.margin(s) + self.scale * self.net(self.features(tau, s)).squeeze(-1)

    def value(self, s: Tensor) -> Tensor:
        s = torch.as_tensor(s, dtype=torch.float32, device=self.lo.device)
        with torch.no_grad():
            v = self(torch.full(s.shape[:-1], self.tau_max, device=s.device), torch.nan_to_num(s))
        return torch.where(torch.isfinite(s).all(-1), v, torch.full_like(v, float("-inf")))

    def value_and_gradient(self, tau: Tensor, s: Tensor, create_graph: bool = False) -> tuple[Tensor, Tensor, Tensor]:
        """``V``, ``∂V/∂τ`` and ``∇_s V`` by autograd (the margin is treated as a constant field in τ)."""
        tau = tau.detach().requires_grad_(True)
        s = s.detach().requires_grad_(True)
        with torch.enable_grad():
            v = self(tau, s)
            d_tau, d_s = torch.autograd.grad(v.sum(), (tau, s), create_graph=create_graph)
        return v, d_tau, d_s

    def gradient(self, s: Tensor) -> Tensor:
        s = torch.as_tensor(s, dtype=torch.float32, device=self.lo.device)
        _, _, grad = self.value_and_gradient(torch.full(s.shape[:-1], self.tau_max, device=s.device),
                                             torch.nan_to_num(s))
        return torch.where(torch.isfinite(s).all(-1, keepdim=True), grad, torch.full_like(grad, float("nan")))

    def safe_control(self, s: Tensor, dynamics: ControlAffineDynamics) -> Tensor:
        return dynamics.optimal_control(torch.as_tensor(s, dtype=torch.float32, device=self.lo.device), self.gradient(s))


def hji_residual(value_fn: Callable[[Tensor, Tensor], Tensor], dynamics: ControlAffineDynamics,
                 margin: Callable[[Tensor], Tensor], tau: Tensor, s: Tensor, create_graph: bool = True) -> Tensor:
    """The avoid problem's HJI-VI residual in τ = −t: ``min(H(s, ∇V) − ∂_τV, g(s) − V)`` ``(...)``.

    Zero for the exact value function (``V_τ = H`` where ``V < g``; ``V = g`` with ``H − V_τ ≥ 0`` on the
    failure boundary). DeepReach writes the same condition in backward time t as ``min(D_tV + H, l − V)``.
    """
    tau = tau.detach().requires_grad_(True)
    s = s.detach().requires_grad_(True)
    with torch.enable_grad():
        v = value_fn(tau, s)
        d_tau, d_s = torch.autograd.grad(v.sum(), (tau, s), create_graph=create_graph)
    return torch.minimum(dynamics.hamiltonian(s, d_s) - d_tau, margin(s) - v)
