"""A real base between a command and its motion: actuation delay, acceleration limits and pose error.

The ideal robot of the sampled-data filter executes the chosen action the instant it is chosen, at once at
the commanded velocity, from the exact pose. A real base does not (docs/design.md, "Imperfect robots"):

* **delay** ``delay_s`` [s]: a command issued at ``t`` starts to act at ``t + delay_s`` (transport, the base's
  firmware; a pose that arrives late by ``L`` adds ``L``). With ``m = ⌈delay / dt⌉`` and ``r = m dt − delay``
  the commands in the pipe at a control tick are the last ``m`` issued; the oldest acts for ``dt − r`` more
  seconds, the others for ``dt`` each, then the new one for ``dt`` (:meth:`Imperfections.pipe`).
* **acceleration limits** ``accel_limits`` ``(a_v, a_ω)`` [m/s², rad/s²]: the executed velocity ``w`` moves
  toward the applied command at most this fast, per component (a velocity smoother / the motor controller):
  ``w(t) = c + (w0 − c) · max(0, 1 − t / T)``, ``T = |c − w0| / a``.
* **pose error** ``pose_error_m``, ``heading_error_rad``: bounds on how far the measured pose is from the true
  one; ``pose_jitter_m``, ``heading_jitter_rad``: bounds on how far that error moves from one control tick's
  measurement to the next (``None``: up to twice the bound — fresh noise each tick; a localiser's error is
  mostly a slowly varying bias, and the tick-to-tick part is what test (B)'s box pays twice).

:func:`drive` integrates the unicycle through a sequence of commands under the ramp; headings are exact, the
positions within :meth:`Imperfections.integration_error` of the continuous motion. 0 / ``None`` everywhere
is the ideal robot, and then :func:`drive` is the exact held arc of :meth:`~solvers.dynamics.Unicycle3D.hold`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Mapping, Sequence

import numpy as np
import torch
from torch import Tensor

from solvers.dynamics import wrap_angle


@dataclass(frozen=True)
class Imperfections:
    """The bounds of a real base (module docstring); the defaults are the ideal robot."""

    delay_s: float = 0.0
    pose_error_m: float = 0.0
    heading_error_rad: float = 0.0
    accel_limits: tuple[float, float] | None = None
    pose_jitter_m: float | None = None
    heading_jitter_rad: float | None = None

    def __post_init__(self) -> None:
        for name, nullable in (("delay_s", False), ("pose_error_m", False), ("heading_error_rad", False),
                               ("pose_jitter_m", True), ("heading_jitter_rad", True)):
            value = getattr(self, name)
            if value is None and nullable:
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"robot.{name}={value!r}: must be a finite number >= 0" + (" or null" if nullable else ""))
        if self.accel_limits is not None:
            a = tuple(float(x) for x in self.accel_limits)
            if len(a) != 2 or not all(x > 0 for x in a):
                raise ValueError(f"robot.accel_limits={self.accel_limits!r}: two numbers > 0 [m/s², rad/s²] or null")
            object.__setattr__(self, "accel_limits", a)

    @classmethod
    def of(cls, robot: Mapping) -> "Imperfections":
        """From a config's ``robot`` section (missing keys: ideal)."""
        accel = robot.get("accel_limits")
        jitter = [None if robot.get(k) is None else float(robot[k]) for k in ("pose_jitter_m", "heading_jitter_rad")]
        return cls(float(robot.get("delay_s") or 0.0), float(robot.get("pose_error_m") or 0.0),
                   float(robot.get("heading_error_rad") or 0.0), None if accel is None else tuple(accel), *jitter)

    @property
    def ideal(self) -> bool:
        return (self.delay_s, self.pose_error_m, self.heading_error_rad, self.accel_limits) == (0.0, 0.0, 0.0, None)

    @property
    def pose_step(self) -> float:
        """How far [m] the position error can move between consecutive ticks' measurements: the jitter bound,
        at most twice the error bound (two errors of opposite sign)."""
        return _step(self.pose_error_m, self.pose_jitter_m)

    @property
    def heading_step(self) -> float:
        """How far [rad] the heading error can move between consecutive ticks' measurements (:attr:`pose_step`)."""
        return _step(self.heading_error_rad, self.heading_jitter_rad)

    def scaled(self, k: float) -> "Imperfections":
        """Every bound ``k`` times as bad (accelerations ``k`` times lower): the benchmark's 2× rows."""
        accel = None if self.accel_limits is None else tuple(a / k for a in self.accel_limits)
        jitter = [None if j is None else j * k for j in (self.pose_jitter_m, self.heading_jitter_rad)]
        return replace(self, delay_s=self.delay_s * k, pose_error_m=self.pose_error_m * k,
                       heading_error_rad=self.heading_error_rad * k, accel_limits=accel, pose_jitter_m=jitter[0],
                       heading_jitter_rad=jitter[1])

    def pipe(self, dt: float) -> tuple[int, float]:
        """``(m, first_s)``: how many issued commands are still to act at a control tick, and for how long the
        oldest of them still acts [s] (the others act for ``dt`` each)."""
        m = int(math.ceil(self.delay_s / dt - 1e-9))
        return m, (self.delay_s - (m - 1) * dt) if m else 0.0

    def accel(self, ref: Tensor) -> Tensor:
        """``(2,)`` the acceleration limits (``inf``: none), in ``ref``'s dtype and device."""
        a = (math.inf, math.inf) if self.accel_limits is None else self.accel_limits
        return torch.tensor(a, dtype=ref.dtype, device=ref.device)

    def integration_error(self, horizon: float, v_fast: float, steps: int) -> float:
        """A bound [m] on how far :func:`drive`'s positions (``steps`` sub-steps of equal length over
        ``horizon`` s) are from the continuous ramped motion — doubled, so that it also covers any finer
        integration of the same motion (the simulator's). Per sub-step of length ``h``: the speed's deviation
        from its mean moves the robot by at most ``a_v h²/4``, the heading's deviation from the mean turn rate's
        (at most ``a_ω h²/8``) by at most ``v h · a_ω h²/8``; headings at the sub-step ends are exact."""
        if self.accel_limits is None or horizon <= 0:
            return 0.0
        a_v, a_w = self.accel_limits
        h = horizon / steps
        return 2 * steps * (a_v * h * h / 4 + v_fast * a_w * h ** 3 / 8)

    def brake_distance(self, slow: float, fast: float, dt: float) -> float:
        """The furthest [m] a robot moving at up to ``fast`` travels in ``dt`` while commanded ``slow``."""
        if self.accel_limits is None:
            return slow * dt
        a = self.accel_limits[0]
        ramp = min(dt, max(fast - slow, 0.0) / a)
        return fast * ramp - a * ramp * ramp / 2 + slow * (dt - ramp)


