# The paper's workflow (Shi et al. 2022): Plackett-Burman screening of the factors -> ANOVA ->
# steepest ascent along the significant ones -> rotatable central composite design in the bracket of the
# target -> quadratic response surface -> setting that hits the target -> verification runs (5 seeds, as the paper).
# Every run at the top fidelity of calibration.fidelities (default: the scene as configured).
#   fjfsim task=calibrate calibration=paper +scene=repose
defaults:
  - factors: table2
  - fidelities: single
  - shared@_here_: common
  - _self_

name: paper
material_name: calibrated_paper
settings:
  n_dummy: 3              # dummy columns of the 12-run Plackett-Burman design (the paper: I, J, K)
  n_center_screening: 1
  screening_replicates: 1
  alpha: 0.05             # significance level (screening and model reduction)
  min_factors: 2          # factors carried into the central composite design
  max_factors: 3
  ascent_step: 0.25       # coded step per path run of the factor with the largest effect
  ascent_steps: 4         # path runs after the centre (reaching the edge of the range)
  ccd_alpha: rotatable
  ccd_center: 6
  ccd_replicates: 1
  reduce_model: true      # drop non-significant terms (hierarchically) before solving for the target
