"""Value backends: one protocol for the grid HJI solver and the neural value function.

``update(margin, changed_region) -> UpdateReport`` recomputes the value function for a new failure margin;
``value``, ``gradient``, ``margin``, ``safe_control`` query the latest *valid* one. A failed update (an
exception, or values with NaN) is reported and the previous value function stays in force — safety fails
closed. While an update is pending, :meth:`expect` makes the queries respect the failure set that is already
known: ``value = min(V_old, g_new)`` and ``margin = min(g_old, g_new)``. That never calls a state inside the
new failure set safe, and a removed constraint stays avoided until its value is published; it does *not*
make ``{V > level}`` control-invariant for the new set (the new tube is missing), so the robot may still
reach a state from which contact with a new constraint cannot be avoided before its value arrives.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Protocol

import torch
from torch import Tensor

from solvers.dynamics import ControlAffineDynamics
from solvers.grid import Grid, broadcast_margin
from solvers.hji import HJISolver, SolveResult, ValueGrid
from solvers.hji.sampled import SampledDataResult, sampled_data_value

log = logging.getLogger(__name__)


@dataclass
class UpdateReport:
    """One value update: ``ok`` (published), wall ``seconds``, solver ``iterations``, the ``strategy``
    (cold / warm / local / unchanged) and an ``error`` message when it failed."""

    ok: bool
    seconds: float
    iterations: int = 0
    strategy: str = ""
    error: str = ""


class ValueBackend(Protocol):
    def update(self, margin: Tensor, changed_region=None) -> UpdateReport: ...
    def expect(self, margin: Tensor | None) -> None: ...
    def value(self, s: Tensor) -> Tensor: ...
    def margin(self, s: Tensor) -> Tensor: ...
    def gradient(self, s: Tensor) -> Tensor: ...
    def safe_control(self, s: Tensor) -> Tensor: ...
    @property
    def ready(self) -> bool: ...


class MarginQuery:
    """A failure margin ``g`` on the grid's ``(x, y)`` nodes, queried at states ``(..., n)`` → ``(...)`` [m]
    by bilinear interpolation; ``-inf`` off the grid and for NaN states (unsafe)."""

    def __init__(self, grid: Grid, margin: Tensor) -> None:
        g = torch.as_tensor(margin, dtype=grid.dtype)
        self.margin = g if g.ndim == 2 else g[..., 0]
        self.plane = Grid(grid.lo[:2], grid.hi[:2], grid.shape[:2], periodic_dims=(), dtype=grid.dtype)

    def __call__(self, s: Tensor) -> Tensor:
        return self.plane.interpolate(self.margin, torch.as_tensor(s)[..., :2], outside=float("-inf"))


class _KnownFailureSet:
    """What both backends share: the margin in force and the newer one a pending update is computing
    (:meth:`expect`; module docstring). Subclasses set ``self.grid`` and call :meth:`_published`."""

    _in_force: MarginQuery | None = None
    _expected: MarginQuery | None = None

    def expect(self, margin: Tensor | None) -> None:
        """The failure margin ``(nx, ny)`` a pending update is computing (``None``: nothing pending)."""
        self._expected = None if margin is None else MarginQuery(self.grid, margin)

    def _published(self, margin: Tensor) -> None:
        self._in_force = MarginQuery(self.grid, margin)
        if self._expected is not None and torch.equal(self._capped(self._expected.margin), self._in_force.margin):
            self._expected = None

    def _capped(self, margin: Tensor) -> Tensor:
        return margin

    def _guard(self, s: Tensor, v: Tensor) -> Tensor:
        return v if self._expected is None else torch.minimum(v, self._expected(s))

    def margin(self, s: Tensor) -> Tensor:
        """``g(s)`` ``(...)`` of the failure set in force and any expected one (their minimum) [m]."""
        if self._in_force is None:
            return torch.full(s.shape[:-1], float("-inf"))
        return self._guard(s, self._in_force(s))


def correct_for_hold(values: Tensor, grid: Grid, dynamics, hold, level: float, band: float, margin: Tensor,
                     init: Tensor | None = None) -> SampledDataResult:
    """``values`` lowered to the value of the held-action game for the filter's ``hold`` (a
    :class:`~safelang.safety.filter.HoldCheck`) and ``level``, on the nodes with ``0 < V ≤ level + band``
    (:func:`solvers.hji.sampled.sampled_data_value`); ``margin`` is the failure margin the values are for."""
    g = MarginQuery(grid, margin)
    floor = float(values.min())
    result = sampled_data_value(values, grid, dynamics.hold, hold.bang_bang_actions(), hold.dt, hold.corners,
                                lambda s, a: hold.contact(g, hold.arc(s, a)).clamp(min=floor), hold.threshold, level,
                                band=(0.0, level + band), init=init)
    result.values = result.values.clamp(min=floor)
    return result


@dataclass
class GridValue:
    """A grid update ready to publish: the solver's ``result`` (kept for the next warm start) and the
    ``values`` the filter will use — the sampled-data correction of ``result.values`` when enabled."""

    result: SolveResult
    values: Tensor
    correction: SampledDataResult | None = None

    @property
    def iterations(self) -> int:
        return self.result.iterations

    @property
    def strategy(self) -> str:
        return self.result.strategy


class GridBackend(_KnownFailureSet):
    """The grid HJI solver behind :class:`ValueBackend`: warm starts and local updates between calls.

    Args:
        dynamics: the reachability model (with the disturbance bound).
        grid: the solver grid (one node per map cell, see :meth:`safelang.maps.MapSpec.solver_grid`).
        hold: the filter's :class:`~safelang.safety.filter.HoldCheck`; with it, each solution is corrected to
            the value of the sampled-data system (:func:`solvers.hji.sampled.sampled_data_value`) for ``level``
            on the band ``(0, level + correction_band]``. ``None`` publishes the continuous-time value as it is.
        settings: :class:`~solvers.hji.HJISolver` keyword arguments.
    """

    def __init__(self, dynamics: ControlAffineDynamics, grid: Grid, hold=None, level: float = 0.1,
                 correction_band: float = 0.3, **settings) -> None:
        self.dynamics, self.grid = dynamics, grid
        self.solver = HJISolver(dynamics, grid, **settings)
        self.hold, self.level, self.correction_band = hold, float(level), float(correction_band)
        self.result: SolveResult | None = None
        self.values: Tensor | None = None
        self._query: ValueGrid | None = None

    @property
    def ready(self) -> bool:
        return self._query is not None

    def compute(self, margin: Tensor) -> GridValue:
        """Solve (warm or local from the last valid result) and correct for the hold; raises on failure.
        Pure with respect to the published state, so it can run on a worker thread; :meth:`publish` swaps
        the result in."""
        result = self.solver.solve(margin, init=self.result)
        if self.hold is None:
            return GridValue(result, result.values)
        if result.strategy == "unchanged" and self.values is not None:
            return GridValue(result, self.values)
        correction = correct_for_hold(result.values, self.grid, self.dynamics, self.hold, self.level,
                                      self.correction_band, result.margin,
                                      init=self.values if result.strategy in ("warm", "local") else None)
        return GridValue(result, correction.values, correction)

    def publish(self, update: GridValue) -> None:
        """Make ``update`` the value function in force (checked: NaN values are rejected)."""
        if not torch.isfinite(update.values).all():
            raise ValueError("value update produced NaN/inf values")
        self.result, self.values = update.result, update.values
        self._query = ValueGrid(self.grid, update.values, self.solver.settings.scheme)
        self._published(update.result.margin)

    def _capped(self, margin: Tensor) -> Tensor:
        return self.solver.prepare_margin(margin)[..., 0]

    def update(self, margin: Tensor, changed_region=None) -> UpdateReport:
        start = time.perf_counter()
        try:
            result = self.compute(margin)
            self.publish(result)
        except Exception as e:              # keep the last valid value function
            log.exception("value update failed; keeping the previous value function")
            return UpdateReport(False, time.perf_counter() - start, error=f"{type(e).__name__}: {e}")
        return UpdateReport(True, time.perf_counter() - start, result.iterations, result.strategy)

    def value(self, s: Tensor) -> Tensor:
        if self._query is None:
            return torch.full(s.shape[:-1], float("-inf"))
        return self._guard(s, self._query.value(s))

    def gradient(self, s: Tensor) -> Tensor:
        if self._query is None:
            return torch.full(s.shape, float("nan"))
        return self._query.gradient(s)

    def safe_control(self, s: Tensor) -> Tensor:
        return self.dynamics.optimal_control(s.to(self.grid.dtype), self.gradient(s))

    def worst_disturbance(self, s: Tensor) -> Tensor:
        """The disturbance the value function fears most at ``s`` (for adversarial simulation)."""
        p = torch.nan_to_num(self.gradient(s))
        return self.dynamics.optimal_disturbance(s.to(self.grid.dtype), p)


@dataclass
class NeuralResult:
    """A fine-tuned network ready to publish: the model, its optimiser, the calibration shift ``delta``
    [m] with the rates it was chosen from, and the values on the grid (for plots and diagnostics)."""

    model: object
    optimizer: object
    delta: float
    false_safe_rate: float
    unsafe_rate: float
    values: Tensor
    iterations: int
    seconds: float
    strategy: str = "fine-tune"
    margin: Tensor | None = None          # the margin it was trained for (what the next update compares)
    correction: SampledDataResult | None = None   # the held-action verification of the grid values
    calibrated_delta: float = 0.0         # the rollout-calibrated shift (``delta`` is the one applied)


class NeuralBackend(_KnownFailureSet):
    """A DeepReach-style neural value function behind :class:`ValueBackend` (``brt=neural``).

    The first update trains from scratch; later ones fine-tune the previous weights (warm start), sampling
    a share of states around the changed region, under an iteration / wall-time budget. The published value
    is ``V_θ(s) − δ`` where the shift ``δ`` is calibrated by rollouts: on validation states the network
    calls safe, its own safe controller is rolled out against its own worst-case disturbance, and ``δ`` is
    the smallest shift for which the share of those states that still reach the failure set is at most
    ``false_safe_bound``. Queries return ``min(V_θ − δ, g)``: the true value never exceeds the margin, so a
    network that has not yet caught up with a new constraint can never call a state in it safe.

    With ``hold`` (the filter's :class:`~safelang.safety.filter.HoldCheck`) the network is not trusted
    blindly: its values on the grid nodes are lowered to the value of the held-action game
    (:func:`correct_for_hold`, on every node with ``V > 0`` unless ``correction_band`` says otherwise), and the
    queries interpolate those verified values.
    """

    def __init__(self, dynamics: ControlAffineDynamics, grid: Grid, network: dict, training: dict,
                 finetune: dict, calibration: dict, seed: int = 0, checkpoint: str | None = None, hold=None,
                 level: float = 0.1, correction_band: float = float("inf")) -> None:
        from models.neural_value import NeuralValue
        from train.deepreach import TrainSettings

        self.dynamics, self.grid = dynamics, grid
        lo, hi = list(grid.lo[:2]), list(grid.hi[:2])
        torch.manual_seed(seed)
        self.model = NeuralValue(lo, hi, **network)
        self.training = TrainSettings(**{**training, "seed": seed})
        self.finetune = dict(finetune)
        self.calibration = dict(calibration)
        self.result: NeuralResult | None = None
        self._optimizer = None
        self._margin: Tensor | None = None
        self._query = None
        self.delta = 0.0
        self.pretrained = False
        self.hold, self.level, self.correction_band = hold, float(level), float(correction_band)
        self._verified: ValueGrid | None = None
        if checkpoint:                      # weights from `python -m train.deepreach`: the first update fine-tunes
            self.model.load_state_dict(torch.load(checkpoint, map_location="cpu"))
            self.pretrained = True

    @property
    def ready(self) -> bool:
        return self._query is not None

    @property
    def values(self) -> Tensor | None:
        """The published value on the grid nodes (verified when ``hold`` is set), for plots."""
        return None if self.result is None else self.result.values

    def compute(self, margin: Tensor) -> NeuralResult:
        from dataclasses import replace

        from models.neural_value import MarginField
        from train.deepreach import fine_tune, train

        start = time.perf_counter()
        field = MarginField(self.grid, margin)
        if self.result is None and not self.pretrained:
            model = self.model
            optimizer, history = train(model, self.dynamics, field, self.training)
        else:
            if self.result is None:         # pretrained weights, no optimiser state yet
                self.result = NeuralResult(self.model, None, 0.0, 0.0, 0.0, torch.zeros(()), 0, 0.0)
                self._optimizer = torch.optim.Adam(self.model.parameters(), lr=self.training.lr)
                self._margin = margin
            changed = (margin != self._margin).any(-1) if margin.ndim == 3 else margin != self._margin
            focus = None
            if changed.any():
                i, j = torch.nonzero(changed, as_tuple=True)
                xs, ys = self.grid.coordinates(0), self.grid.coordinates(1)
                pad = 0.5
                focus = (float(xs[i.min()]) - pad, float(xs[i.max()]) + pad, float(ys[j.min()]) - pad,
                         float(ys[j.max()]) + pad)
            settings = replace(self.training, steps=int(self.finetune["steps"]), seconds=self.finetune.get("seconds"),
                               focus=focus, focus_fraction=float(self.finetune.get("focus_fraction", 0.5)))
            model, optimizer, history = fine_tune(self.result.model, self._optimizer, self.dynamics, field, settings)
        delta, false_safe, unsafe = self._calibrate(model, field)
        with torch.no_grad():
            states = self.grid.states.reshape(-1, 3)
            values = torch.cat([model(torch.full((len(c),), model.tau_max), c) for c in states.split(65536)])
        calibrated, delta = delta, self._applied_shift(delta)
        values = torch.minimum(values.reshape(self.grid.shape) - delta, broadcast_margin(margin, self.grid))
        correction = None
        if self.hold is not None:
            correction = correct_for_hold(values, self.grid, self.dynamics, self.hold, self.level,
                                          self.correction_band, margin)
            values = correction.values
        return NeuralResult(model, optimizer, delta, false_safe, unsafe, values, history.steps,
                            time.perf_counter() - start, margin=margin, correction=correction,
                            calibrated_delta=calibrated)

    def _applied_shift(self, delta: float) -> float:
        """The level shift subtracted from ``V_θ``: ``calibration.shift`` ``auto`` applies the calibrated ``δ``
        only when the values are not verified on the grid (the verification already lowers every value no
        held action keeps, and the shift on top made the network ~0.3 m more conservative everywhere)."""
        shift = self.calibration.get("shift", "auto")
        if shift not in ("auto", True, False):
            raise ValueError(f"calibration.shift must be auto, true or false, got {shift!r}")
        return delta if shift is True or (shift == "auto" and self.hold is None) else 0.0

    def _calibrate(self, model, margin) -> tuple[float, float, float]:
        """Rollout-based level shift (see the class docstring); returns (δ, false-safe rate, unsafe share)."""
        c = self.calibration
        gen = torch.Generator().manual_seed(int(c.get("seed", 0)))
        lo, hi = self.grid.lo, self.grid.hi
        s = torch.tensor([lo[0], lo[1], -torch.pi]) + torch.rand(int(c["samples"]), 3, generator=gen) * torch.tensor(
            [hi[0] - lo[0], hi[1] - lo[1], 2 * torch.pi])
        with torch.no_grad():
            v0 = model(torch.full((len(s),), model.tau_max), s)
        pose, worst = s.clone(), margin(s)
        dt = float(c.get("dt", 0.05))
        for _ in range(int(round(float(c["horizon"]) / dt))):
            _, _, p = model.value_and_gradient(torch.full((len(pose),), model.tau_max), pose)
            a = self.dynamics.optimal_control(pose, p)
            d = self.dynamics.optimal_disturbance(pose, p)
            pose = pose + dt * self.dynamics.dynamics(pose, a, d)
            worst = torch.minimum(worst, margin(pose))
        unsafe = worst <= 0
        bound = float(c["false_safe_bound"])
        delta = 0.0
        for candidate in torch.sort(v0[unsafe]).values.tolist() + [float("inf")]:
            called_safe = v0 > max(candidate, 0.0)
            rate = float((unsafe & called_safe).sum()) / max(1, int(called_safe.sum()))
            delta = max(candidate, 0.0)
            if rate <= bound:
                break
        called_safe = v0 > delta
        return delta, float((unsafe & called_safe).sum()) / max(1, int(called_safe.sum())), float(unsafe.float().mean())

    def publish(self, result: NeuralResult) -> None:
        from models.neural_value import MarginField

        if not torch.isfinite(result.values).all():
            raise ValueError("neural value update produced NaN/inf values")
        self.result, self._optimizer, self._margin = result, result.optimizer, result.margin
        self._query, self.delta = result.model, result.delta
        self._field = MarginField(self.grid, result.margin)
        self._verified = ValueGrid(self.grid, result.values) if result.correction is not None else None
        self._published(result.margin)

    def _net_or_margin(self, s: Tensor) -> tuple[Tensor, Tensor]:
        """(value, which) with which = True where the network's shifted value is below the margin."""
        v_net = self._query.value(s) - self.delta
        with torch.no_grad():
            g = self._field(torch.nan_to_num(s.float()))
        return torch.minimum(v_net, g), v_net <= g

    def update(self, margin: Tensor, changed_region=None) -> UpdateReport:
        start = time.perf_counter()
        try:
            self.publish(self.compute(margin))
        except Exception as e:
            log.exception("neural value update failed; keeping the previous value function")
            return UpdateReport(False, time.perf_counter() - start, error=f"{type(e).__name__}: {e}")
        return UpdateReport(True, time.perf_counter() - start, self.result.iterations, self.result.strategy)

    def value(self, s: Tensor) -> Tensor:
        if self._query is None:
            return torch.full(s.shape[:-1], float("-inf"))
        s = torch.as_tensor(s, dtype=torch.float32)
        if self._verified is not None:
            return self._guard(s, self._verified.value(s))
        v, _ = self._net_or_margin(s)
        return self._guard(s, torch.where(self.grid.contains(s), v, torch.full_like(v, float("-inf"))))

    def gradient(self, s: Tensor) -> Tensor:
        if self._query is None:
            return torch.full(s.shape, float("nan"))
        s = torch.as_tensor(s, dtype=torch.float32)
        if self._verified is not None:
            return self._verified.gradient(s)
        _, from_net = self._net_or_margin(s)
        x = torch.nan_to_num(s).detach().requires_grad_(True)
        with torch.enable_grad():
            grad_g, = torch.autograd.grad(self._field(x).sum(), x)
        grad = torch.where(from_net[..., None], self._query.gradient(s), grad_g)
        return torch.where(torch.isfinite(s).all(-1, keepdim=True), grad, torch.full_like(grad, float("nan")))

    def safe_control(self, s: Tensor) -> Tensor:
        return self.dynamics.optimal_control(s.float(), self.gradient(s))

    def worst_disturbance(self, s: Tensor) -> Tensor:
        return self.dynamics.optimal_disturbance(s.float(), torch.nan_to_num(self.gradient(s)))