def _step(bound: float, jitter: float | None) -> float:
    """How far an error within ``bound`` moves between two ticks when it moves at most ``jitter`` (``None``: any)."""
    return 2 * bound if jitter is None else min(2 * bound, jitter)


def velocity_after(w0: Tensor, c: Tensor, accel: Tensor, t: float | Tensor) -> Tensor:
    """The executed velocity ``(..., 2)`` ``t`` s after command ``c`` started to act on velocity ``w0``."""
    step = accel * t
    return w0 + torch.minimum(torch.maximum(c - w0, -step), step)


def _velocity_integral(w0: Tensor, c: Tensor, accel: Tensor, t: Tensor) -> Tensor:
    """``∫₀ᵗ w`` ``(..., N, 2)`` for the ramp from ``w0`` ``(..., 2)`` toward ``c`` at times ``t`` ``(N,)``."""
    ramp = (c - w0).abs() / accel                                      # (..., 2), 0 without limits
    tau = torch.minimum(t[:, None], ramp[..., None, :])               # (..., N, 2)
    frac = torch.where(ramp[..., None, :] > 0, tau - tau * tau / (2 * ramp[..., None, :].clamp(min=1e-12)),
                       torch.zeros_like(tau))
    return c[..., None, :] * t[:, None] + (w0 - c)[..., None, :] * frac


