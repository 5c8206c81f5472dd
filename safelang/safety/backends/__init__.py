"""Value backends behind one protocol (:class:`ValueBackend`): the grid HJI solver and the neural value."""
from safelang.safety.backends.base import (BackendBase, MarginQuery, UpdateReport, ValueBackend, ValueUpdate,
                                           correct_for_hold)
from safelang.safety.backends.grid import GridBackend, GridValue
from safelang.safety.backends.neural import NeuralBackend, NeuralResult

__all__ = ["BackendBase", "GridBackend", "GridValue", "MarginQuery", "NeuralBackend", "NeuralResult",
           "UpdateReport", "ValueBackend", "ValueUpdate", "correct_for_hold"]
