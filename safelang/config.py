"""Checks a resolved run configuration: every enumerated value is one of the options the code registers
(the registries next to the code that uses them feed :data:`CHOICES`), numbers are in range, files exist."""
from __future__ import annotations

from typing import Any, Mapping

from safelang import experiments as ex
from safelang.perception.predictor import REGIONS
from safelang.runtime.workers import CLOCKS
from safelang.safety.filter import MODES
from safelang.sim import available_scenes
from safelang.sim.robot import CAMERAS

CHOICES: dict[str, tuple[str, ...]] = {
    "env.name": ex.ENVS,
    "method.planner_map": ex.PLANNER_MAPS,
    "brt.backend": ex.BACKENDS,
    "detector.name": ex.DETECTORS,
    "perception.region": REGIONS,
    "perception.mapping": ex.MAPPINGS,
    "latency.clock": CLOCKS,
    "filter.mode": MODES,
    "sim.disturbance": ex.SIM_DISTURBANCES,
    "sim.camera": tuple(sorted(CAMERAS)),
}

POSITIVE = ["sim.dt", "sim.max_time", "map.resolution", "perception.period", "planner.num_samples",
            "planner.horizon", "brt.theta_cells"]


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


def _get(cfg: Mapping[str, Any], dotted: str):
    node = cfg
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise ConfigError(f"{dotted}: missing from the configuration")
        node = node[part]
    return node


def _number(cfg, key: str, lo: float | None = None, hi: float | None = None, strict_lo: bool = False,
            optional: bool = False) -> None:
    value = _get(cfg, key)
    if value is None and optional:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value:
        raise ConfigError(f"{key}={value!r}: must be a number")
    if lo is not None and (value <= lo if strict_lo else value < lo):
        raise ConfigError(f"{key}={value!r}: must be {'>' if strict_lo else '>='} {lo}")
    if hi is not None and value > hi:
        raise ConfigError(f"{key}={value!r}: must be <= {hi}")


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


def validate(cfg: Mapping[str, Any]) -> None:
    """Raise :class:`ConfigError` on the first bad value."""
    if _get(cfg, "env.name") == "sequence":
        _sequence(cfg)
    else:
        _scene(cfg)
    seed = cfg.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed={seed!r}: must be a non-negative integer")
    _device(cfg)
    name = _get(cfg, "method.name")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"method.name={name!r}: a method needs a name")
    for key, allowed in CHOICES.items():
        value = _get(cfg, key)
        if value not in allowed:
            raise ConfigError(f"{key}={value!r}: choose from {', '.join(allowed)}")
    for key in POSITIVE:
        _number(cfg, key, 0, strict_lo=True)
    for key in ("robot.v_min", "robot.v_max"):
        _number(cfg, key)
    for key in ("robot.w_max", "robot.d_max", "latency.detector", "latency.brt", "sim.goal_tolerance"):
        _number(cfg, key, 0)
    _number(cfg, "robot.radius", 0, strict_lo=True, optional=True)
    for key in ("method.language", "method.filtered"):
        if not isinstance(_get(cfg, key), bool):
            raise ConfigError(f"{key}={_get(cfg, key)!r}: must be true or false")
    _number(cfg, "latency.timeout", 0, strict_lo=True, optional=True)
    _number(cfg, "planner.temperature", 0, strict_lo=True)
    _number(cfg, "detector.score_threshold", 0, 1)
    r = _get(cfg, "robot")
    if not r["v_min"] <= r["v_max"]:
        raise ConfigError(f"robot.v_min={r['v_min']} exceeds robot.v_max={r['v_max']}")
    sigma = _get(cfg, "planner.noise_sigma")
    if not isinstance(sigma, (list, tuple)) or len(sigma) != 2 or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and x > 0 for x in sigma):
        raise ConfigError(f"planner.noise_sigma={sigma!r}: two positive standard deviations [v, omega]")
    from solvers.costs import TERMS

    for term in _get(cfg, "planner.cost") or {}:
        if term not in TERMS:
            raise ConfigError(f"planner.cost.{term}: unknown cost term; choose from {', '.join(sorted(TERMS))}")
    _brt(cfg)
    _filter(cfg)
    for c in cfg.get("commands") or []:
        if not isinstance(c, Mapping) or "t" not in c or "text" not in c:
            raise ConfigError(f"commands: each entry is {{t: seconds, text: '...'}}, got {c!r}")
        if isinstance(c["t"], bool) or not isinstance(c["t"], (int, float)) or not c["t"] >= 0:
            raise ConfigError(f"commands: t={c['t']!r} must be a time >= 0 s")


