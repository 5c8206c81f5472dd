"""A real base — actuation delay, acceleration limits, pose error: the ramped motion against a fine
integration, the pipe of commands, the simulator's base, the derived level, and the filter that accounts for
them against one that does not, in adversarial rollouts on the real control period (docs/design.md,
"Imperfect robots")."""
import math

import numpy as np
import pytest
import torch

from safelang.config import ConfigError, compose, validate
from safelang.safety.filter import SafetyFilter, brake_level, minimum_level
from safelang.safety.imperfections import Imperfections, SimulatedBase, drive, next_period, velocity_after
from safelang.safety.verify import Adversary, brake_witness
from solvers.dynamics import Unicycle3D

F64 = dict(dtype=torch.float64)
INF = torch.tensor([math.inf, math.inf], **F64)


def _fine(s, w0, commands, durations, accel, n=30000):
    """Reference: the continuous ramp integrated with ``n`` tiny exact steps."""
    x, y, th = (float(c) for c in s)
    w = np.array(w0, dtype=float)
    t_end, ends = sum(durations), np.cumsum(durations)
    h = t_end / n
    for i in range(n):
        c = np.asarray(commands[min(int(np.searchsorted(ends, (i + 0.5) * h)), len(durations) - 1)])
        new = w + np.clip(c - w, -np.asarray(accel) * h, np.asarray(accel) * h)
        v, om = (w + new) / 2
        x += v * math.cos(th + om * h / 2) * h
        y += v * math.sin(th + om * h / 2) * h
        th += om * h
        w = new
    return np.array([x, y, th]), w


def test_the_ideal_drive_is_the_exact_held_arc():
    dyn = Unicycle3D(0.1, 1.0, 1.0, 0.1)
    s, a = torch.tensor([[1.0, 2.0, 0.3]], **F64), torch.tensor([[0.7, -0.6]], **F64)
    times = [0.0125 * j for j in range(1, 9)]
    states, w = drive(s, torch.zeros(1, 2, **F64), a[:, None], [0.1], times, INF)
    torch.testing.assert_close(states, dyn.hold(s, a, torch.tensor(times, **F64)), rtol=0, atol=1e-12)
    assert torch.equal(w, a)                                       # no limits: the command's velocity at once


def test_the_ramped_drive_matches_a_fine_integration_within_its_bound():
    accel = (1.0, 3.0)
    s, w0 = torch.tensor([[1.0, 2.0, 0.3]], **F64), torch.tensor([[0.2, 0.5]], **F64)
    commands = torch.tensor([[[0.9, -1.0], [0.0, 1.0]]], **F64)
    states, w = drive(s, w0, commands, [0.05, 0.1], [0.05, 0.15], torch.tensor(accel, **F64), substeps=2)
    ref, w_ref = _fine(s[0], w0[0], commands[0].numpy(), [0.05, 0.1], accel)
    bound = Imperfections(accel_limits=accel).integration_error(0.15, 1.0, 4)
    assert np.hypot(*(states[0, -1, :2].numpy() - ref[:2])) <= bound
    assert abs(float(states[0, -1, 2]) - ref[2]) < 1e-9                      # headings are exact
    np.testing.assert_allclose(w[0].numpy(), w_ref, atol=1e-9)
    torch.testing.assert_close(w, torch.tensor([[0.15, 0.65]], **F64))      # 0.9 then 0.0 at 1 m/s²; ±1 at 3 rad/s²
    # an output time handed over in float32 (0.15 → 0.15000000596) is the end it means, not a point past it
    late, _ = drive(s, w0, commands, [0.05, 0.1], [0.05, float(torch.tensor(0.15))], torch.tensor(accel, **F64), substeps=2)
    torch.testing.assert_close(late, states)
    with pytest.raises(ValueError, match="output times"):
        drive(s, w0, commands, [0.05, 0.1], [0.2], torch.tensor(accel, **F64))
    # velocity_after ramps each component at its own rate and stops at the command
    torch.testing.assert_close(velocity_after(torch.zeros(2, **F64), torch.tensor([0.05, -2.0], **F64),
                                              torch.tensor(accel, **F64), 0.1), torch.tensor([0.05, -0.3], **F64))


