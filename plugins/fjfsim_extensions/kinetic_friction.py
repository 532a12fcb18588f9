"""Kinetic friction lower than static friction: friction weakening with sliding speed (friction slot).

mu(v) = mu_s [r + (1 - r) exp(-v / v_c)], v the slip speed at the contact [m/s], r = mu_k / mu_s
the kinetic-to-static ratio and v_c the speed over which the coefficient falls from mu_s to
mu_k = r mu_s. r = 1 is neutral (the Coulomb limit stays mu_s F_n at every speed).
"""

from __future__ import annotations

import math

import warp as wp

from fjfsim.contact import SubModel
from fjfsim.extensions import Extension, ExtensionParameter


@wp.func
def speed_weakening_friction(params: wp.array2d(dtype=float), pair: int, static_friction: float,
                             slip_speed: float) -> float:
    """mu_s (r + (1 - r) exp(-v / v_c)) with r = params[pair, 0], v_c = params[pair, 1] [m/s]."""
    ratio = params[pair, 0]
    return static_friction * (ratio + (1.0 - ratio) * wp.exp(-slip_speed / params[pair, 1]))


class KineticFriction(Extension):
    slot = "friction"
    sub_model = SubModel("speed_weakening", speed_weakening_friction, n_params=2)
    description = "kinetic friction below static friction (Coulomb coefficient weakening with slip speed)"
    parameters = (
        ExtensionParameter("kinetic_ratio", "-", neutral=1.0, default=0.7, low=0.05, high=1.0,
                           description="mu_k / mu_s; 1 switches the weakening off"),
        ExtensionParameter("decay_speed_m_s", "m/s", neutral=0.02, default=0.02, low=1.0e-4, high=10.0,
                           description="slip speed v_c over which mu falls from mu_s towards mu_k",
                           fitted=False),
    )

    def pack(self, values, pair):
        return (values["kinetic_ratio"], values["decay_speed_m_s"])


def friction_coefficient_reference(static_friction: float, kinetic_ratio: float, decay_speed: float, slip_speed: float) -> float:
    return static_friction * (kinetic_ratio + (1.0 - kinetic_ratio) * math.exp(-slip_speed / decay_speed))
