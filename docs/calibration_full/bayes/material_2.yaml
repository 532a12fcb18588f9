# Calibrated by fjfsim task=calibrate, strategy 'bayes'.
# Set: fjf.poisson = 0.221749, fjf.shear_modulus = 665445, fjf_fjf.restitution = 0.152517, fjf_fjf.static_friction = 0.867857, fjf_fjf.rolling_friction = 0.0446177, fjf_steel.restitution = 0.294059, fjf_steel.static_friction = 0.688309, fjf_steel.rolling_friction = 0.026143; other values from the base material.
# Calibrated at 0.25 x the Rayleigh time step (dt = 0.000159 s in the verification runs): run it at the same (timestep.rayleigh_fraction=0.25).
# Target: angle_of_repose_deg = 29.85 (SD not reported by the paper; 1.0 deg assumed (see the file header))
# Verification: P(|mean - 29.85| <= 2.75) = 0.95 over 6 seeds (mean 29.23, SD 2.44); with 90 % confidence the mean is
# within 2.63 of the target, inside the tolerance 2.75: met.
# Met; 19 simulations. Details: calibration.json of the run.
fjf:
  density: 807.87
  poisson: 0.22174874265348746
  shear_modulus: 665445.0675710238
steel:
  density: 7850.0
  poisson: 0.3
  shear_modulus: 79400000000.0
fjf_fjf:
  restitution: 0.1525174785823381
  static_friction: 0.8678572197239973
  rolling_friction: 0.04461774855488372
fjf_steel:
  restitution: 0.2940590943136318
  static_friction: 0.6883085472613482
  rolling_friction: 0.026143033253223768
pu_belt:
  density: 1200.0
  poisson: 0.45
  shear_modulus: 10000000.0
rubber:
  density: 1100.0
  poisson: 0.47
  shear_modulus: 1000000.0
fjf_pu_belt:
  restitution: 0.3
  static_friction: 0.5
  rolling_friction: 0.04
fjf_rubber:
  restitution: 0.2
  static_friction: 0.8
  rolling_friction: 0.06
