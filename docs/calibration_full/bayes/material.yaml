# Calibrated by fjfsim task=calibrate, strategy 'bayes'.
# Set: fjf.poisson = 0.24797, fjf.shear_modulus = 330331, fjf_fjf.restitution = 0.132268, fjf_fjf.static_friction = 0.89799, fjf_fjf.rolling_friction = 0.0559354, fjf_steel.restitution = 0.20692, fjf_steel.static_friction = 0.618845, fjf_steel.rolling_friction = 0.021629; other values from the base material.
# Calibrated at 0.11 x the Rayleigh time step (dt = 9.89e-05 s in the verification runs): run it at the same (timestep.rayleigh_fraction=0.11).
# Target: angle_of_repose_deg = 29.85 (SD not reported by the paper; 1.0 deg assumed (see the file header))
# Verification: P(|mean - 29.85| <= 0.5) = 0.40 over 10 seeds (mean 29.52, SD 2.68); with 90 % confidence the mean is
# within 1.88 of the target, outside the tolerance 0.5: NOT met.
# NOT met; 29 simulations. Details: calibration.json of the run.
fjf:
  density: 807.87
  poisson: 0.24796999927220836
  shear_modulus: 330331.44206304324
steel:
  density: 7850.0
  poisson: 0.3
  shear_modulus: 79400000000.0
fjf_fjf:
  restitution: 0.13226812894971055
  static_friction: 0.8979895964161417
  rolling_friction: 0.0559353807351032
fjf_steel:
  restitution: 0.2069195029420508
  static_friction: 0.6188450890446978
  rolling_friction: 0.02162902287070688