def drive(s: Tensor, w0: Tensor, commands: Tensor, durations: Sequence[float], times: Sequence[float],
          accel: Tensor, substeps: int = 1) -> tuple[Tensor, Tensor]:
    """States of the unicycle driven through ``commands`` under the ramp, without disturbance.

    Args:
        s: start states ``(..., 3)``; w0: executed velocities there ``(..., 2)``.
        commands: ``(..., K, 2)``, each acting for ``durations[k]`` s in turn.
        times: ascending output times in ``(0, Σ durations]`` [s].
        accel: ``(2,)`` acceleration limits (``inf``: none).
        substeps: equal sub-steps per interval between output times (and segment ends).

    Returns ``(states (..., J, 3), velocity at Σ durations (..., 2))``. Each sub-step moves on the exact arc
    of its mean velocity (exact when the velocity is constant in it: the ideal robot's held arc).
    """
    ends = [0.0]
    for d in durations:
        ends.append(ends[-1] + float(d))
    # times to 0.1 µs: a time given in float32 (0.1 → 0.10000000149) is the segment end it means
    ends = [round(e, 7) for e in ends]
    times = [round(float(t), 7) for t in times]
    if any(not 0 < t <= ends[-1] for t in times):
        raise ValueError(f"drive: output times {times} must lie in (0, {ends[-1]}] s, the commands' span")
    knots = sorted({x for x in [*ends, *times] if x >= 0})
    grid: list[float] = [knots[0]]
    for a, b in zip(knots[:-1], knots[1:]):
        grid.extend(a + (b - a) * (i + 1) / substeps for i in range(substeps))
    u = torch.tensor(grid, dtype=s.dtype, device=s.device)            # (N + 1,), 0 first
    integral = torch.zeros(*s.shape[:-1], len(grid), 2, dtype=s.dtype, device=s.device)
    w, done = w0, torch.zeros_like(w0)
    for k, d in enumerate(durations):
        c = commands[..., k, :]
        inside = (u > ends[k] - 1e-9) & (u <= ends[k + 1] + 1e-9)
        local = (u[inside] - ends[k]).clamp(min=0.0)
        integral[..., inside, :] = done[..., None, :] + _velocity_integral(w, c, accel, local)
        done = done + _velocity_integral(w, c, accel, torch.tensor([float(d)], dtype=s.dtype, device=s.device))[..., 0, :]
        w = velocity_after(w, c, accel, float(d))
    h = (u[1:] - u[:-1])                                               # (N,)
    mean = (integral[..., 1:, :] - integral[..., :-1, :]) / h[:, None].clamp(min=1e-12)   # (..., N, 2)
    theta = s[..., 2:3] + integral[..., :-1, 1]                        # heading at each sub-step start
    half = mean[..., 1] * h / 2
    arc = mean[..., 0] * h * torch.sinc(half / math.pi)
    x = s[..., 0:1] + torch.cumsum(arc * torch.cos(theta + half), -1)
    y = s[..., 1:2] + torch.cumsum(arc * torch.sin(theta + half), -1)
    th = wrap_angle(s[..., 2:3] + integral[..., 1:, 1])
    pick = torch.tensor([grid.index(min(grid, key=lambda g: abs(g - float(t)))) - 1 for t in times], device=s.device)
    states = torch.stack([x, y, th], -1)[..., pick, :]
    return states, w


def next_period(pipe: tuple[int, float], dt: float) -> list[float]:
    """How long each command of the queue (the pipe, oldest first, then the one issued now) acts during the
    next ``dt`` s [s] — the queue's leading entries that act at all."""
    m, first = pipe
    spans, left = [], dt
    for span in ([first] + [dt] * m) if m else [dt]:
        spans.append(min(span, left))
        left -= spans[-1]
        if left <= 1e-12:
            break
    return spans


class SimulatedBase:
    """The executed side of an imperfect base, for simulators and adversarial rollouts: each issued command
    enters the pipe and acts after the delay, the velocity ramps toward it; a batch of robots keeps one
    history each. It starts at rest with the pipe full of the admissible command nearest standstill.

    Args:
        imperfections: the delay and acceleration limits (the pose error is the caller's to add).
        dt: the control period [s].
        v_bounds, w_max: the admissible commands (``(v_min, v_max)`` [m/s], ``|ω| ≤ w_max`` [rad/s]).
        substeps: integration sub-steps per output interval.
    """

    def __init__(self, imperfections: Imperfections, dt: float, v_bounds: tuple[float, float], w_max: float,
                 substeps: int = 4) -> None:
        self.imperfections, self.dt, self.substeps = imperfections, float(dt), int(substeps)
        self.pipe = imperfections.pipe(self.dt)
        lo, hi = v_bounds
        self._rest = torch.tensor([min(max(0.0, lo), hi), 0.0], dtype=torch.float64)
        self.reset()

    @property
    def ideal(self) -> bool:
        """No delay and no ramp: every command acts at once, in full."""
        return self.pipe[0] == 0 and self.imperfections.accel_limits is None

    def reset(self, n: int = 1) -> None:
        """``n`` robots at rest, their pipes full of the standstill command."""
        self.pending = self._rest.expand(n, self.pipe[0], 2).clone()
        self.velocity = torch.zeros(n, 2, dtype=torch.float64)

    def advance(self, pose: Tensor, action: Tensor, times: Sequence[float]) -> Tensor:
        """Issue ``action`` ``(B, 2)`` at ``pose`` ``(B, 3)`` and drive one period: the disturbance-free
        states ``(B, J, 3)`` at ``times`` in ``(0, dt]``."""
        queue = torch.cat([self.pending, action.to(self.pending)[:, None, :]], 1)
        spans = next_period(self.pipe, self.dt)
        states, self.velocity = drive(pose.to(queue), self.velocity, queue[:, :len(spans)], spans, times,
                                      self.imperfections.accel(queue), self.substeps)
        self.pending = queue[:, 1:]
        return states

    def step(self, pose: np.ndarray, action: tuple[float, float]) -> np.ndarray:
        """One robot: the pose ``(3,)`` after issuing ``action`` and driving ``dt``."""
        s = torch.as_tensor(pose, dtype=torch.float64)[None]
        out = self.advance(s, torch.tensor([action], dtype=torch.float64), [self.dt])
        return out[0, -1].numpy().copy()