@pytest.mark.parametrize("delay,expected", [(0.0, (0, 0.0)), (0.1, (1, 0.1)), (0.15, (2, 0.05)), (0.05, (1, 0.05))])
def test_the_pipe_holds_the_commands_still_to_act(delay, expected):
    m, first = Imperfections(delay_s=delay).pipe(0.1)
    assert m == expected[0] and first == pytest.approx(expected[1])
    spans = next_period((m, first), 0.1)
    assert sum(spans) == pytest.approx(0.1) and len(spans) == (1 if m == 0 or first >= 0.1 - 1e-12 else 2)


def test_the_simulated_base_acts_after_the_delay_through_the_ramp():
    base = SimulatedBase(Imperfections(delay_s=0.2, accel_limits=(1.0, 3.0)), 0.1, (0.0, 1.0), 1.0, substeps=8)
    pose = np.array([0.0, 0.0, 0.0])
    poses = []
    for _ in range(4):
        pose = base.step(pose, (1.0, 0.0))
        poses.append(pose)
    assert poses[0][0] == 0.0 and poses[1][0] == 0.0                # two periods in the pipe: at rest
    assert poses[2][0] == pytest.approx(0.005)                     # then a 1 m/s² ramp: ½ a t²
    assert poses[3][0] - poses[2][0] == pytest.approx(0.015)
    with pytest.raises(ValueError, match="robot.delay_s"):
        Imperfections(delay_s=-0.1)
    with pytest.raises(ValueError, match="accel_limits"):
        Imperfections(accel_limits=(1.0, 0.0))


def test_the_derived_level_is_the_ideal_one_without_imperfections_and_grows_with_each_and_with_speed():
    dyn = Unicycle3D(0.0, 0.5, 1.0, 0.1)
    ideal = minimum_level(dyn, 0.1, 8, 0.04)
    assert ideal == pytest.approx(0.04 + (0.5 + 0.1 * math.sqrt(2)) * 0.1 / 16 + 0.1 * math.sqrt(2) * 0.1)
    assert minimum_level(dyn, 0.1, 8, 0.04, Imperfections()) == ideal
    each = [Imperfections(delay_s=0.1), Imperfections(accel_limits=(1.0, 3.0)),
            Imperfections(pose_error_m=0.02), Imperfections(heading_error_rad=0.03)]
    levels = [minimum_level(dyn, 0.1, 8, 0.04, imp) for imp in each]
    assert all(level > ideal for level in levels[:3])
    # a heading error turns paths about the measured pose: a brake that stands still is not moved by it (it
    # widens (B)'s headings, test_test_b_box_holds_every_place_the_next_prediction_can_land)
    assert levels[3] == pytest.approx(ideal)
    # the pose error counts once here (this test's samples; (B)'s box holds where the next prediction lands)
    assert levels[2] - ideal == pytest.approx(0.02)
    # a ramped base at rest brakes where it stands (only the ramp's integration error is added) ...
    ramp = Imperfections(accel_limits=(1.0, 3.0))
    assert levels[1] - ideal == pytest.approx(0.0, abs=1e-3)
    # ... and at the top speed through its whole stop: 0.045 m in the hold, then 0.08 m over 0.4 s of tail,
    # the disturbance's reach over the 0.5 s, the tail's own sample spacing
    stop = 0.5 * 0.1 - 0.5 * 0.1 ** 2 + 0.4 * 0.4 - 0.5 * 0.4 ** 2
    tail_threshold = 0.04 + (0.5 + 0.1 * math.sqrt(2)) * 0.1 / 8
    expected = tail_threshold + math.sqrt(2) * stop + 0.1 * math.sqrt(2) * 0.5 + ramp.integration_error(0.5, 0.5, 40)
    assert brake_level(dyn, 0.1, 8, 0.04, ramp, speed=0.5) == pytest.approx(expected, abs=1e-6)
    table = [[brake_level(dyn, 0.1, 8, 0.04, ramp, speed=v, turn=w) for w in (0.0, 0.5, 1.0)] for v in (0.0, 0.1, 0.3, 0.5)]
    assert all(row == sorted(row) for row in table) and all(list(c) == sorted(c) for c in zip(*table))
    assert table[-1][-1] > table[0][0] + 0.2
    together = minimum_level(dyn, 0.1, 8, 0.04, Imperfections(0.1, 0.02, 0.03, (1.0, 3.0)))
    assert together >= max(levels)


