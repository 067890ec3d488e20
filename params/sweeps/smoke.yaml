# Smoke sweep: 2 laws x 3 mismatch draws x 2 iterations (6 points, well under a minute).
#   scripts/sweep.sh params/sweeps/smoke.yaml --out runs/sweep_smoke
laws: [fuzzy_adaptive_ilc, pd_ilc]
iterations: 2
draws:
  count: 3
  seed: 2023
  parameters:                  # the controller's nominal masses, each +-15 % of the truth
    nominal.mismatch.m_b: {uniform: [0.85, 1.15]}
    nominal.mismatch.m_l: {uniform: [0.85, 1.15]}
    nominal.mismatch.m_1: {uniform: [0.85, 1.15]}
    nominal.mismatch.m_2: {uniform: [0.85, 1.15]}
