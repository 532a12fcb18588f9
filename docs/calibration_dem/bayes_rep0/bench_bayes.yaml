# Calibrated by fjfsim task=calibrate, strategy 'bayes'.
# Set: fjf.poisson = 0.214315, fjf.shear_modulus = 629044, fjf_fjf.restitution = 0.195943, fjf_fjf.static_friction = 0.828038, fjf_fjf.rolling_friction = 0.0462994, fjf_steel.restitution = 0.299691, fjf_steel.static_friction = 0.679528, fjf_steel.rolling_friction = 0.0261983; other values from the base material.
# Verification: angle_of_repose_deg 30.58 +/- 2.79 over 5 seeds, target 29.85 +/- 0.5; NOT met.
# 28 simulations. Details: calibration.json of the run.
fjf:
  density: 807.87
  poisson: 0.21431458285182037
  shear_modulus: 629044.1730794839
steel:
  density: 7850.0
  poisson: 0.3
  shear_modulus: 79400000000.0
fjf_fjf:
  restitution: 0.19594336288955622
  static_friction: 0.8280381105673904
  rolling_friction: 0.04629942397705726
fjf_steel:
  restitution: 0.29969119021354496
  static_friction: 0.6795283924939028
  rolling_friction: 0.02619827429716167
