# Bayesian optimisation with a Gaussian-process surrogate of the mean response over all factors at once.
# Every point keeps the seed sequence base_seed + 0, 1, ...: its first verification_seeds runs are its
# verification, judged once when all are done. Each step adds seeds where a verification is most likely
# to pass per simulation still needed (or explores where the expected gain in closeness to the target is
# largest); it stops when a verification passes (|mean - target| <= tolerance).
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
  n_init: 3               # initial runs: the centre twice (seeds 0 and 1), then a Latin hypercube
  replicates: 1           # seeds per exploration run
  max_simulations: 60
  verify_ratio: 0.5       # add verification seeds at a point once P(pass) >= this x the best P(pass) the noise allows
  verify_batch: 1         # verification seeds added at a time (2 keeps both local cores busy, at times a seed more)
  centre_weight: 0.02     # preference for settings near the centre of the ranges
  candidates: 2048
  noise_sd: null          # seed-to-seed SD of the response; null: fitted
  seed: 0                 # initial design and candidates (not the simulations: those use the top-level seed)
