"""Recorded RGB-D sequences in the TUM layout: written by ``python -m safelang.record``, replayed by
``python -m safelang.run env=sequence env.path=DIR`` through :class:`SequenceEnv`."""
from safelang.sequence.env import SequenceEnv
from safelang.sequence.tum import FrameRecord, SequenceWriter

__all__ = ["FrameRecord", "SequenceEnv", "SequenceWriter"]
