# DeepReach-style neural value function, trained on the initial failure set and fine-tuned online.
backend: neural
checkpoint: null           # weights from `python -m train.deepreach brt=neural`: the first update then fine-tunes
theta_cells: 24            # grid used only to sample the margin and to plot the value
network: {hidden: 64, layers: 3, omega: 10.0, tau_max: 2.5, scale: 0.5}   # omega 30 (DeepReach) wiggles in theta and fakes |dV/dtheta| on CPU-sized budgets
training:                  # the first (offline) training on the floor plan
  steps: 800
  pretrain_steps: 100
  batch: 2048
  lr: 1.0e-3
  boundary_weight: 1.0
finetune:                  # each online update: continue from the previous weights and optimiser
  steps: 150
  seconds: 5.0
  focus_fraction: 0.5
calibration:               # rollout-calibrated level shift
  samples: 2048
  horizon: 2.5             # s of rollout against the network's worst-case disturbance
  false_safe_bound: 0.01   # at most 1 % of the states called safe may still reach the failure set
  shift: auto              # subtract the calibrated shift: auto = only when sampled_data does not verify the values
sampled_data:              # verify the network on the grid: lower its values to the held-action (10 Hz) game's
  enabled: true
  band: .inf               # m above filter.level: every node with V > 0 (the network is not trusted anywhere)