def test_the_kobuki_base_derives_its_level_and_rejects_one_below_it():
    cfg = compose("config=hardware")
    validate(cfg)
    assert cfg["robot"]["delay_s"] == 0.1 and cfg["robot"]["accel_limits"] == [1.0, 3.0]
    with pytest.raises(ConfigError, match=r"filter.level=0.06: below the sound minimum 0.069 m .*delay"):
        validate(compose("config=hardware", "filter.level=0.06"))
    assert cfg["map"]["resolution"] == 0.05 and compose("config=sim_hallway", "base=kobuki")["map"]["resolution"] == 0.05
    ideal = compose("config=hardware", "base=ideal")
    assert ideal["robot"]["delay_s"] == 0.0 and ideal["map"]["resolution"] == 0.1
    assert compose("config=sim_hallway", "base=kobuki")["robot"]["v_max"] == 0.5


@pytest.mark.parametrize("base, under", [(Imperfections(0.1, 0.02, 0.03, None), 0.06),
                                         (Imperfections(0.1, 0.02, 0.03, (1.0, 3.0)), 0.2)], ids=["delay+pose", "kobuki"])
def test_the_derived_level_lets_the_brake_pass_from_every_state_above_it(walled_room, base, under):
    """The claim the level is derived for, sampled: from states just above the level for their velocity (the
    top speed), the next tick's prediction pushed E(D) toward the walls, the brake passes (A), hold and brake
    tail (at 0.5 m/s: at the room's 1 m/s the Kobuki's ramp needs more than the room has). The sampler finds
    states that fail it below the derived level (the value's heading dependence gives the moving robot's tail
    more room than the margin-only derivation counts on)."""
    _, _, backend, _ = walled_room
    level = minimum_level(backend.dynamics, 0.1, 8, 0.0364, base)
    filt = SafetyFilter(backend, backend.dynamics, level=level, dt=0.1, margin_error=0.0364, imperfections=base)
    derived = brake_witness(filt, 100_000, 0.06, torch.Generator().manual_seed(0), speed=0.5)
    assert derived.states > 1000 and derived.tail_fails == 0 and derived.worst_slack > 0
    below = brake_witness(filt, 100_000, 0.06, torch.Generator().manual_seed(0), under=under, speed=0.5)
    assert below.tail_fails > 0


@pytest.mark.parametrize("jitter", [None, (0.02, 0.03)], ids=["fresh-noise", "jitter"])
def test_test_b_box_holds_every_place_the_next_prediction_can_land(jitter):
    """(B) takes V over a box about this tick's predicted successor; the level's claim starts from the next
    tick's prediction. Driven exactly (a fine ramp) from true states under the extreme disturbance, measured
    off by the pose bounds at both ticks — fresh noise each tick, or a bias plus noise whose step between the
    ticks stays within the jitter bounds — the next prediction lands inside the box, its heading within the
    heading error's step; and a box that counts half that step less is too small."""
    from safelang.safety.filter import HoldCheck
    from solvers.dynamics import wrap_angle

    dyn, dt = Unicycle3D(0.0, 0.5, 1.0, 0.1), 0.1
    base = Imperfections(0.1, 0.02, 0.03, (1.0, 3.0), *(jitter or (None, None)))
    check = HoldCheck(dyn, dt, 8, 0.0364, base)
    g = torch.Generator().manual_seed(0)
    n, p, q = 2000, base.pose_error_m, base.heading_error_rad
    step, turn = base.pose_step, base.heading_step
    lo, hi = torch.tensor([0.0, -1.0], **F64), torch.tensor([0.5, 1.0], **F64)

    def commands(*shape):
        return lo + (hi - lo) * torch.rand(*shape, 2, generator=g, **F64)

    def at(radius, angle, heading):                   # (n, 3) errors at the extremes of their bounds
        return torch.stack([radius * torch.cos(angle), radius * torch.sin(angle), heading], -1)

    def sign():
        return torch.sign(torch.rand(n, generator=g, **F64) - 0.5)

    def angle():
        return 2 * math.pi * torch.rand(n, generator=g, **F64)

    bias = at(p - step / 2, angle(), (q - turn / 2) * sign())           # 0 for fresh noise

    def measured(true):
        return true + bias + at(step / 2 * torch.ones(n, **F64), angle(), turn / 2 * sign())

    true0 = torch.cat([4 * torch.rand(n, 2, generator=g, **F64), math.pi * (2 * torch.rand(n, 1, generator=g, **F64) - 1)], -1)
    w0, pending, action = commands(n), commands(n, 1), commands(n)
    m0 = measured(true0)
    start, w_start = check.predict(m0, w0, pending)
    end = check.arc(start, action[:, None], w_start)
    box = check.successor_box(end, m0)[:, 0]                                  # (n, 12, 3)
    centre = end[:, 0, -1]
    # the truth over the period, the disturbance at a corner of its box all along
    queue = torch.cat([pending, action[:, None]], 1)
    spans = next_period(check.pipe, dt)
    true1, w1 = drive(true0, w0, queue[:, :len(spans)], spans, [dt], check.imperfections.accel(true0), substeps=400)
    d = dyn.d_max * torch.sign(torch.rand(n, 2, generator=g, **F64) - 0.5)
    true1 = true1[:, 0] + torch.nn.functional.pad(d * dt, (0, 1))
    nxt, _ = check.predict(measured(true1), w1, action[:, None])
    half = (box[..., :2] - centre[:, None, :2]).abs().amax(1)                 # (n, 2)
    off = (nxt[:, :2] - centre[:, :2]).abs()
    assert bool((off <= half + 1e-6).all())
    assert float(wrap_angle(nxt[:, 2] - centre[:, 2]).abs().max()) <= turn + 1e-6
    assert float((box[..., 2] - centre[:, None, 2]).abs().max()) == pytest.approx(turn)
    assert bool((off > half - step / 2).any())


