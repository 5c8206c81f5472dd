"""The solver with ``compile=True`` (torch.compile of the RK step; slow to compile, so not in the tiny-grid
file the mutation run uses)."""
import math

import torch

from solvers.dynamics import Unicycle3D
from solvers.grid import Grid, signed_distance
from solvers.hji import HJISolver


def test_the_compiled_step_integrates_like_the_eager_one():
    """The same iterations and values to float rounding; and the step really went through dynamo."""
    from torch._dynamo.utils import counters

    grid = Grid([-2.0, -2.0, -math.pi], [2.0, 2.0, math.pi], (21, 21, 8))
    occ = torch.zeros(21, 21, dtype=torch.bool)
    occ[8:12, 8:12] = True
    g = signed_distance(occ.numpy(), grid)
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    eager = HJISolver(dyn, grid).solve(g, horizon=0.5)
    counters.clear()
    compiled = HJISolver(dyn, grid, compile=True).solve(g, horizon=0.5)
    assert counters["stats"]["unique_graphs"] > 0
    assert compiled.iterations == eager.iterations and math.isclose(compiled.tau, eager.tau)
    torch.testing.assert_close(compiled.values, eager.values, atol=1e-5, rtol=0)


def test_a_step_that_cannot_compile_falls_back_to_the_eager_one_with_one_warning(monkeypatch, caplog):
    """A platform without a working inductor (no C++ compiler): the warm-up and the solve still run — the eager
    step, the same values — and say so once."""
    from solvers.hji import integrate

    grid = Grid([-2.0, -2.0, -math.pi], [2.0, 2.0, math.pi], (21, 21, 8))
    occ = torch.zeros(21, 21, dtype=torch.bool)
    occ[8:12, 8:12] = True
    g = signed_distance(occ.numpy(), grid)
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)

    def broken(fn, dynamic=False):
        def fails(*args):
            raise RuntimeError("no C++ compiler")
        return fails

    monkeypatch.setattr(integrate.torch, "compile", broken)
    with caplog.at_level("WARNING"):
        solver = HJISolver(dyn, grid, compile=True, local="auto")
        solver.warm_up()
        fallen = solver.solve(g, horizon=0.5)
    assert sum("using the eager step" in r.message for r in caplog.records) == 1
    torch.testing.assert_close(fallen.values, HJISolver(dyn, grid).solve(g, horizon=0.5).values, atol=0, rtol=0)


def test_a_compiled_kernel_lets_another_thread_run_while_it_computes():
    """The value update's compiled step runs beside the control loop's thread: while one long compiled kernel
    computes, a Python thread keeps running. Inductor's own binding holds the GIL for the whole kernel: the
    thread would stand still from the call to its return."""
    import threading
    import time

    import numpy as np

    from solvers.compiled import compile_releasing_gil, release_gil_in_kernels

    def heavy(x):                        # one fused elementwise kernel and a sum
        for _ in range(10):
            x = torch.sin(x) + 0.5
        return x.sum()

    assert release_gil_in_kernels()
    f = compile_releasing_gil(heavy, dynamic=False)
    x = torch.rand(2 ** 23)
    f(x)                                 # compiled here
    ticks, stop = [], threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(time.perf_counter())

    thread = threading.Thread(target=count)
    thread.start()
    time.sleep(0.02)
    start = time.perf_counter()
    total = f(x)
    end = time.perf_counter()
    stop.set()
    thread.join()
    torch.testing.assert_close(total, heavy(x), rtol=1e-4, atol=0)
    # the longest the other thread stood still inside the call: a switch interval or two, not the whole kernel
    gaps = np.diff([start, *[t for t in ticks if start < t < end], end])
    assert gaps.max() < 0.25 * (end - start), (gaps.max(), end - start)
