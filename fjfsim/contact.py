"""The Hertz–Mindlin (no-slip) contact law, assembled from small sub-models.

Slots, evaluated in this fixed order (as in LAMMPS' GRANULAR package):
geometry -> normal (Hertz) -> damping (from restitution) -> Coulomb limit ->
tangential (Mindlin spring with history) -> rolling (constant torque, EDEM type A).
Each slot is a stateless ``@wp.func``; the NumPy functions at the bottom are the
reference implementation the tests compare against.

Symbols: E* effective Young's modulus [Pa], G* effective shear modulus [Pa],
R* effective radius [m], m* effective mass [kg], delta normal overlap [m].
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

DAMPING_FACTOR = 2.0 * math.sqrt(5.0 / 6.0)


def damping_ratio(restitution: float) -> float:
    """-beta with beta = ln e / sqrt(ln^2 e + pi^2) (paper Eq. 7); 0 for e = 1.

    With the Hertz stiffness k_n = dF_n/d delta this gives a coefficient of
    restitution equal to e at every impact speed (checked by the impact tests).
    """
    if restitution >= 1.0:
        return 0.0
    ln_e = math.log(restitution)
    return -ln_e / math.sqrt(ln_e * ln_e + math.pi * math.pi)


@wp.struct
class PairParameters:
    """Per material pair, flattened as ``pair = a * n_materials + b``."""

    young_eff: wp.array(dtype=float)  # E* [Pa]
    shear_eff: wp.array(dtype=float)  # G* [Pa]
    damping_ratio: wp.array(dtype=float)  # -beta [-]
    static_friction: wp.array(dtype=float)  # mu_s [-]
    rolling_friction: wp.array(dtype=float)  # mu_r [-]
    n_materials: int


@wp.func
def contact_radius(radius_eff: float, overlap: float):
    """Hertz contact radius a = sqrt(R* delta) [m], shared by the normal and tangential sub-models."""
    return wp.sqrt(radius_eff * overlap)


@wp.func
def hertz_normal(young_eff: float, contact_radius: float, overlap: float):
    """Hertz: F_n = 4/3 E* sqrt(R*) delta^(3/2) = 4/3 E* a delta [N] and k_n = 2 E* a [N/m] (Eqs. 3, 8)."""
    return 4.0 / 3.0 * young_eff * contact_radius * overlap, 2.0 * young_eff * contact_radius


@wp.func
def mindlin_stiffness(shear_eff: float, contact_radius: float):
    """Mindlin no-slip: k_t = 8 G* sqrt(R* delta) = 8 G* a [N/m] (Eq. 11)."""
    return 8.0 * shear_eff * contact_radius


@wp.func
def restitution_damping(damping_ratio: float, stiffness: float, mass_eff: float):
    """Viscous coefficient c = 2 sqrt(5/6) (-beta) sqrt(k m*) [N s/m] (Eqs. 6, 12)."""
    return 2.0 * wp.sqrt(5.0 / 6.0) * damping_ratio * wp.sqrt(stiffness * mass_eff)


@wp.func
def rotate_history(history: wp.vec3, normal: wp.vec3):
    """Project the stored tangential displacement onto the current tangent plane, keeping its length."""
    old2 = wp.dot(history, history)
    if old2 == 0.0:
        return history
    h = history - wp.dot(history, normal) * normal
    new2 = wp.dot(h, h)
    if new2 > 1.0e-40:
        h = h * wp.sqrt(old2 / new2)
    return h


@wp.func
def mindlin_tangential(
    history: wp.vec3, slip_velocity: wp.vec3, k_t: float, c_t: float, coulomb_limit: float, dt: float
):
    """Tangential force on body i and the updated spring displacement.

    delta_t += v_t dt;  F_t = -k_t delta_t - c_t v_t;  if |F_t| > mu_s F_n the force
    is scaled to the Coulomb limit and the spring is reset to hold it,
    delta_t = -(F_t + c_t v_t) / k_t (sliding).  ``slip_velocity`` is the velocity of
    i relative to j at the contact point, in the tangent plane [m/s].
    """
    h = history + slip_velocity * dt
    f = -k_t * h - c_t * slip_velocity
    mag = wp.length(f)
    if mag > coulomb_limit:
        if mag > 0.0:
            f = f * (coulomb_limit / mag)
        h = -(f + c_t * slip_velocity) / k_t
    return f, h


@wp.func
def rolling_constant_torque(rolling_friction: float, normal_force: float, lever: float):
    """Magnitude of the EDEM type-A rolling torque mu_r F_n R [N m]; it acts along -omega_hat of each body."""
    return rolling_friction * wp.max(normal_force, 0.0) * lever


@wp.func
def damping_scale(stiffness: float, group_stiffness: float):
    """sqrt(k_i / K_i): share of the damping of a contact acting in parallel with others (1 when alone)."""
    if group_stiffness > stiffness:
        return wp.sqrt(stiffness / group_stiffness)
    return 1.0


@wp.func
def hertz_mindlin(
    pairs: PairParameters,
    pair: int,
    radius_eff: float,
    mass_eff: float,
    overlap: float,
    normal: wp.vec3,
    relative_velocity: wp.vec3,
    history: wp.vec3,
    group_stiffness: float,
    dt: float,
):
    """The contact law: slots in order, for one contact.

    ``normal`` points from body i to the other body; ``relative_velocity`` is
    that of i relative to it at the contact point [m/s]; ``group_stiffness`` is
    K_i of the parallel contacts (0: no correction).  Returns the force on i [N],
    the updated tangential history [m] and the normal force F_n [N] (for the
    rolling slot, which the caller applies per body with its own lever arm).
    """
    a = contact_radius(radius_eff, overlap)
    fn_elastic, kn = hertz_normal(pairs.young_eff[pair], a, overlap)
    kt = mindlin_stiffness(pairs.shear_eff[pair], a)
    scale = damping_scale(kn, group_stiffness)
    zeta = pairs.damping_ratio[pair]
    cn = restitution_damping(zeta, kn, mass_eff) * scale
    ct = restitution_damping(zeta, kt, mass_eff) * scale
    vn = wp.dot(relative_velocity, normal)  # > 0: approaching
    fn = fn_elastic + cn * vn
    slip = relative_velocity - vn * normal
    h = rotate_history(history, normal)
    ft, h = mindlin_tangential(h, slip, kt, ct, pairs.static_friction[pair] * wp.max(fn, 0.0), dt)
    return ft - fn * normal, h, fn


# ---------------------------------------------------------------------------
# NumPy reference (float64) of the same law, for tests.


def hertz_normal_reference(young_eff, radius_eff, overlap):
    s = np.sqrt(radius_eff * overlap)
    return 4.0 / 3.0 * young_eff * s * overlap, 2.0 * young_eff * s


def hertz_contact_duration(young_eff, radius_eff, mass_eff, impact_speed):
    """Hertz elastic contact time t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5) [s]."""
    return 2.868 * (mass_eff**2 / (radius_eff * young_eff**2 * impact_speed)) ** 0.2


def hertz_max_overlap(young_eff, radius_eff, mass_eff, impact_speed):
    """Hertz elastic maximum overlap delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5) [m]."""
    return (15.0 * mass_eff * impact_speed**2 / (16.0 * young_eff * math.sqrt(radius_eff))) ** 0.4


def hertz_energy_reference(young_eff, radius_eff, overlap):
    """Elastic energy stored in a Hertz contact, U = 8/15 E* sqrt(R*) delta^(5/2) [J]."""
    return 8.0 / 15.0 * young_eff * np.sqrt(radius_eff) * overlap**2.5


def hertz_mindlin_reference(young_eff, shear_eff, damping_ratio, static_friction, radius_eff, mass_eff, overlap,
                            normal, relative_velocity, history, dt):
    """Float64 NumPy version of :func:`hertz_mindlin` (no parallel-contact scale) for tests."""
    n = np.asarray(normal, float)
    v = np.asarray(relative_velocity, float)
    a = math.sqrt(radius_eff * overlap)
    fn_el, kn = 4.0 / 3.0 * young_eff * a * overlap, 2.0 * young_eff * a
    kt = 8.0 * shear_eff * a
    cn = DAMPING_FACTOR * damping_ratio * math.sqrt(kn * mass_eff)
    ct = DAMPING_FACTOR * damping_ratio * math.sqrt(kt * mass_eff)
    vn = v @ n
    fn = fn_el + cn * vn
    slip = v - vn * n
    h = np.asarray(history, float)
    if h @ h > 0:
        h_t = h - (h @ n) * n
        h = h_t * (np.linalg.norm(h) / np.linalg.norm(h_t))
    h = h + slip * dt
    ft = -kt * h - ct * slip
    limit = static_friction * max(fn, 0.0)
    if np.linalg.norm(ft) > limit:
        ft = ft * limit / np.linalg.norm(ft)
        h = -(ft + ct * slip) / kt
    return ft - fn * n, h, fn
