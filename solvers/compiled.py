"""``torch.compile`` for code that runs beside a control loop: inductor's CPU kernels without the GIL.

torch 2.14's inductor calls every C++ kernel it generates for the CPU through a small CPython binding
(``torch._inductor.codecache.CppPythonBindingsCodeCache``) that keeps the GIL for the whole kernel. The compiled
HJI step on the value-update thread (≈ 1.6 ms a call, hundreds of calls an update) then holds the GIL almost all
the time, and the control loop's thread — whose planner and filter give the GIL up and take it back at every
tensor op, as eager torch ops do — waits up to a kernel at each op: planner + filter steps of 0.5–1.1 s instead
of 35–60 ms while an update computes (realtime clock, 2 cores; README, "Where the loop's time goes").
:func:`release_gil_in_kernels` makes the compiled kernels do what eager ops do: the arguments are parsed with
the GIL, the kernel runs without it (it only reads and writes the tensors' memory, which the calling frame keeps
alive), and an exception it throws is raised again once the GIL is back.
"""
from __future__ import annotations

import functools
import logging
from typing import Callable

import torch

log = logging.getLogger(__name__)

# the binding's call as torch 2.14 writes it, and ours (``{}``: the parsed arguments; braces doubled for format)
HOLDING = "kernel({}); Py_RETURN_NONE;"
RELEASING = ("{{ auto args_ = std::make_tuple({}); std::string error_; bool failed_ = false;"
             " Py_BEGIN_ALLOW_THREADS"
             " try {{ std::apply(kernel, args_); }}"
             " catch (std::exception const& e) {{ failed_ = true; error_ = e.what(); }}"
             " catch (...) {{ failed_ = true; error_ = \"unhandled error\"; }}"
             " Py_END_ALLOW_THREADS"
             " if (failed_) throw std::runtime_error(error_); }}"
             " Py_RETURN_NONE;")


def release_gil_in_kernels() -> bool:
    """Make the CPU kernels inductor builds from now on release the GIL while they run; ``True`` if they do.
    Another torch whose binding differs is left as it is (logged once): its kernels keep the GIL, the
    arithmetic is the same."""
    try:
        from torch._inductor.codecache import CppPythonBindingsCodeCache as binding
    except ImportError:
        binding = None
    current = getattr(binding, "call_entry_function", None)
    if current == RELEASING:
        return True
    if current != HOLDING:
        _say_unknown_binding(torch.__version__)
        return False
    binding.call_entry_function = RELEASING
    return True


@functools.lru_cache(maxsize=1)
def _say_unknown_binding(version: str) -> None:
    log.info("torch %s: inductor's kernel binding is not the known one; compiled kernels keep the GIL (a thread "
             "beside them waits for each)", version)


def compile_releasing_gil(fn: Callable, **options) -> Callable:
    """``torch.compile(fn, **options)`` with :func:`release_gil_in_kernels` applied first."""
    release_gil_in_kernels()
    return torch.compile(fn, **options)
