# Calibration against several measurements at once with an identifiability report:
#   fjfsim task=calibrate calibration=multi calibration.data_file=<measurements.csv>
# The CSV (see fjfsim/data/example_measurements.csv) has columns scene, observable, value, tolerance,
# optional name and scene.<param> (e.g. scene.incline_deg). Each scene's parameters are its config
# (scene/<name>.yaml; for the scene chosen with +scene=..., that config with its overrides) updated
# with the row's scene.<param> values.
defaults:
  - factors: table2
  - shared@_here_: common
  - _self_

name: multi
data_file: ???            # required
use: [A, D, G]            # the paper's significant factors; a quadratic design in all 8 would need 90 runs
material_name: calibrated_multi
settings:
  design: ccd             # ccd (rotatable), box_behnken or lhs (Latin hypercube of n_runs points)
  n_runs: 20              # lhs only
  n_center: 6
  replicates: 1
  reduce_model: false
  weight_centre: 0.001
  seed: 0
