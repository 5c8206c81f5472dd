# safelang's top-level config: `python -m safelang.run config=NAME method=NAME brt=grid ...`
defaults:
  - config: sim_hallway      # the experiment: sim_hallway | sim_home_gym | household | hardware
  - env: sim                 # sim (MuJoCo, closed loop) | sequence (a recorded RGB-D log, env.path=DIR)
  - method: safe_lang        # plan_slam | plan_lang | safe_slam | safe_lang
  - brt: grid                # the value-function backend
  - detector: semantic       # semantic (simulation) | owlv2
  - planner: mppi           # mppi (ours: cost-to-go, tube-aware) | paper (the paper's Euclidean-goal MPPI)
  - base: config             # the robot's base: config (the experiment's own: ideal in simulation, the Kobuki on
                             # config=hardware) | ideal (exact pose, instant actuation) | kobuki (delay, acceleration
                             # limits, pose error, the LoCoBot's speeds)
  - _self_

seed: 0
device: auto                 # auto (CUDA when present) | cpu | cuda | cuda:N: the solver, MPPI, neural value, detector
output:
  tensorboard: true
  profile: false             # torch.profiler trace into the run folder (TensorBoard's profiler tab)
  progress: true

hydra:
  run:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${scene}_${method.name}_s${seed}
  sweep:
    dir: runs/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${scene}_${method.name}_s${seed}
  job:
    chdir: false
