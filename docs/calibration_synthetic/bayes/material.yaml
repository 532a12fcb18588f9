# Calibrated by fjfsim task=calibrate, strategy 'bayes' on a SYNTHETIC simulator (a demo, not a physical calibration).
# Set: fjf.poisson = 0.447917, fjf.shear_modulus = 334400, fjf_fjf.restitution = 0.255221, fjf_fjf.static_friction = 0.390599, fjf_fjf.rolling_friction = 0.0467798, fjf_steel.restitution = 0.404371, fjf_steel.static_friction = 0.36286, fjf_steel.rolling_friction = 0.0445251; other values from the base material.
# Calibrated at 0.11 x the Rayleigh time step: run it at the same (timestep.rayleigh_fraction=0.11).
# Target: angle_of_repose_deg = 29.85 (SD not reported by the paper; 1.0 deg assumed (see the file header))
# Verification: P(|mean - 29.85| <= 0.5) = 1.00 over 20 seeds (mean 30.01, SD 0.454); with 90 % confidence the mean is
# within 0.332 of the target, inside the tolerance 0.5: met.
# Met; 59 simulations. Details: calibration.json of the run.
fjf:
  density: 807.87
  poisson: 0.44791713412021034
  shear_modulus: 334400.390282337
steel:
  density: 7850.0
  poisson: 0.3
  shear_modulus: 79400000000.0
fjf_fjf:
  restitution: 0.25522122461815694
  static_friction: 0.39059947566447684
  rolling_friction: 0.046779784524390695
fjf_steel:
  restitution: 0.40437097025525065
  static_friction: 0.36285981173663523
  rolling_friction: 0.04452507753211992
