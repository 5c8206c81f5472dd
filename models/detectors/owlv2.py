"""The paper's open-vocabulary detector: OWLv2 through transformers, with per-query NMS (torchvision)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from models.detectors.base import Detections, check_image, clamp_boxes
from models.hub import resolve_pretrained

DEFAULT_MODEL = "google/owlv2-base-patch16-ensemble"


class OWLv2Detector:
    """OWLv2 (Minderer et al. 2023) text-queried detection.

    Args:
        model: hub id (default ``google/owlv2-base-patch16-ensemble``) or a local ``save_pretrained`` folder
            holding both the model and its processor. Offline and not cached → :class:`ModelUnavailableError`.
        score_threshold: keep boxes scoring at least this (the paper used 0.1–0.3).
        nms_iou: per-query non-maximum suppression IoU.
        device: where the model runs.
    """

    def __init__(self, model: str | Path = DEFAULT_MODEL, score_threshold: float = 0.2, nms_iou: float = 0.5,
                 device: str | torch.device = "cpu") -> None:
        from transformers import Owlv2ForObjectDetection, Owlv2Processor

        name, local = resolve_pretrained(model, "OWLv2 detector")
        self.processor = Owlv2Processor.from_pretrained(name, local_files_only=local)
        self.model = Owlv2ForObjectDetection.from_pretrained(name, local_files_only=local).to(device).eval()
        self.score_threshold, self.nms_iou, self.device = float(score_threshold), float(nms_iou), torch.device(device)

    @torch.no_grad()
    def detect(self, rgb: np.ndarray, queries: Sequence[str], **extra) -> Detections:
        """Boxes for ``queries`` in ``rgb``; ``extra`` is accepted and ignored (other detectors use it)."""
        from torchvision.ops import batched_nms

        rgb = check_image(rgb)
        h, w = rgb.shape[:2]
        if not queries:
            return Detections.empty(h, w)
        inputs = self.processor(text=[list(queries)], images=rgb, return_tensors="pt", padding="max_length",
                                truncation=True).to(self.device)
        outputs = self.model(**inputs)
        side = max(h, w)             # OWLv2 pads to a square at the bottom/right: boxes are in that frame
        result = self.processor.post_process_grounded_object_detection(
            outputs, threshold=self.score_threshold, target_sizes=[(side, side)])[0]
        boxes = clamp_boxes(result["boxes"].float().cpu(), h, w)
        scores, labels = result["scores"].float().cpu(), result["labels"].long().cpu()
        keep = batched_nms(boxes, scores, labels, self.nms_iou)
        return Detections(boxes[keep], scores[keep], labels[keep], None, [queries[i] for i in labels[keep].tolist()])
