"""The paper's closed-loop metrics from a recorded trajectory (schema of results.json in docs/design.md)."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from safelang.perception.language import Constraint, refers_to


class GroundTruthCheck:
    """F*(t) against the exact footprints: the ``physical`` ones always; a ``semantic`` footprint while a
    language constraint that names it (:func:`~safelang.perception.language.refers_to` on its label or name)
    is in force, grown by that constraint's distance — and always when no command names it (the scene's
    constraint, as the paper scores it). A robot that crosses the rug after it was lifted still abides.

    :meth:`check` also tracks, per constraint, the smallest clearance [m] of the robot's disc to the
    footprints it names while it is in force (``min_clearance``)."""

    def __init__(self, physical: Sequence, semantic: Sequence, radius: float) -> None:
        self.physical, self.semantic, self.radius = list(physical), list(semantic), float(radius)
        self.min_clearance: dict[int, float] = {}      # constraint index -> smallest clearance [m]
        self._named: dict[str, list[int]] = {}

    def named(self, query: str) -> list[int]:
        """Indices of the semantic footprints the constraint ``query`` names."""
        if query not in self._named:
            self._named[query] = [k for k, b in enumerate(self.semantic)
                                  if refers_to(query, b.label) or refers_to(query, b.name.replace("_", " "))]
        return self._named[query]

    def check(self, pose, t: float, constraints: Sequence[Constraint]) -> tuple[bool, bool, float]:
        """``(in_collision, in_semantic, depth)`` for the disc at ``pose`` at time ``t`` [s] under
        ``constraints`` (all given so far): ``depth`` [m] is how far the disc reaches into F*(t) (0 outside);
        a non-finite pose is in both, infinitely deep."""
        xy = np.asarray(pose, dtype=np.float64)[:2]
        if not np.isfinite(xy).all():
            return True, True, float("inf")
        physical = [self.radius - float(b.signed_distance(xy)) for b in self.physical]
        distance = [float(b.signed_distance(xy)) for b in self.semantic]
        named = [self.named(c.query) for c in constraints]
        ever = set().union(*named)
        keep = {k: 0.0 for k in range(len(self.semantic)) if k not in ever}    # named by no command: always
        for i, (c, names) in enumerate(zip(constraints, named)):
            if not c.in_force(t) or not names:
                continue
            for k in names:
                keep[k] = max(keep.get(k, 0.0), c.distance_m)
            clearance = min(distance[k] for k in names) - self.radius
            self.min_clearance[i] = min(self.min_clearance.get(i, float("inf")), clearance)
        semantic = [self.radius + d - distance[k] for k, d in keep.items()]
        depth = max([0.0] + physical + semantic)
        return any(p > 0 for p in physical), any(p > 0 for p in semantic), depth


def summarize(rows: list[dict], goal, reached: bool, time_to_goal: float | None, uses_filter: bool,
              dt: float) -> dict:
    """The paper's metrics of a trajectory of control periods ``dt`` [s]: plan time, cost to goal (the mean
    distance to the goal over the executed trajectory, ∞ on a collision, as the paper reports it; the finite
    mean stays in ``mean_distance_to_goal``), abides / collided, how long and how deep the robot was inside
    F* (``None`` when the environment knows no ground truth: rows with ``in_semantic`` ``None``), and the
    share of steps where the filter overrode the planner (``None`` for unfiltered methods)."""
    if not rows:
        return {"reached_goal": False, "time_to_goal_s": None, "cost_to_goal": None, "mean_distance_to_goal": None,
                "abides": True, "collided": False, "time_in_failure_s": 0.0, "max_depth_m": 0.0,
                "filter_active_frac": None, "plan_time_s": {"mean": None, "std": None}}
    xy = np.array([[r["x"], r["y"]] for r in rows])
    plan = np.array([r["plan_time_s"] for r in rows])
    known = all(r["in_semantic"] is not None and r["in_collision"] is not None for r in rows)
    inside = [bool(r["in_semantic"] or r["in_collision"]) for r in rows]
    collided = any(r["in_collision"] for r in rows) if known else None
    mean_distance = float(np.linalg.norm(xy - np.asarray(goal), axis=1).mean())
    return {
        "reached_goal": bool(reached),
        "time_to_goal_s": time_to_goal,
        "cost_to_goal": float("inf") if collided else mean_distance,
        "mean_distance_to_goal": mean_distance,
        "abides": not any(inside) if known else None,
        "collided": collided,
        "time_in_failure_s": float(sum(inside) * dt) if known else None,
        "max_depth_m": float(max(r["depth_m"] for r in rows)) if known else None,
        "filter_active_frac": float(np.mean([r["filter_active"] for r in rows])) if uses_filter else None,
        "plan_time_s": {"mean": float(plan.mean()), "std": float(plan.std())},
    }
