"""Moisture cohesion: a simplified-JKR attraction proportional to the contact area (cohesion slot).

F_c = k_c A with A = pi a^2 = pi R* delta (the Hertz contact area) and k_c the cohesion energy
density [J/m^3] -- the "SJKR" model of LIGGGHTS (``cohesionModel sjkr``) and EDEM's
"Hertz-Mindlin with JKR" in its linearised form. It acts while the surfaces overlap and is
subtracted from the normal force; the Coulomb and rolling limits keep the compressive load.
Applies to every pair (fruit-fruit and fruit-steel) unless ``pairs`` overrides one. The range
stops at 1e5 J/m^3: with the soft fruit (E* ~ 1.2 MPa) the equilibrium overlap,
sqrt(delta / R*) = 3 pi k_c / (4 E*), reaches 4 % of the radius there and grows quadratically
beyond, where the small-overlap contact law no longer holds.
"""

from __future__ import annotations

import math

import warp as wp

from fjfsim.contact import SubModel
from fjfsim.extensions import Extension, ExtensionParameter


@wp.func
def sjkr_cohesion(params: wp.array2d(dtype=float), pair: int, radius_eff: float, overlap: float,
                  contact_radius: float) -> float:
    """F_c = k_c pi a^2 [N] with k_c = params[pair, 0] [J/m^3]."""
    return params[pair, 0] * wp.pi * contact_radius * contact_radius


class Cohesion(Extension):
    slot = "cohesion"
    sub_model = SubModel("sjkr", sjkr_cohesion, n_params=1)
    description = "moisture cohesion between fruit and between fruit and steel (SJKR: F = k_c pi a^2)"
    parameters = (
        ExtensionParameter("energy_density", "J/m^3", neutral=0.0, default=2.0e4, low=0.0, high=1.0e5,
                           description="cohesion energy density k_c; 0 switches cohesion off; at 1e5 a "
                                       "fruit-steel contact already rests at an overlap of ~4 % of the radius"),
    )

    def pack(self, values, pair):
        return (values["energy_density"],)


def cohesion_force_reference(energy_density: float, radius_eff: float, overlap: float) -> float:
    """NumPy/Python reference of :func:`sjkr_cohesion` [N]."""
    return energy_density * math.pi * radius_eff * overlap