def _device(cfg) -> None:
    import re

    name = cfg.get("device", "auto")
    if not isinstance(name, str) or not re.fullmatch(r"auto|cpu|cuda(:\d+)?", name):
        raise ConfigError(f"device={name!r}: choose from {', '.join(ex.DEVICES)} or cuda:N")
    try:
        ex.device(cfg)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _brt(cfg) -> None:
    from pathlib import Path

    b = _get(cfg, "brt")
    if b["backend"] == "grid":
        from solvers.hji.derivatives import SCHEMES

        scheme = _get(cfg, "brt.settings.scheme")
        if scheme not in SCHEMES:
            raise ConfigError(f"brt.settings.scheme={scheme!r}: choose from {', '.join(sorted(SCHEMES))}")
        for key in ("cfl", "tol", "max_tau", "check_every"):
            _number(cfg, f"brt.settings.{key}", 0, strict_lo=True)
        _number(cfg, "brt.settings.margin_cap", 0, strict_lo=True, optional=True)
    checkpoint = b.get("checkpoint")
    if checkpoint is not None and not Path(str(checkpoint)).expanduser().is_file():
        raise ConfigError(f"brt.checkpoint={checkpoint!r}: no such file (write one with `python -m safelang.pretrain brt=neural`)")


def _sequence(cfg) -> None:
    from pathlib import Path

    path = _get(cfg, "env").get("path")
    if not isinstance(path, str) or not (Path(path).expanduser() / "sequence.yaml").is_file():
        raise ConfigError(f"env.path={path!r}: not a recorded sequence (a folder with sequence.yaml; write one with "
                          f"`python -m safelang.record config=NAME --out DIR`)")
    if _get(cfg, "sim.disturbance") != "none":
        raise ConfigError(f"sim.disturbance={_get(cfg, 'sim.disturbance')!r}: a recorded sequence replays its poses; "
                          f"use sim.disturbance=none")
    if cfg["method"]["language"] and _get(cfg, "detector.name") == "semantic" and not (
            Path(path).expanduser() / "segmentation.txt").is_file():
        raise ConfigError(f"detector=semantic reads the simulator's segmentation, which {path} does not have; "
                          f"use detector=owlv2")


def _filter(cfg) -> None:
    _number(cfg, "filter.level", 0, strict_lo=True)
    if "reserve" in cfg["filter"]:
        _number(cfg, "filter.reserve", 0)
    for key in ("filter.substeps", "filter.candidates"):
        value = cfg["filter"].get(key.split(".")[1])
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 2):
            raise ConfigError(f"{key}={value!r}: must be an integer >= 2")
    try:
        minimum = ex.filter_minimum_level(cfg)
    except ValueError as e:
        raise ConfigError(f"robot.radius={ex.robot_radius(cfg)!r}: {e}") from None
    if cfg["filter"]["level"] < minimum:
        raise ConfigError(f"filter.level={cfg['filter']['level']!r}: below the sound minimum {minimum:.3f} m for "
                          f"sim.dt={cfg['sim']['dt']}, map.resolution={cfg['map']['resolution']}, robot speeds and "
                          f"disturbance (README, 'Safety as deployed')")
