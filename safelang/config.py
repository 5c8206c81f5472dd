"""Checks a resolved run configuration: every enumerated value is one of its allowed options."""
from __future__ import annotations

from typing import Any, Mapping

from safelang.experiments import METHODS
from safelang.sim import available_scenes
from safelang.sim.robot import CAMERAS

CHOICES: dict[str, list[str]] = {
    "method.name": sorted(METHODS),
    "brt.backend": ["grid", "neural"],
    "detector.name": ["owlv2", "semantic"],
    "perception.region": ["box", "mask"],
    "perception.mapping": ["depth", "floor_plan"],
    "latency.clock": ["fixed", "measured", "realtime"],
    "filter.mode": ["closest", "switch"],
    "sim.disturbance": ["adversarial", "none", "uniform"],
    "sim.camera": sorted(CAMERAS),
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


def validate(cfg: Mapping[str, Any]) -> None:
    """Raise :class:`ConfigError` on the first bad value."""
    scenes = available_scenes()
    if cfg.get("scene") not in scenes:
        raise ConfigError(f"scene={cfg.get('scene')!r}: choose from {', '.join(scenes)}")
    for key, allowed in CHOICES.items():
        value = _get(cfg, key)
        if value not in allowed:
            raise ConfigError(f"{key}={value!r}: choose from {', '.join(allowed)}")
    for key in POSITIVE:
        value = _get(cfg, key)
        if not isinstance(value, (int, float)) or not value > 0:
            raise ConfigError(f"{key}={value!r}: must be a positive number")
    r = _get(cfg, "robot")
    if not r["v_min"] <= r["v_max"]:
        raise ConfigError(f"robot.v_min={r['v_min']} exceeds robot.v_max={r['v_max']}")
    planner_map = cfg["method"].get("planner_map")
    if planner_map not in (None, "inferred", "slam"):
        raise ConfigError(f"method.planner_map={planner_map!r}: choose from inferred, slam")
    for c in cfg.get("commands") or []:
        if not isinstance(c, Mapping) or "t" not in c or "text" not in c:
            raise ConfigError(f"commands: each entry is {{t: seconds, text: '...'}}, got {c!r}")
