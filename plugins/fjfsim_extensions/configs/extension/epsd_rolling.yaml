# @package extension.epsd_rolling
# EPSD rolling resistance (EDEM/LIGGGHTS type C) in place of the constant torque.
# k_r = k_n mu_r^2 R*^2 / compliance; compliance 0 is the constant torque (neutral); 0.444 is Ai et al.'s 2.25 factor.
compliance: 0.444          # range [0, 20]
damping_ratio: 0.3         # eta_r, range [0, 2]
