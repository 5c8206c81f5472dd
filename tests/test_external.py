"""Filter-only mode's parts without ROS: the external planner (a stale, missing or non-finite nominal is the stop,
one outside the velocity box is clipped, both counted; a fresh one passes exactly), the filter-change report, the
teleop's keys and scripts, and the configurations refused in one line (planner=external off ROS, ROS 2 without
rclpy, without tf)."""
import math
import subprocess
import sys

import numpy as np
import pytest
import torch

from safelang.config import ConfigError, compose, validate
from safelang.nominal import ExternalPlanner, filter_changes
from safelang.ros.teleop import Drive, read_script, split_keys


class Source:
    """A nominal topic as the environment keeps it: the latest ``(v, ω)`` and its age."""

    def __init__(self):
        self.latest = None

    def __call__(self):
        return self.latest


def planner(source, **kw):
    return ExternalPlanner(source, (0.0, 0.5), 1.0, **{"max_age_s": 0.5, "topic": "/cmd_vel_nav", **kw})


def test_a_fresh_nominal_inside_the_box_passes_exactly():
    src = Source()
    p = planner(src)
    src.latest = (np.array([0.3, -0.4]), 0.05)
    a = p.command(torch.zeros(3))
    assert a.tolist() == pytest.approx([0.3, -0.4]) and a.dtype == torch.float32
    assert p.report() == {"topic": "/cmd_vel_nav", "max_age_s": 0.5, "steps": 1, "stale_steps": 0, "clipped_steps": 0,
                          "non_finite_steps": 0, "max_clip": 0.0, "oldest_used_s": 0.05}


def test_a_missing_stale_or_non_finite_nominal_is_the_stop_and_counted():
    src = Source()
    p = ExternalPlanner(src, (0.1, 1.0), 1.0, max_age_s=0.5)      # v_min 0.1: the stop is the slowest admissible
    assert p.command(torch.zeros(3)).tolist() == pytest.approx([0.1, 0.0])          # nothing yet
    src.latest = (np.array([0.8, 0.2]), 0.51)
    assert p.command(torch.zeros(3)).tolist() == pytest.approx([0.1, 0.0])          # older than the bound
    src.latest = (np.array([math.nan, 0.2]), 0.0)
    assert p.command(torch.zeros(3)).tolist() == pytest.approx([0.1, 0.0])
    src.latest = (np.array([0.8, 0.2]), 0.49)
    assert p.command(torch.zeros(3)).tolist() == pytest.approx([0.8, 0.2])          # just inside the bound
    r = p.report()
    assert (r["steps"], r["stale_steps"], r["non_finite_steps"]) == (4, 2, 1)
    with pytest.raises(ValueError, match="max_age_s"):
        ExternalPlanner(src, (0.0, 1.0), 1.0, max_age_s=0)


def test_a_nominal_outside_the_velocity_box_is_clipped_and_counted():
    src = Source()
    p = planner(src)
    for nominal, executed in (([0.9, 0.0], [0.5, 0.0]), ([-0.2, 3.0], [0.0, 1.0]), ([0.2, -1.5], [0.2, -1.0])):
        src.latest = (np.array(nominal), 0.0)
        assert p.command(torch.zeros(3)).tolist() == pytest.approx(executed)
    r = p.report()
    assert r["clipped_steps"] == 3 and r["max_clip"] == pytest.approx(2.0)


def test_filter_changes_counts_the_steps_where_the_executed_action_differs():
    rows = [{"v_nom": 0.5, "w_nom": 0.0, "v": 0.5, "w": 0.0}, {"v_nom": 0.5, "w_nom": 0.0, "v": 0.0, "w": -1.0},
            {"v_nom": 0.2, "w_nom": 0.1, "v": 0.2, "w": 0.1}, {"v_nom": 0.5, "w_nom": 0.0, "v": 0.25, "w": 0.0}]
    c = filter_changes(rows)
    assert (c["steps"], c["changed_steps"], c["changed_frac"]) == (4, 2, 0.5)
    assert c["mean_change"] == pytest.approx({"v": 0.375, "w": 0.5})
    assert c["max_change"] == pytest.approx({"v": 0.5, "w": 1.0})
    assert filter_changes([]) is None


