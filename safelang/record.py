"""Record an RGB-D sequence from the simulator, as a TUM folder (:mod:`safelang.sequence.tum`) or a rosbag
(:mod:`safelang.sequence.bags`):

    python -m safelang.record config=NAME --out PATH [--format tum|rosbag1|rosbag2] [--period S] [key=value ...]

drives the configured episode (method, commands, seed) closed-loop and writes a frame — colour, depth,
segmentation, the camera pose — every ``--period`` seconds of simulated time (default: every control step),
with the intrinsics, the camera mount, the map, the floor plan, the goal and the ground-truth footprints
(``sequence.yaml``; in a bag, on the topics of ``env=ros`` and ``/safelang/sequence``). ``PATH`` is a folder
(``tum``, ``rosbag2``) or a ``.bag`` file (``rosbag1``); the recording episode's own outputs go to
``PATH/run/`` (tum) or ``PATH.run/`` (a bag). Replay it with ``python -m safelang.run env=sequence env.path=PATH``.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from safelang.sequence.tum import FrameRecord, SequenceWriter, box_dict  # noqa: E402


def sequence_meta(env, cfg: dict) -> dict:
    """``sequence.yaml`` for a recording of :class:`~safelang.sim.SimEnv` ``env`` under ``cfg``."""
    from safelang.sim.robot import world_from_camera

    cam = env.camera
    mount = world_from_camera([0.0, 0.0, 0.0], env.pan, env.tilt).numpy()     # the base at the origin
    spec = env.spec
    return {"name": env.name,
            "camera": {"width": cam.width, "height": cam.height, "fx": float(cam.fx), "fy": float(cam.fy),
                       "cx": float(cam.cx), "cy": float(cam.cy)},
            "base_from_camera": mount.tolist(),
            "map": {"origin": list(spec.origin), "resolution": spec.resolution, "shape": list(spec.shape)},
            "goal": [float(g) for g in env.goal],
            "objects": [list(o) for o in env.objects],
            "ground_truth": {"physical": [box_dict(b) for b in env.scene.physical],
                             "semantic": [box_dict(b) for b in env.scene.semantic]},
            "recorded_with": {"method": cfg["method"]["name"], "seed": int(cfg["seed"]), "dt": env.dt,
                              "commands": list(cfg.get("commands") or [])}}


class Recorder:
    """An :class:`~safelang.env.Env` that passes everything to ``env`` and writes a frame into ``writer``
    at reset and whenever ``period`` [s] of simulated time has passed since the last one."""

    def __init__(self, env, writer: SequenceWriter, period: float) -> None:
        self.__dict__.update(_env=env, _writer=writer, _period=float(period), _last=None)

    def __getattr__(self, name: str):
        return getattr(self._env, name)

    def __setattr__(self, name: str, value) -> None:       # e.g. the loop's adversarial ``disturbance``
        setattr(self._env, name, value)

    def reset(self, seed: int | None = 0):
        obs = self._env.reset(seed)
        self.__dict__["_last"] = None
        self._record()
        return obs

    def step(self, action):
        obs = self._env.step(action)
        if self._env.t - self._last >= self._period - 1e-9:
            self._record()
        return obs

    def _record(self) -> None:
        o = self._env.render()
        self._writer.write(FrameRecord(o.t, o.rgb, o.depth, o.segmentation, o.world_from_camera))
        self.__dict__["_last"] = o.t

    def close(self) -> None:
        self._writer.close()
        self._env.close()


def main(argv: list[str] | None = None) -> Path:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="the sequence folder (tum, rosbag2) or .bag file (rosbag1)")
    ap.add_argument("--format", choices=("tum", "rosbag1", "rosbag2"), default="tum")
    ap.add_argument("--storage", choices=("sqlite3", "mcap"), default="sqlite3", help="rosbag2's storage")
    ap.add_argument("--period", type=float, default=None, help="s of simulated time between frames (default: sim.dt)")
    args, overrides = ap.parse_known_args(argv)
    from safelang import experiments as ex
    from safelang.config import ConfigError, compose, validate
    from safelang.run import run, unwritable

    try:
        cfg = compose(*overrides)
        validate(cfg)
        if cfg["env"]["name"] != "sim":
            raise ConfigError("env: only the simulator (env=sim) records sequences")
        problem = unwritable(args.out.parent if args.format == "rosbag1" else args.out)
        if problem:
            raise ConfigError(problem)
        if args.format != "tum" and args.out.exists():
            raise ConfigError(f"--out {args.out}: exists; a bag is written new")
        if args.format == "rosbag1" and args.out.suffix != ".bag":
            raise ConfigError(f"--out {args.out}: a ROS 1 bag is a .bag file")
        period = cfg["sim"]["dt"] if args.period is None else args.period
        if not period > 0:
            raise ConfigError(f"--period={period}: must be > 0 s")
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    env = ex.make_env(cfg)
    meta = sequence_meta(env, cfg)
    if args.format == "tum":
        writer = SequenceWriter(args.out, meta, floor_plan=env.floor_plan())
    else:
        from safelang.sequence.bags import BagWriter

        writer = BagWriter(args.out, args.format, meta, floor_plan=env.floor_plan(), storage=args.storage)
    run_dir = args.out / "run" if args.format == "tum" else Path(f"{args.out}.run")
    results = run(cfg, run_dir, env=Recorder(env, writer, period))
    print(f"recorded {writer.frames} frames of {results['scene']} ({results['steps']} steps, "
          f"reached_goal={results['reached_goal']}) -> {args.out}")
    return args.out


if __name__ == "__main__":
    main()
