"""The simulation detector: candidate objects from the simulator's segmentation, grounded in language by
a real sentence-embedding model (OWLv2 weights cannot be fetched here; this keeps the language part real).

An object is detected for a query when the cosine similarity between the query and the object's text —
its label, or label plus description — reaches ``score_threshold``. Queries joined by "and" are also
scored part by part. Like a VLM, vague phrasing ("workout room") scores lower and, at a low threshold,
pulls in nearby objects.
"""
from __future__ import annotations

import re
from typing import Sequence

import numpy as np
import torch

from models.detectors.base import Detections, check_image
from models.text import PACKAGED, TextEmbedder


def query_parts(query: str) -> list[str]:
    """The query and, if it joins several things with 'and'/',', each of them."""
    parts = [p.strip() for p in re.split(r",|\band\b", query) if p.strip()]
    return list(dict.fromkeys([query.strip()] + (parts if len(parts) > 1 else [])))


class SemanticDetector:
    """Language-grounded detection of segmented objects.

    Args:
        text_model: sentence encoder for :class:`~models.text.TextEmbedder` (packaged MiniLM by default).
        score_threshold: minimum cosine similarity to detect an object.
        min_pixels: ignore objects with fewer visible pixels.
        embedder: an existing :class:`TextEmbedder` to share.
        device: where the sentence encoder runs (the scores come back on the CPU).
    """

    def __init__(self, text_model: str = PACKAGED, score_threshold: float = 0.5, min_pixels: int = 20,
                 embedder: TextEmbedder | None = None, device: str | torch.device = "cpu") -> None:
        self.embedder = embedder or TextEmbedder(text_model, device=device)
        self.score_threshold, self.min_pixels = float(score_threshold), int(min_pixels)

    def scores(self, queries: Sequence[str], objects: Sequence[tuple[str, str]]) -> torch.Tensor:
        """Grounding scores ``(len(queries), len(objects))`` for objects given as ``(label, description)``."""
        labels = [label for label, _ in objects]
        documents = [f"{label}. {desc}" if desc else label for label, desc in objects]
        out = []
        for q in queries:
            parts = query_parts(q)
            s = torch.maximum(self.embedder.similarity(parts, labels), self.embedder.similarity(parts, documents))
            out.append(s.max(0).values)
        return torch.stack(out) if out else torch.zeros(0, len(objects))

    def detect(self, rgb: np.ndarray, queries: Sequence[str], *, segmentation: np.ndarray,
               objects: Sequence[tuple[str, str]], **extra) -> Detections:
        """Detections for ``queries``.

        Args:
            rgb: ``(H, W, 3)`` uint8 (checked; the candidates come from the segmentation).
            segmentation: ``(H, W)`` int, the index of the object seen at each pixel (-1: none).
            objects: ``(label, description)`` per segmentation index; index 0 (the floor) is never a candidate.
        """
        rgb = check_image(rgb)
        h, w = rgb.shape[:2]
        seg = np.asarray(segmentation)
        if seg.shape != (h, w):
            raise ValueError(f"segmentation {seg.shape} does not match the image {(h, w)}")
        ids, counts = np.unique(seg[seg > 0], return_counts=True)
        visible = [int(i) for i, c in zip(ids, counts) if c >= self.min_pixels and i < len(objects)]
        if not queries or not visible:
            return Detections.empty(h, w, with_masks=True)
        scores = self.scores(queries, [objects[i] for i in visible])              # (Q, V)
        boxes, kept_scores, query_index, masks, labels = [], [], [], [], []
        for q, v in zip(*torch.nonzero(scores >= self.score_threshold, as_tuple=True)):
            obj = visible[int(v)]
            mask = seg == obj
            rows, cols = np.nonzero(mask)
            boxes.append([cols.min(), rows.min(), cols.max(), rows.max()])
            kept_scores.append(float(scores[q, v]))
            query_index.append(int(q))
            masks.append(torch.from_numpy(mask))
            labels.append(objects[obj][0])
        if not boxes:
            return Detections.empty(h, w, with_masks=True)
        return Detections(torch.tensor(boxes, dtype=torch.float32), torch.tensor(kept_scores),
                          torch.tensor(query_index, dtype=torch.long), torch.stack(masks), labels)
