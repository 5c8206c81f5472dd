"""One-sided (upwind) first derivatives on padded lines, and the ghost-cell boundary conditions.

A scheme takes values padded with ``width`` ghost cells on both ends of dimension ``dim`` and returns the
left- and right-biased derivative approximations ``(D⁻u, D⁺u)`` at the unpadded nodes. The schemes and
their constants follow the standard HJ literature (Osher & Fedkiw, *Level Set Methods*, ch. 3; Jiang & Peng
2000) and agree with hj_reachability's to rounding: first-order upwind, ENO2, WENO3 and WENO5 with the
un-scaled ``ε = 1e-6`` in the nonlinear weights.
"""
from __future__ import annotations

from typing import Callable

import torch
from torch import Tensor

WENO_EPS = 1e-6


def _sl(u: Tensor, dim: int, start: int, length: int) -> Tensor:
    return u.narrow(dim, start, length)


def _diffs(u: Tensor, dim: int, spacing: float) -> Tensor:
    n = u.shape[dim]
    return (_sl(u, dim, 1, n - 1) - _sl(u, dim, 0, n - 1)) / spacing


def upwind1(u: Tensor, dim: int, spacing: float) -> tuple[Tensor, Tensor]:
    """First-order upwind differences; ``u`` carries 1 ghost cell per side."""
    d = _diffs(u, dim, spacing)
    n = d.shape[dim] - 1
    return _sl(d, dim, 0, n), _sl(d, dim, 1, n)


def eno2(u: Tensor, dim: int, spacing: float) -> tuple[Tensor, Tensor]:
    """Second-order ENO: the smoother of two 3-point stencils; ``u`` carries 2 ghost cells per side.

    Ties keep the left-most stencil (as hj_reachability does).
    """
    d = _diffs(u, dim, spacing)            # n + 3 first differences d[k] between padded nodes k, k+1
    n = d.shape[dim] - 3
    s = _diffs(d, dim, 1.0)                # n + 2 undivided differences of d
    a = s.abs()
    d1, d2 = _sl(d, dim, 1, n), _sl(d, dim, 2, n)
    central = 0.5 * (d1 + d2)
    left = torch.where(_sl(a, dim, 1, n) < _sl(a, dim, 0, n), central, 1.5 * d1 - 0.5 * _sl(d, dim, 0, n))
    right = torch.where(_sl(a, dim, 2, n) < _sl(a, dim, 1, n), 1.5 * d2 - 0.5 * _sl(d, dim, 3, n), central)
    return left, right


def weno3(u: Tensor, dim: int, spacing: float) -> tuple[Tensor, Tensor]:
    """Third-order WENO (two 3-point stencils, ideal weights 1/3 and 2/3); 2 ghost cells per side.

    Written as ``central + ω · (one-sided − central)``: with ``s`` the differences of the first
    differences, ``one-sided − central = −(s_mid − s_side)/2`` and ``ω_side = 1/(1 + 2 q_side/q_mid)`` with
    ``q = (s² + ε)²`` — the textbook weights, in fewer tensor operations.
    """
    d = _diffs(u, dim, spacing)            # n + 3 first differences; backward difference at node i is d[i+1]
    n = d.shape[dim] - 3
    s = _diffs(d, dim, 1.0)                # n + 2
    q = (s.square() + WENO_EPS).square()
    s_left, s_mid, s_right = (_sl(s, dim, k, n) for k in range(3))
    q_left, q_mid, q_right = (_sl(q, dim, k, n) for k in range(3))
    central = 0.5 * (_sl(d, dim, 1, n) + _sl(d, dim, 2, n))
    left = central - 0.5 * (s_mid - s_left) * q_mid / (q_mid + 2.0 * q_left)
    right = central - 0.5 * (s_right - s_mid) * q_mid / (q_mid + 2.0 * q_right)
    return left, right


