# The eight factors of the paper's Table 2 (Plackett-Burman levels), by label: the material path each
# sets and its screening range [low, high] (SI units). Override one with e.g. calibration.factors.D.high=0.8,
# choose a subset with calibration.use=[A,D,G].
# A: the paper's upper level 0.5 is the incompressible limit, outside the engine's open interval
# (-1, 0.5) for Poisson's ratio; 0.49 is used, with the centre kept at the paper's 0.35.
A: {path: fjf.poisson, low: 0.2, high: 0.49, center: 0.35}
B: {path: fjf.shear_modulus, low: 3.0e4, high: 9.0e5}
C: {path: fjf_fjf.restitution, low: 0.1, high: 0.4}
D: {path: fjf_fjf.static_friction, low: 0.3, high: 0.9}
E: {path: fjf_fjf.rolling_friction, low: 0.03, high: 0.06}
F: {path: fjf_steel.restitution, low: 0.2, high: 0.5}
G: {path: fjf_steel.static_friction, low: 0.3, high: 0.7}
H: {path: fjf_steel.rolling_friction, low: 0.02, high: 0.05}
