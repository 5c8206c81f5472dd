"""The least-restrictive safety filter as the robot runs it: sampled data, zero-order hold, any disturbance.

The paper's law (Eq. 5) is continuous-time: the nominal action while ``V(s) > ε``, else
``argmax_a min_d ∇V·f``. On a robot the action is held for a control period ``dt`` (0.1 s at 10 Hz — up to
0.11 m of motion), and ``V`` lives on a raster, so that law leaks. This filter certifies the *held* action:

(A) **contact-free hold.** The exact arc of ``a`` held for ``dt`` is sampled at ``substeps`` times ``t_j``. Any
    admissible disturbance moves the state by a vector in the box ``reach(t_j)`` (exactly, for the unicycle),
    and the exact clearance is 1-Lipschitz, so ``g(arc(t_j)) − ‖reach(t_j)‖₂ − e`` bounds the clearance of
    every possible state at ``t_j`` from below, where ``e`` is the margin's :func:`discretisation_error`.
    Requiring this to exceed the motion between samples, ``(v_max + ‖d‖) dt / (2 · substeps)``, proves that
    the robot's disc does not touch the failure set at any time of the hold.
(B) **stays called safe.** The value at the four corners of the successor's disturbance box exceeds ``level``.

The nominal action is applied when it passes (A) and (B) — the filter stays least-restrictive. Otherwise,
over a lattice of admissible actions plus the continuous optimum ``argmax_a min_d ∇V·f`` and the fallback:

* ``switch`` (the paper's law, sampled): the action passing (A) with the highest worst-case successor value;
* ``closest`` (smoother): the action nearest the nominal one that passes (A) and keeps the successor
  ``reserve`` above the level (riding the level exactly leaves no room for the value's interpolation error
  between grid nodes), else as ``switch``.

If no action passes (A) on the rim of F̂ (closer than the contact threshold), the action with the best
worst-case successor value is applied. Inside F̂ — a constraint that arrived too late — the filter takes the
fastest way out it knows (:mod:`safelang.safety.exit`: the first
action of the held-action plan that soonest brings the margin in force above the contact threshold, at the
speed that leaves fastest; the planner's own action where it leaves as soon); where nothing is finite (no value function yet, a NaN state, a state off the
grid) it applies :meth:`SafetyFilter.fallback`.

:func:`minimum_level` is the smallest ``level`` for which (A) is always satisfiable from a state the filter
calls safe (``V > level``) by the slowest straight action; configs below it are rejected at start-up.

On a real base (:mod:`safelang.safety.imperfections`: delay, acceleration limits, pose error) both tests run on
the ramped arc from the state the commands already in the pipe drive the robot to: (A) less how far the true
state can be from each sample, and also over a brake tail; (B) over the box where the next tick's prediction
can land (:func:`prediction_spread`), held to the level the successor's velocity needs (:func:`brake_level`:
the brake's hold and tail from that prediction; docs/design.md, "Imperfect robots"). The filter keeps the
command history this needs, one per robot of the batch.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from safelang.safety.exit import ExitPlanner
from safelang.safety.imperfections import Imperfections, drive, next_period, velocity_after
from solvers.dynamics import Unicycle3D


def discretisation_error(resolution: float, radius: float) -> float:
    """How much the interpolated raster margin can overstate the exact clearance [m].

    The margin on cell-centred nodes is the distance to the nearest occupied cell centre minus half a cell
    minus the robot radius. With the conservative raster (every cell a footprint touches,
    :func:`safelang.maps.rasterize`) that exceeds the exact clearance by at most ``h(√2 − 1)/2``; bilinear
    interpolation of a distance to points at least ``ρ = r + h/2 − h/√2`` away overstates it by at most
    ``h² / (4ρ)`` (the cone's Hessian trace is ``1/ρ``). Both bounds are tight at a footprint corner.
    """
    h, r = float(resolution), float(radius)
    rho = r + h / 2 - h / math.sqrt(2)
    if rho <= 0:
        raise ValueError(f"robot radius {r} m is too small for {h} m cells: the margin's interpolation error is "
                         f"unbounded; use cells finer than {r / (1 / math.sqrt(2) - 0.5):.3f} m")
    return h * (math.sqrt(2) - 1) / 2 + h * h / (4 * rho)


def _speed_bounds(dynamics: Unicycle3D, dt: float) -> tuple[float, float, float]:
    """(slowest speed, fastest speed, disturbance displacement per period ‖reach(dt)‖₂ / dt) [m/s]."""
    slow = min(abs(dynamics.v_min), abs(dynamics.v_max)) if dynamics.v_min * dynamics.v_max > 0 else 0.0
    fast = max(abs(dynamics.v_min), abs(dynamics.v_max))
    return slow, fast, math.hypot(*dynamics.disturbance_reach(dt)) / dt


def contact_threshold(dynamics: Unicycle3D, dt: float, substeps: int, margin_error: float) -> float:
    """The bound (A) must exceed [m]: the margin error plus half the largest motion between two samples."""
    _, fast, dist = _speed_bounds(dynamics, dt)
    return margin_error + (fast + dist) * dt / (2 * substeps)


def position_error(dynamics: Unicycle3D, imperfections: Imperfections, t: float, chord: float, dt: float,
                   substeps: int) -> float:
    """How far [m] the true position ``t`` s ahead can be from the predicted one whose straight-line distance
    from the measured position is ``chord``: the pose error (the heading error turns the predicted path about
    its start, which moves a point ``chord`` away by at most ``heading_error · chord``), the disturbance's
    reach and the ramp integration's error."""
    _, fast, _ = _speed_bounds(dynamics, dt)
    imp = imperfections
    steps = substeps * max(1, int(math.ceil(t / dt - 1e-9)))
    return (imp.pose_error_m + imp.heading_error_rad * chord + math.hypot(*dynamics.disturbance_reach(t))
            + imp.integration_error(t, fast, steps))


def prediction_spread(dynamics: Unicycle3D, imperfections: Imperfections, dt: float, substeps: int) -> float:
    """How far [m], beyond the disturbance's box over one period, the next tick's prediction of the state its
    command acts at can be from this tick's predicted successor (test (B) takes ``V`` over that box, widened
    by this plus the heading error times this tick's chord, at headings ``±`` the heading error's step between
    ticks).

    Both predictions drive the same commands, each from its own measured pose: each is off by its pose error
    (the two differ by at most :attr:`~safelang.safety.imperfections.Imperfections.pose_step`: ``2p`` for fresh
    noise, the jitter bound for a slowly varying error), the heading error turning its path about its start
    (``q`` times the chord, at most ``v_max · D`` for the next one) and its integration error. The true state
    moves by the disturbance's integral over ``[t_k, t_{k+1} + D]``, the next prediction misses the part over its own delay ``[t_{k+1}, t_{k+1} + D]``,
    so their difference keeps only the period ``[t_k, t_{k+1}]`` — exactly (the disturbance does not touch the
    heading). Headings: exact along both paths, so the two heading errors' difference
    (:attr:`~safelang.safety.imperfections.Imperfections.heading_step`, ``2q`` for fresh noise) is all."""
    _, fast, _ = _speed_bounds(dynamics, dt)
    imp, delay = imperfections, imperfections.delay_s

    def integration(t: float) -> float:
        return imp.integration_error(t, fast, substeps * max(1, int(math.ceil(t / dt - 1e-9))))

    return imp.pose_step + imp.heading_error_rad * fast * delay + integration(delay + dt) + integration(delay)


def brake_level(dynamics: Unicycle3D, dt: float, substeps: int, margin_error: float,
                imperfections: Imperfections = Imperfections(), speed: float = 0.0, turn: float = 0.0) -> float:
    """The smallest sound ``level`` [m] for a robot whose executed velocity is ``(speed, turn)`` [m/s, rad/s]
    where the next command starts to act: whenever the next tick's prediction of that state has ``V > level``
    (so ``g > level`` there), the brake — the command "slowest speed, straight" — passes (A) at that tick, its
    hold and, on a base with acceleration limits, its brake tail. Test (B) holds every place that prediction
    can land above the level (:func:`prediction_spread`).

    The brake's ramped arc from the prediction stays within its braking distance ``b`` of it during the hold
    and ``b + b_tail(x)`` at a tail sample ``x`` s later (the tail lasts until the ramp reaches the brake,
    :func:`tail_samples`); the interpolated margin is √2-Lipschitz, and (A) subtracts ``E`` at each sample
    (:func:`position_error`), so ``level ≥ threshold + √2 b + E(D + dt)`` and, at every tail sample,
    ``level ≥ tail threshold + √2 (b + b_tail(x)) + E(D + dt + x)``. For the ideal robot the speed does not
    matter (the brake acts at once, no tail): the old minimum."""
    slow, fast, dist = _speed_bounds(dynamics, dt)
    imp, delay = imperfections, imperfections.delay_s
    brake = imp.brake_distance(slow, speed if imp.accel_limits is not None else slow, dt)
    after = position_error(dynamics, imp, delay + dt, fast * delay + brake, dt, substeps)
    level = contact_threshold(dynamics, dt, substeps, margin_error) + math.sqrt(2) * brake + after
    if imp.accel_limits is None:
        return level
    a_v, a_w = imp.accel_limits
    v1 = max(slow, speed - a_v * dt) if speed >= slow else min(slow, speed + a_v * dt)   # after the brake's hold
    w1 = max(0.0, abs(turn) - a_w * dt)
    h = dt / TAIL_SAMPLES
    tail_threshold = margin_error + (fast + dist) * h / 2
    for x in tail_samples(abs(v1 - slow) / a_v, w1 / a_w, h):
        travel = brake + imp.brake_distance(slow, v1, x)
        e = position_error(dynamics, imp, delay + dt + x, fast * delay + travel, dt, substeps)
        level = max(level, tail_threshold + math.sqrt(2) * travel + e)
    return level


def tail_samples(ramp_v: float, ramp_w: float, h: float) -> list[float]:
    """The brake tail's sample times [s] after the hold for a ramp that takes ``ramp_v`` s (speed) and
    ``ramp_w`` s (turn rate) to reach the brake: every ``h`` s up to the first sample at or after its end
    (between samples the spacing threshold covers the motion; none when the hold ends at the brake)."""
    n = max(0, int(math.ceil(max(ramp_v, ramp_w) / h - 1e-9)))
    return [h * (j + 1) for j in range(n)]


def minimum_level(dynamics: Unicycle3D, dt: float, substeps: int, margin_error: float,
                  imperfections: Imperfections = Imperfections()) -> float:
    """The smallest sound ``level`` [m]: :func:`brake_level` of a robot at rest. A faster robot needs more
    (:meth:`HoldCheck.successor_level`); for the ideal robot it is the same at every speed."""
    return brake_level(dynamics, dt, substeps, margin_error, imperfections)


TAIL_SAMPLES = 4        # samples per period of the brake tail (HoldCheck.brake_tail)
LEVEL_LATTICE = (51, 11)  # speeds × turn rates at which a ramped base's level is tabulated (HoldCheck.successor_level)


class HoldCheck:
    """The two tests of a command (module docstring), independent of where ``g`` and ``V`` come from.

    With a real base (:class:`~safelang.safety.imperfections.Imperfections`) the command acts ``delay`` s
    after it is issued, from the state the commands already in the pipe drive the robot to (:meth:`predict`),
    through the ramp from the velocity it has then; the tests then run on that ramped arc: (A) each sample's
    margin less how far the true state can be from it (:func:`position_error`), (B) the value over the box
    where the next tick's prediction can land (:meth:`successor_box`).

    Args:
        dynamics: the model (:class:`~solvers.dynamics.Unicycle3D`: ``hold`` and ``disturbance_reach``).
        dt: the control period the action is held for [s].
        substeps: samples of each held arc for test (A).
        margin_error: the margin's :func:`discretisation_error` [m].
        imperfections: the base's delay, acceleration limits and pose error bounds (default: ideal).
    """

    def __init__(self, dynamics: Unicycle3D, dt: float, substeps: int = 8, margin_error: float = 0.0,
                 imperfections: Imperfections = Imperfections()) -> None:
        if not dt > 0 or substeps < 1:
            raise ValueError(f"a held action needs dt > 0 and substeps >= 1, got dt={dt}, substeps={substeps}")
        self.dynamics, self.dt, self.substeps, self.imperfections = dynamics, float(dt), int(substeps), imperfections
        self.threshold = contact_threshold(dynamics, dt, substeps, margin_error)
        self.minimum_level = minimum_level(dynamics, dt, substeps, margin_error, imperfections)
        self.pipe = imperfections.pipe(self.dt)                 # (commands in the pipe, the oldest's time left)
        self.delay = imperfections.delay_s
        self._sample_times = [self.dt * (j + 1) / self.substeps for j in range(self.substeps)]     # [s]
        self.times = torch.tensor(self._sample_times, dtype=torch.float32)
        ahead = [self.delay + float(t) for t in self.times]      # when the samples happen, from now [s]
        # the part of E that does not depend on the path: pose error + disturbance reach + integration error
        self._reach = torch.tensor([position_error(dynamics, imperfections, t, 0.0, dt, substeps) for t in ahead])
        self._heading = imperfections.heading_error_rad
        # the disturbance's box over one hold: test (B)'s box (widened by the prediction_spread) and the
        # sampled-data correction's recursion (the pose error and the delay's reach do not accumulate from hold
        # to hold, so they stay out of it)
        hx, hy, _ = dynamics.disturbance_reach(self.dt)
        self._box = torch.tensor([hx, hy])
        self._spread = prediction_spread(dynamics, imperfections, dt, substeps)
        self._signs = torch.tensor([[sx, sy, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
        self.corners = self._signs * torch.tensor([hx, hy, 0.0])
        turn = imperfections.heading_step
        # the heading offsets of each box corner: 0 and ± the heading error's step between ticks
        self._turns = torch.tensor([[0.0, 0.0, h] for h in ([0.0] if turn == 0 else [-turn, 0.0, turn])],
                                   dtype=torch.float64)                                     # (1|3, 3)
        self._ramped = imperfections.accel_limits is not None
        # the brake tail (a base with acceleration limits): after the hold, the fallback command until the
        # velocity has ramped to it from anywhere, sampled TAIL_SAMPLES times a period
        slow, fast, dist = _speed_bounds(dynamics, dt)
        self.tail_periods = 0
        if self._ramped:
            a_v, a_w = imperfections.accel_limits
            ramp = max((fast - slow) / a_v, dynamics.w_max / a_w)
            self.tail_periods = max(1, int(math.ceil(ramp / self.dt - 1e-9)))
            n = self.tail_periods * TAIL_SAMPLES
            self._tail_times = [self.dt * (j + 1) / TAIL_SAMPLES for j in range(n)]
            after = [self.delay + self.dt + x for x in self._tail_times]
            self._tail_reach = torch.tensor([position_error(dynamics, imperfections, x, 0.0, dt, substeps) for x in after])
            self._tail_threshold = margin_error + (fast + dist) * dt / (2 * TAIL_SAMPLES)
            # the sound level by the executed velocity where the next command acts (brake_level), on a lattice
            # of speeds and turn rates, each entry the largest at or below it: read at the lattice point at or
            # above a velocity, it bounds that velocity's level from above (the level grows with both)
            speeds, turns = torch.linspace(0, fast, LEVEL_LATTICE[0]), torch.linspace(0, dynamics.w_max, LEVEL_LATTICE[1])
            table = torch.tensor([[brake_level(dynamics, dt, substeps, margin_error, imperfections, float(v), float(w))
                                   for w in turns] for v in speeds])
            self._level_table = table.cummax(0).values.cummax(1).values
            self._level_scale = (fast, max(dynamics.w_max, 1e-12))
            self.fastest_level = float(self._level_table[-1, -1])

    @property
    def stateful(self) -> bool:
        """The decision depends on the commands already issued (a delay or a ramp)."""
        return self.pipe[0] > 0 or self._ramped

    def predict(self, s: Tensor, velocity: Tensor, pending: Tensor) -> tuple[Tensor, Tensor]:
        """``(state, velocity)`` ``(B, 3)``, ``(B, 2)`` when the next command starts to act: from states ``s``
        and executed velocities ``velocity`` through the ``pending`` commands ``(B, m, 2)``."""
        m, first = self.pipe
        if m == 0:
            return s, velocity
        ends, w = drive(s, velocity, pending.to(s), [first] + [self.dt] * (m - 1), [self.delay],
                        self.imperfections.accel(s), substeps=self.substeps * m)
        return ends[:, 0], w

    def arc(self, s: Tensor, actions: Tensor, velocity: Tensor | None = None) -> Tensor:
        """The held arcs ``(B, C, J, 3)`` of actions ``(B, C, 2)`` from (predicted) states ``(B, 3)`` at the sample
        times (the last one is the successor, at ``dt``), ramped from ``velocity`` ``(B, 2)`` where the base
        has acceleration limits."""
        s = s[:, None, :].expand(*actions.shape[:-1], s.shape[-1])
        if not self._ramped or velocity is None:
            return self.dynamics.hold(s, actions, self.times.to(s))
        w0 = velocity[:, None, :].expand_as(actions).to(s)
        return drive(s, w0, actions[..., None, :], [self.dt], self._sample_times,
                     self.imperfections.accel(s), substeps=1)[0]

    def _error(self, arc: Tensor, origin: Tensor | None) -> Tensor:
        """``E`` ``(B, C, J)`` at the arc's samples: the fixed part plus the heading error times the chord."""
        e = self._reach.to(arc)
        if self._heading == 0 or origin is None:
            return e.expand(arc.shape[:-1])
        chord = torch.linalg.vector_norm(arc[..., :2] - origin[:, None, None, :2].to(arc), dim=-1)
        return e + self._heading * chord

    def contact(self, margin, arc: Tensor, origin: Tensor | None = None) -> Tensor:
        """Test (A)'s bound ``(B, C)`` [m] on held arcs: the smallest ``g(arc(t_j)) − E(t_j)`` over the
        hold (compare with :attr:`threshold`); ``origin`` ``(B, 3)`` is the measured pose; NaN is ``-inf``."""
        return self.contact_from(margin(arc), arc, origin)

    def contact_from(self, samples: Tensor, arc: Tensor | None = None, origin: Tensor | None = None) -> Tensor:
        """:meth:`contact` from the margin at the arc's samples ``(B, C, J)`` (the ``arc`` is needed only for
        the heading error's chord, with an ``origin``)."""
        error = self._reach.to(samples) if arc is None or origin is None else self._error(arc, origin)
        return _no_nan((samples - error).amin(-1))

    def brake_tail(self, margin, arc: Tensor, actions: Tensor, velocity: Tensor, origin: Tensor | None = None,
                   brakes: Tensor | None = None) -> Tensor:
        """Test (A) continued past the hold on a base with acceleration limits ``(B, C)`` [m]: from each arc's
        successor, a brake — one of ``brakes`` ``(K, 2)`` (default :meth:`brakes`: the slowest speed, straight
        or turning fully either way) — until the velocity has ramped to it; the best brake's smallest ``g − E``
        less the tail's sample-spacing threshold, plus :attr:`threshold` (compare with it).

        The turning brakes let a robot being pushed toward an obstacle it runs beside be certified turning away
        (braking straight, the push would carry it in); a brake whose ramp outlasts the tail does not count.
        The fallback alone is what the level is derived for (:func:`brake_level`), so the best of the three
        passes wherever it does."""
        accel = self.imperfections.accel(arc)
        w_end = velocity_after(velocity[:, None, :].to(arc), actions.to(arc), accel, self.dt)     # (B, C, 2)
        brakes = (self.brakes() if brakes is None else brakes).to(arc)                         # (K, 2)
        k = len(brakes)
        start = arc[..., -1, None, :].expand(*actions.shape[:-1], k, 3)
        w0 = w_end[..., None, :].expand(*actions.shape[:-1], k, 2)
        tail = drive(start, w0, brakes.expand(*actions.shape[:-1], k, 2)[..., None, :], [self.dt * self.tail_periods],
                     self._tail_times, accel)[0]                                                # (B, C, K, T, 3)
        e = self._tail_reach.to(arc)
        if self._heading and origin is not None:
            e = e + self._heading * torch.linalg.vector_norm(tail[..., :2] - origin[:, None, None, None, :2].to(arc),
                                                             dim=-1)
        # a tail lasts until the ramp from w_end reaches its brake (tail_samples); later samples do not count
        h = self.dt / TAIL_SAMPLES
        ramp = ((w0 - brakes).abs() / accel).amax(-1)                                           # (B, C, K) s
        used = torch.ceil(ramp / h - 1e-9).clamp(min=0)
        late = torch.arange(1, len(self._tail_times) + 1, device=arc.device) > used[..., None]
        inf = torch.tensor(float("inf"), dtype=arc.dtype, device=arc.device)
        bound = _no_nan(torch.where(late, inf, margin(tail) - e).amin(-1))                     # (B, C, K)
        bound = torch.where(used > len(self._tail_times), -inf, bound)        # its ramp outlasts the tail
        return bound.amax(-1) - self._tail_threshold + self.threshold

    def brakes(self) -> Tensor:
        """``(3, 2)``: the brake tail's commands — the fallback (the admissible command nearest zero: the
        slowest speed, straight), then the same speed turning fully right and left."""
        lo, hi = self.dynamics.control_lo.float(), self.dynamics.control_hi.float()
        stop = torch.maximum(torch.minimum(torch.zeros_like(lo), hi), lo)
        return torch.stack([stop, torch.stack([stop[0], lo[1]]), torch.stack([stop[0], hi[1]])])

    @property
    def ramped(self) -> bool:
        """The base has acceleration limits: its sound level grows with its speed (:meth:`level_at`)."""
        return self._ramped

    def level_at(self, velocity: Tensor) -> Tensor:
        """:func:`brake_level` ``(...)`` [m] of executed velocities ``(..., 2)`` where the next command acts, read
        from above on the tabulated lattice (a ramped base)."""
        n_v, n_w = LEVEL_LATTICE
        w = velocity.abs()
        i = torch.ceil(w[..., 0] / self._level_scale[0] * (n_v - 1)).clamp(0, n_v - 1).long()
        k = torch.ceil(w[..., 1] / self._level_scale[1] * (n_w - 1)).clamp(0, n_w - 1).long()
        return self._level_table.to(velocity)[i, k]

    def successor_level(self, velocity: Tensor, actions: Tensor) -> Tensor:
        """The sound level ``(B, C)`` [m] at each action's successor (a ramped base): :meth:`level_at` the
        executed velocity after its hold from ``velocity`` ``(B, 2)``."""
        accel = self.imperfections.accel(actions)
        return self.level_at(velocity_after(velocity[:, None, :].to(actions), actions, accel, self.dt))

    def committed(self, value, arc: Tensor, actions: Tensor, velocity: Tensor) -> Tensor:
        """Where each action leads ``(B, C)`` [m]: the smallest value at the corners of the disturbance box after
        the hold and :attr:`tail_periods` more periods of the same command — by then the ramp has reached it. A
        ramped base barely moves in one period, so one period's successor cannot tell a command that leads away
        from one that stays; the filter ranks replacements by the lower of the two."""
        accel = self.imperfections.accel(arc)
        w_end = velocity_after(velocity[:, None, :].to(arc), actions.to(arc), accel, self.dt)
        end = drive(arc[..., -1, :], w_end, actions.to(arc)[..., None, :], [self.dt * self.tail_periods],
                    [self.dt * self.tail_periods], accel)[0][..., -1, :]
        rx, ry, _ = self.dynamics.disturbance_reach(self.delay + self.dt * (1 + self.tail_periods))
        box = self._signs.to(arc) * torch.tensor([rx, ry, 0.0], dtype=arc.dtype, device=arc.device)
        return _no_nan(value(end[..., None, :] + box).amin(-1))

    def successor_box(self, arc: Tensor, origin: Tensor | None = None) -> Tensor:
        """Where the next tick's prediction of the state its command acts at can land ``(B, C, K, 3)``: the
        corners of the box about each held arc's successor — the disturbance over one period, widened by
        :func:`prediction_spread` and the heading error times the chord from the measured pose ``origin``
        ``(B, 3)`` — each at headings ``0`` and ``±`` the heading error's step between ticks (``2q`` for fresh
        noise; ``K = 4``, or 12 with a heading error)."""
        end = arc[..., -1, :]
        disc = self._spread + (0.0 if self._heading == 0 or origin is None else self._heading * torch.linalg.vector_norm(
            end[..., :2] - origin[:, None, :2].to(arc), dim=-1))
        half = self._box.to(arc) + torch.as_tensor(disc, dtype=arc.dtype, device=arc.device)[..., None]  # (B, C, 2)|(2,)
        return end[..., None, :] + self._corners(half)

    def _corners(self, half: Tensor) -> Tensor:
        """``(..., K, 3)``: the corners of boxes of half-widths ``half`` ``(..., 2)`` [m] about the origin, each at
        headings ``0`` and ``±`` the heading error's step (``K = 4``, or 12 with a heading error)."""
        corners = self._signs.to(half) * torch.nn.functional.pad(half, (0, 1))[..., None, :]   # (..., 4, 3)
        if len(self._turns) == 1:
            return corners
        return (corners[..., :, None, :] + self._turns.to(half)).flatten(-3, -2)           # (..., 12, 3)

    def spread_offsets(self) -> Tensor:
        """``(K, 3)``: the corners the base's imperfections add to :meth:`successor_box` about a successor — the
        :func:`prediction_spread` a side, at headings ``0`` and ``±`` the heading error's step (``K = 4``, or 12
        with a heading error); one zero row for the ideal robot, whose box is the disturbance's alone. A planner
        that keeps ``V`` above the level at these corners plans where the filter will move the robot."""
        if self._spread == 0 and len(self._turns) == 1:
            return torch.zeros(1, 3)
        return self._corners(torch.tensor([self._spread, self._spread]))

    def successor(self, value, arc: Tensor, origin: Tensor | None = None) -> Tensor:
        """Test (B)'s bound ``(B, C)`` [m] on held arcs: the smallest value over :meth:`successor_box`; NaN is
        ``-inf``."""
        return _no_nan(value(self.successor_box(arc, origin)).amin(-1))

    def bang_bang_actions(self) -> Tensor:
        """``(6, 2)``: slowest and fastest speed × full left, straight, full right."""
        lo, hi = self.dynamics.control_lo.float(), self.dynamics.control_hi.float()
        return torch.tensor([[v, w] for v in (float(lo[0]), float(hi[0])) for w in (float(lo[1]), 0.0, float(hi[1]))])


def _no_nan(x: Tensor) -> Tensor:
    return torch.nan_to_num(x, nan=float("-inf"), neginf=float("-inf"))


@dataclass
class FilterDecision:
    action: Tensor          # (..., m) the action to apply
    active: Tensor          # (...) bool: the filter overrode the nominal action
    value: Tensor           # (...) V(s) (-inf off the grid or before any value exists)


MODES = ("switch", "closest")        # see the module docstring


class SafetyFilter:
    """Shields a nominal action with a value backend (``ready``, ``value``, ``margin``, ``gradient``).

    One call per control period with the measured pose and the nominal action; on a real base the filter keeps
    what the decision needs — the commands issued but not yet acting, the executed velocity they imply — one
    history per robot of the batch (:meth:`reset` forgets it: the robot at rest, the pipe full of
    :meth:`fallback` commands).

    Args:
        backend: the value function source; ``margin(s)`` is the interpolated failure margin in force.
        dynamics: the model (:class:`~solvers.dynamics.Unicycle3D`: ``hold`` and ``disturbance_reach``).
        level: ``V`` must stay above this at every successor [m]; at least :func:`minimum_level`.
        mode: ``'switch'`` or ``'closest'`` (see the module docstring).
        dt: the control period the action is held for [s].
        margin_error: the margin's :func:`discretisation_error` [m].
        candidates: lattice values per control dimension searched when the nominal action is rejected.
        substeps: samples of each held arc for test (A).
        reserve: how far above the level ``closest`` keeps the successor when it can [m].
        imperfections: the base's delay, acceleration limits and pose error bounds (default: the ideal robot).
    """

    def __init__(self, backend, dynamics: Unicycle3D, level: float = 0.1, mode: str = "switch", dt: float = 0.1,
                 margin_error: float = 0.0, candidates: int = 11, substeps: int = 8, reserve: float = 0.02,
                 imperfections: Imperfections = Imperfections()) -> None:
        if mode not in MODES:
            raise ValueError(f"filter mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.backend, self.dynamics, self.level, self.mode, self.dt = backend, dynamics, float(level), mode, float(dt)
        self.reserve, self.imperfections = float(reserve), imperfections
        self.check = HoldCheck(dynamics, dt, substeps, margin_error, imperfections)
        self.threshold, self.minimum_level = self.check.threshold, self.check.minimum_level
        if self.level < self.minimum_level:
            raise ValueError(f"filter level {self.level:.3f} m is below the sound minimum {self.minimum_level:.3f} m "
                             f"for dt={dt} s, a margin error of {margin_error:.3f} m"
                             + ("" if imperfections.ideal else f" and {imperfections}"))
        lo, hi = dynamics.control_lo.float(), dynamics.control_hi.float()
        axes = [torch.linspace(float(l), float(h), candidates) for l, h in zip(lo, hi)]
        self._lattice = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(axes))
        self.exit = ExitPlanner(dynamics, dt)
        self._pending: Tensor | None = None     # (B, m, 2) commands issued, not yet acting (oldest first)
        self._velocity: Tensor | None = None    # (B, 2) the executed velocity now, as the commands imply

    def reset(self) -> None:
        """Forget the command history: the next call starts from a robot at rest with the pipe full of
        :meth:`fallback` commands (a new episode, a robot that was stopped)."""
        self._pending = self._velocity = None

    def fallback(self) -> Tensor:
        """The most conservative action when nothing is known: the admissible action nearest zero (the
        slowest speed, forward or reverse, and no turn)."""
        return self.check.brakes()[0]

    def certify(self, s: Tensor, actions: Tensor, velocity: Tensor | None = None,
                origin: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """``(contact, successor)`` bounds ``(B, C)`` of actions ``(B, C, 2)`` starting to act at (predicted)
        states ``(B, 3)`` with executed ``velocity`` ``(B, 2)``; ``origin`` ``(B, 3)``: the measured poses
        (:class:`HoldCheck`), with the backend's margin and value."""
        return self._certify(s, actions, velocity, origin)[:2]

    def _certify(self, s: Tensor, actions: Tensor, velocity: Tensor | None, origin: Tensor | None
                 ) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`certify` and the arcs ``(B, C, J, 3)`` it tested."""
        arc = self.check.arc(s, actions, velocity)
        contact = self.check.contact(self.backend.margin, arc, origin)
        if self.check.tail_periods and velocity is not None:
            contact = torch.minimum(contact, self.check.brake_tail(self.backend.margin, arc, actions, velocity, origin))
        return contact, self.check.successor(self.backend.value, arc, origin), arc

    def successor_level(self, velocity: Tensor | None, actions: Tensor) -> Tensor:
        """The level ``(B, C)`` [m] test (B) holds each action's successor to: :attr:`level`, and on a ramped
        base at least what its velocity after the hold needs (:meth:`HoldCheck.successor_level`)."""
        level = torch.full(actions.shape[:-1], self.level, dtype=actions.dtype, device=actions.device)
        if not self.check.ramped or velocity is None:
            return level
        return torch.maximum(level, self.check.successor_level(velocity, actions))

    def _history(self, n: int) -> tuple[Tensor, Tensor]:
        """``(pending (n, m, 2), velocity (n, 2))``, started at rest on the first call."""
        m = self.check.pipe[0]
        if self._velocity is None:
            self._pending = self.fallback().expand(n, m, 2).clone()
            self._velocity = torch.zeros(n, 2)
        if len(self._velocity) != n:
            raise ValueError(f"this filter keeps the command history of {len(self._velocity)} robots, called with "
                             f"{n}: one filter per batch, or reset() between batches")
        return self._pending, self._velocity

    def _issued(self, action: Tensor) -> None:
        """Advance the history by one period in which ``action`` ``(B, 2)`` was issued."""
        queue = torch.cat([self._pending, action[:, None, :]], 1)                 # (B, m + 1, 2)
        accel, velocity = self.imperfections.accel(self._velocity), self._velocity
        for k, span in enumerate(next_period(self.check.pipe, self.dt)):
            velocity = velocity_after(velocity, queue[:, k], accel, span)
        self._pending, self._velocity = queue[:, 1:], velocity

    def __call__(self, state: Tensor, nominal: Tensor) -> FilterDecision:
        s0 = torch.as_tensor(state, dtype=torch.float32)
        a0 = torch.as_tensor(nominal, dtype=torch.float32)
        batch = s0.shape[:-1]
        s, a_nom = s0.reshape(-1, s0.shape[-1]), a0.reshape(-1, a0.shape[-1])
        lo, hi = self.dynamics.control_lo.float(), self.dynamics.control_hi.float()
        a_nom = torch.maximum(torch.minimum(a_nom, hi), lo)     # what the robot will execute (NaN stays NaN)
        velocity = None
        start = s
        if self.check.stateful:
            pending, velocity = self._history(len(s))
            start, velocity = self.check.predict(s, velocity, pending)
        if not self.backend.ready:
            action = self.fallback().expand_as(a_nom).clone()
            if self.check.stateful:
                self._issued(action)
            return FilterDecision(action.reshape(a0.shape), torch.ones(batch, dtype=torch.bool),
                                  torch.full(batch, float("-inf")))
        value = self.backend.value(s)
        contact, successor = self.certify(start, a_nom[:, None, :], velocity, s)
        level = self.successor_level(velocity, a_nom[:, None, :])
        rejected = ~((contact[:, 0] > self.threshold) & (successor[:, 0] > level[:, 0]))
        action = a_nom.clone()          # an admissible nominal comes back exactly as given
        if rejected.any():
            action[rejected] = self._safe_action(start[rejected], a_nom[rejected],
                                                 None if velocity is None else velocity[rejected], s[rejected])
        if self.check.stateful:
            self._issued(torch.where(torch.isfinite(action), action, self.fallback()))
        return FilterDecision(action.reshape(a0.shape), rejected.reshape(batch), value.reshape(batch))

    def _safe_action(self, s: Tensor, a_nom: Tensor, velocity: Tensor | None, origin: Tensor) -> Tensor:
        """The replacement ``(R, 2)`` for rejected nominal actions (module docstring), from the states ``s``
        where the next command starts to act (the measured ``origin`` for the ideal robot)."""
        fallback = self.fallback().expand(len(s), -1)
        # a non-finite optimum (no gradient off the grid) certifies to -inf and is never chosen
        optimal = self.dynamics.optimal_control(s, self.backend.gradient(s))
        cand = torch.cat([self._lattice.expand(len(s), -1, -1), optimal[:, None], fallback[:, None]], 1)
        contact, successor, arc = self._certify(s, cand, velocity, origin)
        passes = contact > self.threshold
        level = self.successor_level(velocity, cand)
        rank = successor - level             # (B)'s slack: a faster successor must stay further above the level
        if self.check.tail_periods and velocity is not None:      # a ramped base: where each command leads
            committed = self.check.committed(self.backend.value, arc, cand, velocity)
            rank = torch.minimum(rank, committed - level)
            # where no command passes (B), the level by speed would rank standing still first — and a robot
            # turning in place while the disturbance pushes it loses 1 cm a period: rank by where each command
            # leads instead (any that passes (A) is contact-free, tail included)
            recover = ~(passes & (successor > level)).any(-1, keepdim=True)
            rank = torch.where(recover, committed, rank)
        score = torch.where(passes, rank, torch.tensor(float("-inf")))
        # no action passes (A) on the rim of F̂ (closer than the contact threshold, not in it): the best
        # worst-case successor value; where that is not finite, the best contact bound; else the fallback
        escape = torch.where(torch.isfinite(successor).any(-1, keepdim=True), successor, contact)
        score = torch.where(passes.any(-1, keepdim=True), score, escape)
        best = torch.where(torch.isfinite(score).any(-1), score.argmax(-1), cand.shape[1] - 1)
        if self.mode == "closest":
            span = (self.dynamics.control_hi - self.dynamics.control_lo).float().clamp(min=1e-6)
            dist = (((cand - a_nom[:, None]) / span) ** 2).sum(-1)
            ok = passes & (successor > level + self.reserve)
            nearest = torch.where(ok, dist, torch.full_like(dist, float("inf"))).argmin(-1)
            best = torch.where(ok.any(-1), nearest, best)
        action = cand[torch.arange(len(s)), best]
        # inside the failure set in force (a constraint that came too late): the fastest way out it knows
        stuck = (~passes.any(-1)).nonzero()[:, 0]
        if len(stuck):          # a NaN state or one off the grid keeps the fallback (fail closed)
            known = torch.isfinite(s[stuck]).all(-1) & torch.isfinite(self.backend.value(s[stuck]))
            stuck = stuck[known & (self.backend.margin(s[stuck]) <= 0)]
        if len(stuck):
            action[stuck] = self.exit.first_action(s[stuck], self.backend.margin, self.threshold, a_nom[stuck],
                                                   self.backend.value)[0]
        return action
