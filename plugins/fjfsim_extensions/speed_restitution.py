"""Restitution that depends on impact speed (restitution slot).

e(v) = e_0 (max(v, v_ref) / v_ref)^(-alpha): e_0 is the pair's restitution, kept up to the
reference speed v_ref, and alpha the power of its fall above it (alpha = 1/4 is the classic
elastic-plastic impact law, Johnson 1985). Below v_ref the restitution stays e_0 rather than
rising towards 1, so slow contacts in a settling heap keep their damping. The impact speed v
is the normal approach speed at the first step of a contact, kept for the contact's life; the
damping ratio -beta(e(v)) of paper Eq. 7 follows. alpha = 0 is neutral.
"""

from __future__ import annotations

import warp as wp

from fjfsim.contact import SubModel
from fjfsim.extensions import Extension, ExtensionParameter


@wp.func
def speed_dependent_restitution(params: wp.array2d(dtype=float), pair: int, damping_ratio: float,
                                impact_speed: float) -> float:
    """-beta of e(v) = e_0 (max(v, v_ref) / v_ref)^(-alpha), with e_0, alpha, v_ref = params[pair, 0:3]."""
    alpha = params[pair, 1]
    v_ref = params[pair, 2]
    if alpha == 0.0 or impact_speed <= v_ref:
        return damping_ratio
    e = params[pair, 0] * wp.pow(impact_speed / v_ref, -alpha)
    ln_e = wp.log(e)
    return -ln_e / wp.sqrt(ln_e * ln_e + wp.pi * wp.pi)


class SpeedDependentRestitution(Extension):
    slot = "restitution"
    sub_model = SubModel("speed_power_law", speed_dependent_restitution, n_params=3)
    description = "restitution falling with impact speed above v_ref, e = e_0 (v / v_ref)^-alpha"
    parameters = (
        ExtensionParameter("speed_exponent", "-", neutral=0.0, default=0.25, low=0.0, high=1.0,
                           description="alpha; 0 keeps the restitution constant"),
        ExtensionParameter("reference_speed_m_s", "m/s", neutral=1.0, default=1.0, low=0.01, high=20.0,
                           description="impact speed up to which e is the pair's restitution", fitted=False),
    )

    def pack(self, values, pair):
        return (pair.restitution, values["speed_exponent"], values["reference_speed_m_s"])


def restitution_reference(restitution: float, speed_exponent: float, reference_speed: float, impact_speed: float) -> float:
    return restitution * (max(impact_speed, reference_speed) / reference_speed) ** (-speed_exponent)