def _weno5_side(v1: Tensor, v2: Tensor, v3: Tensor, v4: Tensor, v5: Tensor) -> Tensor:
    p1 = v1 / 3.0 - 7.0 / 6.0 * v2 + 11.0 / 6.0 * v3
    p2 = -v2 / 6.0 + 5.0 / 6.0 * v3 + v4 / 3.0
    p3 = v3 / 3.0 + 5.0 / 6.0 * v4 - v5 / 6.0
    s1 = 13.0 / 12.0 * (v1 - 2 * v2 + v3).square() + 0.25 * (v1 - 4 * v2 + 3 * v3).square()
    s2 = 13.0 / 12.0 * (v2 - 2 * v3 + v4).square() + 0.25 * (v2 - v4).square()
    s3 = 13.0 / 12.0 * (v3 - 2 * v4 + v5).square() + 0.25 * (3 * v3 - 4 * v4 + v5).square()
    a1 = 0.1 / (s1 + WENO_EPS).square()
    a2 = 0.6 / (s2 + WENO_EPS).square()
    a3 = 0.3 / (s3 + WENO_EPS).square()
    return (a1 * p1 + a2 * p2 + a3 * p3) / (a1 + a2 + a3)


def weno5(u: Tensor, dim: int, spacing: float) -> tuple[Tensor, Tensor]:
    """Fifth-order WENO (Jiang & Peng); 3 ghost cells per side."""
    d = _diffs(u, dim, spacing)            # n + 5; backward difference at node i is d[i + 2]
    n = d.shape[dim] - 5
    v = [_sl(d, dim, k, n) for k in range(6)]
    left = _weno5_side(v[0], v[1], v[2], v[3], v[4])
    right = _weno5_side(v[5], v[4], v[3], v[2], v[1])
    return left, right


Scheme = Callable[[Tensor, int, float], "tuple[Tensor, Tensor]"]

SCHEMES: dict[str, tuple[Scheme, int]] = {
    "upwind1": (upwind1, 1),
    "eno2": (eno2, 2),
    "weno3": (weno3, 2),
    "weno5": (weno5, 3),
}


def scheme(name: str) -> tuple[Scheme, int]:
    """``(function, ghost width)`` of a scheme by name."""
    try:
        return SCHEMES[name]
    except KeyError:
        raise ValueError(f"unknown derivative scheme {name!r}; choose one of {sorted(SCHEMES)}") from None


# --- ghost cells --------------------------------------------------------------------------------------------
def pad_periodic(u: Tensor, dim: int, width: int) -> Tensor:
    n = u.shape[dim]
    return torch.cat([_sl(u, dim, n - width, width), u, _sl(u, dim, 0, width)], dim)


def _ramp(width: int, like: Tensor, dim: int, reverse: bool) -> Tensor:
    k = torch.arange(1, width + 1, dtype=like.dtype, device=like.device)
    if reverse:
        k = k.flip(0)
    shape = [1] * like.ndim
    shape[dim] = width
    return k.reshape(shape)


def pad_extrapolate(u: Tensor, dim: int, lo: int, hi: int) -> Tensor:
    """Linear extrapolation *away from zero*: the ghost values continue the edge slope's magnitude in the
    direction of the edge value's sign, so a boundary node never drags the zero level set out of the grid
    (hj_reachability's default). ``lo``/``hi`` ghost cells on the low/high end of ``dim``."""
    n = u.shape[dim]
    parts = []
    if lo:
        e, nb = _sl(u, dim, 0, 1), _sl(u, dim, 1, 1)
        parts.append(e + torch.sign(e) * (e - nb).abs() * _ramp(lo, u, dim, reverse=True))
    parts.append(u)
    if hi:
        e, nb = _sl(u, dim, n - 1, 1), _sl(u, dim, n - 2, 1)
        parts.append(e + torch.sign(e) * (e - nb).abs() * _ramp(hi, u, dim, reverse=False))
    return torch.cat(parts, dim) if len(parts) > 1 else u
