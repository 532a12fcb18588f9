# @package hydra.launcher
# The default multirun launcher: joblib processes on this machine, one simulation per core
# (Warp runs CPU kernels single-threaded). Raise n_jobs on a machine with more cores.
defaults:
  - joblib
n_jobs: 2
