# Grid HJI backend: the node grid has one node per map cell; settings are solvers.hji.HJISolver's.
backend: grid
theta_cells: 36
cache: ${oc.env:SAFELANG_CACHE,'~/.cache/safelang'}/brt  # the first (floor-plan) solve is kept here and read back; null: always solve
settings:
  scheme: weno3            # upwind1 | eno2 | weno3 | weno5
  time_order: 2            # TVD-RK order. The tube is integrated to a steady state, whose fixed point does not
                           # depend on the order: RK2 takes 2 stages a step instead of 3 (1.5x faster) and agrees in
                           # sign with RK3 on 99.97 % of nodes (hallway, floor plan + every semantic object; the
                           # difference, <= 1.2 cm on |V| < 0.2, is RK3's own step-to-step jitter there)
  cfl: 0.75
  tol: 1.0e-3              # max |dV| per check_every seconds of tau, on the band |V| < band
  convergence: band        # band | global
  band: 0.2
  check_every: 0.5
  max_tau: 22.0            # the rug's tube still grows until tau ~ 20 s (a snapshot at 15 s is up to 0.12 m optimistic);
                           # after that the scheme limit-cycles by +-5 mm near the filter level instead of settling
  envelope: 2.0            # so a solve stops once the lowest values of two successive 2 s spans of tau agree (the
                           # cycle has settled) and publishes that envelope; one that gives up at max_tau publishes
                           # its last 2 s' envelope: within 4.5 mm of the one over 30-40 s
  margin_cap: 0.5          # exact for every level below the cap; the filter acts near 0.1
  local: auto              # warm starts recompute a growing window around the change (eager step) or the whole
                           # grid (compiled step: one shape, compiled once)
  compile: ${oc.decode:${oc.env:SAFELANG_COMPILE,true}}   # torch.compile the RK step: ~5x faster per step on
                           # the CPU; ~10 s to compile once per grid shape and machine (inductor's disk cache;
                           # the first update compiles before the robot starts); eager if it cannot compile
sampled_data:              # correct the solution to the value of the held-action (10 Hz) game near the filter level
  enabled: true
  band: 0.3                # m above filter.level: the nodes corrected (the rest do not change what the filter does)
