"""The main job: ``python -m safelang.run [config=NAME] [method=NAME] [key=value ...]`` (Hydra).

With no arguments it runs the default simulation (``config=sim_hallway``) with the full method
(``method=safe_lang``). Each run writes ``results.json``, ``trajectory.csv``, ``plot.png``,
``config.yaml`` and TensorBoard events into its folder (``hydra.run.dir=...`` to choose it; ``-m`` sweeps,
e.g. ``-m method=plan_slam,plan_lang,safe_slam,safe_lang seed=0,1,2``).
"""
from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import hydra  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from safelang.config import ConfigError, validate  # noqa: E402

CONFIG_DIR = str(Path(__file__).resolve().parents[1] / "configs")
log = logging.getLogger("safelang")


def run(cfg: dict, out_dir: str | Path, env=None) -> dict:
    """Validate ``cfg`` (a plain nested dict), run one episode into ``out_dir`` and return its results;
    ``env`` (an :class:`~safelang.env.Env`) replaces the configured environment."""
    import torch

    from safelang.experiments import assemble
    from safelang.runtime.loop import Episode

    from models.hub import ModelUnavailableError
    from safelang.telemetry import write_json

    validate(cfg)
    out = Path(out_dir)
    problem = unwritable(out)
    if problem:
        raise ConfigError(problem)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(cfg)))
    torch.manual_seed(int(cfg["seed"]))
    try:
        episode = Episode(cfg, out, assemble(cfg, env))
    except BaseException as e:              # nothing ran; say so in results.json, then report
        write_json(out / "results.json", {
            "method": cfg["method"]["name"], "scene": cfg["scene"] if env is None else env.name,
            "seed": int(cfg["seed"]), "steps": 0,
            "status": f"failed during set-up: {type(e).__name__}: {' '.join(str(e).split())}", "complete": False})
        if isinstance(e, (ModelUnavailableError, FileNotFoundError)):   # set-up input that is not there
            raise ConfigError(" ".join(str(e).split())) from e
        raise
    progress = bool(cfg["output"].get("progress", False)) and sys.stderr.isatty()
    if cfg["output"].get("profile"):
        from torch.profiler import ProfilerActivity, profile, tensorboard_trace_handler

        activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if torch.cuda.is_available() else [])
        with profile(activities=activities, on_trace_ready=tensorboard_trace_handler(str(out))):
            return episode.run(progress)
    return episode.run(progress)


def unwritable(folder: str | Path) -> str | None:
    """Why a run folder cannot be created and written (``None`` if it can), checked before any work."""
    path = Path(folder).expanduser().absolute()
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        return f"cannot write the run folder {path}: {probe} is a file, not a folder"
    if not os.access(probe, os.W_OK | os.X_OK):
        return f"cannot write the run folder {path}: {probe} is not writable"
    return None


def _run_folder_problem(argv: list[str]) -> str | None:
    """The run-folder check for the CLI, before Hydra creates it (Hydra would fail with a traceback)."""
    keys = ("hydra.sweep.dir=",) if any(a in ("-m", "--multirun") for a in argv) else ("hydra.run.dir=",)
    given = [a.split("=", 1)[1] for a in argv if a.startswith(keys)]
    return unwritable(given[-1] if given else "runs")


@hydra.main(config_path=CONFIG_DIR, config_name="main", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    plain = OmegaConf.to_container(cfg, resolve=True)
    out = HydraConfig.get().runtime.output_dir
    try:
        results = run(plain, out)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    filt, cost = results["filter_active_frac"], results["cost_to_goal"]
    print(f"{results['scene']} / {results['method']} (seed {results['seed']}): reached_goal={results['reached_goal']} "
          f"abides={results['abides']} collided={results['collided']} "
          f"cost_to_goal={'n/a' if cost is None else f'{cost:.2f}'} "
          f"filter_active={'n/a' if filt is None else f'{100 * filt:.1f}%'} -> {out}")


def cli() -> None:
    problem = _run_folder_problem(sys.argv[1:])
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        raise SystemExit(2)
    main()


if __name__ == "__main__":
    cli()
