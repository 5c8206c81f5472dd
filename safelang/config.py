"""Checks a resolved run configuration against one schema (:data:`SCHEMA`): every key is known, every
enumerated value is one of the options the code registers (the registries next to the code that uses them),
numbers are in range, the solver's and trainer's settings build, files exist — each failure one line."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from safelang import experiments as ex
from safelang.perception.predictor import REGIONS
from safelang.runtime.workers import CLOCKS
from safelang.safety.filter import MODES
from safelang.sim import available_scenes
from safelang.sim.robot import CAMERAS

def compose(*overrides: str) -> dict:
    """The resolved configuration (a plain nested dict) of ``configs/main.yaml`` with Hydra ``overrides``,
    as ``python -m safelang.run`` would build it — for scripts, benchmarks and tests."""
    from pathlib import Path

    from hydra import compose as hydra_compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(Path(__file__).resolve().parents[1] / "configs"), version_base="1.3"):
        return OmegaConf.to_container(hydra_compose("main", overrides=list(overrides)), resolve=True)


class ConfigError(ValueError):
    """A bad configuration value; the message is one line naming the key and what is allowed."""


@dataclass(frozen=True)
class Rule:
    """What one configuration key may hold: a ``kind`` (``number``, ``integer``, ``flag``, ``choice``,
    ``text``, ``pair``, ``numbers``) with its bounds or options; ``optional`` allows ``null``; ``required``
    keys must be present (the others belong to one group option, e.g. ``brt.settings`` to ``brt=grid``)."""

    kind: str
    lo: float | None = None
    hi: float | None = None
    strict: bool = False                    # lo is exclusive
    options: tuple = ()
    optional: bool = False
    required: bool = True

    def check(self, key: str, value) -> None:
        if value is None and self.optional:
            return
        bad = f"{key}={value!r}"
        if self.kind == "choice":
            if value not in self.options:
                raise ConfigError(f"{bad}: choose from {', '.join(map(str, self.options))}")
        elif self.kind == "flag":
            if not isinstance(value, bool):
                raise ConfigError(f"{bad}: must be true or false")
        elif self.kind == "text":
            if not isinstance(value, str) or not value:
                raise ConfigError(f"{bad}: must be a non-empty string")
        elif self.kind in ("pair", "numbers"):
            if not isinstance(value, (list, tuple)) or (self.kind == "pair" and len(value) != 2) or not value \
                    or not all(_is_number(x) and self._in_range(x) for x in value):
                what = "two numbers [v, omega]" if self.kind == "pair" else "a list of numbers"
                raise ConfigError(f"{bad}: {what}{self._range()}")
        else:
            if not _is_number(value) or (self.kind == "integer" and not isinstance(value, int)):
                raise ConfigError(f"{bad}: must be {'an integer' if self.kind == 'integer' else 'a number'}"
                                  f"{self._range()}")
            if not self._in_range(value):
                raise ConfigError(f"{bad}: must be {self._range().strip()}")

    def _in_range(self, x) -> bool:
        return not ((self.lo is not None and (x <= self.lo if self.strict else x < self.lo))
                    or (self.hi is not None and x > self.hi))

    def _range(self) -> str:
        parts = ([f"{'>' if self.strict else '>='} {self.lo}"] if self.lo is not None else []) + \
                ([f"<= {self.hi}"] if self.hi is not None else [])
        return (" " + " and ".join(parts)) if parts else ""


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and x == x


def number(lo=None, hi=None, strict=False, **kw) -> Rule:
    return Rule("number", lo, hi, strict, **kw)


def positive(**kw) -> Rule:
    return Rule("number", 0, strict=True, **kw)


def integer(lo=None, hi=None, **kw) -> Rule:
    return Rule("integer", lo, hi, **kw)


def choice(options, **kw) -> Rule:
    return Rule("choice", options=tuple(options), **kw)


FLAG, TEXT = Rule("flag"), Rule("text")
NEURAL = dict(required=False)                  # keys of brt=neural only

SCHEMA: dict[str, Rule] = {
    "seed": integer(0), "device": Rule("device"), "scene": Rule("scene"), "commands": Rule("commands"),
    "command_t": number(0, required=False),
    "env.name": choice(ex.ENVS), "env.path": Rule("text", optional=True, required=False),
    **{f"env.topics.{name}": Rule("text", optional=name in ("segmentation", "map"), required=False) for name in (
        "rgb", "depth", "camera_info", "segmentation", "pose", "map", "language", "goal", "cmd_vel", "nominal",
        "failure_set", "value_slice", "filter_state", "nominal_in")},
    "env.nominal_type": choice(("Twist", "TwistStamped"), required=False),
    "env.node": Rule("text", required=False), "env.pose_source": choice(("odometry", "pose_with_covariance", "tf"), required=False),
    "env.frames.map": Rule("text", required=False), "env.frames.base": Rule("text", required=False),
    "env.frames.camera": Rule("text", optional=True, required=False),
    "env.base_from_camera": Rule("transform", required=False),
    "env.map_region.origin": Rule("pair", optional=True, required=False),
    "env.map_region.size": Rule("pair", 0, strict=True, optional=True, required=False),
    "env.goal": Rule("pair", optional=True, required=False),
    **{f"env.faults.{name}": positive(required=False) for name in (
        "max_pose_age", "max_pose_jump", "max_heading_jump", "max_image_age", "command_timeout", "startup_timeout",
        "master_check_period")},
    "env.maps_period": positive(required=False), "env.ground_truth": Rule("flag", required=False),
    "method.name": TEXT, "method.language": FLAG, "method.filtered": FLAG, "method.planner_map": choice(ex.PLANNER_MAPS),
    "output.tensorboard": FLAG, "output.profile": FLAG, "output.progress": FLAG,
    "robot.v_min": number(), "robot.v_max": number(), "robot.w_max": number(0), "robot.d_max": number(0),
    "robot.radius": positive(optional=True),
    "robot.delay_s": number(0, hi=1.0, required=False), "robot.pose_error_m": number(0, hi=0.5, required=False),
    "robot.heading_error_rad": number(0, hi=0.5, required=False),
    "robot.pose_jitter_m": number(0, hi=1.0, optional=True, required=False),
    "robot.heading_jitter_rad": number(0, hi=1.0, optional=True, required=False),
    "robot.accel_limits": Rule("pair", 0, strict=True, optional=True, required=False),
    "sim.dt": positive(), "sim.max_time": positive(), "sim.goal_tolerance": number(0), "sim.tilt": number(),
    "sim.stop_on_collision": FLAG, "sim.disturbance": choice(ex.SIM_DISTURBANCES),
    "sim.camera": choice(sorted(CAMERAS)),
    "map.resolution": positive(),
    "perception.period": positive(), "perception.region": choice(REGIONS), "perception.mapping": choice(ex.MAPPINGS),
    "perception.tau_dist": positive(), "perception.subcells": choice((1, 3, 5, 7, 9), required=False),
    "perception.box_tau_dist": positive(optional=True, required=False),
    "detector.name": choice(ex.DETECTORS), "detector.score_threshold": number(0, 1),
    "detector.model": Rule("text", required=False), "detector.text_model": Rule("text", required=False),
    "language.reader": choice(("rules", "llm"), required=False),
    "language.model": Rule("text", optional=True, required=False),
    "language.encoder": Rule("text", optional=True, required=False),
    "latency.clock": choice(CLOCKS), "latency.detector": number(0), "latency.brt": number(0),
    "latency.timeout": positive(optional=True),
    "filter.mode": choice(MODES), "filter.level": Rule("level"), "filter.reserve": number(0, required=False),
    "filter.substeps": integer(2, required=False), "filter.candidates": integer(2, required=False),
    "planner.name": choice(ex.PLANNERS, required=False), "planner.max_age_s": positive(required=False), "planner.num_samples": integer(1), "planner.horizon": integer(1), "planner.temperature": positive(),
    "planner.control_cost": number(0), "planner.noise_sigma": Rule("pair", 0, strict=True),
    "planner.noise_mu": Rule("pair", optional=True), "planner.smoothing": Rule("numbers", optional=True),
    "planner.cost": Rule("costs"), "planner.avoid_value_unsafe": FLAG,
    "planner.heading_cells": integer(0, required=False),
    "planner.stall_s": positive(optional=True, required=False),
    "planner.obstacle_radius": number(0, optional=True, required=False),
    "brt.backend": choice(ex.BACKENDS), "brt.theta_cells": integer(4),      # fewer heading cells is no unicycle
    "brt.checkpoint": Rule("text", optional=True, required=False),
    "brt.cache": Rule("text", optional=True, required=False),
    "brt.sampled_data.enabled": Rule("flag", required=False),
    "brt.sampled_data.band": number(0, required=False),
    "brt.settings": Rule("dataclass", required=False),
    "brt.network.hidden": integer(1, **NEURAL), "brt.network.layers": integer(1, **NEURAL),
    "brt.network.omega": positive(**NEURAL), "brt.network.tau_max": positive(**NEURAL),
    "brt.network.scale": positive(**NEURAL),
    "brt.training": Rule("dataclass", required=False),
    "brt.finetune.steps": integer(1, **NEURAL), "brt.finetune.seconds": positive(optional=True, **NEURAL),
    "brt.finetune.focus_fraction": number(0, 1, **NEURAL),
    "brt.calibration.samples": integer(1, **NEURAL), "brt.calibration.horizon": positive(**NEURAL),
    "brt.calibration.false_safe_bound": number(0, 1, **NEURAL),
    "brt.calibration.shift": choice(("auto", True, False), **NEURAL),
    "brt.calibration.dt": positive(**NEURAL), "brt.calibration.seed": integer(0, **NEURAL),
}
"""Every configuration key and what it may hold. A key that is not here (or under a ``dataclass`` /
``costs`` entry, whose fields come from the code's own settings classes) is an error; so is a ``required``
key that is missing. Cross-key rules (speeds, the sound filter level, files) follow in :func:`validate`."""

FIELDS: dict[str, Rule] = {
    "brt.settings.convergence": choice(("band", "global")),
    "brt.settings.time_order": choice((1, 2, 3)), "brt.settings.margin_cap": positive(optional=True),
    "brt.training.steps": integer(1), "brt.training.pretrain_steps": integer(0), "brt.training.batch": integer(1),
    "brt.training.lr": positive(), "brt.training.boundary_weight": number(0),
}
"""Rules for fields of the ``dataclass`` entries beyond their type (the class's own checks run after)."""

CHOICES: dict[str, tuple] = {key: rule.options for key, rule in SCHEMA.items() if rule.kind == "choice" and rule.required}
"""The enumerated keys every run has, with the options the code registers next to where it uses them."""


def _leaves(cfg: Mapping[str, Any], prefix: str = ""):
    """``(dotted key, value)`` of ``cfg``, not descending into SCHEMA entries (dicts held whole)."""
    for k, v in cfg.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and key not in SCHEMA:
            yield from _leaves(v, key + ".")
        else:
            yield key, v


def _lookup(cfg: Mapping[str, Any], dotted: str):
    node = cfg
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return _MISSING
        node = node[part]
    return node


_MISSING = object()


def _get(cfg: Mapping[str, Any], dotted: str):
    value = _lookup(cfg, dotted)
    if value is _MISSING:
        raise ConfigError(f"{dotted}: missing from the configuration")
    return value


def _unknown(key: str) -> ConfigError:
    import difflib

    close = difflib.get_close_matches(key, list(SCHEMA), n=1)
    return ConfigError(f"{key}: not a configuration key{f' (did you mean {close[0]}?)' if close else ''}")


def _dataclass_fields(key: str, value, cls) -> None:
    """A mapping of ``cls``'s fields (e.g. brt.settings → SolverSettings), checked by building it."""
    import dataclasses

    if not isinstance(value, Mapping):
        raise ConfigError(f"{key}={value!r}: must be a mapping of {cls.__name__} fields")
    names = {f.name for f in dataclasses.fields(cls)}
    for name in value:
        if name not in names:
            raise ConfigError(f"{key}.{name}: not a configuration key (the fields are {', '.join(sorted(names))})")
    for f in dataclasses.fields(cls):
        if f.name not in value:
            continue
        field_key, v = f"{key}.{f.name}", value[f.name]
        if field_key == "brt.settings.scheme":
            from solvers.hji.derivatives import SCHEMES

            choice(sorted(SCHEMES)).check(field_key, v)
        elif field_key in FIELDS:
            FIELDS[field_key].check(field_key, v)
        elif f.type in ("float", "int", "float | None", "bool") and v is not None:
            rule = FLAG if f.type == "bool" else integer() if f.type == "int" else number()
            rule.check(field_key, v)
    try:
        cls(**value)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{key}: {' '.join(str(e).split())}") from None


def _costs(value) -> None:
    import inspect

    from solvers.costs import TERMS

    if not isinstance(value, Mapping) or not value:
        raise ConfigError(f"planner.cost={value!r}: a mapping of cost terms ({', '.join(sorted(TERMS))})")
    for term, params in value.items():
        if term not in TERMS:
            raise ConfigError(f"planner.cost.{term}: unknown cost term; choose from {', '.join(sorted(TERMS))}")
        accepted = [n for n in inspect.signature(TERMS[term].__init__).parameters if n != "self"]
        for name, v in (params or {}).items():
            if name not in accepted:
                raise ConfigError(f"planner.cost.{term}.{name}: not a parameter of the {term} term "
                                  f"(it takes {', '.join(accepted)})")
            if name == "weight":
                number(0).check(f"planner.cost.{term}.weight", v)


def _commands(value) -> None:
    for c in value or []:
        if not isinstance(c, Mapping) or "t" not in c or "text" not in c:
            raise ConfigError(f"commands: each entry is {{t: seconds, text: '...'}}, got {c!r}")
        if not _is_number(c["t"]) or not c["t"] >= 0:
            raise ConfigError(f"commands: t={c['t']!r} must be a time >= 0 s")


def _scene(cfg) -> None:
    from safelang.sim import load_scene

    scene = cfg.get("scene")
    if not isinstance(scene, str) or not scene:
        raise ConfigError(f"scene={scene!r}: choose from {', '.join(available_scenes())} or give a scene .yaml path")
    if scene in available_scenes():
        return
    if not scene.endswith((".yaml", ".yml")):
        raise ConfigError(f"scene={scene!r}: choose from {', '.join(available_scenes())} or give a scene .yaml path")
    try:
        load_scene(scene)
    except FileNotFoundError:
        raise ConfigError(f"scene={scene!r}: no such file") from None
    except Exception as e:                  # YAML syntax or schema errors: say which, in one line
        raise ConfigError(f"scene={scene!r}: {' '.join(str(e).split())}") from None


def _check(cfg, key: str, rule: Rule, value, here: bool = True) -> None:
    from solvers.hji.solver import SolverSettings
    from train.deepreach import TrainSettings

    special = {"device": lambda: _device(cfg, here), "scene": lambda: None if _get(cfg, "env.name") == "sequence" else _scene(cfg),
               "commands": lambda: _commands(value), "costs": lambda: _costs(value),
               "transform": lambda: _transform(key, value),
               "level": lambda: None if value == "auto" else _level(key, value),
               "dataclass": lambda: _dataclass_fields(key, value, SolverSettings if key == "brt.settings" else TrainSettings)}
    if rule.kind in special:
        special[rule.kind]()
    else:
        rule.check(key, value)


def validate(cfg: Mapping[str, Any], here: bool = True) -> None:
    """Raise :class:`ConfigError` (one line) on the first unknown key, missing key or bad value. With ``here``
    also what this machine must have for the run: the files it names, CUDA for ``device=cuda``, the ROS version
    of ``env=ros``/``ros2`` (``False``: the schema alone, for a command written down for another machine)."""
    for key, _ in _leaves({k: v for k, v in cfg.items() if k != "hydra"}):
        if key not in SCHEMA:
            raise _unknown(key)
    for key, rule in SCHEMA.items():
        value = _lookup(cfg, key)
        if value is _MISSING:
            if rule.required:
                raise ConfigError(f"{key}: missing from the configuration")
            continue
        _check(cfg, key, rule, value, here)
    if _get(cfg, "env.name") == "sequence":
        _sequence(cfg, here)
    if _get(cfg, "env.name") in ("ros", "ros2"):
        _ros(cfg, here)
    elif ex.external_planner(cfg):
        raise ConfigError(f"planner=external takes the nominal from a ROS topic: use it with env=ros or env=ros2 "
                          f"(env={_get(cfg, 'env.name')})")
    r = _get(cfg, "robot")
    if not r["v_min"] <= r["v_max"]:
        raise ConfigError(f"robot.v_min={r['v_min']} exceeds robot.v_max={r['v_max']}")
    if _lookup(cfg, "language.reader") == "llm" and _lookup(cfg, "language.model") in (None, "", _MISSING):
        raise ConfigError("language.reader=llm needs language.model=FOLDER|HUB_ID (a local instruction-tuned causal LM)")
    headings = _lookup(cfg, "planner.heading_cells")
    if headings not in (_MISSING, None, 0) and headings < 4:
        raise ConfigError(f"planner.heading_cells={headings}: 0 (no heading-aware cost-to-go) or at least 4 headings")
    if here:
        _brt(cfg)
    _filter(cfg)


def _device(cfg, here: bool = True) -> None:
    import re

    name = cfg.get("device", "auto")
    if not isinstance(name, str) or not re.fullmatch(r"auto|cpu|cuda(:\d+)?", name):
        raise ConfigError(f"device={name!r}: choose from {', '.join(ex.DEVICES)} or cuda:N")
    if not here:
        return
    try:
        ex.device(cfg)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _level(key: str, value) -> None:
    if not _is_number(value) or not value > 0:
        raise ConfigError(f"{key}={value!r}: must be a number > 0 [m] or auto (the sound minimum + 2 cm, up to the cm)")


def _brt(cfg) -> None:
    from pathlib import Path

    checkpoint = _get(cfg, "brt").get("checkpoint")
    if checkpoint is not None and not Path(str(checkpoint)).expanduser().is_file():
        raise ConfigError(f"brt.checkpoint={checkpoint!r}: no such file (write one with `python -m safelang.pretrain brt=neural`)")


def _sequence(cfg, here: bool = True) -> None:
    from pathlib import Path

    from safelang.sequence.bags import is_bag

    path = _get(cfg, "env").get("path")
    if not isinstance(path, str):
        raise ConfigError(f"env.path={path!r}: the recording to replay (a folder or a bag)")
    bag = is_bag(path) if here else path.endswith((".bag", ".mcap"))
    if here and not (bag or (Path(path).expanduser() / "sequence.yaml").is_file()):
        raise ConfigError(f"env.path={path!r}: not a recorded sequence (a TUM folder with sequence.yaml, a ROS 1 .bag "
                          f"or a ROS 2 bag folder; write one with `python -m safelang.record config=NAME --out PATH`)")
    if _get(cfg, "sim.disturbance") != "none":
        raise ConfigError(f"sim.disturbance={_get(cfg, 'sim.disturbance')!r}: a recorded sequence replays its poses; "
                          f"use sim.disturbance=none")
    if here and cfg["method"]["language"] and _get(cfg, "detector.name") == "semantic" and not (
            _get(cfg, "env").get("topics", {}).get("segmentation") if bag else
            (Path(path).expanduser() / "segmentation.txt").is_file()):
        raise ConfigError(f"detector=semantic reads the simulator's segmentation, which {path} does not have; "
                          f"use detector=owlv2")


def _transform(key: str, value) -> None:
    import numpy as np

    if value is None:
        return
    m = np.asarray(value, dtype=object)
    if m.shape != (4, 4) or not all(_is_number(x) for x in m.reshape(-1)) or \
            not np.allclose(np.asarray(value, float)[3], [0, 0, 0, 1]):
        raise ConfigError(f"{key}: a 4×4 rigid transform (rows of 4 numbers, the last [0, 0, 0, 1]) or null (from tf)")


def _ros(cfg, here: bool = True) -> None:
    from safelang.ros import RosUnavailableError, require

    e = _get(cfg, "env")
    name = e["name"]
    if not isinstance(e.get("topics"), Mapping):
        raise ConfigError(f"env.name={name}: the robot's topics, frames and fault bounds come with the group: "
                          f"use env={name}")
    try:
        if here:
            require(2 if name == "ros2" else 1)
    except RosUnavailableError as err:
        raise ConfigError(str(err)) from None
    if (e.get("map_region") or {}).get("size") is None and not e["topics"].get("map"):
        raise ConfigError(f"env={name}: the solved map needs env.map_region.size=[W,H] (and .origin) or an "
                          f"OccupancyGrid topic env.topics.map=/map")
    if name == "ros2" and e.get("pose_source") == "tf":
        raise ConfigError("env=ros2: env.pose_source=tf needs tf2, which ROS 2's wheels do not carry: use odometry "
                          "or pose_with_covariance")
    if name == "ros2" and e.get("base_from_camera") is None and not e.get("ground_truth") and ex.perceives(cfg):
        raise ConfigError("env=ros2: the camera mount needs env.base_from_camera=[[...4x4...]] (the camera optical "
                          "frame in the base frame; ROS 2's wheels carry no tf2 to read it from)")
    if _get(cfg, "sim.disturbance") != "none":
        raise ConfigError(f"sim.disturbance={_get(cfg, 'sim.disturbance')!r}: on a robot the world disturbs; "
                          f"use sim.disturbance=none")
    if cfg["method"]["language"] and _get(cfg, "detector.name") == "semantic" and not (
            e["topics"].get("segmentation") and e.get("ground_truth")):
        raise ConfigError("detector=semantic reads a simulator's segmentation (env=ros_sim with "
                          "`python -m safelang.ros_sim`); on a robot use detector=owlv2")


def _filter(cfg) -> None:
    try:
        minimum = ex.filter_minimum_level(cfg)
    except ValueError as e:
        raise ConfigError(f"robot.radius={ex.robot_radius(cfg)!r}: {e}") from None
    if cfg["filter"]["level"] != "auto" and cfg["filter"]["level"] < minimum:
        raise ConfigError(f"filter.level={cfg['filter']['level']!r}: below the sound minimum {minimum:.3f} m for "
                          f"sim.dt={cfg['sim']['dt']}, map.resolution={cfg['map']['resolution']}, robot speeds, "
                          f"disturbance, delay, acceleration limits and pose error (README, 'Safety as deployed')")
