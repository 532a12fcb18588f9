# Bayesian calibration with a Gaussian-process surrogate of the mean response over all factors at once, the
# seed-to-seed noise of each fidelity and the offset between fidelities modelled (fjfsim/calibration/bayesian.py).
# Every point keeps the seed sequence base_seed + 0, 1, ... (common random numbers): its first verification seeds
# at the top fidelity are its verification, judged once when all are done. Each step adds seeds where a
# verification is most likely to pass per simulation still needed, or explores where the expected gain in closeness
# to the target is largest, at the fidelity whose run tells most about the top fidelity per unit of cost; it stops
# when a verification passes.
#   fjfsim task=calibrate calibration=bayes +scene=repose
#   fjfsim task=calibrate calibration=bayes calibration/fidelities=repose_small_full +scene=repose   # small heaps to screen
defaults:
  - factors: table2
  - fidelities: single
  - shared@_here_: common
  - _self_

name: bayes
material_name: calibrated_bayes
verification_seeds: auto  # the fewest seeds with which a point on target passes with probability 0.8, at the fitted noise
settings:
  n_init: 3               # initial runs at the cheapest fidelity: the centre twice (seeds 0 and 1), then a Latin hypercube
  replicates: 1           # seeds per exploration run
  max_simulations: 60     # budget in top-fidelity simulations (a cheaper run counts its cost)
  verify_ratio: 0.5       # add verification seeds at a point once P(pass) >= this x the best P(pass) the noise allows
  batch: ${..n_jobs}      # simulations per step: one per local core
  min_verification_seeds: 5    # the fewest seeds verification_seeds=auto asks for (the paper's 5)
  max_verification_seeds: 20   # the most
  centre_weight: 0.02     # preference for settings near the centre of the ranges
  candidates: 2048
  noise_sd: null          # seed-to-seed SD of the response; null: fitted (per fidelity)
  seed: 0                 # initial design and candidates (not the simulations: those use the top-level seed)
