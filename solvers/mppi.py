"""Model Predictive Path Integral control (Williams et al. 2016; 2017, Alg. 2), batched over robots.

One :meth:`MPPI.command` samples ``K`` perturbed control sequences per robot, rolls them all out at once
(``(B, K, T+1, n)`` states, the dynamics' ``rollout``), scores them with the cost callable, and moves the
nominal sequence by the exponentially weighted mean perturbation. Controls are clamped to their bounds
before the rollout, so the cost and the update see the controls that would actually be applied. The
nominal sequence is shifted by one step and reused by the next call (warm start).
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import torch
from torch import Tensor

from solvers.compiled import compile_releasing_gil
from solvers.dynamics import ControlAffineDynamics

Cost = Callable[[Tensor, Tensor], Tensor]


def savgol_coefficients(window: int, order: int) -> np.ndarray:
    """Savitzky–Golay smoothing coefficients (the fitted polynomial's value at the window centre)."""
    if window < 3 or window % 2 == 0 or order >= window:
        raise ValueError(f"Savitzky-Golay needs an odd window >= 3 larger than the order, got {window}, {order}")
    half = window // 2
    vander = np.vander(np.arange(-half, half + 1, dtype=np.float64), order + 1, increasing=True)
    return np.linalg.pinv(vander)[0]


class MPPI:
    """Sampling-based MPC with the MPPI update.

    Args:
        dynamics: a :class:`~solvers.dynamics.ControlAffineDynamics` (its ``rollout`` is used, without
            disturbance) — or any object with ``rollout(s0 (..., n), actions (..., T, m), dt)``.
        cost: ``cost(states (B, K, T+1, n), actions (B, K, T, m)[, context]) -> (B, K)`` (see :mod:`solvers.costs`);
            called with the ``context`` of :meth:`command` when one is given.
        num_samples: ``K`` sampled sequences per robot.
        horizon: ``T`` steps of ``dt`` seconds.
        noise_sigma: per-control standard deviations ``(m,)`` or a covariance ``(m, m)``.
        temperature: ``λ`` of the exponential weights (and of the control-cost term).
        u_min, u_max: control bounds ``(m,)``; default to the dynamics' control box.
        noise_mu: mean of the sampling noise ``(m,)`` (e.g. a forward bias when ``v`` is bounded below).
        u_init: control appended after each shift, and the initial sequence; defaults to 0 clamped.
        control_cost: weight ``γ`` of MPPI's information-theoretic control cost ``γ Σ_t u_tᵀ Σ⁻¹ ε_t``
            (Williams et al. 2017: ``γ = λ(1 − α)``; pytorch_mppi uses ``γ = λ``, Nav2 defaults to 0.015, which
            regularises far less towards zero controls); 0 disables it.
        smoothing: odd Savitzky–Golay window over the updated sequence (as Nav2's MPPI), or ``None``.
        seed: robot ``b`` draws its noise from a generator seeded ``seed + b``, so a batched call equals
            ``B`` single-robot planners seeded ``seed, seed+1, ...``.
        device, dtype: of the planner's tensors.
        compile: fuse the rollout and the cost with ``torch.compile`` (seconds to compile per batch size;
            the cost callable must be traceable); the noise and the weighted update stay eager.
    """

    def __init__(self, dynamics: ControlAffineDynamics, cost: Cost, num_samples: int = 1024, horizon: int = 30,
                 dt: float = 0.1, noise_sigma: Sequence[float] | Tensor = (0.5, 0.8), temperature: float = 1.0,
                 u_min: Sequence[float] | None = None, u_max: Sequence[float] | None = None,
                 noise_mu: Sequence[float] | None = None, u_init: Sequence[float] | None = None,
                 control_cost: float = 0.015, smoothing: int | None = None, smoothing_order: int = 2,
                 seed: int = 0, device: torch.device | str | None = None,
                 dtype: torch.dtype = torch.float32, compile: bool = False) -> None:
        if num_samples < 1 or horizon < 1 or not dt > 0 or not temperature > 0:
            raise ValueError("num_samples and horizon must be >= 1, dt and temperature > 0; got "
                             f"{num_samples}, {horizon}, {dt}, {temperature}")
        self.dynamics, self.cost = dynamics, cost
        self.K, self.T, self.dt, self.lam = int(num_samples), int(horizon), float(dt), float(temperature)
        self.control_cost, self.seed = float(control_cost), int(seed)
        kw = dict(device=torch.device(device) if device is not None else None, dtype=dtype)
        lo = dynamics.control_lo if u_min is None else u_min
        hi = dynamics.control_hi if u_max is None else u_max
        self.u_min, self.u_max = torch.as_tensor(lo, **kw).clone(), torch.as_tensor(hi, **kw).clone()
        m = self.u_min.numel()
        self._bounds = list(zip(self.u_min.tolist(), self.u_max.tolist()))
        if (self.u_min > self.u_max).any():
            raise ValueError(f"u_min {self.u_min.tolist()} exceeds u_max {self.u_max.tolist()}")
        sigma = torch.as_tensor(noise_sigma, dtype=torch.float64)
        cov = torch.diag(sigma.square()) if sigma.ndim == 1 else sigma
        if cov.shape != (m, m):
            raise ValueError(f"noise_sigma must be ({m},) standard deviations or a ({m}, {m}) covariance")
        self.noise_chol = torch.linalg.cholesky(cov).to(**kw)
        self.noise_precision = torch.linalg.inv(cov).to(**kw)
        self._diagonal = bool((cov == torch.diag(cov.diagonal())).all())
        self._sigma = cov.diagonal().sqrt().tolist()
        self.noise_mu = torch.zeros(m, **kw) if noise_mu is None else torch.as_tensor(noise_mu, **kw)
        self._mu = self.noise_mu.tolist()
        init = torch.zeros(m, **kw) if u_init is None else torch.as_tensor(u_init, **kw)
        self.u_init = torch.maximum(torch.minimum(init, self.u_max), self.u_min)
        self.smoothing = None
        if smoothing:
            coeffs = savgol_coefficients(int(smoothing), int(smoothing_order))
            self.smoothing = torch.as_tensor(coeffs, **kw).reshape(1, 1, -1)
        self.device, self.dtype = kw["device"], dtype
        # rollout + cost fused by torch.compile (static shapes; the noise is drawn outside it)
        if compile:
            self._score = compile_releasing_gil(self._score, dynamic=False)
        self.U: Tensor | None = None                  # nominal sequence (B, T, m)
        self.last_costs: Tensor | None = None         # sample costs (B, K) of the last command
        self._generators: list[torch.Generator] = []

    def reset(self) -> None:
        """Forget the nominal sequence and restart every robot's noise stream from its seed."""
        self.U, self._generators = None, []

    # --- one planning step -------------------------------------------------------------------------------
    def command(self, state: Tensor, context=None) -> Tensor:
        """The action to apply now: ``(m,)`` for a state ``(n,)``, ``(B, m)`` for states ``(B, n)``.
        ``context`` (e.g. a :class:`solvers.costs.PlanContext`: goal, cost map) goes to every cost call."""
        s = torch.as_tensor(state, device=self.device, dtype=self.dtype)
        single = s.ndim == 1
        s = s.reshape(-1, s.shape[-1])
        B = s.shape[0]
        if self.U is None or self.U.shape[0] != B:
            self.U = self.u_init.expand(B, self.T, -1).clone()
            self._generators = []
        noise = self._sample(B)                                          # (B, m, K, T)
        U, costs = self._improve(s, self.U, noise, context)
        action = U[:, 0].clone()
        self.U = torch.cat([U[:, 1:], self.u_init.expand(B, 1, -1)], 1)
        self.last_costs = costs
        return action[0] if single else action

    def _score(self, s: Tensor, nominal: Tensor, noise: Tensor, tilt: Tensor | None, context=None
               ) -> tuple[Tensor, Tensor]:
        """Roll out and score the nominal sequences ``nominal`` ``(B, m, T)`` perturbed by ``noise``
        ``(B, m, K, T)`` at states ``s`` ``(B, n)``: returns the perturbations actually applied (after clamping,
        ``(B, m, K, T)``) and the sample costs ``(B, K)``, with the control cost ``Σ_t tilt_t · ε_t`` when
        ``tilt`` ``(B, m, T)`` is given. Channel first, every per-control operation runs over contiguous
        ``(K, T)`` planes; the rollout and the cost see the controls as a ``(B, K, T, m)`` view of the same memory."""
        B = s.shape[0]
        nominal = nominal[:, :, None, :]                                  # (B, m, 1, T)
        applied = nominal + noise                                         # (B, m, K, T)
        for j, (lo, hi) in enumerate(self._bounds):                       # scalar bounds: 3x a broadcast clamp
            applied[:, j].clamp_(lo, hi)
        noise = applied - nominal                                         # what is actually applied
        controls = applied.permute(0, 2, 3, 1)                            # (B, K, T, m) view
        states = self.dynamics.rollout(s[:, None, :].expand(B, self.K, -1), controls, self.dt)
        costs = self.cost(states, controls) if context is None else self.cost(states, controls, context)   # (B, K)
        if tilt is not None:       # one (K, T) plane per control: Inductor vectorises a reduction over m poorly
            costs = costs + sum((noise[:, j] * tilt[:, j, None, :]).sum(-1) for j in range(noise.shape[1]))
        return noise, costs

    def _improve(self, s: Tensor, U: Tensor, noise: Tensor, context=None) -> tuple[Tensor, Tensor]:
        """One MPPI update of ``U`` ``(B, T, m)`` from raw ``noise`` ``(B, m, K, T)``: returns the new ``U`` and
        the sample costs ``(B, K)``. The weighted mean runs eagerly (one batched matrix-vector product): Inductor
        turns it into 30 parallel reductions over K, 20× slower on the CPU (measured)."""
        tilt = None
        if self.control_cost:
            tilt = (self.control_cost * (U @ self.noise_precision)).transpose(1, 2).contiguous()    # (B, m, T)
        noise, costs = self._score(s, U.transpose(1, 2).contiguous(), noise, tilt, context)
        big = torch.finfo(costs.dtype).max / 4          # NaN / inf costs lose, without NaN weights
        costs = torch.nan_to_num(costs, nan=big, posinf=big)
        weights = torch.softmax(-(costs - costs.min(-1, keepdim=True).values) / self.lam, -1)
        U = U + (weights[:, None, None, :] @ noise).squeeze(2).transpose(1, 2)           # Σ_k w_k ε_k
        if self.smoothing is not None:
            U = self._smooth(U)
        return torch.maximum(torch.minimum(U, self.u_max), self.u_min), costs

    def _sample(self, B: int) -> Tensor:
        """Noise ``(B, m, K, T)`` with mean ``noise_mu`` and covariance ``LLᵀ``; robot ``b`` from its own generator."""
        while len(self._generators) < B:
            gen = torch.Generator(device=self.device or "cpu")
            gen.manual_seed(self.seed + len(self._generators))
            self._generators.append(gen)
        m = self.u_min.numel()
        noise = torch.empty(B, m, self.K * self.T, device=self.device, dtype=self.dtype)
        if self._diagonal:                  # each control's plane drawn with its own mean and deviation
            for planes, gen in zip(noise, self._generators):
                for plane, mu, sigma in zip(planes, self._mu, self._sigma):
                    plane.normal_(mu, sigma, generator=gen)
        else:
            for plane, gen in zip(noise, self._generators):
                plane.normal_(generator=gen)
            noise = torch.baddbmm(self.noise_mu[None, :, None], self.noise_chol.expand(B, m, m), noise)
        return noise.reshape(B, m, self.K, self.T)

    def _smooth(self, U: Tensor) -> Tensor:
        B, T, m = U.shape
        half = self.smoothing.shape[-1] // 2
        x = U.transpose(1, 2).reshape(B * m, 1, T)
        x = torch.nn.functional.pad(x, (half, half), mode="replicate")
        return torch.nn.functional.conv1d(x, self.smoothing).reshape(B, m, T).transpose(1, 2)
