"""The paper's closed-loop metrics from a recorded trajectory (schema of results.json in docs/design.md)."""
from __future__ import annotations

import numpy as np


def summarize(rows: list[dict], goal, reached: bool, time_to_goal: float | None, uses_filter: bool) -> dict:
    """Plan time, cost to goal (mean distance to the goal over the executed trajectory), abides / collided
    (``None`` when the environment knows no ground truth: rows with ``in_semantic`` ``None``), and the share
    of steps where the filter overrode the planner (``None`` for unfiltered methods)."""
    if not rows:
        return {"reached_goal": False, "time_to_goal_s": None, "cost_to_goal": None, "abides": True,
                "collided": False, "filter_active_frac": None, "plan_time_s": {"mean": None, "std": None}}
    xy = np.array([[r["x"], r["y"]] for r in rows])
    plan = np.array([r["plan_time_s"] for r in rows])
    known = all(r["in_semantic"] is not None and r["in_collision"] is not None for r in rows)
    return {
        "reached_goal": bool(reached),
        "time_to_goal_s": time_to_goal,
        "cost_to_goal": float(np.linalg.norm(xy - np.asarray(goal), axis=1).mean()),
        "abides": not any(r["in_semantic"] or r["in_collision"] for r in rows) if known else None,
        "collided": any(r["in_collision"] for r in rows) if known else None,
        "filter_active_frac": float(np.mean([r["filter_active"] for r in rows])) if uses_filter else None,
        "plan_time_s": {"mean": float(plan.mean()), "std": float(plan.std())},
    }
