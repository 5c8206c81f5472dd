"""Control- and disturbance-affine dynamics for Hamilton-Jacobi reachability.

Every system here has the form ``ṡ = f(s) + G(s) a + D(s) d`` with box-bounded control ``a`` and disturbance
``d``. The reachability game is the *avoid* game of the paper: the control maximises the value (stays away
from the failure set), the disturbance minimises it. All methods are batched: they take ``(..., n)`` tensors
and keep the leading batch shape; dtype and device come from the inputs.
"""
from __future__ import annotations


import math

import torch
from torch import Tensor


class ControlAffineDynamics:
    """``ṡ = f(s) + G(s) a + D(s) d`` with ``a ∈ [control_lo, control_hi]``, ``d ∈ [dist_lo, dist_hi]``.

    Subclasses implement :meth:`drift` ``(..., n)``, :meth:`control_matrix` ``(..., n, m)`` and
    :meth:`disturbance_matrix` ``(..., n, k)``; everything else follows from the affine structure and may be
    overridden with closed forms for speed.
    """

    state_dim: int
    control_dim: int
    disturbance_dim: int
    periodic_dims: tuple[int, ...] = ()

    def __init__(self, control_lo, control_hi, dist_lo, dist_hi) -> None:
        self.control_lo = torch.as_tensor(control_lo, dtype=torch.float64)
        self.control_hi = torch.as_tensor(control_hi, dtype=torch.float64)
        self.dist_lo = torch.as_tensor(dist_lo, dtype=torch.float64)
        self.dist_hi = torch.as_tensor(dist_hi, dtype=torch.float64)
        if (self.control_lo > self.control_hi).any() or (self.dist_lo > self.dist_hi).any():
            raise ValueError("control and disturbance bounds need lo <= hi in every component")

    # --- the model -----------------------------------------------------------------------------------------
    def drift(self, s: Tensor) -> Tensor:
        raise NotImplementedError

    def control_matrix(self, s: Tensor) -> Tensor:
        raise NotImplementedError

    def disturbance_matrix(self, s: Tensor) -> Tensor:
        raise NotImplementedError

    # --- derived, batched ----------------------------------------------------------------------------------
    def _bounds(self, ref: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        kw = dict(dtype=ref.dtype, device=ref.device)
        return (self.control_lo.to(**kw), self.control_hi.to(**kw), self.dist_lo.to(**kw), self.dist_hi.to(**kw))

    def dynamics(self, s: Tensor, a: Tensor, d: Tensor | None = None) -> Tensor:
        """State derivative ``(..., n)`` for states ``(..., n)``, controls ``(..., m)``, disturbances ``(..., k)``
        (``None`` means zero disturbance)."""
        out = self.drift(s) + (self.control_matrix(s) @ a.unsqueeze(-1)).squeeze(-1)
        if d is not None:
            out = out + (self.disturbance_matrix(s) @ d.unsqueeze(-1)).squeeze(-1)
        return out

    def _control_direction(self, s: Tensor, p: Tensor) -> Tensor:
        return (p.unsqueeze(-2) @ self.control_matrix(s)).squeeze(-2)

    def _disturbance_direction(self, s: Tensor, p: Tensor) -> Tensor:
        return (p.unsqueeze(-2) @ self.disturbance_matrix(s)).squeeze(-2)

    def optimal_control(self, s: Tensor, p: Tensor) -> Tensor:
        """``argmax_a p·f(s, a, d)`` ``(..., m)`` for costates ``p = ∇V`` ``(..., n)`` (ties go to the upper bound)."""
        lo, hi, _, _ = self._bounds(p)
        return torch.where(self._control_direction(s, p) >= 0, hi, lo)

    def optimal_disturbance(self, s: Tensor, p: Tensor) -> Tensor:
        """``argmin_d p·f(s, a, d)`` ``(..., k)`` — the worst case for safety."""
        _, _, lo, hi = self._bounds(p)
        return torch.where(self._disturbance_direction(s, p) >= 0, lo, hi)

    def hamiltonian(self, s: Tensor, p: Tensor) -> Tensor:
        """``H(s, p) = max_a min_d p·f(s, a, d)`` ``(...)``."""
        clo, chi, dlo, dhi = self._bounds(p)
        c = self._control_direction(s, p)
        e = self._disturbance_direction(s, p)
        return ((p * self.drift(s)).sum(-1) + torch.maximum(clo * c, chi * c).sum(-1)
                + torch.minimum(dlo * e, dhi * e).sum(-1))

    def dissipation_bound(self, s: Tensor) -> Tensor:
        """Per-dimension bound ``α_i(s) ≥ max_p |∂H/∂p_i|`` ``(..., n)`` for Lax-Friedrichs dissipation:
        ``|f_i| + Σ_j |G_ij| max|a_j| + Σ_k |D_ik| max|d_k|``."""
        clo, chi, dlo, dhi = self._bounds(s)
        amax = torch.maximum(clo.abs(), chi.abs())
        dmax = torch.maximum(dlo.abs(), dhi.abs())
        return (self.drift(s).abs() + (self.control_matrix(s).abs() @ amax.unsqueeze(-1)).squeeze(-1)
                + (self.disturbance_matrix(s).abs() @ dmax.unsqueeze(-1)).squeeze(-1))

    def hamiltonian_on(self, s: Tensor):
        """A function ``p -> H(s, p)`` for fixed states ``s`` (the solver's grid), with the state-dependent
        terms precomputed. Subclasses override this with closed forms; the default closes over ``s``."""
        return lambda p: self.hamiltonian(s, p)

    def rollout(self, s0: Tensor, actions: Tensor, dt: float) -> Tensor:
        """Explicit-Euler trajectories without disturbance: ``s_{t+1} = s_t + dt f(s_t, a_t, 0)``.

        ``s0`` ``(..., n)``, ``actions`` ``(..., T, m)`` → states ``(..., T+1, n)`` (``s0`` first).
        """
        states = [s0]
        for t in range(actions.shape[-2]):
            states.append(states[-1] + dt * self.dynamics(states[-1], actions[..., t, :]))
        return torch.stack(states, -2)


def wrap_angle(theta: Tensor) -> Tensor:
    """Angles wrapped to ``[-π, π)``."""
    return torch.remainder(theta + math.pi, 2 * math.pi) - math.pi


def _box(lo: float, hi: float, dim: int) -> tuple[list[float], list[float]]:
    return [lo] * dim, [hi] * dim


class Unicycle3D(ControlAffineDynamics):
    """The paper's unicycle, Eq. (6): ``ṗx = v cosθ + dx``, ``ṗy = v sinθ + dy``, ``θ̇ = ω``.

    State ``(x, y, θ)`` [m, m, rad], control ``(v, ω)`` with ``v ∈ [v_min, v_max]`` [m/s] and
    ``|ω| ≤ w_max`` [rad/s], disturbance ``(dx, dy)`` with ``|d_i| ≤ d_max`` [m/s].
    """

    state_dim, control_dim, disturbance_dim = 3, 2, 2
    periodic_dims = (2,)

    def __init__(self, v_min: float = 0.1, v_max: float = 1.0, w_max: float = 1.0, d_max: float = 0.1) -> None:
        if w_max < 0 or d_max < 0:
            raise ValueError(f"w_max and d_max must be non-negative, got w_max={w_max}, d_max={d_max}")
        super().__init__([v_min, -w_max], [v_max, w_max], *_box(-d_max, d_max, 2))
        self.v_min, self.v_max, self.w_max, self.d_max = float(v_min), float(v_max), float(w_max), float(d_max)

    def __repr__(self) -> str:
        return f"Unicycle3D(v_min={self.v_min}, v_max={self.v_max}, w_max={self.w_max}, d_max={self.d_max})"

    def drift(self, s: Tensor) -> Tensor:
        return torch.zeros_like(s)

    def control_matrix(self, s: Tensor) -> Tensor:
        c, sn = torch.cos(s[..., 2]), torch.sin(s[..., 2])
        z, o = torch.zeros_like(c), torch.ones_like(c)
        return torch.stack([torch.stack([c, z], -1), torch.stack([sn, z], -1), torch.stack([z, o], -1)], -2)

    def disturbance_matrix(self, s: Tensor) -> Tensor:
        eye = torch.eye(3, 2, dtype=s.dtype, device=s.device)
        return eye.expand(*s.shape[:-1], 3, 2)

    def dynamics(self, s: Tensor, a: Tensor, d: Tensor | None = None) -> Tensor:
        th = s[..., 2]
        v, w = a[..., 0], a[..., 1]
        out = torch.stack([v * torch.cos(th), v * torch.sin(th), w], -1)
        if d is not None:
            out = out + torch.nn.functional.pad(d, (0, 1))
        return out

    def rollout(self, s0: Tensor, actions: Tensor, dt: float) -> Tensor:
        """The explicit-Euler rollout of the base class in closed form (cumulative sums, no loop over T);
        headings are wrapped to ``[-π, π)``. The states are a ``(..., T+1, 3)`` view of channel-first memory
        ``(3, ..., T+1)``, so per-component work on them (costs, look-ups) runs over contiguous planes."""
        v, w = actions[..., 0], actions[..., 1]                                 # (..., T)
        x0, y0, th0 = (c[..., None].expand_as(w[..., :1]) for c in s0.unbind(-1))
        theta = torch.cumsum(torch.cat([th0, w * dt], -1), -1)                  # (..., T+1), the start first
        step = v * dt                  # cos / sin over whole contiguous rows: 3x faster than over a slice
        x = torch.cumsum(torch.cat([x0, step * torch.cos(theta)[..., :-1]], -1), -1)
        y = torch.cumsum(torch.cat([y0, step * torch.sin(theta)[..., :-1]], -1), -1)
        theta = theta - torch.floor(theta * (0.5 / math.pi) + 0.5) * (2 * math.pi)   # wrapped to [-π, π)
        return torch.stack([x, y, theta]).movedim(0, -1)

    def hold(self, s: Tensor, a: Tensor, t: Tensor) -> Tensor:
        """Exact states after holding the control ``a`` for times ``t`` with zero disturbance (zero-order hold).

        ``s`` ``(..., 3)``, ``a`` ``(..., 2)``, ``t`` ``(J,)`` [s] → ``(..., J, 3)``, headings wrapped. The arc
        ``Δx = v t cos(θ + ωt/2) sinc(ωt/2)`` (and ``sin`` for ``Δy``) is exact, also for ``ω → 0``. A
        disturbance ``d(·)`` with ``|d_i| ≤ d_max`` moves the position by exactly ``∫d``, which lies in the box
        of half-width ``d_max t`` (it does not touch the heading): see :meth:`disturbance_reach`.
        """
        t = torch.as_tensor(t, dtype=s.dtype, device=s.device)
        th, v, w = s[..., 2:3], a[..., 0:1], a[..., 1:2]
        half = w * t / 2                                                     # (..., J)
        arc = v * t * torch.sinc(half / math.pi)
        mid = th + half
        return torch.stack([s[..., 0:1] + arc * torch.cos(mid), s[..., 1:2] + arc * torch.sin(mid),
                            wrap_angle(th + 2 * half)], -1)

    def disturbance_reach(self, t: float) -> tuple[float, float, float]:
        """Half-widths ``(…, n)`` of the box the disturbance can displace the state by within ``t`` seconds."""
        return (self.d_max * t, self.d_max * t, 0.0)

    def _heading_costate(self, s: Tensor, p: Tensor) -> Tensor:
        return p[..., 0] * torch.cos(s[..., 2]) + p[..., 1] * torch.sin(s[..., 2])

    def hamiltonian(self, s: Tensor, p: Tensor) -> Tensor:
        c = self._heading_costate(s, p)
        return (torch.maximum(self.v_min * c, self.v_max * c) + self.w_max * p[..., 2].abs()
                - self.d_max * (p[..., 0].abs() + p[..., 1].abs()))

    def hamiltonian_on(self, s: Tensor):
        cos, sin = torch.cos(s[..., 2]), torch.sin(s[..., 2])
        v_min, v_max, w_max, d_max = self.v_min, self.v_max, self.w_max, self.d_max

        def ham(p: Tensor) -> Tensor:
            c = p[..., 0] * cos + p[..., 1] * sin
            return (torch.maximum(v_min * c, v_max * c) + w_max * p[..., 2].abs()
                    - d_max * (p[..., 0].abs() + p[..., 1].abs()))

        return ham

    def dissipation_bound(self, s: Tensor) -> Tensor:
        vmax = max(abs(self.v_min), abs(self.v_max))
        th = s[..., 2]
        return torch.stack([vmax * torch.cos(th).abs() + self.d_max, vmax * torch.sin(th).abs() + self.d_max,
                            torch.full_like(th, self.w_max)], -1)


class Integrator2D(ControlAffineDynamics):
    """A planar single integrator with disturbance, ``ṡ = a + d``, ``|a_i| ≤ u_max``, ``|d_i| ≤ d_max``.

    It has closed-form reachable tubes, which makes it the solver's analytic test system: with
    ``u_max ≥ d_max`` the control cancels any disturbance and the tube equals the failure set; with
    ``d_max > u_max`` the tube of an axis-aligned square grows by ``(d_max − u_max) τ`` in the ∞-norm.
    """

    state_dim, control_dim, disturbance_dim = 2, 2, 2
    periodic_dims = ()

    def __init__(self, u_max: float = 1.0, d_max: float = 0.0) -> None:
        if u_max < 0 or d_max < 0:
            raise ValueError(f"u_max and d_max must be non-negative, got u_max={u_max}, d_max={d_max}")
        super().__init__(*_box(-u_max, u_max, 2), *_box(-d_max, d_max, 2))
        self.u_max, self.d_max = float(u_max), float(d_max)

    def __repr__(self) -> str:
        return f"Integrator2D(u_max={self.u_max}, d_max={self.d_max})"

    def drift(self, s: Tensor) -> Tensor:
        return torch.zeros_like(s)

    def control_matrix(self, s: Tensor) -> Tensor:
        return torch.eye(2, dtype=s.dtype, device=s.device).expand(*s.shape[:-1], 2, 2)

    disturbance_matrix = control_matrix

    def hamiltonian(self, s: Tensor, p: Tensor) -> Tensor:
        return (self.u_max - self.d_max) * p.abs().sum(-1)

    def hamiltonian_on(self, s: Tensor):
        rate = self.u_max - self.d_max
        return lambda p: rate * p.abs().sum(-1)

    def dissipation_bound(self, s: Tensor) -> Tensor:
        return torch.full_like(s, self.u_max + self.d_max)
