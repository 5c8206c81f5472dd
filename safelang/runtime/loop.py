"""One episode (docs/design.md, "The loop"): sense → constraint predictor (worker) → value update (worker)
→ MPPI → safety filter → act, with every output written as it happens. It runs against any
:class:`~safelang.env.Env`: the simulator (closed loop) or a recorded sequence (open loop: the actions are
logged, the poses come from the recording)."""
from __future__ import annotations

import contextlib
import dataclasses
import logging
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch

from safelang import planning as plan
from safelang.maps import area_ratio, iou, rasterize
from safelang.metrics import GroundTruthCheck, summarize
from safelang.nominal import filter_changes
from safelang.perception.predictor import grow
from safelang.runtime.workers import Worker
from safelang.telemetry import RunWriter, detections_image, map_image, plot_run
from solvers.costs import PlanContext

log = logging.getLogger(__name__)

PROGRESS_M = 0.1
"""[m] The path length to the goal must shrink by this much to count as progress (:meth:`Episode._watch_progress`)."""

HOLD_LEAVE_M = 1.0
"""[m] A robot holding where it waits goes back to planning beyond this distance from the spot."""

TIMED = ("render", "perception", "value_updates", "planner", "filter", "physics")
"""The phases of the loop's wall time in results.json ``timing_s`` (``other``: the rest: logging, metrics)."""


@dataclasses.dataclass(frozen=True)
class Plan:
    """What the nominal planner plans with (:meth:`Episode._plan`): its ``context``, the ``reach`` context the
    goal's reachability is judged in, where it waits (``waiting_at`` [m], ``None``: it heads for the goal), and
    the physical map ``(W, H)`` and the ``goal`` [m] it was made for."""

    context: PlanContext
    reach: PlanContext
    waiting_at: tuple[float, float] | None
    physical: np.ndarray
    goal: tuple[float, float]


def _progress(total: int, enabled: bool):
    if not enabled:
        return contextlib.nullcontext(None)
    try:
        from tqdm import tqdm
    except ImportError:
        return contextlib.nullcontext(None)
    return tqdm(total=total, unit="step", leave=False)


