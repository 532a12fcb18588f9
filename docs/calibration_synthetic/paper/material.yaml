# Calibrated by fjfsim task=calibrate, strategy 'paper' on a SYNTHETIC simulator (a demo, not a physical calibration).
# Set: fjf.poisson = 0.398989, fjf.shear_modulus = 465000, fjf_fjf.restitution = 0.25, fjf_fjf.static_friction = 0.394776, fjf_fjf.rolling_friction = 0.045, fjf_steel.restitution = 0.35, fjf_steel.static_friction = 0.33715, fjf_steel.rolling_friction = 0.035; other values from the base material.
# Calibrated at 0.11 x the Rayleigh time step: run it at the same (timestep.rayleigh_fraction=0.11).
# Target: angle_of_repose_deg = 29.85 (SD not reported by the paper; 1.0 deg assumed (see the file header))
# Verification: P(|mean - 29.85| <= 0.5) = 0.69 over 5 seeds (mean 30.2, SD 0.571); with 90 % confidence the mean is
# within 0.895 of the target, outside the tolerance 0.5: NOT met.
# NOT met; 41 simulations. Details: calibration.json of the run.
fjf:
  density: 807.87
  poisson: 0.3989889609275927
  shear_modulus: 465000.0
steel:
  density: 7850.0
  poisson: 0.3
  shear_modulus: 79400000000.0
fjf_fjf:
  restitution: 0.25
  static_friction: 0.39477638668561976
  rolling_friction: 0.045
fjf_steel:
  restitution: 0.35
  static_friction: 0.3371499627405077
  rolling_friction: 0.035
