# The reference paper's calibrated FJF parameter set (Shi et al. 2022), SI units.
# Solids have density [kg/m^3], poisson [-], shear_modulus [Pa]; a pair "<a>_<b>" of two solids has
# restitution, static_friction, rolling_friction. Calibrated: fjf.poisson, fjf_fjf.static_friction,
# fjf_steel.static_friction. The other FJF values are the centres of the paper's Table 2 ranges.
# Steel from a handbook; its shear modulus is 79.4 GPa (the paper's 7.94 MPa is a misprint, see ERRATA).
fjf:
  density: 807.87
  poisson: 0.248
  shear_modulus: 4.65e+5
steel:
  density: 7850.0
  poisson: 0.3
  shear_modulus: 7.94e+10
fjf_fjf:
  restitution: 0.25
  static_friction: 0.480
  rolling_friction: 0.045
fjf_steel:
  restitution: 0.35
  static_friction: 0.309
  rolling_friction: 0.035
