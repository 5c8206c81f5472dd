"""The detector interface: image + text queries → boxes, scores, query indices, optional masks."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np
import torch
from torch import Tensor


@dataclass
class Detections:
    """``boxes`` ``(N, 4)`` xyxy pixels (clamped to the image), ``scores`` ``(N,)``, ``query_index`` ``(N,)``
    (which query each box answers), ``masks`` ``(N, H, W)`` bool or ``None``; ``labels`` names what was
    detected when the detector knows (the semantic detector's object labels)."""

    boxes: Tensor
    scores: Tensor
    query_index: Tensor
    masks: Tensor | None = None
    labels: list[str] | None = None

    def __len__(self) -> int:
        return int(self.boxes.shape[0])

    @staticmethod
    def empty(height: int, width: int, with_masks: bool = False) -> "Detections":
        return Detections(torch.zeros(0, 4), torch.zeros(0), torch.zeros(0, dtype=torch.long),
                          torch.zeros(0, height, width, dtype=torch.bool) if with_masks else None, [])


class Detector(Protocol):
    """``detect(rgb (H, W, 3) uint8, queries, **extra) -> Detections``."""

    def detect(self, rgb: np.ndarray, queries: Sequence[str], **extra) -> Detections: ...


def clamp_boxes(boxes: Tensor, height: int, width: int) -> Tensor:
    """Boxes ``(N, 4)`` xyxy clamped into a ``height × width`` image."""
    out = boxes.clone()
    out[:, 0::2] = out[:, 0::2].clamp(0, width - 1)
    out[:, 1::2] = out[:, 1::2].clamp(0, height - 1)
    return out


def check_image(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"detectors take (H, W, 3) uint8 RGB images, got {rgb.shape} {rgb.dtype}")
    return rgb