def test_a_jitter_bound_narrows_test_b_box_and_a_bad_one_is_rejected():
    """The pose error's step between ticks is at most twice its bound; a jitter bound below that narrows (B)'s
    box by the difference and leaves the level at rest alone (the brake's hold pays one pose error); a
    negative one is a clear error."""
    from safelang.safety.filter import minimum_level, prediction_spread

    dyn = Unicycle3D(0.0, 0.5, 1.0, 0.1)
    noise = Imperfections(0.1, 0.02, 0.03, (1.0, 3.0))
    biased = Imperfections(0.1, 0.02, 0.03, (1.0, 3.0), 0.01, 0.03)
    assert noise.pose_step == pytest.approx(0.04)
    assert Imperfections(pose_error_m=0.02, pose_jitter_m=0.5).pose_step == pytest.approx(0.04)
    assert prediction_spread(dyn, noise, 0.1, 8) - prediction_spread(dyn, biased, 0.1, 8) == pytest.approx(0.03)
    assert minimum_level(dyn, 0.1, 8, 0.0364, noise) == minimum_level(dyn, 0.1, 8, 0.0364, biased)
    assert noise.scaled(2).pose_jitter_m is None and biased.scaled(2).pose_jitter_m == pytest.approx(0.02)
    with pytest.raises(ValueError, match="pose_jitter_m"):
        Imperfections(pose_error_m=0.02, pose_jitter_m=-0.01)


@pytest.fixture(scope="module")
def kobuki_room():
    """The tests' walled room's value for the Kobuki (``base=kobuki``: v in [0, 0.5] m/s) on 10 cm cells, its
    filter on a 0.19 m floor."""
    from safelang import experiments as ex
    from safelang.maps import MapSpec, rasterize
    from safelang.sim.scenes import Box
    from solvers.grid import signed_distance

    cfg = compose("config=sim_hallway", "base=kobuki", "brt.theta_cells=16", "output.tensorboard=false",
                  "map.resolution=0.1", "filter.level=0.19")
    spec = MapSpec.covering((0.0, 0.0), (4.0, 3.0), 0.1)
    backend = ex.make_backend(cfg, spec)
    walls = [Box("w", (2.0, 0.05), (4.0, 0.1), 1.0), Box("e", (2.0, 2.95), (4.0, 0.1), 1.0),
             Box("s", (0.05, 1.5), (0.1, 3.0), 1.0), Box("n", (3.95, 1.5), (0.1, 3.0), 1.0)]
    backend.update(signed_distance(rasterize(walls, spec), backend.grid, robot_radius=0.18))
    return cfg, backend