def deadline_report(rows: list[dict], period: float) -> dict | None:
    """How the loop's per-step compute (sense to action, ``step_compute_s``) met the control period: its
    median, 99th percentile and maximum [ms] and the steps that overran (``missed``)."""
    if not rows:
        return None
    ms = np.array([r["step_compute_s"] for r in rows]) * 1e3
    return {"period_ms": period * 1e3, "missed": int((ms > period * 1e3).sum()), "steps": len(rows),
            "p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max())}


class Episode:
    """Runs one episode of ``cfg`` (a nested mapping; see ``configs/``) with its ``parts``
    (:class:`safelang.experiments.Parts`, which :func:`safelang.experiments.assemble` builds from ``cfg``) and
    writes into ``out_dir``."""

    def __init__(self, cfg, out_dir: str | Path, parts) -> None:
        self._created = time.perf_counter()
        self.cfg, self.out = cfg, Path(out_dir)
        self.setup_s: float | None = None        # building the episode and its first value [s]
        self.timing = dict.fromkeys(TIMED, 0.0)  # loop wall time per phase [s]
        self.wall_s: float | None = None         # the episode loop alone [s]
        self.env, self.method, self.predictor, self.planner = parts.env, parts.method, parts.predictor, parts.planner
        self.backend, self.filter = parts.backend, parts.filter
        self.detector_worker, self.brt_worker = parts.detector_worker, parts.brt_worker
        self.spec = self.env.spec
        self.truth = self.env.ground_truth()
        self.radius = parts.radius
        self.plan_radius = parts.plan_radius        # the planner's obstacle inflation (planner=paper: 0)
        self._heading_plan = parts.heading_plan
        footprints = self.env.footprints()
        self.truth_check = None if footprints is None else GroundTruthCheck(*footprints, self.radius)
        self.failure = self.predictor.failure.copy()                       # the latest *completed* F̂
        self.detail = self.predictor.detail.copy()                         # ... on the predictor's sub-cells
        # the nominal planner avoids the inferred failure set or the mapped obstacles only (method.planner_map);
        # planner_map=slam gives safe_lang a language-blind planner, so the filter alone adds the constraints.
        # A filtered planner that plans in the filter's own failure set also knows the published value: it
        # plans around the cells the value rules out in most headings and prices rollouts that dip below the
        # filter's level (the ``value`` cost term), so it does not aim for gaps the filter will not let it through
        # a planner from outside (filter-only mode) has no goal and plans with nothing of ours
        self.has_goal = getattr(self.planner, "needs_goal", True)
        self._value_aware = bool(cfg["planner"].get("avoid_value_unsafe", True)) and self.method.filtered and (
            self.method.planner_map == "inferred" or not self.method.language) and self.has_goal
        self._safe_headings: np.ndarray | None = None       # (W, H) share of certified headings, published value
        self._heading = None                                # the planner's (x, y, θ) cost-to-go of that value
        self._spread = None                                 # that value at its worst over (B)'s spread (plan.spread_values)
        self._physical = self.predictor.physical_source.occupied
        self._goal = tuple(self.env.goal) if self.has_goal else None
        self._stall: dict | None = None         # the stall in force (:meth:`_watch_progress`)
        self._shrunk = 0                        # how often F̂ lost cells (a lifted or narrowed constraint)
        self.waiting_at: tuple[float, float] | None = None     # where the planner waits while no path reaches the goal
        self.realtime = parts.realtime
        # plans computed beside the loop under the realtime clock (:meth:`_replan`): the next request, the reason
        # of the one in flight
        self._planning = Worker("planning", "realtime") if self.realtime and self.has_goal else None
        self._replan_next: tuple | None = None
        self._replan_for: tuple[str, bool] = ("map", False)
        self.plan_context = self.reach_context = None
        if self.has_goal:
            self._adopt(self._plan(self._physical))
        self.goal_reachable, self.reachability = True, []     # the latest verdict and its changes
        self.stall_s = cfg["planner"].get("stall_s") if self.has_goal else None   # [s] no progress: a stall
        self._progress: dict | None = None                     # the best path length to the target so far, when, where
        self._hold = torch.tensor(parts.hold, dtype=torch.float32)    # the nominal action while waiting
        self._holding: tuple[float, float] | None = None       # the waiting place the robot holds at
        if self.filter is not None:
            log.info("filter: %s mode, level %.3f m (sound minimum %.3f m at dt=%g s; contact threshold %.3f m)",
                     self.filter.mode, self.filter.level, self.filter.minimum_level, cfg["sim"]["dt"],
                     self.filter.threshold)
            imp = self.filter.imperfections
            if not imp.ideal:
                log.info("filter: the base's imperfections are in the level and the tests: commands act %.2f s after "
                         "they are issued, %s, the pose is off by up to %.3f m / %.3f rad, moving up to %.3f m / "
                         "%.3f rad between ticks%s",
                         imp.delay_s, "at once" if imp.accel_limits is None else
                         "ramping at %g m/s², %g rad/s²" % imp.accel_limits, imp.pose_error_m, imp.heading_error_rad,
                         imp.pose_step, imp.heading_step,
                         "" if not self.filter.check.ramped else
                         "; the level grows with the speed: %.3f m at %g m/s (brake tail up to %d periods)"
                         % (self.filter.check.fastest_level, self.filter.dynamics.v_max, self.filter.check.tail_periods))
        # the predictor needs images when it detects language constraints or maps obstacles from depth
        self.perceives = parts.perceives
        self._device = parts.device
        self.commands = sorted(((float(c["t"]), c["text"]) for c in cfg.get("commands") or []), key=lambda c: c[0])
        self.brt_pending = False
        self.log = {"brt_update_s": [], "detector_s": [], "errors": [], "value_updates": []}
        # the watchdog: F̂ versions with the time each was completed; which version the value in force solves
        self._failure_times = [0.0]
        self._value_version = 0
        self._brt_version = 0                   # the version the update in flight computes
        self.max_staleness = 0.0
        self._typed: list[str] = []             # commands typed on stdin (realtime mode)
        self.command_stream = sys.stdin         # where realtime mode reads commands, a line each

    def _listen_stdin(self) -> None:
        """Realtime mode: every line on :attr:`command_stream` (stdin: typed or piped) is a language command,
        given when it arrives."""
        import threading

        def read():
            try:
                for line in self.command_stream:
                    if line.strip():
                        self._typed.append(line.strip())
            except (OSError, ValueError):       # closed, or not readable (e.g. under a test runner)
                log.info("stdin is not readable: no typed commands")

        if self.command_stream is not None:
            threading.Thread(target=read, daemon=True, name="stdin-commands").start()

    def _plan(self, physical: np.ndarray) -> Plan:
        """The planner's context for the physical map ``physical`` ``(W, H)`` and the episode's F̂, value and
        goal now, with the reach context ``goal_reachable`` judges: F̂ and the cells the published value rules
        out in every heading (no pose there is one the filter certifies, so no safe path runs through them).
        With value-blocked cells (most headings) the planner gets F̂ ∪ blocked — unless that leaves it no path
        from the robot's position, where it falls back to the reach context. Reads the episode, changes
        nothing (:meth:`_adopt` puts it in force), so it can run beside the loop (:meth:`_replan`)."""
        goal = tuple(self.env.goal)
        occupied = self.failure if self.method.planner_map == "inferred" else physical
        r = self.plan_radius
        shares = self._safe_headings
        closed = None if shares is None else shares == 0
        reach = plan.plan_context(goal, occupied, self.spec, r, blocked=closed)
        context = reach
        pose = self.env.measured_pose
        if shares is not None and (shares < plan.BLOCKED_BELOW).any():
            strict = plan.plan_context(goal, occupied, self.spec, r, blocked=shares < plan.BLOCKED_BELOW)
            detour = plan.path_length(strict, pose, r) - plan.path_length(reach, pose, r)
            context = strict if detour <= plan.MAX_DETOUR else reach
        waiting_at = None
        heading = self._certified_route(goal)
        if not self._reaches_goal(pose, reach):
            # no safe path to the goal: wait at the reachable place nearest to it (never wander back) — after a
            # stall, at the stall's place (_watch_progress)
            waiting_at = self._stall["at"] if self._stalled(goal) else \
                plan.nearest_reachable(reach, occupied, self.spec, r, pose, closed)
            heading = None                  # solved for the goal, not the waiting place
            if waiting_at is not None:
                context = plan.plan_context(waiting_at, occupied, self.spec, r, blocked=closed)
        if self._value_aware:               # the planner's ``value`` term reads the value in force
            context = dataclasses.replace(context, value=plan.planner_value(self.backend, self._spread),
                                          value_level=self.filter.level, heading_cost=heading)
        return Plan(context, reach, waiting_at, physical, goal)

    def _adopt(self, p: Plan) -> None:
        """Put the plan ``p`` (:meth:`_plan`) in force."""
        self._physical, self._goal = p.physical, p.goal
        self.plan_context, self.reach_context, self.waiting_at = p.context, p.reach, p.waiting_at

    def _replan(self, t: float, physical: np.ndarray | None = None, reason: str = "map", force: bool = False) -> None:
        """Plan again for ``physical`` (default: the map in force) and judge the goal's reachability
        (:meth:`_check_reachable` with ``reason`` and ``force``). Under the realtime clock the plan is computed
        on a thread beside the loop (the path lengths cost tens of milliseconds a control period cannot spare)
        and put in force when done, requests meanwhile keeping only the latest; otherwise at once."""
        if not self.has_goal:
            return
        physical = self._physical if physical is None else physical
        if self._planning is None:
            self._adopt(self._plan(physical))
            self._check_reachable(t, reason, force)
        elif not self._planning.submit(t, self._plan, physical):
            stalled = self._replan_next is not None and self._replan_next[2]
            self._replan_next = (physical, "stalled" if force or stalled else reason, force or stalled)
        else:
            self._replan_for = (reason, force)

    def _poll_planning(self, t: float) -> None:
        """Put a plan computed beside the loop in force (:meth:`_replan`); a failed one keeps the plan in force."""
        done = None if self._planning is None else self._planning.poll(t)
        if done is None:
            return
        if done.error is not None:
            log.error("planning failed at t=%.1f (%s); keeping the previous plan", t, done.error)
            self.log["errors"].append(f"plan t={t:.1f}: {type(done.error).__name__}: {done.error}")
        else:
            self._adopt(done.value)
            self._check_reachable(t, *self._replan_for)
        if self._replan_next is not None:
            physical, reason, force = self._replan_next
            self._replan_next = None
            self._replan(t, physical, reason, force)

    def _certified_route(self, goal: tuple | None = None):
        """The (x, y, θ) cost-to-go of the value in force when it was solved for ``goal`` (default: the goal in
        force), else ``None``."""
        h = self._heading
        return h if h is not None and h.goal == (self._goal if goal is None else goal) else None

    def _route_key(self, goal: tuple | None = None) -> tuple:
        """What a stall is judged against: the goal (default: the goal in force) and how often F̂ has shrunk
        (only a smaller F̂ can open a way a stall found closed; one that grows keeps it closed)."""
        return self._shrunk, self._goal if goal is None else goal

    def _stalled(self, goal: tuple | None = None) -> bool:
        return self._stall is not None and self._stall["key"] == self._route_key(goal)

    def _reaches_goal(self, pose, reach=None) -> bool:
        """Whether a safe path to the goal leaves from ``pose`` in the planner's maps (``reach``, default the
        reach context in force; :func:`plan.goal_reachable`) and the robot has not stalled on the way to it in
        the same failure set (:meth:`_watch_progress`)."""
        reach = self.reach_context if reach is None else reach
        return plan.goal_reachable(reach, pose, self.plan_radius) and not self._stalled(reach.goal)

    def _watch_progress(self, t: float) -> None:
        """The stall check, once a perception period. The robot has stalled when its path length to where it
        is heading (the planner's context: the goal, or where it waits) has not shrunk by :data:`PROGRESS_M`
        for ``planner.stall_s`` [s] (the best so far re-measured in each new F̂) and — heading for the goal —
        no certified (x, y, θ) path to the goal leaves from where it is: the tube closes the last stretch for
        every heading it can turn into. Then the goal is unreachable until F̂ shrinks or the goal moves, and the
        robot waits at the place with room to hold nearest its target along the path (:func:`plan.loiter_place`;
        where it is when there is none), never driving back. For the goal, neither sign alone is a verdict:
        the lattice is conservative at its heading resolution (it closes passages the filter lets the robot
        through), and a robot that aligns before a gap makes no progress for a while. Heading for a waiting
        place, no progress is the verdict (the goal is out of reach already)."""
        if self.stall_s is None or self._holding is not None:
            return
        pose, context = self.env.measured_pose, self.plan_context
        if not np.isfinite(pose).all():         # no pose (a robot's fault): nothing to judge progress by
            return
        r, best, here = self.plan_radius, self._progress, tuple(map(float, pose[:2]))
        if best is None or best["target"] != context.goal or \
                plan.path_length(context, pose, r) < plan.path_length(context, best["at"], r) - PROGRESS_M:
            self._progress = {"target": context.goal, "t": t, "at": here}     # the best, in today's F̂
            return
        if t - best["t"] < self.stall_s or not plan.free_at(context, here):   # never hold inside F̂: plan out of it
            return
        if self.waiting_at is None:
            route = self._certified_route()
            if route is None or route.leaves(pose[:2], r):
                return
        shares = self._safe_headings
        place = None if shares is None else plan.loiter_place(context, shares)
        if place is None or place == self.waiting_at:         # none, or it stalled on the way there: hold here
            place = here
        self._stall = {"key": self._route_key(), "at": place, "t": t}
        self._progress = None
        log.warning("t=%.1f s: no progress to %s for %.1f s", t, "the goal" if self.waiting_at is None else
                    "where it waits", t - best["t"])
        self._replan(t, reason="stalled", force=True)

    def _holds(self, tolerance: float) -> bool:
        """Whether the robot holds (:func:`safelang.experiments.hold_action`) instead of planning: from its arrival within
        ``tolerance`` [m] of where it waits while it stays within :data:`HOLD_LEAVE_M` of it (a held circle or a
        disturbance moves it off the spot; the planner brings it back from further) and in a free cell of the
        planner's map (never inside F̂: a constraint said late finds the robot there, and the planner's
        collision cost is what takes an unfiltered one out)."""
        if self.waiting_at is None:
            self._holding = None
            return False
        pose = self.env.measured_pose
        gap = float(np.hypot(*(pose[:2] - np.asarray(self.waiting_at))))
        if not np.isfinite(gap) or not plan.free_at(self.plan_context, pose):    # inside F̂ (a late constraint):
            self._holding = None                                                # the planner takes it out
        elif self._holding != self.waiting_at:
            self._holding = self.waiting_at if gap <= tolerance else None
        elif gap > HOLD_LEAVE_M:
            self._holding = None
        return self._holding is not None

    def _value_published(self, heading_cost=None, spread=None) -> bool:
        """Keep what a value-aware planner plans with from the value just published: the share of headings it
        certifies per cell (``V > filter.level``), the cost-to-go over (x, y, θ) through the states it certifies
        (``heading_cost``, solved with it) and the value at its worst over test (B)'s spread (``spread``:
        :func:`plan.spread_values`, solved with it). Returns whether the plan needs to be made again."""
        if not self._value_aware or self.backend.values is None:
            return False
        self._safe_headings = plan.safe_headings(self.backend.values, self.filter.level)
        self._heading, self._spread = heading_cost, spread
        return True

    def _solve(self, margin: torch.Tensor, goal) -> tuple:
        """The worker's job: the value of ``margin`` and, for a value-aware planner, what it plans with — its
        (x, y, θ) cost-to-go to ``goal`` and its worst over test (B)'s spread — all off the loop's thread under
        the realtime clock."""
        update = self.backend.compute(margin)
        return (update, *self._plans(update.values, goal)) if self._value_aware else (update, None, None)

    def _plans(self, values: torch.Tensor, goal) -> tuple:
        """What a value-aware planner plans with from published ``values``: the (x, y, θ) cost-to-go to ``goal``
        through the states they certify and their worst over test (B)'s spread (:func:`plan.spread_values`)."""
        grid = self.backend.grid
        return (self._heading_plan(values, grid, self.filter.level, goal),
                plan.spread_values(self.filter.check, grid, values))

    def _timing_split(self) -> dict[str, float] | None:
        """The loop's wall time by phase [s], ``other`` the remainder (``None`` before the loop ran)."""
        if self.wall_s is None:
            return None
        return {**self.timing, "other": max(0.0, self.wall_s - sum(self.timing.values()))}

    @contextlib.contextmanager
    def _timed(self, phase: str):
        """Add the wall time of the block to :attr:`timing` [s] (results.json ``timing_s``)."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.timing[phase] += time.perf_counter() - start

    def _check_reachable(self, t: float, reason: str = "map", force: bool = False) -> None:
        """Log (and keep for results.json) when the planner's map stops or starts to hold a path to the goal
        (``reason``: ``map``, the maps' verdict; ``stalled``, :meth:`_watch_progress`'s, logged even when the
        verdict stays — the robot then waits somewhere else)."""
        if not self.has_goal:
            return
        now = self._reaches_goal(self.env.measured_pose)
        if now != self.goal_reachable or force:
            wait = None if now or self.waiting_at is None else [round(v, 2) for v in self.waiting_at]
            self.reachability.append({"t": t, "goal_reachable": now, "waiting_at": wait, "reason": reason})
            why = "the robot stalled; waiting at {} (room to hold, nearest its target)" if reason == "stalled" \
                else "no safe path to the goal in the current failure set; waiting at {} (the reachable place " \
                "nearest the goal)"
            (log.info if now else log.warning)("t=%.1f s: %s", t, "a path to the goal exists again" if now else
                                               why.format(wait))
        self.goal_reachable = now

    # --- the slow parts --------------------------------------------------------------------------------
    def _margin(self) -> torch.Tensor:
        """The margin of the latest completed F̂ (not the predictor's newest, which its worker may be updating)."""
        return self.predictor.margin(self.backend.grid, self.radius, self.detail)

    def initial_value(self) -> None:
        """The offline BRT of the initial failure set (the paper's S^{†,0}), before t = 0."""
        if self.backend is not None:
            report = self.backend.update(self._margin())
            self.log["brt_update_s"].append(report.seconds)
            if self._value_aware and report.ok and self._value_published(*self._plans(self.backend.values, self.env.goal)):
                self._adopt(self._plan(self._physical))         # before the clock starts: at once

    def _request_brt(self, t: float) -> None:
        """Ask for the value of the latest F̂; meanwhile the queries respect it (``backend.expect``)."""
        if self.backend is None:
            return
        margin = self._margin()
        self.backend.expect(margin)
        if self.brt_worker.busy:
            self.brt_pending = True
            return
        self.brt_pending = False
        self._brt_version = len(self._failure_times) - 1
        with self._timed("value_updates"):
            self.brt_worker.submit(t, self._solve, margin, self._goal)

    def staleness(self, t: float) -> float:
        """How long the value in force has been older than the failure set [s] (0 when it is current or
        when no filter uses it)."""
        if self.filter is None or self._value_version == len(self._failure_times) - 1:
            return 0.0
        return t - self._failure_times[self._value_version + 1]

    def _poll_workers(self, t: float, step: int, writer: RunWriter) -> None:
        self._poll_planning(t)
        done = self.detector_worker.poll(t)
        if done is not None:
            if done.error is not None:
                log.error("detector update failed at t=%.1f: %s", t, done.error)
                self.log["errors"].append(f"detector t={t:.1f}: {done.error}")
            else:
                update = done.value
                if update.detector_s is not None:
                    self.log["detector_s"].append(update.detector_s)
                    writer.scalar("update/detector_s", update.detector_s, step)
                if update.detections is not None and len(update.detections):
                    writer.image("camera/detections", detections_image(self._perceived.rgb, update.detections), step)
                if update.changed is not None:
                    changed = int((update.failure != self.failure).sum())
                    if (self.detail & ~update.detail).any():        # F̂ shrank: the value's cells are stale
                        self._safe_headings = None
                    self.failure, self.detail = update.failure.copy(), update.detail.copy()
                    self._failure_times.append(t)
                    writer.scalar("update/changed_cells", changed, step)
                    writer.image("map/failure_set", map_image(self.spec, [(self.failure, (60, 60, 220))]), step)
                    self._replan(t, update.physical)
                    if self.method.filtered:
                        self._request_brt(t)
        done = self.brt_worker.poll(t)
        if done is not None:
            record = {"requested_t": done.t, "published_t": None, "compute_s": done.seconds, "strategy": None,
                      "error": None}
            self.log["value_updates"].append(record)
            try:
                if done.error is not None:
                    raise done.error
                update, heading_cost, spread = done.value
                with self._timed("value_updates"):
                    self.backend.publish(update)
                with self._timed("planner"):
                    if self._value_published(heading_cost, spread):
                        self._replan(t)
                    else:
                        self._check_reachable(t)
                self._value_version = self._brt_version
                record.update(published_t=t, strategy=update.strategy)
                self.log["brt_update_s"].append(done.seconds)
                writer.scalar("update/brt_s", done.seconds, step)
                writer.scalar("update/brt_iterations", update.iterations, step)
                writer.image("map/brt_slice", self._brt_image(), step)
            except Exception as e:          # keep the last valid value function, keep going
                log.error("value update failed at t=%.1f (%s); keeping the previous value function", t, e)
                self.log["errors"].append(f"brt t={t:.1f}: {type(e).__name__}: {e}")
                record["error"] = f"{type(e).__name__}: {e}"
            if self.brt_pending:
                self._request_brt(t)

    def _perceive(self, t: float) -> None:
        if self.detector_worker.busy:
            return
        with self._timed("render"):
            obs = self.env.render()
        self._perceived = obs
        with self._timed("perception"):
            self.detector_worker.submit(t, self.predictor.observe, obs, segmentation=obs.segmentation,
                                        objects=self.env.objects)

    def _brt_slice(self, theta: float) -> np.ndarray | None:
        s = None if self.backend is None else self.backend.unsafe_slice(theta)
        return None if s is None else s.cpu().numpy()

    def _brt_image(self):
        layers = [(self._brt_slice(float(self.env.pose[2])), (240, 160, 90))]
        return map_image(self.spec, layers + [(self.predictor.physical_source.occupied, (80, 80, 80))])

    # --- the loop ----------------------------------------------------------------------------------------
    def run(self, progress: bool = False) -> dict:
        cfg, env = self.cfg, self.env
        writer = RunWriter(self.out, tensorboard=cfg["output"]["tensorboard"])
        rows, reached, t_goal, status = [], False, None, "complete"
        results = {}
        sim = cfg["sim"]
        max_steps = int(round(sim["max_time"] / sim["dt"]))
        perceive_every = max(1, int(round(cfg["perception"]["period"] / sim["dt"])))
        pending = deque(self.commands)           # configured commands not yet given
        threads = torch.get_num_threads()
        if self.realtime:                        # one core for the loop, one for the update beside it: two
            torch.set_num_threads(1)             # OpenMP teams on two cores stall each other (workers.py)
        try:
            self.initial_value()                  # before the clock starts (a robot's is the wall clock)
            obs = env.reset(cfg["seed"])
            self._check_reachable(env.t)
            if sim["disturbance"] == "adversarial" and self.backend is not None:     # the value's worst case (sim)
                env.disturbance = lambda pose: self.backend.worst_disturbance(
                    torch.tensor(pose, dtype=torch.float32)).numpy()
            if self.realtime:
                self._listen_stdin()
            wall_start = time.perf_counter()
            self.setup_s = wall_start - self._created
            self.timing = dict.fromkeys(TIMED, 0.0)
            with _progress(max_steps, progress) as bar:
                for step in range(max_steps):
                    if env.done:                  # a replay ran out of data
                        break
                    t = env.t
                    if t >= sim["max_time"] - 1e-9:     # a live robot skips the ticks the loop overran
                        break
                    if self.realtime and not env.live:  # hold the control period in wall-clock time
                        time.sleep(max(0.0, wall_start + t - time.perf_counter()))
                    step_start = time.perf_counter()    # the step's compute, not the wait for its tick
                    arrived = [self._typed.pop(0) for _ in range(len(self._typed))] + env.take_commands()
                    for text in arrived:
                        self.commands.append((t, text))            # logged in results.json
                        self.predictor.command(text, t)
                    if self.has_goal and tuple(env.goal) != self._goal:   # a new goal (a robot's goal topic)
                        log.info("t=%.1f s: new goal (%.2f, %.2f)", t, *env.goal)
                        self._goal = tuple(env.goal)        # in force now; the plan for it follows (_replan)
                        self._replan(t)
                    while pending and pending[0][0] <= t + 1e-9:
                        self.predictor.command(pending.popleft()[1], t)
                    self._poll_workers(t, step, writer)
                    if step % perceive_every == 0:
                        if self.perceives:
                            self._perceive(t)
                        self._watch_progress(t)
                    state = torch.tensor(env.measured_pose, dtype=torch.float32)   # what the robot knows
                    start = time.perf_counter()
                    with self._timed("planner"):
                        a_nom = self.planner.command(state, self.plan_context).cpu()
                    if self._holds(sim["goal_tolerance"]):
                        a_nom = self._hold      # arrived where it waits: hold there (MPPI's average drifts off)
                    filter_start = time.perf_counter()
                    if self.filter is not None:
                        with self._timed("filter"):
                            decision = self.filter(state, a_nom)
                        action, active, value = decision.action, bool(decision.active), float(decision.value)
                    else:
                        action, active = a_nom, False
                        value = float(self.backend.value(state)) if self.backend is not None else float("nan")
                    end = time.perf_counter()
                    row = {"t": t, "x": float(env.pose[0]), "y": float(env.pose[1]), "theta": float(env.pose[2]),
                           "v_nom": float(a_nom[0]), "w_nom": float(a_nom[1]), "v": float(action[0]),
                           "w": float(action[1]), "V": value, "filter_active": active,
                           "plan_time_s": end - start, "filter_time_s": end - filter_start,
                           "speed": float(action[0]), "value_staleness_s": self.staleness(t), "fault": env.fault}
                    row["in_collision"], row["in_semantic"], row["depth_m"] = (None, None, None) \
                        if self.truth_check is None else \
                        self.truth_check.check(env.pose, t, self.predictor.language.constraints)
                    self.max_staleness = max(self.max_staleness, row["value_staleness_s"])
                    row["step_compute_s"] = time.perf_counter() - step_start      # against the control period
                    row["deadline_missed"] = row["step_compute_s"] > env.dt
                    rows.append(row)
                    writer.step(step, row)
                    env.report(row, self.failure, lambda: self._brt_slice(float(env.pose[2])))
                    with self._timed("physics"):
                        obs = env.step(action.numpy())
                    if bar is not None:
                        bar.update(1)
                    if self.has_goal and not reached and \
                            np.linalg.norm(env.pose[:2] - np.asarray(env.goal)) <= sim["goal_tolerance"]:
                        reached, t_goal = True, env.t
                        if env.closed_loop:
                            break
                    if obs.in_collision and sim["stop_on_collision"] and env.closed_loop:
                        rows[-1]["in_collision"] = True
                        break
        except KeyboardInterrupt:
            status = "interrupted"
            raise
        except Exception as e:
            status = f"failed: {type(e).__name__}: {e}"
            raise
        finally:
            torch.set_num_threads(threads)
            if self.setup_s is not None:
                self.wall_s = time.perf_counter() - wall_start
                for phase, seconds in self._timing_split().items():
                    writer.scalar(f"timing/{phase}_s", seconds, len(rows))
            results = self._results(rows, reached, t_goal, status)
            writer.results(results)
            writer.close()
            self._plot(rows, results)
            self.detector_worker.close()
            self.brt_worker.close()
            if self._planning is not None:
                self._planning.close()
            env.close()
        return results

    def semantic_truth(self, t: float) -> np.ndarray | None:
        """``(W, H)`` bool: F*'s semantic part in force at ``t`` [s] (the objects the in-force constraints name,
        each grown by its distance), rasterised conservatively; ``None`` without ground truth."""
        if self.truth_check is None or self.truth is None:
            return None
        held = self.truth_check.in_force(t, self.predictor.language.constraints)
        cells = np.zeros(self.truth.spec.shape, dtype=bool)
        for k, distance in held.items():
            cells |= grow(rasterize([self.truth_check.semantic[k]], self.truth.spec), distance, self.truth.spec)
        return cells

    def _results(self, rows, reached, t_goal, status) -> dict:
        semantic = self.failure & ~self.predictor.physical_source.occupied
        truth = self.semantic_truth(rows[-1]["t"] if rows else 0.0) if self.method.language else None
        lang = self.method.language
        out = {"method": self.method.name, "scene": self.env.name, "seed": int(self.cfg["seed"]),
               "env": self.cfg["env"]["name"], "device": str(self._device),
               "actions_applied": bool(self.env.closed_loop),
               "commands": [{"t": t, "text": text if isinstance(text, str) else repr(text)} for t, text in self.commands],
               "command_messages": list(self.predictor.language.messages), "status": status,
               "complete": status == "complete", "steps": len(rows), "setup_s": self.setup_s, "wall_s": self.wall_s,
               "real_time_factor": None if not self.wall_s or not rows else (rows[-1]["t"] + self.env.dt) / self.wall_s}
        out.update(summarize(rows, self._goal, reached, t_goal, self.method.filtered, self.env.dt))
        out.update({"brt_update_s": self.log["brt_update_s"], "detector_s": self.log["detector_s"],
                    "value_updates": self.log["value_updates"],
                    "value_staleness_s": {"max": self.max_staleness, "final": self.staleness(rows[-1]["t"]) if rows else 0.0},
                    "filter_level": None if self.filter is None else
                    {"level_m": self.filter.level, "minimum_m": self.filter.minimum_level,
                     "at_top_speed_m": max(self.filter.level, self.filter.check.fastest_level) if self.filter.check.ramped
                     else self.filter.level,
                     "base": {**dataclasses.asdict(self.filter.imperfections), "accel_limits": None if
                              self.filter.imperfections.accel_limits is None else
                              list(self.filter.imperfections.accel_limits)}},
                    "iou": iou(semantic, truth) if lang and truth is not None else None,
                    "area_ratio": area_ratio(semantic, truth) if lang and truth is not None else None,
                    "ground_truth": None if self.truth_check is None else self.truth_check.changes,
                    "inferred_failure": {"cells": int(self.failure.sum()), "semantic_cells": int(semantic.sum()),
                                         "area_m2": float(self.failure.sum() * self.spec.resolution ** 2),
                                         "file": "failure_set.npy"},
                    "value_backend": None if self.backend is None else self.backend.diagnostics(),
                    "constraints": [{**c.as_dict(), "min_clearance_m": None if self.truth_check is None
                                     else self.truth_check.min_clearance.get(i)}
                                    for i, c in enumerate(self.predictor.language.constraints)],
                    "timing_s": self._timing_split(), "deadline": deadline_report(rows, self.env.dt),
                    "filter_changes": filter_changes(rows) if self.filter is not None else None,
                    "external_nominal": self.planner.report() if not self.has_goal else None,
                    "goal_reachable": self.goal_reachable if self.has_goal else None, "goal_reachability_changes": self.reachability,
                    "waiting_at": None if self.waiting_at is None else list(self.waiting_at),
                    "faults": list(self.env.faults), "clock_started_unix": self.env.started_unix,
                    "errors": self.log["errors"]})
        return out

    def _plot(self, rows, results: dict) -> None:
        traj = np.array([[r["x"], r["y"]] for r in rows]) if rows else np.zeros((0, 2))
        active = np.array([r["filter_active"] for r in rows], dtype=bool)
        theta = rows[-1]["theta"] if rows else 0.0
        np.save(self.out / "failure_set.npy", self.failure)
        if self.predictor.subcells > 1:          # what the margin was measured to (the map cells' sub-cells)
            np.save(self.out / "failure_detail.npy", self.detail)
        truth = self.truth
        semantic = self.semantic_truth(rows[-1]["t"] if rows else 0.0)
        plot_run(self.out / "plot.png", self.spec, self.predictor.physical_source.occupied if truth is None else truth.physical,
                 semantic, self.failure, self._brt_slice(theta), traj, active,
                 self._goal, self._title(results))

    def _title(self, r: dict) -> str:
        fa = r.get("filter_active_frac")
        facts = [f"reached={r.get('reached_goal')}", f"abides={r.get('abides')}",
                 "filter n/a" if fa is None else f"filter {100 * fa:.0f}%"]
        replay = "" if self.env.closed_loop else " (replay)"
        return f"{self.env.name} / {self.method.name}{replay} — " + ", ".join(facts)
