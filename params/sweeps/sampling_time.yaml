# Sampling time: every ILC law at dt = 1, 0.5 and 0.25 ms (the reference grid, the plant
# step and the controller's rate together), 15 iterations, the default nominal model.
#   scripts/sweep.sh params/sweeps/sampling_time.yaml --out runs/sweep_dt --report
laws: [fuzzy_adaptive_ilc, pd_ilc, d_ilc, ocl_pd_ilc]
iterations: 15
grid:
  path.dt: [0.001, 0.0005, 0.00025]
