# @package extension.kinetic_friction
# Kinetic friction below static: mu(v) = mu_s (r + (1 - r) exp(-v / v_c)). r = 1 is neutral.
kinetic_ratio: 0.7         # mu_k / mu_s, range [0.05, 1]
decay_speed_m_s: 0.02      # v_c [m/s], range [1e-4, 10]
