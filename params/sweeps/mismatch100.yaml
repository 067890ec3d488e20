# The study's mismatch sweep (docs/sweeps.md, "Across 100 mismatch draws"): every ILC law
# on the same 100 draws of the controller's nominal model, each mass uniformly within
# +-15 % of the truth (robot.yaml), 15 iterations each; the plant is the true robot.
#   scripts/sweep.sh params/sweeps/mismatch100.yaml --out runs/sweep_mismatch100 --report
#   scripts/sweep.sh study runs/sweep_mismatch100 --docs docs
laws: [fuzzy_adaptive_ilc, pd_ilc, d_ilc, ocl_pd_ilc, noilc]
iterations: 15
draws:
  count: 100
  seed: 2023
  parameters:
    nominal.mismatch.m_b: {uniform: [0.85, 1.15]}
    nominal.mismatch.m_l: {uniform: [0.85, 1.15]}
    nominal.mismatch.m_1: {uniform: [0.85, 1.15]}
    nominal.mismatch.m_2: {uniform: [0.85, 1.15]}
