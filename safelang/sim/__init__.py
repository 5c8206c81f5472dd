"""MuJoCo simulation: scenes as data, the robot and its RGB-D camera, ground-truth failure sets."""
from safelang.env import GroundTruth, Observation
from safelang.sim.env import SimEnv
from safelang.sim.scenes import Scene, available_scenes, load_scene

__all__ = ["GroundTruth", "Observation", "Scene", "SimEnv", "available_scenes", "load_scene"]
