# Calibrated by fjfsim task=calibrate, strategy 'bayes' on a SYNTHETIC simulator (a demo, not a physical calibration).
# Set: fjf.poisson = 0.422291, fjf.shear_modulus = 409542, fjf_fjf.restitution = 0.311273, fjf_fjf.static_friction = 0.39082, fjf_fjf.rolling_friction = 0.0534955, fjf_steel.restitution = 0.404333, fjf_steel.static_friction = 0.347644, fjf_steel.rolling_friction = 0.0439628; other values from the base material.
# Calibrated at 0.11 x the Rayleigh time step: run it at the same (timestep.rayleigh_fraction=0.11).
# Target: angle_of_repose_deg = 29.85 (SD not reported by the paper; 1.0 deg assumed (see the file header))
# Verification: P(|mean - 29.85| <= 0.5) = 0.94 over 20 seeds (mean 30.11, SD 0.647); with 90 % confidence the mean is
# within 0.51 of the target, outside the tolerance 0.5: NOT met.
# NOT met; 43 simulations. Details: calibration.json of the run.
fjf:
  density: 807.87
  poisson: 0.4222911746328115
  shear_modulus: 409541.9613692233
steel:
  density: 7850.0
  poisson: 0.3
  shear_modulus: 79400000000.0
fjf_fjf:
  restitution: 0.31127278800612945
  static_friction: 0.3908203255681142
  rolling_friction: 0.05349545968395036
fjf_steel:
  restitution: 0.40433263081065024
  static_friction: 0.34764412471518585
  rolling_friction: 0.04396284140902941
