"""A DeepReach-style neural value function behind :class:`~safelang.safety.backends.ValueBackend`
(``brt=neural``); the training and calibration live in :mod:`train.online`."""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from models.neural_value import MarginField, NeuralValue
from safelang.safety.backends.base import BackendBase
from solvers.dynamics import ControlAffineDynamics
from solvers.grid import Grid, broadcast_margin
from solvers.hji import ValueGrid
from solvers.hji.sampled import SampledDataResult
from train.deepreach import TrainSettings
from train.online import Calibration, calibrate_shift, online_update


@dataclass
class NeuralResult:
    """A fine-tuned network ready to publish: the model and its optimiser, the calibration, the applied
    shift ``delta`` [m], the values on the grid nodes (verified when a hold is set) and the ``margin`` they
    are for."""

    model: NeuralValue
    optimizer: torch.optim.Optimizer
    calibration: Calibration
    delta: float
    values: Tensor
    margin: Tensor
    iterations: int
    seconds: float
    strategy: str
    correction: SampledDataResult | None = None


class NeuralBackend(BackendBase):
    """The first update trains from scratch (or fine-tunes a ``checkpoint``); later ones fine-tune the
    previous weights (warm start) under an iteration / wall-time budget (:func:`train.online.online_update`).

    The published value is ``min(V_θ − δ, g)``: the true value never exceeds the margin, so a network that has
    not caught up with a new constraint never calls a state in it safe. The shift ``δ`` is calibrated by
    rollouts (:func:`train.online.calibrate_shift`); ``calibration.shift: auto`` subtracts it only when the
    values are not verified.

    With ``hold`` (the filter's :class:`~safelang.safety.filter.HoldCheck`) the network is not trusted
    blindly: its values on the grid nodes are lowered to the value of the held-action game
    (:func:`~safelang.safety.backends.base.correct_for_hold`, on every node with ``V > 0`` unless
    ``correction_band`` says otherwise), and the queries interpolate those verified values.
    """

    name = "neural"

    def __init__(self, dynamics: ControlAffineDynamics, grid: Grid, network: dict, training: dict,
                 finetune: dict, calibration: dict, seed: int = 0, checkpoint: str | None = None, hold=None,
                 level: float = 0.1, correction_band: float = float("inf")) -> None:
        shift = calibration.get("shift", "auto")
        if shift not in ("auto", True, False):
            raise ValueError(f"brt.calibration.shift must be auto, true or false, got {shift!r}")
        self.dynamics, self.grid, self.dtype = dynamics, grid, torch.float32
        torch.manual_seed(seed)
        self.model = NeuralValue(list(grid.lo[:2]), list(grid.hi[:2]), **network).to(grid.device)
        self.training = TrainSettings(**{**training, "seed": seed})
        self.finetune, self.calibration = dict(finetune), dict(calibration)
        self.hold, self.level, self.correction_band = hold, float(level), float(correction_band)
        self.result: NeuralResult | None = None
        self.pretrained = bool(checkpoint)
        if checkpoint:                      # weights from `python -m safelang.pretrain`: the first update fine-tunes
            self.model.load_state_dict(torch.load(checkpoint, map_location=grid.device))
        self._field: MarginField | None = None
        self._verified: ValueGrid | None = None

    @property
    def delta(self) -> float:
        """The shift subtracted from ``V_θ`` in the published value [m]."""
        return 0.0 if self.result is None else self.result.delta

    def compute(self, margin: Tensor) -> NeuralResult:
        """Train or fine-tune (:func:`train.online.online_update`), calibrate, evaluate on the grid nodes and
        verify against the hold; the published network is untouched."""
        start = time.perf_counter()
        previous = self.result
        model, optimizer, history = online_update(
            self.model if previous is None else previous.model, None if previous is None else previous.optimizer,
            self.dynamics, self.grid, margin, None if previous is None else previous.margin, self.training,
            self.finetune, from_scratch=previous is None and not self.pretrained)
        c = self.calibration
        calibration = calibrate_shift(model, self.dynamics, MarginField(self.grid, margin), int(c["samples"]),
                                      float(c["horizon"]), float(c["false_safe_bound"]), float(c.get("dt", 0.05)),
                                      int(c.get("seed", 0)))
        shift = c.get("shift", "auto")
        delta = calibration.delta if shift is True or (shift == "auto" and self.hold is None) else 0.0
        with torch.no_grad():
            states = self.grid.states.reshape(-1, 3)
            values = torch.cat([model(torch.full((len(chunk),), model.tau_max, device=chunk.device), chunk) for chunk in states.split(65536)])
        values = torch.minimum(values.reshape(self.grid.shape) - delta, broadcast_margin(margin, self.grid))
        correction = None
        if self.hold is not None:
            correction = self._correct(values, margin)
            values = correction.values
        strategy = "train" if previous is None and not self.pretrained else "fine-tune"
        return NeuralResult(model, optimizer, calibration, delta, values, margin, history.steps,
                            time.perf_counter() - start, strategy, correction)

    def _install(self, update: NeuralResult) -> None:
        self.result = update
        self._field = MarginField(self.grid, update.margin)
        self._verified = ValueGrid(self.grid, update.values) if update.correction is not None else None

    def _from_network(self, s: Tensor) -> tuple[Tensor, Tensor]:
        """(``min(V_θ − δ, g)``, where the network's shifted value is the smaller)."""
        v_net = self.result.model.value(s) - self.delta
        with torch.no_grad():
            g = self._field(torch.nan_to_num(s))
        return torch.minimum(v_net, g), v_net <= g

    def _raw_value(self, s: Tensor) -> Tensor:
        if self._verified is not None:
            return self._verified.value(s)
        v, _ = self._from_network(s)
        return torch.where(self.grid.contains(s), v, torch.full_like(v, float("-inf")))

    def _raw_gradient(self, s: Tensor) -> Tensor:
        if self._verified is not None:
            return self._verified.gradient(s)
        _, from_net = self._from_network(s)
        x = torch.nan_to_num(s).detach().requires_grad_(True)
        with torch.enable_grad():
            grad_g, = torch.autograd.grad(self._field(x).sum(), x)
        grad = torch.where(from_net[..., None], self.result.model.gradient(s), grad_g)
        return torch.where(torch.isfinite(s).all(-1, keepdim=True), grad, torch.full_like(grad, float("nan")))

    def diagnostics(self) -> dict[str, Any]:
        out: dict[str, Any] = {"backend": self.name, "verified": self.hold is not None}
        if self.result is not None:
            c = self.result.calibration
            out["neural_calibration"] = {"delta": self.result.delta, "calibrated_delta": c.delta,
                                         "false_safe_rate": c.false_safe_rate, "unsafe_rate": c.unsafe_rate}
        return out
