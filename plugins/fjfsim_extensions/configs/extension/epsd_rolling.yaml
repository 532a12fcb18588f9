# @package extension.epsd_rolling
# EPSD rolling resistance (EDEM/LIGGGHTS type C) in place of the constant torque.
# k_r = k_n mu_r^2 R*^2 / compliance (k_n = dF_n/d delta); compliance 0 is the constant torque (neutral);
# 2/3 gives the k_r of LIGGGHTS epsd2 (2.25 x its secant Hertz stiffness).
compliance: 0.6667         # range [0, 20]
damping_ratio: 0.3         # eta_r, range [0, 2]
