# Bayesian optimisation with a Gaussian-process surrogate of the mean response over all factors at once:
# simulate where a 5-seed verification is most likely to pass (or expected to get closest), verify as soon
# as passing is likely, stop when a verification passes (|mean - target| <= tolerance).
#   fjfsim task=calibrate calibration=bayes +scene=repose
defaults:
  - factors: table2
  - shared@_here_: common
  - _self_

name: bayes
observable: angle_of_repose_deg
target: 29.85
tolerance: 0.5
material_name: calibrated_bayes
settings:
  n_init: 4               # initial runs: the centre twice, then a Latin hypercube
  replicates: 1           # seeds per exploration run
  max_simulations: 60
  verify_ratio: 0.6       # verify once P(pass) >= this x the best P(pass) the noise allows
  verify_batch: 2         # verification seeds at a time; a verification that cannot pass any more stops early
  abort_probability: 0.05
  centre_weight: 0.02     # preference for settings near the centre of the ranges
  candidates: 2048
  noise_sd: null          # seed-to-seed SD of the response; null: fitted
  seed: 0                 # initial design and candidates (not the simulations: those use the top-level seed)
