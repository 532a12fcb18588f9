# Calibrated by fjfsim task=calibrate, strategy 'paper'.
# Set: fjf.poisson = 0.35, fjf.shear_modulus = 500000, fjf_fjf.restitution = 0.25, fjf_fjf.static_friction = 0.833611, fjf_fjf.rolling_friction = 0.0536586, fjf_steel.restitution = 0.35, fjf_steel.static_friction = 0.5, fjf_steel.rolling_friction = 0.035; other values from the base material.
# Calibrated at 0.25 x the Rayleigh time step (dt = 0.00018 s in the verification runs): run it at the same (timestep.rayleigh_fraction=0.25).
# Target: angle_of_repose_deg = 29.85 (SD not reported by the paper; 1.0 deg assumed (see the file header))
# Verification: P(|mean - 29.85| <= 2.75) = 0.59 over 5 seeds (mean 27.2, SD 0.91); with 90 % confidence the mean is
# within 3.52 of the target, outside the tolerance 2.75: NOT met.
# NOT met; 33 simulations. Details: calibration.json of the run.
fjf:
  density: 807.87
  poisson: 0.35
  shear_modulus: 500000.0
steel:
  density: 7850.0
  poisson: 0.3
  shear_modulus: 79400000000.0
fjf_fjf:
  restitution: 0.25
  static_friction: 0.8336109709305285
  rolling_friction: 0.05365864884563215
fjf_steel:
  restitution: 0.35
  static_friction: 0.5
  rolling_friction: 0.035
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
