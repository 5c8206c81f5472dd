"""The Lax-Friedrichs numerical Hamiltonian of the backward (τ = −t) avoid problem."""
from __future__ import annotations

from typing import Callable, Sequence

import torch
from torch import Tensor


def lax_friedrichs_rate(hamiltonian: Callable[[Tensor], Tensor], left: Sequence[Tensor], right: Sequence[Tensor],
                        alpha: Sequence[Tensor | float]) -> Tensor:
    """``dV/dτ = H(s, (p⁻ + p⁺)/2) + Σ_i α_i (p⁺_i − p⁻_i)/2``.

    ``left``/``right`` are the one-sided derivatives per dimension (each shaped like the values), ``alpha``
    the dissipation bounds ``α_i ≥ max|∂H/∂p_i|`` per dimension (tensors broadcastable to the values, or
    floats). In τ the dissipation term is a diffusion, which is what makes the scheme monotone.
    """
    p = torch.stack([0.5 * (l + r) for l, r in zip(left, right)], -1)
    rate = hamiltonian(p)
    for l, r, a in zip(left, right, alpha):
        rate = rate + 0.5 * a * (r - l)
    return rate
