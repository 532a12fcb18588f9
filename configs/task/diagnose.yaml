# @package _global_
# Diagnose the model against measured data: what it gets wrong, which model extension explains it, the gain.
#   fjfsim task=diagnose data=<file.yaml|file.csv>     (format: fjfsim/measured.py, docs/diagnosis.md)
#   fjfsim task=diagnose data=demo_synthetic           (shipped synthetic demonstration, ~2 min on 2 cores)
# Writes diagnosis.json, diagnosis.md and PNG plots into Hydra's run dir.
task:
  name: diagnose
data: ???                   # measured-data file, or the name of a shipped one (fjfsim/data/measured/<name>.yaml)
diagnosis:
  replicates: 3             # seeds per condition for the base model (deterministic conditions: candidates use 1)
  alpha: 0.05               # significance level (Bonferroni-split over the candidates for naming a cause)
  candidates: null          # extension names to test; null: every registered extension
  grid_levels: 10           # grid points per side of neutral: 1, 1/2, ..., 2^-(levels-1) of the way to the range end
  refine_rounds: 3          # simulate the fitted optimum and refit, at most this often
  loo_up_to: 20             # leave-one-condition-out up to this many conditions, else `folds` interleaved folds
  folds: 10
  min_conditions: 3         # fewer: residuals and goodness of fit only (no cross-validation, no cause)
  separation_relative_se: 0.05  # assumed SE (fraction of the value) of an observable the data do not hold
  separation_top: 5         # separating measurements listed per pair of indistinguishable causes
  store: outputs/fjfsim_results.sqlite   # SQLite result store shared with calibrations; null: one in the run dir
  n_jobs: 2                 # simulations at once on local cores (1: in this process)
