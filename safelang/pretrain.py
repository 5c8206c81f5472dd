"""Offline training of the neural value function on an experiment's floor plan (the paper's offline BRT):
``python -m safelang.pretrain brt=neural [config=NAME] [brt.training.steps=N] ...`` writes ``neural_value.pt``
and TensorBoard events into the run folder; ``brt.checkpoint=.../neural_value.pt`` then starts online
fine-tuning from it."""
from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig, OmegaConf

from safelang.run import CONFIG_DIR


@hydra.main(config_path=CONFIG_DIR, config_name="main", version_base="1.3")
def main(cfg: DictConfig) -> None:
    import torch
    from hydra.core.hydra_config import HydraConfig
    from torch.utils.tensorboard import SummaryWriter

    from models.neural_value import MarginField
    from safelang import experiments as ex
    from solvers.grid import signed_distance
    from train.deepreach import TrainSettings, train

    plain = OmegaConf.to_container(cfg, resolve=True)
    if plain["brt"]["backend"] != "neural":
        print("error: brt=neural is needed to train the neural value function (python -m safelang.pretrain brt=neural)",
              file=sys.stderr)
        raise SystemExit(2)
    out = HydraConfig.get().runtime.output_dir
    env = ex.make_env(plain)
    backend = ex.make_backend(plain, env.spec)
    g = signed_distance(env.floor_plan(), backend.grid, robot_radius=ex.robot_radius(plain))
    env.close()
    writer = SummaryWriter(out)
    _, history = train(backend.model, backend.dynamics, MarginField(backend.grid, g),
                       TrainSettings(**plain["brt"]["training"]), writer=writer)
    writer.close()
    torch.save(backend.model.state_dict(), f"{out}/neural_value.pt")
    print(f"trained {history.steps} steps in {history.seconds:.1f} s, final loss {history.loss[-1]:.4f} -> {out}")


if __name__ == "__main__":
    main()