def test_teleop_keys_step_inside_the_box_and_stop():
    d = Drive(v_max=0.5, w_max=1.0)
    for key in split_keys("wwwwwwww"):
        d.key(key)
    assert (d.v, d.w) == (0.5, 0.0)                              # capped at v_max
    for key in split_keys("\x1b[D\x1b[Dx"):                      # two ← and a slower
        d.key(key)
    assert (d.v, d.w) == (0.4, 0.5)
    for key in "dddddddd":
        d.key(key)
    assert d.w == -1.0
    assert d.key(" ") and (d.v, d.w) == (0.0, 0.0)
    for key in "xxx":
        d.key(key)
    assert d.v == 0.0                                            # never backwards below 0
    d.key("w")
    assert not d.key("q") and (d.v, d.w) == (0.0, 0.0)           # quit: a stop
    assert split_keys("a\x1b[Cq") == ["a", "\x1b[C", "q"]


def test_teleop_scripts_are_checked(tmp_path):
    good = tmp_path / "good.yaml"
    good.write_text("- {for: 2.0, v: 0.5, w: 0.0}\n- {say: avoid the rug}\n- {for: 1, v: 0, w: 1}\n")
    assert [e.get("say") for e in read_script(str(good))] == [None, "avoid the rug", None]
    for text in ("- {for: -1, v: 0.5, w: 0}\n", "- {v: 0.5}\n", "- {say: 3}\n", "- [1, 2]\n", "{for: 1\n"):
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(ValueError, match="--script"):
            read_script(str(bad))


def test_planner_external_is_refused_off_ros_in_one_line():
    with pytest.raises(ConfigError, match="planner=external takes the nominal from a ROS topic"):
        validate(compose("planner=external"))
    with pytest.raises(ConfigError, match="planner.name"):
        validate(compose("planner.name=joystick"))


def validate_in_a_fresh_process(*overrides: str, hide: str | None = None) -> subprocess.CompletedProcess:
    """The config check of ``overrides`` in a process of its own (one ROS version per process), optionally
    with the module ``hide`` made unimportable."""
    code = ("import sys\n" + (f"sys.modules[{hide!r}] = None\n" if hide else "") +
            "from safelang.config import ConfigError, compose, validate\n"
            "try:\n    validate(compose(*sys.argv[1:]))\nexcept ConfigError as e:\n    print(e); sys.exit(2)\n")
    return subprocess.run([sys.executable, "-c", code, *overrides], capture_output=True, text=True, timeout=120)


def test_env_ros2_without_rclpy_is_a_one_line_error_with_the_install_command():
    proc = validate_in_a_fresh_process("config=hardware", "env=ros2_sim", hide="rclpy")
    assert proc.returncode == 2 and proc.stdout.count("\n") == 1
    assert 'pip install -e ".[ros2]"' in proc.stdout and "env=ros2" in proc.stdout


@pytest.mark.skipif(not __import__("safelang.ros", fromlist=["ros2_available"]).ros2_available(),
                    reason='ROS 2 not installed (pip install -e ".[ros2]")')
def test_env_ros2_refuses_what_needs_tf_in_one_line():
    proc = validate_in_a_fresh_process("config=hardware", "env=ros2", "env.topics.map=/map", "detector=owlv2")
    assert proc.returncode == 2 and "env.base_from_camera" in proc.stdout
    proc = validate_in_a_fresh_process("config=hardware", "env=ros2_sim", "env.pose_source=tf")
    assert proc.returncode == 2 and "pose_source=tf" in proc.stdout
    proc = validate_in_a_fresh_process("config=hardware", "env=ros2_sim", "planner=external")
    assert proc.returncode == 0, proc.stdout + proc.stderr