def test_where_no_command_passes_b_a_ramped_base_leaves_at_full_speed(kobuki_room):
    """0.45 m from the west wall's centre line, facing east, at rest: V (0.17 m) is below the floor (0.19 m) and
    no command's successor box clears it. Ranked by the level by speed the filter crawled away at the slowest
    forward speed (a faster successor needs a higher level) — and a crawling robot loses the race against the
    push; ranked by where each command leads, it leaves at full speed, and turning toward the room."""
    from safelang import experiments as ex

    cfg, backend = kobuki_room
    for heading, turn in ((0.0, 0.0), (0.5, -1.0)):
        filt = ex.make_filter(cfg, backend)
        state = torch.tensor([[0.45, 1.5, heading]])
        assert float(backend.value(state)) < filt.level
        decision = filt(state, torch.tensor([[0.0, 1.0]]))
        assert bool(decision.active)
        assert decision.action[0].tolist() == pytest.approx([0.5, turn], abs=1e-6)


def test_the_brake_tail_may_turn_away_and_what_it_certifies_is_contact_free(kobuki_room):
    """At full speed along the south wall, 12 cm clear of it: braking straight, the push (its box over the
    hold and the tail) carries the robot's disc to the wall's contact threshold, so a filter
    whose tail only brakes straight rejects turning away at speed — and a robot that crawls loses the race
    against the push. The slowest speed turning fully left is a brake too: with it the turn-away passes (A).
    What that certifies holds: the command and that brake, driven finely through their ramp under every
    constant disturbance of the box, keep the disc off the exact wall."""
    from safelang.sim.scenes import Box
    from safelang.safety.verify import clearance

    cfg, backend = kobuki_room
    filt = SafetyFilter(backend, backend.dynamics, level=0.19, dt=0.1, margin_error=0.0364,
                        imperfections=Imperfections(accel_limits=(1.0, 3.0)))
    check = filt.check
    state, velocity = torch.tensor([[2.0, 0.4, 0.0]]), torch.tensor([[0.5, 0.0]])
    away = torch.tensor([[[0.5, 1.0]]])
    arc = check.arc(state, away, velocity)
    assert float(check.contact(backend.margin, arc, state)) > filt.threshold
    straight = check.brake_tail(backend.margin, arc, away, velocity, state, check.brakes()[:1])
    turning = check.brake_tail(backend.margin, arc, away, velocity, state)
    assert float(straight) <= filt.threshold < float(turning)
    contact, _ = filt.certify(state, away, velocity, state)
    assert float(contact) > filt.threshold

    left = check.brakes()[2]
    assert left.tolist() == [0.0, 1.0]
    span = 0.1 * (1 + check.tail_periods)
    times = [span * (j + 1) / 400 for j in range(400)]
    path, _ = drive(state.double(), velocity.double(), torch.stack([away[0, 0], left]).double()[None],
                    [0.1, 0.1 * check.tail_periods], times, torch.tensor([1.0, 3.0], **F64), substeps=4)
    t = torch.tensor(times, **F64)[:, None]
    south = [Box("w", (2.0, 0.05), (4.0, 0.1), 1.0)]
    for d in [(sx * 0.1, sy * 0.1) for sx in (-1, 1) for sy in (-1, 1)]:
        pushed = path[0, :, :2] + t * torch.tensor(d, **F64)
        assert clearance(pushed.numpy(), south, 0.18).min() > 0


def _rollouts(backend, walls, filter_imperfections, world, starts, level):
    """Entries into the walls over the adversaries that hurt a base most, with a filter built for
    ``filter_imperfections`` in a world with ``world``."""
    filt = SafetyFilter(backend, backend.dynamics, level=level, dt=0.1, margin_error=0.0364,
                        imperfections=filter_imperfections)
    adversary = Adversary(filt, walls, 0.18, seed=0, world=world)
    stats = adversary.run_cases(starts, ["toward", "swerve"], ["delayed"], steps=20)

    return sum(s.entries for s in stats.values()), min(s.worst_clearance for s in stats.values())


@pytest.mark.parametrize("world", [Imperfections(delay_s=0.2), Imperfections(pose_error_m=0.15, heading_error_rad=0.1),
                                   Imperfections(accel_limits=(1.0, 3.0))], ids=["delay", "pose", "accel"])
