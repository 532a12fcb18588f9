"""Elastic-plastic spring-dashpot rolling resistance (EDEM/LIGGGHTS "type C", EPSD; rolling slot).

After Ai, Chen, Rotter & Ooi (2011, Powder Technol. 206:269) as in LIGGGHTS ``rolling_friction epsd``:
a rolling spring M_k += -k_r (omega_rel,t dt) with k_r = k_n mu_r^2 R*^2 / c, capped at the
plastic limit |M_k| <= mu_r R* F_n (then the spring holds the limit), plus a viscous
M_d = -eta_r 2 sqrt(I_r k_r) omega_rel,t while below the limit (I_r = m* R*^2).
omega_rel,t is the relative angular velocity omega_i - omega_j in the tangent plane and c the
rolling compliance. k_n here is the Hertz tangent stiffness dF_n/d delta = 2 E* a; LIGGGHTS
``epsd2`` writes k_r = 2.25 k_n mu_r^2 R*^2 with its secant k_n = F_n / delta = 4/3 E* a, which is
c = 2/3, the default (Ai et al.'s 2.25 with the tangent stiffness would be c = 0.444). The torque acts on
each body as +-M (a couple), in place of the constant torque.

Compliance c = 0 is the rigid-plastic limit (an infinitely stiff spring reaches the cap at once):
it is handed back to the constant-torque model (EDEM type A), so c = 0 is neutral.
"""

from __future__ import annotations

import warp as wp

from fjfsim.contact import SubModel, rotate_history
from fjfsim.extensions import Extension, ExtensionParameter


@wp.func
def epsd_rolling(params: wp.array2d(dtype=float), pair: int, rolling_friction: float, normal_force: float,
                 normal_stiffness: float, radius_eff: float, mass_eff: float, rolling_rate: wp.vec3, normal: wp.vec3,
                 arm_i: wp.vec3, arm_j: wp.vec3, rolling_state: wp.vec3, dt: float):
    """EPSD torque on i [N m], no resistance (or the constant torque's at c = 0), and the new spring torque."""
    compliance = params[pair, 0]
    if compliance <= 0.0 or rolling_friction <= 0.0:
        load = rolling_friction * wp.max(normal_force, 0.0)
        return wp.vec3(0.0), load * wp.length(arm_i), load * wp.length(arm_j), wp.vec3(0.0)
    w = rolling_rate - wp.dot(rolling_rate, normal) * normal
    r2 = radius_eff * radius_eff
    k_r = normal_stiffness * rolling_friction * rolling_friction * r2 / compliance
    spring = rotate_history(rolling_state, normal) - k_r * dt * w
    limit = rolling_friction * radius_eff * wp.max(normal_force, 0.0)
    magnitude = wp.length(spring)
    torque = spring
    if magnitude > limit:
        if magnitude > 0.0:
            spring = spring * (limit / magnitude)
        torque = spring
    else:
        torque = spring - params[pair, 1] * 2.0 * wp.sqrt(mass_eff * r2 * k_r) * w
    return torque, 0.0, 0.0, spring


class EpsdRolling(Extension):
    slot = "rolling"
    sub_model = SubModel("epsd", epsd_rolling, n_params=2, state_size=3)
    description = "elastic-plastic spring-dashpot rolling resistance (type C) in place of the constant torque"
    parameters = (
        ExtensionParameter("compliance", "-", neutral=0.0, default=0.6667, low=0.0, high=20.0,
                           description="c in k_r = k_n mu_r^2 R*^2 / c; 0 is the constant torque (type A)"),
        ExtensionParameter("damping_ratio", "-", neutral=0.3, default=0.3, low=0.0, high=2.0,
                           description="viscous rolling damping ratio eta_r", fitted=False),
    )

    def pack(self, values, pair):
        return (values["compliance"], values["damping_ratio"])
