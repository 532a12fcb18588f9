# @package extension.cohesion
# Moisture cohesion (SJKR): F = k_c pi a^2 while in contact, for every pair (fruit-fruit, fruit-steel).
# The value below is a typical order of magnitude for a wet fruit (an assumption, not a measurement);
# 0 is neutral. Per pair: pairs: {fjf_steel: {energy_density: ...}}
energy_density: 2.0e+4     # J/m^3, range [0, 1e5]
