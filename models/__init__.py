"""Learned parts of safelang: detectors, text embedding, the neural value function."""
