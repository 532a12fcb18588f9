# Calibrated by fjfsim task=calibrate, strategy 'paper'.
# Set: fjf.poisson = 0.350246, fjf.shear_modulus = 465000, fjf_fjf.restitution = 0.25, fjf_fjf.static_friction = 0.675, fjf_fjf.rolling_friction = 0.045, fjf_steel.restitution = 0.35, fjf_steel.static_friction = 0.5, fjf_steel.rolling_friction = 0.035; other values from the base material.
# Verification: angle_of_repose_deg 24.72 +/- 2.31 over 5 seeds, target 29.85 +/- 0.5; NOT met.
# 35 simulations. Details: calibration.json of the run.
fjf:
  density: 807.87
  poisson: 0.35024578773578685
  shear_modulus: 465000.0
steel:
  density: 7850.0
  poisson: 0.3
  shear_modulus: 79400000000.0
fjf_fjf:
  restitution: 0.25
  static_friction: 0.6749999999220091
  rolling_friction: 0.045
fjf_steel:
  restitution: 0.35
  static_friction: 0.5
  rolling_friction: 0.035
