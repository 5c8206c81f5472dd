"""The benchmark room of the solver issue and an adapter that solves the same problem with hj_reachability.

Room: 8 × 8 m, 0.2 m thick walls on all sides, two furniture boxes; ``add_box`` places the 1 × 1 m
constraint the warm-start and local-update studies add. Everything is in state order ``[ix, iy]``.
"""
from __future__ import annotations

import math
import time

import numpy as np

ROOM_HALF = 4.0
FURNITURE = {
    "room": [((1.5, 1.0), (0.5, 0.7)), ((-1.5, -1.5), (0.6, 0.4))],      # (centre, half extents) [m]
    "office": [((0.0, -1.0), (1.2, 0.3)), ((2.2, 2.0), (0.4, 0.9)), ((-2.5, 1.8), (0.5, 0.5))],
}
NEW_BOX = ((0.0, 2.0), (0.5, 0.5))          # in free space, between the furniture
WALL_BOX = ((-3.3, 0.0), (0.5, 0.5))        # touching the west wall


def axes(n: int) -> tuple[np.ndarray, np.ndarray]:
    x = np.linspace(-ROOM_HALF, ROOM_HALF, n)
    return np.meshgrid(x, x, indexing="ij")


def add_box(occ: np.ndarray, box) -> np.ndarray:
    (cx, cy), (hx, hy) = box
    X, Y = axes(occ.shape[0])
    return occ | ((np.abs(X - cx) <= hx) & (np.abs(Y - cy) <= hy))


def room(n: int, layout: str = "room", wall: float = 0.2) -> np.ndarray:
    """``(n, n)`` bool occupancy of the walled room with the ``layout``'s furniture."""
    X, Y = axes(n)
    occ = (np.abs(X) >= ROOM_HALF - wall) | (np.abs(Y) >= ROOM_HALF - wall)
    for box in FURNITURE[layout]:
        occ = add_box(occ, box)
    return occ


def grid_bounds(n_theta: int):
    return [-ROOM_HALF, -ROOM_HALF, -math.pi], [ROOM_HALF, ROOM_HALF, math.pi]


class HJReachabilityUnicycle:
    """The paper's unicycle avoid problem solved by hj_reachability (JAX), to the same convergence rule as
    our solver: 0.5 s chunks of τ, stop when max|ΔV| < tol on the band |V| < band with no sign flip."""

    def __init__(self, shape, v_min=0.1, v_max=1.0, w_max=1.0, d_max=0.1, accuracy="high"):
        import jax.numpy as jnp
        import hj_reachability as hj

        class Unicycle(hj.ControlAndDisturbanceAffineDynamics):
            def __init__(self):
                super().__init__("max", "min", hj.sets.Box(jnp.array([v_min, -w_max]), jnp.array([v_max, w_max])),
                                 hj.sets.Box(jnp.array([-d_max, -d_max]), jnp.array([d_max, d_max])))

            def open_loop_dynamics(self, state, time):
                return jnp.zeros(3)

            def control_jacobian(self, state, time):
                c, s = jnp.cos(state[2]), jnp.sin(state[2])
                return jnp.array([[c, 0.0], [s, 0.0], [0.0, 1.0]])

            def disturbance_jacobian(self, state, time):
                return jnp.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])

        self.hj, self.jnp = hj, jnp
        lo, hi = grid_bounds(shape[2])
        self.grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
            hj.sets.Box(np.array(lo), np.array(hi)), tuple(shape), periodic_dims=2)
        self.dynamics = Unicycle()
        self.accuracy = accuracy

    def solve(self, margin: np.ndarray, init: np.ndarray | None = None, tol=1e-3, band=0.2, chunk=0.5,
              max_tau=30.0):
        """Returns (values, tau, converged, seconds, compile_seconds)."""
        hj, jnp = self.hj, self.jnp
        g = jnp.asarray(margin, dtype=jnp.float32)
        settings = hj.SolverSettings.with_accuracy(self.accuracy, value_postprocessor=lambda t, v: jnp.minimum(v, g))
        v = g if init is None else jnp.minimum(jnp.asarray(init, dtype=jnp.float32), g)
        t0 = time.perf_counter()
        hj.step(settings, self.dynamics, self.grid, 0.0, v, -chunk, progress_bar=False).block_until_ready()
        compile_s = time.perf_counter() - t0
        start = time.perf_counter()
        t, converged = 0.0, False
        while -t < max_tau:
            nv = hj.step(settings, self.dynamics, self.grid, t, v, t - chunk, progress_bar=False)
            t -= chunk
            near = jnp.minimum(jnp.abs(v), jnp.abs(nv)) < band
            flip = bool(jnp.any((v <= 0) != (nv <= 0)))
            change = float(jnp.max(jnp.where(near, jnp.abs(nv - v), 0.0)))
            v = nv
            if not flip and change < tol:
                converged = True
                break
        v.block_until_ready()
        return np.asarray(v), -t, converged, time.perf_counter() - start - 0.0, compile_s
