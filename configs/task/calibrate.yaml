# Calibrate material parameters: fjfsim task=calibrate calibration=<paper|bayes|multi> +scene=repose
# The target is a measured-data row (calibration.data, default paper); see docs/calibration.md.
# Writes calibration.json, calibration.md with plots and <material_name>.yaml into Hydra's run dir.
defaults:
  - /calibration@_global_.calibration: paper

name: calibrate
