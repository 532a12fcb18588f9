# @package _global_
# Diagnose the model against measured data: what it gets wrong (a mis-set base parameter, a missing physical
# effect), how sure the data are, and what to measure next.
#   fjfsim task=diagnose data=<file.yaml|file.csv>     (format: fjfsim/runs/measured.py, docs/diagnosis.md)
#   fjfsim task=diagnose data=demo_synthetic           (shipped synthetic single-particle demonstration)
#   fjfsim task=diagnose data=demo_bulk                (shipped synthetic groove + repose demonstration)
#   fjfsim task=diagnose data=demo_bulk_lab            (the same at lab sizes: a 400-fruit heap, the default groove)
#   fjfsim task=diagnose data=paper                    (the paper's repose angle and flow-test errors)
# Writes diagnosis.json, diagnosis.md and PNG plots into Hydra's run dir.
defaults:
  - /calibration/factors@diagnosis.parameters: table2   # base-parameter candidates: the calibration factors
  - _self_

task:
  name: diagnose
data: ???                   # measured-data file, or the name of a shipped one (fjfsim/data/measured/<name>.yaml)
diagnosis:
  use: null                 # labels of diagnosis.parameters to use (e.g. [D, G]); null: all; []: no base parameters
  candidates: null          # extension names to test; null: every registered extension; []: none
  replicates: 3             # seeds per condition of a stochastic scene, >= 2 (a deterministic scene runs one)
  alpha: 0.05               # chance of naming a cause when the base model is right (split over steps and candidates)
  pair_alpha_fraction: 0.2  # the part of alpha spent on pairs of causes that only work together
  max_causes: 3             # most causes named
  max_points: 12            # most simulated values per candidate (its range ends and null value included)
  beyond_range: 2           # range widths a base parameter lowest at a range end is profiled past it (0: walls)
  refine_rounds: 4          # simulate a fitted optimum and refit, at most this often per fit
  refine_top: 3             # candidates of a step fitted with simulations (the rest on surrogates)
  loo_up_to: 20             # leave-one-condition-out up to this many conditions, else `folds` interleaved folds
  folds: 10
  max_particles: null       # largest n_particles a data row may ask (null: twice the scene's default size)
  min_conditions: 3         # fewer: residuals and goodness of fit only (no cross-validation, no cause)
  search_budget_s: null     # seconds for the searches after the selection (null: 10 % of the time so far, >= 5 s)
  fidelity:                 # cheap twins: a row asking >= 2x a twin's fruit runs the candidates on it, corrected
    groove:                 # by runs at the data's size (fjfsim/diagnosis/fidelity.py); {}: every row at its size
      n_particles: 100
      chute_length_m: 0.6
      reservoir_length_m: 0.2
    repose:
      n_particles: 200
  separation:               # the measurement that would tell indistinguishable causes apart
    scenes: null            # scenes searched (null: every registered scene with declared conditions)
    points: 5               # values of each condition variable across its range (Scene.conditions)
    planned_repeats: 5      # repeats of the planned measurement (sets its SE)
    max_simulations: 300    # simulations the search may spend
    scene_overrides: {}     # parameters of scenes the data do not hold (e.g. {repose: {n_particles: 300}})
    top: 5                  # measurements listed per pair
  store: outputs/fjfsim_results.sqlite   # SQLite result store shared with calibrations; null: one in the run dir
  n_jobs: 2                 # simulations at once on local cores (1: in this process)
