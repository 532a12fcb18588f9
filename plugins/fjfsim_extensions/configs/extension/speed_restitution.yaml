# @package extension.speed_restitution
# Restitution falling with impact speed: e = e_0 (max(v, v_ref) / v_ref)^-alpha, e_0 the pair's restitution.
# alpha = 0 is neutral.
speed_exponent: 0.25       # alpha, range [0, 1] (1/4: elastic-plastic impact theory)
reference_speed_m_s: 1.0   # v_ref [m/s], range [0.01, 20]: e = e_0 up to this impact speed
