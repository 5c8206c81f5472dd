"""Configuration: one-line errors for bad values, the registries the validation reads, the method files,
one robot radius everywhere."""
import subprocess
import sys

import pytest

from safelang import experiments as ex
from safelang.config import CHOICES, ConfigError, compose, validate
from tests.episode_settings import FAST


def cli(*args, timeout=120, env=None):
    return subprocess.run([sys.executable, "-m", "safelang.run", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


@pytest.mark.parametrize("override,message", [
    ("seed=1.5", "seed=1.5: must be an integer >= 0"),
    ("seed=abc", "seed='abc': must be an integer >= 0"),
    ("brt=neural brt.checkpoint=/nonexistent/neural_value.pt",
     "brt.checkpoint='/nonexistent/neural_value.pt': no such file"),
    ("brt.settings.scheme=weno7", "brt.settings.scheme='weno7': choose from"),
    ("filter.level=-5", "filter.level=-5: must be a number > 0 [m] or auto"),
    ("filter.level=high", "filter.level='high': must be a number > 0 [m] or auto"),
    ("brt.theta_cells=1", "brt.theta_cells=1: must be >= 4"),
    ("planner.temperature=0", "planner.temperature=0: must be > 0"),
    ("detector.score_threshold=7", "detector.score_threshold=7: must be >= 0 and <= 1"),
    ("latency.brt=-1", "latency.brt=-1: must be >= 0"),
    ("robot.d_max=-0.1", "robot.d_max=-0.1: must be >= 0"),
    ("planner.noise_sigma=[0.5]", "planner.noise_sigma=[0.5]: two numbers [v, omega] > 0"),
    ("+planner.cost.teleport={weight:1}", "planner.cost.teleport: unknown cost term"),
    ("filter.substeps=1.5", "filter.substeps=1.5: must be an integer"),
    ("scene=nowhere", "scene='nowhere': choose from"),
    ("brt.settings.cfl=2", "brt.settings: cfl must be in (0, 1], got 2"),
    ("brt.settings.convergence=fast", "brt.settings.convergence='fast': choose from band, global"),
    ("brt=neural brt.training.lr=0", "brt.training.lr=0: must be > 0"),
    ("brt=neural brt.calibration.shift=maybe", "brt.calibration.shift='maybe': choose from auto, True, False"),
    ("planner.cost.cost_to_go.weight=-1", "planner.cost.cost_to_go.weight=-1: must be >= 0"),
    ("+planner.cost.cost_to_go.speed=1", "planner.cost.cost_to_go.speed: not a parameter of the cost_to_go term"),
    ("planner.smoothing=[a]", "planner.smoothing=['a']: a list of numbers"),
    ("output.profile=sometimes", "output.profile='sometimes': must be true or false"),
    ("+filter.levle=0.2", "filter.levle: not a configuration key (did you mean filter.level?)"),
    ("+brt.settings.weno=5", "brt.settings.weno: not a configuration key"),
    ("+speed=3", "speed: not a configuration key"),
])
def test_bad_config_values_get_one_line_errors(override, message):
    with pytest.raises(ConfigError) as err:
        validate(compose(*override.split()))
    assert message in str(err.value) and "\n" not in str(err.value)


def test_every_shipped_config_and_group_option_validates():
    """The schema knows every key the shipped files use (an unknown key is an error, so a new key without a
    rule fails here)."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "configs"
    for path in sorted((root / "config").glob("*.yaml")):
        if path.stem != "sim_base":
            validate(compose(f"config={path.stem}"))
    for group in ("brt", "detector", "method", "planner"):
        for path in sorted((root / group).glob("*.yaml")):
            if (group, path.stem) == ("planner", "external"):      # a ROS node's: test_external.py validates it
                continue
            validate(compose(f"{group}={path.stem}"))


def test_a_missing_required_key_is_named():
    cfg = compose()
    del cfg["filter"]["level"]
    with pytest.raises(ConfigError, match="filter.level: missing from the configuration"):
        validate(cfg)


def test_the_cli_turns_bad_values_into_exit_code_2():
    """One process (its start-up is the cost): every bad value raises the same ConfigError, which the tests
    above check one by one in-process."""
    proc = cli("seed=1.5")
    message = "error: seed=1.5: must be an integer >= 0"
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_scene_yaml_with_errors_is_a_one_line_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nroom: {size: [4, 3]}\nfurniture:\n  - {name: t, center: [1, 1], size: [0.5], colour: red}\n"
                   "start: [0.5, 0.5, 0]\ngoal: [3, 2]\n")
    with pytest.raises(ConfigError, match="unknown keys") as err:
        validate(compose(f"scene={bad}"))
    assert "\n" not in str(err.value)
    broken = tmp_path / "broken.yaml"
    broken.write_text("name: [unclosed\n")
    with pytest.raises(ConfigError, match="broken.yaml"):
        validate(compose(f"scene={broken}"))
    with pytest.raises(ConfigError, match="no such file"):
        validate(compose(f"scene={tmp_path / 'missing.yaml'}"))


def test_bad_overrides_get_one_line_errors():
    from safelang.config import ConfigError, validate

    cfg = compose()
    cfg["perception"]["region"] = "blob"
    with pytest.raises(ConfigError, match=r"perception.region='blob': choose from mask, box"):
        validate(cfg)
    proc = subprocess.run([sys.executable, "-m", "safelang.run", "filter.mode=gentle", "output.tensorboard=false"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "error: filter.mode='gentle': choose from switch, closest" in proc.stderr


def test_configs_below_the_sound_level_are_rejected():
    cfg = compose("config=sim_hallway", "filter.level=0.05")
    with pytest.raises(ConfigError, match=r"filter.level=0.05: below the sound minimum 0.07"):
        validate(cfg)
    validate(compose("config=sim_hallway"))
    coarse = compose("config=sim_hallway", "map.resolution=0.2")        # coarser cells need a larger level
    assert ex.filter_minimum_level(coarse) > ex.filter_minimum_level(compose("config=sim_hallway"))
    with pytest.raises(ConfigError, match="robot.radius"):
        validate(compose("config=sim_hallway", "robot.radius=0.01", "map.resolution=0.2"))


def test_every_registered_choice_is_accepted_and_anything_else_named_in_the_error():
    import copy

    base = compose("config=sim_hallway")
    for key, allowed in CHOICES.items():
        section, name = key.split(".")
        for value in allowed:
            if key == "env.name" and value in ("sequence", "ros", "ros2") or (key, value) == ("planner.name", "external"):
                continue                 # needs a recording (tests/test_sequence.py) or ROS (test_ros*.py, test_external.py)
            cfg = copy.deepcopy(base)
            cfg[section][name] = value
            validate(cfg)
        bad = copy.deepcopy(base)
        bad[section][name] = "no-such-value"
        with pytest.raises(ConfigError, match=rf"{key}='no-such-value': choose from {', '.join(allowed)}"):
            validate(bad)
    validate(base)


def test_the_method_files_are_the_papers_four_methods():
    table = {"plan_slam": (False, False, "slam"), "plan_lang": (True, False, "inferred"),
             "safe_slam": (False, True, "slam"), "safe_lang": (True, True, "inferred")}
    for name, (language, filtered, planner_map) in table.items():
        m = ex.method(compose(f"method={name}"))
        assert (m.name, m.language, m.filtered, m.planner_map) == (name, language, filtered, planner_map)
    with pytest.raises(ConfigError, match="method.filtered='yes': must be true or false"):
        cfg = compose()
        cfg["method"]["filtered"] = "yes"
        validate(cfg)


def test_one_robot_radius_reaches_the_simulator_planner_backend_and_filter():
    """robot.radius=0.3: the simulator's collision test, the planner's inflated map, the value's margin and
    the filter's raster bound all use 0.3 m (default: the robot description's base, 0.18 m)."""
    from safelang.sim.robot import ROBOT_RADIUS
    from safelang.sim.scenes import disc_overlaps
    from safelang.safety.filter import discretisation_error

    assert ex.robot_radius(compose()) == ROBOT_RADIUS == 0.18
    cfg = compose("config=sim_hallway", "robot.radius=0.3")
    validate(cfg)
    env = ex.make_env(cfg)
    wall = env.scene.walls[0]                       # the south wall's inner face at y = 0.1
    x = wall.center[0]
    assert env.in_collision((x, 0.1 + 0.25, 0.0)) and not ex.make_env(compose()).in_collision((x, 0.1 + 0.25, 0.0))
    assert disc_overlaps(env.footprints()[0], (x, 0.1 + 0.25, 0.0), env.radius)
    context = ex.plan_context(env.goal, env.floor_plan(), env.spec, ex.robot_radius(cfg))
    thin = ex.plan_context(env.goal, env.floor_plan(), env.spec, ROBOT_RADIUS)
    assert float(context.occupancy.sum()) > float(thin.occupancy.sum())
    assert ex.margin_error(cfg) == discretisation_error(0.1, 0.3)
    env.close()
