"""Detectors: OWLv2 (transformers) and the simulator-semantic detector, behind one interface."""
from models.detectors.base import Detections, Detector

__all__ = ["Detections", "Detector"]