def test_a_filter_that_ignores_an_imperfection_is_caught_and_one_that_accounts_for_it_is_safe(walled_room, world):
    """The walled room at the simulated 1 m/s: a filter built for the ideal robot lets robots with a delay,
    a pose error or acceleration limits into the walls; the same filter told of them (and its derived level)
    keeps every rollout out, on the same value."""
    _, _, backend, walls = walled_room
    starts = torch.tensor([[x, y, th] for x in (0.9, 2.0, 3.1) for y in (0.8, 1.5, 2.2) for th in (0.0, 1.57, 3.14, -1.57)],
                          **F64)
    level = minimum_level(backend.dynamics, 0.1, 8, 0.0364, world) + 0.02
    starts = starts[backend.value(starts.float()) > level][:8]
    assert len(starts) >= 6
    ideal, _ = _rollouts(backend, walls, Imperfections(), world, starts, 0.1)
    aware, worst = _rollouts(backend, walls, world, world, starts, level)
    assert ideal > 0
    assert aware == 0 and worst > 0


def test_the_simulator_applies_the_base_and_reports_the_pose_as_measured():
    from safelang.sim import SimEnv

    base = Imperfections(delay_s=0.1, pose_error_m=0.02, heading_error_rad=0.03, accel_limits=(1.0, 3.0))
    with SimEnv("hallway", dt=0.1, v_min=0.0, v_max=0.5, d_max=0.0, render=False, imperfections=base) as env:
        obs = env.reset(seed=3)
        start = env.pose.copy()
        errors = [np.linalg.norm(obs.pose[:2] - env.pose[:2])]
        env.step((0.5, 0.0))
        assert np.allclose(env.pose, start)                  # the command is still in the pipe
        obs = env.step((0.5, 0.0))
        assert env.pose[0] - start[0] == pytest.approx(0.005)   # acting now, ramping at 1 m/s²
        for _ in range(20):
            obs = env.step((0.5, 0.0))
            errors.append(np.linalg.norm(obs.pose[:2] - env.pose[:2]))
            assert abs(obs.pose[2] - env.pose[2]) <= 0.03 + 1e-9
            assert np.array_equal(obs.pose, env.measured_pose)
        assert max(errors) <= 0.02 + 1e-9 and min(errors) > 0      # off, within the bound
    with SimEnv("hallway", dt=0.1, render=False) as ideal:           # the ideal robot: acts at once, exact pose
        ideal.reset()
        start = ideal.pose.copy()
        obs = ideal.step((0.5, 0.0))
        assert ideal.pose[0] - start[0] == pytest.approx(0.05) and np.array_equal(obs.pose, ideal.pose)


def test_the_planner_reads_the_value_at_its_worst_over_what_the_imperfections_add_to_test_b(kobuki_room):
    """``spread_values``: the Kobuki's value at every node at its worst over the corners its pose error and
    delay add to (B)'s box (``prediction_spread`` a side, at headings ± the heading step) — the same as
    interpolating the value at each corner; nodes whose corners leave the grid are ``-inf``. The ideal robot
    adds nothing (``None``: the planner reads the backend's value), and the planner's value is never above the
    backend's."""
    from safelang import experiments as ex
    from safelang.safety.filter import prediction_spread

    cfg, backend = kobuki_room
    check = ex.hold_check(cfg)
    offsets = check.spread_offsets()
    spread = prediction_spread(check.dynamics, check.imperfections, check.dt, check.substeps)
    assert offsets.shape == (12, 3) and spread > 0.04
    assert offsets[:, :2].abs().unique().tolist() == pytest.approx([spread])
    assert sorted(set(offsets[:, 2].tolist())) == pytest.approx([-0.06, 0.0, 0.06])
    grid = backend.grid.to(dtype=torch.float64)
    values = backend.values.double()
    worst = ex.spread_values(check, grid, values)
    brute = torch.stack([grid.interpolate(values, grid.states + o, outside=-math.inf) for o in offsets.double()]).amin(0)
    inside = torch.isfinite(brute)
    assert 0.5 < inside.float().mean() < 1 and torch.equal(torch.isfinite(worst), inside)
    torch.testing.assert_close(worst[inside], brute[inside], rtol=0, atol=1e-12)
    assert ex.spread_values(ex.hold_check(cfg, Imperfections()), grid, values) is None
    value = ex.planner_value(backend, ex.spread_values(check, backend.grid, backend.values))
    states = torch.rand(2000, 3, dtype=torch.float64) * torch.tensor([4.0, 3.0, 6.28], **F64) - torch.tensor([0, 0, 3.14], **F64)
    ours, theirs = value(states), backend.value(states)
    assert (ours <= theirs).all() and (ours < theirs - 0.01).any()
