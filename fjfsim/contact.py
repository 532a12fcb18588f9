"""The Hertz–Mindlin (no-slip) contact law, assembled from declared sub-models.

Slots, evaluated in this fixed order (as in LAMMPS' GRANULAR package): geometry -> normal
(Hertz spring with the restitution damper, integrated over the step) -> cohesion -> Coulomb
limit (friction) -> tangential (Mindlin spring with history) -> rolling. Each slot is a
stateless ``@wp.func``; the NumPy functions at the bottom are the reference implementation the
tests compare against.

**The normal contact over one step.** The integrator is leapfrog: positions at t_n, velocities
at t_n -+ dt/2. The normal force acts on the kick from t_n - dt/2 to t_n + dt/2, over which the
overlap runs (to second order) along a straight line from delta_- = delta_n - u dt/2 to
delta_+ = delta_n + u_+ dt/2 (u: approach speed, u_+ its value after the kick). The impulse of
the Hertz spring F_s = 4/3 E* sqrt(R*) delta^(3/2) over that line is dt (U(delta_+) - U(delta_-)) /
(delta_+ - delta_-), U = 8/15 E* sqrt(R*) delta^(5/2) its potential (a discrete gradient: a binary
elastic impact conserves energy); the damper's force c(delta) d delta/dt with
c = 2 sqrt(5/6) (-beta) sqrt(k_n m*) ~ delta^(1/4) is the time derivative of
G(delta) = 4/5 c(delta) delta, so its impulse is G(delta_+) - G(delta_-) exactly. Both vanish
below delta = 0, so a contact that starts or ends inside a step gets just its share: the
restitution no longer depends on where in a step the bodies meet (the plain scheme scatters by
+-5 % at 10 steps per contact). u_+ is found by one Newton step on this contact's own impulse,
the rest of the forces on the two bodies taken from the last step (:func:`normal_impulse`).
What remains is a smooth bias of order (dt / t_c)^2 (t_c: Hertz contact time at the impact
speed), removed by a damping ratio raised by B1(beta) (dt/t_c)^2 + B2(beta) (dt/t_c)^4, B1 and
B2 tabulated from the same scheme (:data:`RESTITUTION_CORRECTION_B1`,
``python tools/restitution_correction.py``): the restitution equals the input within 0.2 % for
e in [0.01, 0.99] at >= 8 steps per contact (single impact, every contact phase; the tests check
it in the engine).

**The tangential contact over one step** (:func:`mindlin_tangential`). The Mindlin spring's displacement
advances by the leapfrog's own displacement of the contact point over the last step, v_t(t_n - dt/2) dt (on the
step two bodies meet, by the part of it they overlapped), so the spring is where the bodies are; its dashpot acts at
the kick's mean slip, its own change over the kick implicit in one Newton step (the last step's tangential force is
kept in the history for it): stable at any damping up to leapfrog's omega_t dt < 2, exact at rest.

**Contacts in parallel** (a flat clump landing on three spheres, two clumps touching at two
sphere pairs) would add up their dampers: n equal contacts in parallel have n times the damping
of one but only sqrt(n) times its critical damping. Each contact therefore carries its share of
the effective mass, m_i = m* k_i / K_i with K_i = sum_j k_j (n_i . n_j)^2 over the contacts of the
same two bodies (or body and wall): parallel contacts then act as one contact of stiffness K,
with the damping, contact time and step correction of that contact; a lone contact is unchanged.

**Replaceable slots.** Four slots take a sub-model (:class:`SubModel`) chosen per run by the
model extensions (:mod:`fjfsim.extensions`); each declares its number of per-pair parameters and
of per-contact state values, as LAMMPS' sub-models declare ``num_coeffs`` and ``size_history``.
Parameters arrive as the pair's row of a 2D array (``params[pair, k]``, k < n_params); a state is a
``wp.types.vector`` of its declared size (1-4), passed in and returned. Signatures::

    cohesion(params, pair, radius_eff, overlap, contact_radius) -> attraction [N] (>= 0)
    friction(params, pair, static_friction, slip_speed) -> friction coefficient [-]
    restitution(params, pair, damping_ratio, impact_speed) -> damping ratio -beta [-]
        (evaluated once, at first touch; the contact keeps it)
    rolling(params, pair, rolling_friction, normal_force, normal_stiffness, radius_eff, mass_eff,
            rolling_rate, normal, arm_i, arm_j, dt) -> (torque on i [N m], resistance on i [N m],
            resistance on j [N m])   (arm_i, arm_j: contact point from each centre of mass, vec3 [m])

and with a state, ``state`` as the last argument before ``dt`` and the new state as the last
return value. A *resistance* is a torque magnitude that the integrator applies against the
body's spin and that may stop but never reverse it (EDEM type A); a *torque* acts as given.

Symbols: E* effective Young's modulus [Pa], G* effective shear modulus [Pa], R* effective radius
[m], m* effective mass [kg], delta normal overlap [m], u approach speed [m/s].
"""


import math
from dataclasses import dataclass, field

import numpy as np
import warp as wp

DAMPING_FACTOR = 2.0 * math.sqrt(5.0 / 6.0)
"""c = DAMPING_FACTOR (-beta) sqrt(k m*) (paper Eqs. 6, 12)."""

HERTZ_DURATION_FACTOR = wp.constant(2.868)
"""t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5), the elastic Hertz contact time."""

MIN_IMPACT_SPEED = wp.constant(1.0e-6)
"""Impact speed [m/s] recorded for a contact that starts without approach (marks it as begun)."""

COLINEAR_WALL_NORMALS = wp.constant(0.9999)
"""cos of the angle below which two wall contacts of one sphere are the same surface (merged)."""

WALL_HISTORY_MATCH = wp.constant(0.7)
"""cos of the largest angle between a wall contact's normal and a stored one whose history it takes."""

MIN_CONTACT_DISTANCE = wp.constant(1.0e-12)
"""[m] a sphere centre closer than this to a wall point or another centre has no defined normal."""

# Correction of the damping ratio for the step (module docstring), from tools/restitution_correction.py:
# zeta_eff = zeta + B1(zeta) y + B2(zeta) y^2, y = (dt / t_c)^2, tabulated at zeta = 0, 0.02, ..., 0.88.
RESTITUTION_CORRECTION_STEP = wp.constant(0.02)
RESTITUTION_CORRECTION_B1 = (
    0.00000, 0.02232, 0.04592, 0.06895, 0.09101, 0.11215, 0.13326, 0.15201, 0.17209, 0.18799, 0.20535, 0.21964,
    0.23394, 0.24663, 0.25848, 0.26879, 0.27778, 0.28544, 0.29195, 0.29680, 0.30027, 0.30230, 0.30290, 0.30200,
    0.29917, 0.29338, 0.28987, 0.28362, 0.27327, 0.26352, 0.25170, 0.23723, 0.22278, 0.20604, 0.18793, 0.16934,
    0.14767, 0.12652, 0.10293, 0.07867, 0.05351, 0.02755, 0.00212, -0.02272, -0.04622,
)
RESTITUTION_CORRECTION_B2 = (
    0.0000, 1.0825, 0.9724, 0.7946, 0.7288, 0.6566, 0.3679, 0.4530, -0.0462, 0.2686, -0.0582, 0.1217, 0.0069,
    0.0099, -0.0704, -0.1193, -0.1181, -0.1522, -0.1884, -0.2018, -0.2177, -0.2350, -0.2463, -0.2486, -0.2155, -0.3380,
    -0.2722, -0.5023, -0.1940, -0.2524, -0.2843, -0.1663, -0.1809, -0.1892, -0.1778, -0.3572, -0.1639, -0.4163, -0.3197,
    -0.3056, -0.2404, -0.0988, -0.0980, -0.0964, -0.0990,
)
RESTITUTION_CORRECTION_ZETA = tuple(RESTITUTION_CORRECTION_STEP * k for k in range(len(RESTITUTION_CORRECTION_B1)))

_B1 = wp.constant(wp.types.vector(len(RESTITUTION_CORRECTION_B1), dtype=wp.float32)(*RESTITUTION_CORRECTION_B1))
_B2 = wp.constant(wp.types.vector(len(RESTITUTION_CORRECTION_B2), dtype=wp.float32)(*RESTITUTION_CORRECTION_B2))
_N_TABLE = wp.constant(len(RESTITUTION_CORRECTION_B1))


def damping_ratio(restitution: float) -> float:
    """-beta with beta = ln e / sqrt(ln^2 e + pi^2) (paper Eq. 7); 0 for e = 1."""
    if restitution >= 1.0:
        return 0.0
    ln_e = math.log(restitution)
    return -ln_e / math.sqrt(ln_e * ln_e + math.pi * math.pi)


def restitution_correction(zeta: float) -> tuple[float, float]:
    """(B1, B2) of the step correction at damping ratio ``zeta`` (linear in the table, clamped at its ends)."""
    return (float(np.interp(zeta, RESTITUTION_CORRECTION_ZETA, RESTITUTION_CORRECTION_B1)),
            float(np.interp(zeta, RESTITUTION_CORRECTION_ZETA, RESTITUTION_CORRECTION_B2)))


def contact_resolution_factor(young_eff: float, radius_eff: float, mass_eff: float, impact_speed: float, dt: float) -> float:
    """y = (dt / t_c)^2 at the Hertz contact time t_c of an impact at ``impact_speed`` [m/s] (host version)."""
    return dt * dt * (radius_eff * young_eff * young_eff * impact_speed) ** 0.4 * mass_eff ** -0.8 / HERTZ_DURATION_FACTOR**2


@wp.struct
class PairParameters:
    """Per material pair, flattened as ``pair = a * n_materials + b``."""

    young_eff: wp.array(dtype=float)  # E* [Pa]
    shear_eff: wp.array(dtype=float)  # G* [Pa]
    damping_ratio: wp.array(dtype=float)  # -beta of the pair's restitution [-]
    damping_b1: wp.array(dtype=float)  # B1 of the step correction at that damping ratio [-]
    damping_b2: wp.array(dtype=float)  # B2 [-]
    static_friction: wp.array(dtype=float)  # mu_s [-]
    rolling_friction: wp.array(dtype=float)  # mu_r [-]
    # parameters of the sub-model in each replaceable slot, shape (n_pairs, max(n_params, 1))
    cohesion_parameters: wp.array2d(dtype=float)
    friction_parameters: wp.array2d(dtype=float)
    rolling_parameters: wp.array2d(dtype=float)
    restitution_parameters: wp.array2d(dtype=float)
    n_materials: int


# ---------------------------------------------------------------------------
# Slot functions of the base law


@wp.func
def contact_radius(radius_eff: float, overlap: float):
    """Hertz contact radius a = sqrt(R* delta) [m] (0 for a gap, delta <= 0)."""
    return wp.sqrt(radius_eff * wp.max(overlap, 0.0))


@wp.func
def hertz_normal(young_eff: float, contact_radius: float, overlap: float):
    """Hertz: F_n = 4/3 E* a delta [N] and k_n = dF_n/d delta = 2 E* a [N/m] (paper Eqs. 3, 8)."""
    return 4.0 / 3.0 * young_eff * contact_radius * overlap, 2.0 * young_eff * contact_radius


@wp.func
def mindlin_stiffness(shear_eff: float, contact_radius: float):
    """Mindlin no-slip: k_t = 8 G* a [N/m] (paper Eq. 11)."""
    return 8.0 * shear_eff * contact_radius


@wp.func
def damping_coefficient(damping_ratio: float, stiffness: float, mass_eff: float):
    """c = 2 sqrt(5/6) (-beta) sqrt(k m*) [N s/m] (paper Eqs. 6, 12)."""
    return 2.0 * wp.sqrt(5.0 / 6.0) * damping_ratio * wp.sqrt(stiffness * mass_eff)


@wp.func
def segment_mean_force(spring: float, x: float, y: float, root_x: float, root_y: float):
    """Mean Hertz force over an overlap running linearly from x to y [m]: (U(y) - U(x)) / (y - x) with
    U = 2/5 C delta^(5/2), zero below delta = 0 (a discrete gradient); ``root_*`` = sqrt(max(., 0))."""
    if x > 0.0 and y > 0.0:
        # (y^(5/2) - x^(5/2)) / (y - x) without cancellation
        sx2 = root_x * root_x
        sy2 = root_y * root_y
        p = sy2 * sy2 + sy2 * root_y * root_x + sy2 * sx2 + root_y * sx2 * root_x + sx2 * sx2
        return 0.4 * spring * p / (root_x + root_y)
    if x <= 0.0 and y <= 0.0:
        return 0.0
    return 0.4 * spring * (root_y * root_y * root_y * root_y * root_y - root_x * root_x * root_x * root_x * root_x) / (y - x)


@wp.func
def normal_impulse(spring: float, damper: float, stiffness: float, mass_eff: float, overlap: float, root_overlap: float,
                   approach: float, approach_change: float, impulse_last: float, dt: float):
    """Normal impulse [N s] (compressive > 0) of the kick t_n -+ dt/2.

    ``spring`` C = 4/3 E* sqrt(R*) (F_s = C delta^(3/2)), ``damper`` D = 2 sqrt(5/6) (-beta) sqrt(2 E* sqrt(R*) m*)
    (c = D delta^(1/4)), ``stiffness`` k_n at delta_n [N/m] (:func:`hertz_normal`), ``overlap`` delta_n [m]
    (negative: a gap) and ``root_overlap`` sqrt(max(delta_n, 0)),
    ``approach`` u = closing speed at t_n - dt/2 [m/s], ``approach_change`` its change over the last step (the
    predictor of u_+), ``impulse_last`` this contact's impulse of the last step. Over the kick the overlap runs
    from delta_- = delta_n - u dt/2 to delta_n and on to delta_+ = delta_n + u_+ dt/2 (the leapfrog path):
    J_p = dt/2 (AVF(delta_-, delta_n) + AVF(delta_n, delta_+)) + G(delta_+) - G(delta_-) at the predicted u_+; one
    Newton step on u_+ = u + du_other - J / m* (du_other: the change of u by the other forces, from the last step)
    gives J = J_last + (J_p - J_last) / (1 + J' / m*) with J' = dJ/du_+ ~ dt/2 (dt k_n / 4 + c(delta_+)).
    """
    d_minus = overlap - 0.5 * dt * approach
    d_plus = overlap + 0.5 * dt * (approach + approach_change)
    if d_minus <= 0.0 and d_plus <= 0.0 and overlap <= 0.0:
        return 0.0
    sa = wp.sqrt(wp.max(d_minus, 0.0))
    sb = wp.sqrt(wp.max(d_plus, 0.0))
    impulse = 0.5 * dt * (segment_mean_force(spring, d_minus, overlap, sa, root_overlap)
                          + segment_mean_force(spring, overlap, d_plus, root_overlap, sb))
    qb = wp.sqrt(sb)
    impulse = impulse + 0.8 * damper * (sb * sb * qb - sa * sa * wp.sqrt(sa))
    dj = 0.5 * dt * (0.25 * dt * stiffness + damper * qb)
    return impulse_last + (impulse - impulse_last) / (1.0 + dj / mass_eff)


@wp.func
def hertz_spring(young_eff: float, radius_eff: float):
    """C = 4/3 E* sqrt(R*) [N/m^(3/2)] of F_s = C delta^(3/2): the Hertz force (:func:`hertz_normal`) at unit overlap."""
    force, stiffness = hertz_normal(young_eff, contact_radius(radius_eff, 1.0), 1.0)
    return force


@wp.func
def damper_scale(young_eff: float, radius_eff: float, mass_eff: float):
    """D / (-beta) = 2 sqrt(5/6) sqrt(2 E* sqrt(R*) m*) of the damper c = D delta^(1/4) [N s/m^(5/4)]: the damping
    coefficient (:func:`damping_coefficient`) of -beta = 1 at the Hertz stiffness of unit overlap."""
    force, stiffness = hertz_normal(young_eff, contact_radius(radius_eff, 1.0), 1.0)
    return damping_coefficient(1.0, stiffness, mass_eff)


@wp.func
def normal_impulse_of(young_eff: float, radius_eff: float, mass_eff: float, damping_ratio: float, overlap: float,
                      approach: float, approach_change: float, impulse_last: float, dt: float):
    """:func:`normal_impulse` from the physical parameters (E* [Pa], R* [m], m* [kg], -beta), and k_n [N/m]."""
    force, stiffness = hertz_normal(young_eff, contact_radius(radius_eff, overlap), overlap)
    impulse = normal_impulse(hertz_spring(young_eff, radius_eff), damping_ratio * damper_scale(young_eff, radius_eff, mass_eff),
                             stiffness, mass_eff, overlap, wp.sqrt(wp.max(overlap, 0.0)), approach, approach_change,
                             impulse_last, dt)
    return impulse, stiffness


@wp.func
def corrected_damping_ratio(damping_ratio: float, b1: float, b2: float, resolution: float):
    """-beta + B1 y + B2 y^2 with y = (dt / t_c)^2 (module docstring)."""
    return damping_ratio + (b1 + b2 * resolution) * resolution


@wp.func
def restitution_correction_at(damping_ratio: float):
    """(B1, B2) at ``damping_ratio`` from the table (device version of :func:`restitution_correction`)."""
    x = wp.clamp(damping_ratio / RESTITUTION_CORRECTION_STEP, 0.0, float(_N_TABLE - 1))
    k = wp.min(int(x), _N_TABLE - 2)
    f = x - float(k)
    return _B1[k] + f * (_B1[k + 1] - _B1[k]), _B2[k] + f * (_B2[k + 1] - _B2[k])


@wp.func
def contact_resolution(young_eff: float, radius_eff: float, mass_eff: float, impact_speed: float, dt: float):
    """y = (dt / t_c)^2 at the Hertz contact time of an impact at ``impact_speed`` (evaluated at first touch)."""
    return dt * dt * wp.pow(radius_eff * young_eff * young_eff * impact_speed, 0.4) * wp.pow(mass_eff, -0.8) / (
        HERTZ_DURATION_FACTOR * HERTZ_DURATION_FACTOR)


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
def mindlin_tangential(history: wp.vec3, increment: wp.vec3, slip: wp.vec3, force_last: wp.vec3, k_t: float,
                       c_t: float, coulomb_limit: float, inverse_mass: float, dt: float):
    """Tangential force on body i over the kick t_n -+ dt/2 and the spring displacement at t_n.

    delta_t(t_n) = delta_t(t_n-1) + ``increment`` (the leapfrog's own tangential displacement of the contact point
    over the last step, v_t(t_n - dt/2) dt: the spring is where the bodies are), spring force S = -k_t delta_t. The
    dashpot acts at the kick's mean slip velocity v_mid = v_t,n + w (J_t - J_last) / 2: ``slip`` v_t,n is i's slip
    relative to the other body at t_n predicted from the last step (v_t(t_n - dt/2) plus half its change, which
    holds the last kick of every force, this contact's included), w = ``inverse_mass`` [1/kg] of the contact point
    along the tangent, J_t = F_t dt this contact's impulse and J_last = ``force_last`` dt its last one. With
    F_t = S + P, P = -c_t v_mid is implicit in its own change (one Newton step, as the normal impulse's):

        P = -c_t (v_t,n + w dt (S - F_last) / 2) / (1 + c_t w dt / 2)

    stable for any c_t up to leapfrog's omega_t dt < 2 (the explicit dashpot at v_t,n: 0.72 at damping ratio 0.61)
    and exact at rest (S = F_last, v_t,n = 0: P = 0, F_t = -k_t delta_t). If |F_t| > mu F_n the force is scaled to
    the Coulomb limit and the spring reset to hold it, delta_t = -(F_t + c_t v_mid) / k_t (sliding). docs/physics.md,
    "The tangential spring's half step".
    """
    h = history + increment
    spring = -k_t * h
    half_kick = 0.5 * dt * inverse_mass
    f = spring - c_t * (slip + half_kick * (spring - force_last)) / (1.0 + c_t * half_kick)
    mag2 = wp.dot(f, f)
    if mag2 > coulomb_limit * coulomb_limit:
        if mag2 > 0.0:
            f = f * (coulomb_limit / wp.sqrt(mag2))
        h = -(f + c_t * (slip + half_kick * (f - force_last))) / k_t
    return f, h


# ---------------------------------------------------------------------------
# Replaceable slots: the base sub-models

SLOTS = ("cohesion", "friction", "rolling", "restitution")


@wp.func
def no_cohesion(params: wp.array2d(dtype=float), pair: int, radius_eff: float, overlap: float, contact_radius: float) -> float:
    """Base cohesion slot: no attraction [N]."""
    return 0.0


@wp.func
def static_friction_coefficient(params: wp.array2d(dtype=float), pair: int, static_friction: float, slip_speed: float) -> float:
    """Base friction slot: the Coulomb coefficient is mu_s at every slip speed."""
    return static_friction


@wp.func
def constant_restitution(params: wp.array2d(dtype=float), pair: int, damping_ratio: float, impact_speed: float) -> float:
    """Base restitution slot: -beta of the pair's restitution at every impact speed."""
    return damping_ratio


@wp.func
def constant_torque_rolling(params: wp.array2d(dtype=float), pair: int, rolling_friction: float, normal_force: float,
                            normal_stiffness: float, radius_eff: float, mass_eff: float, rolling_rate: wp.vec3,
                            normal: wp.vec3, arm_i: wp.vec3, arm_j: wp.vec3, dt: float):
    """Base rolling slot, EDEM type A: a resistance mu_r F_n R on each body, R = |arm| the distance from the
    contact point to its centre of mass [m]; no contact torque."""
    if rolling_friction <= 0.0 or normal_force <= 0.0:
        return wp.vec3(0.0), 0.0, 0.0
    load = rolling_friction * normal_force
    return wp.vec3(0.0), load * wp.length(arm_i), load * wp.length(arm_j)


@dataclass(frozen=True)
class SubModel:
    """The ``@wp.func`` filling a slot, with its declared sizes: ``n_params`` per-pair parameters (a row of
    the slot's parameter table) and ``state_size`` per-contact state values (0 to 4), carried from step to
    step with the contact's history."""

    name: str
    func: object
    n_params: int = 0
    state_size: int = 0

    def __post_init__(self):
        if not 0 <= self.state_size <= 4:
            raise ValueError(f"sub-model {self.name!r}: state_size must be 0 to 4, got {self.state_size}")
        if self.n_params < 0:
            raise ValueError(f"sub-model {self.name!r}: n_params must be >= 0, got {self.n_params}")


BASE_SUB_MODELS = {
    "cohesion": SubModel("none", no_cohesion),
    "friction": SubModel("static", static_friction_coefficient),
    "rolling": SubModel("constant_torque", constant_torque_rolling),
    "restitution": SubModel("constant", constant_restitution),
}


# Layout of a contact's history vector: the base law's values, then each slot's state in SLOTS order.
HISTORY_TANGENTIAL = wp.constant(0)  # 3 values: tangential spring displacement of i relative to the other [m]
HISTORY_IMPACT_SPEED = wp.constant(3)  # approach speed at first touch [m/s]; 0: no contact yet
HISTORY_RESOLUTION = wp.constant(4)  # y = (dt / t_c)^2 at the impact speed and the pair's m* [-]
HISTORY_IMPULSE = wp.constant(5)  # normal impulse of the last step [N s]
HISTORY_SPRING = wp.constant(6)  # C = 4/3 E* sqrt(R*) of the pair [N/m^(3/2)]
HISTORY_DAMPER = wp.constant(7)  # D / (-beta sqrt(m*)) of the pair [N s/m^(5/4) kg^-1/2]
HISTORY_TANGENTIAL_FORCE = wp.constant(8)  # 3 values: the tangential force on i of the last step [N]
BASE_HISTORY_SIZE = wp.constant(11)
RESTITUTION_HISTORY_SIZE = wp.constant(3)  # with a replaced restitution sub-model: its -beta, B1, B2 at first touch


@dataclass(frozen=True)
class ContactLaw:
    """The sub-model chosen for each replaceable slot (the base law when built with no arguments).
    Hashable: compiled code is cached per law, keyed by the sub-model functions themselves."""

    cohesion: SubModel = BASE_SUB_MODELS["cohesion"]
    friction: SubModel = BASE_SUB_MODELS["friction"]
    rolling: SubModel = BASE_SUB_MODELS["rolling"]
    restitution: SubModel = BASE_SUB_MODELS["restitution"]

    @property
    def restitution_replaced(self) -> bool:
        return self.restitution.func is not constant_restitution

    def state_offsets(self) -> dict[str, int]:
        """Where each slot's state starts in the history vector."""
        offset = BASE_HISTORY_SIZE + (RESTITUTION_HISTORY_SIZE if self.restitution_replaced else 0)
        out = {}
        for slot in SLOTS:
            out[slot] = offset
            offset += getattr(self, slot).state_size
        return out

    @property
    def history_size(self) -> int:
        offsets = self.state_offsets()
        return offsets[SLOTS[-1]] + getattr(self, SLOTS[-1]).state_size

    @property
    def history_type(self):
        """The ``wp.types.vector`` of one contact's history."""
        return wp.types.vector(length=self.history_size, dtype=wp.float32)


_assembled: dict = {}


def _state_reader(size: int, offset: int, hist_t):
    """A ``@wp.func`` reading a slot's state of ``size`` values (1-4) at ``offset`` of a history vector."""
    o = offset
    if size == 1:
        @wp.func
        def read(h: hist_t):
            return h[wp.static(o)]
    elif size == 2:
        @wp.func
        def read(h: hist_t):
            return wp.vec2(h[wp.static(o)], h[wp.static(o + 1)])
    elif size == 3:
        @wp.func
        def read(h: hist_t):
            return wp.vec3(h[wp.static(o)], h[wp.static(o + 1)], h[wp.static(o + 2)])
    else:
        @wp.func
        def read(h: hist_t):
            return wp.vec4(h[wp.static(o)], h[wp.static(o + 1)], h[wp.static(o + 2)], h[wp.static(o + 3)])
    return read


def assemble_contact_law(law: ContactLaw = ContactLaw()):
    """The contact function of ``law`` (a ``@wp.func``, cached per sub-model choice).

    ``contact(pairs, pair, radius_eff, mass_eff, share, damping_scale, overlap, normal, velocity_half,
    velocity_change, tangential_inverse_mass, spin, arm_i, arm_j, history, dt) -> (force on i, torque on i,
    resistance on i, resistance on the other, history, active, c_t)``:

    * ``normal`` points from body i to the other body; ``velocity_half`` is the velocity of i relative to the
      other at the contact point at t_n - dt/2 [m/s] and ``velocity_change`` its change over the last step: the
      closing speed u and the tangential spring's displacement come from the first, the predicted slip at t_n
      (dashpot, a friction sub-model's slip speed) and the normal law's predictor from both;
      ``tangential_inverse_mass`` w [1/kg] bounds how much a tangential force at the contact point accelerates it
      relative to the other body, sum over the bodies of 1/m + |r|^2 / I_min (the tangential dashpot's own change
      is implicit in it, :func:`mindlin_tangential`);
      ``spin`` the relative angular velocity omega_i - omega_other [rad/s];
    * ``mass_eff`` m* of the two bodies: for a lone contact the mass they show at the contact point along the
      normal, rotation included, 1/m* = sum over the bodies of 1/m + (r x n) . I_w^-1 (r x n) (a clump touched
      off its centre line responds lighter than its mass: with the translational mass its dampers are
      overcritical, and the step unstable, for the rotational modes -- what makes LIGGGHTS' clumps blow up);
      for contacts in parallel the translational m*, of which each carries ``share`` = k_i / K_i (1 alone);
    * ``arm_i``, ``arm_j``: the contact point from each body's centre of mass [m];
    * ``damping_scale`` in (0, 1] multiplies the tangential dashpot (the stability limit of the dashpots of
      a body's many contacts, :func:`fjfsim.kernels_forces.damping_scale`); ``c_t`` is the dashpot's coefficient
      before it [N s/m] (0 apart), what that limit sums;
    * ``active`` is 0 when the bodies are apart (the history is then reset).
    """
    if law in _assembled:
        return _assembled[law]
    H = law.history_size
    hist_t = law.history_type
    cohesion = law.cohesion.func
    friction = law.friction.func
    friction_reads_slip = friction is not static_friction_coefficient
    rolling = law.rolling.func
    restitution = law.restitution.func
    replaced = law.restitution_replaced
    offsets = law.state_offsets()
    rolling_state = law.rolling.state_size
    o_roll = offsets["rolling"]
    if law.cohesion.state_size or law.friction.state_size or law.restitution.state_size:
        raise NotImplementedError("per-contact state is supported in the rolling slot only")
    read_rolling = _state_reader(rolling_state, o_roll, hist_t) if rolling_state else None

    @wp.func
    def contact(
        pairs: PairParameters,
        pair: int,
        radius_eff: float,
        mass_eff: float,
        share: float,
        damping_scale: float,
        overlap: float,
        normal: wp.vec3,
        velocity_half: wp.vec3,
        velocity_change: wp.vec3,
        tangential_inverse_mass: float,
        spin: wp.vec3,
        arm_i: wp.vec3,
        arm_j: wp.vec3,
        history: hist_t,
        dt: float,
    ):
        h = history
        approach = wp.dot(velocity_half, normal)
        approach_change = wp.dot(velocity_change, normal)
        if h[HISTORY_IMPACT_SPEED] == 0.0:  # first touch: keep the impact speed, step resolution and coefficients
            young = pairs.young_eff[pair]
            v_in = wp.max(approach, MIN_IMPACT_SPEED)
            h[HISTORY_IMPACT_SPEED] = v_in
            h[HISTORY_RESOLUTION] = contact_resolution(young, radius_eff, mass_eff, v_in, dt)
            h[HISTORY_IMPULSE] = 0.0
            h[HISTORY_SPRING] = hertz_spring(young, radius_eff)
            h[HISTORY_DAMPER] = damper_scale(young, radius_eff, 1.0)
            if wp.static(replaced):
                z0 = restitution(pairs.restitution_parameters, pair, pairs.damping_ratio[pair], v_in)
                b1, b2 = restitution_correction_at(z0)
                h[BASE_HISTORY_SIZE] = z0
                h[BASE_HISTORY_SIZE + 1] = b1
                h[BASE_HISTORY_SIZE + 2] = b2
        zeta = float(0.0)
        b1 = float(0.0)
        b2 = float(0.0)
        if wp.static(replaced):
            zeta = h[BASE_HISTORY_SIZE]
            b1 = h[BASE_HISTORY_SIZE + 1]
            b2 = h[BASE_HISTORY_SIZE + 2]
        else:
            zeta = pairs.damping_ratio[pair]
            b1 = pairs.damping_b1[pair]
            b2 = pairs.damping_b2[pair]
        m_i = mass_eff
        y = h[HISTORY_RESOLUTION]
        if share < 1.0:  # this contact carries the share k_i / K_i of the mass (parallel contacts)
            m_i = mass_eff * share
            y = y * wp.pow(share, -0.8)
        damper = h[HISTORY_DAMPER] * wp.sqrt(m_i)
        zeta_eff = corrected_damping_ratio(zeta, b1, b2, y)
        damper = damper * zeta_eff
        spring = h[HISTORY_SPRING]
        root = wp.sqrt(wp.max(overlap, 0.0))
        young = pairs.young_eff[pair]
        a = contact_radius(radius_eff, overlap)
        elastic, kn = hertz_normal(young, a, overlap)
        impulse = normal_impulse(spring, damper, kn, m_i, overlap, root, approach, approach_change, h[HISTORY_IMPULSE], dt)
        if impulse == 0.0 and overlap <= 0.0:
            return wp.vec3(0.0), wp.vec3(0.0), 0.0, 0.0, hist_t(), 0, 0.0
        h[HISTORY_IMPULSE] = impulse
        fn = impulse / dt  # mean normal force over the kick [N]
        force = -fn * normal
        torque = wp.vec3(0.0)
        resist_i = float(0.0)
        resist_j = float(0.0)
        ct = float(0.0)
        if overlap > 0.0:
            attraction = cohesion(pairs.cohesion_parameters, pair, radius_eff, overlap, a)
            force = force + attraction * normal
            slip_half = velocity_half - approach * normal
            velocity = velocity_half + 0.5 * velocity_change  # predicted at t_n
            slip = velocity - wp.dot(velocity, normal) * normal
            # the displacement over the part of the last step the bodies overlapped: delta / u of it when they met
            # inside it (u dt > delta), else all of it
            overlapped = dt
            if approach * dt > overlap:
                overlapped = overlap / approach
            increment = slip_half * overlapped
            slip_speed = float(0.0)  # the base friction slot does not read it: no square root for it
            if wp.static(friction_reads_slip):
                slip_speed = wp.length(slip)
            mu = friction(pairs.friction_parameters, pair, pairs.static_friction[pair], slip_speed)
            kt = mindlin_stiffness(pairs.shear_eff[pair], a)
            ct = damping_coefficient(zeta_eff, kt, m_i)
            ht = rotate_history(wp.vec3(h[0], h[1], h[2]), normal)
            f_last = wp.vec3(h[HISTORY_TANGENTIAL_FORCE], h[HISTORY_TANGENTIAL_FORCE + 1], h[HISTORY_TANGENTIAL_FORCE + 2])
            f_last = f_last - wp.dot(f_last, normal) * normal
            ft, ht = mindlin_tangential(ht, increment, slip, f_last, kt, ct * damping_scale, mu * wp.max(fn, 0.0),
                                        tangential_inverse_mass, dt)
            h[0] = ht[0]
            h[1] = ht[1]
            h[2] = ht[2]
            h[HISTORY_TANGENTIAL_FORCE] = ft[0]
            h[HISTORY_TANGENTIAL_FORCE + 1] = ft[1]
            h[HISTORY_TANGENTIAL_FORCE + 2] = ft[2]
            force = force + ft
            if wp.static(rolling_state == 0):
                torque, resist_i, resist_j = rolling(pairs.rolling_parameters, pair, pairs.rolling_friction[pair], fn,
                                                     kn, radius_eff, m_i, spin, normal, arm_i, arm_j, dt)
            else:
                rs = read_rolling(h)
                torque, resist_i, resist_j, rs = rolling(pairs.rolling_parameters, pair, pairs.rolling_friction[pair],
                                                         fn, kn, radius_eff, m_i, spin, normal, arm_i, arm_j, rs, dt)
                for c in range(wp.static(rolling_state)):
                    h[wp.static(o_roll) + c] = rs[c]
        return force, torque, resist_i, resist_j, h, 1, ct

    _assembled[law] = contact
    return contact


# ---------------------------------------------------------------------------
# NumPy reference (float64) of the same law, for tests and tools.


def hertz_normal_reference(young_eff, radius_eff, overlap):
    s = np.sqrt(radius_eff * overlap)
    return 4.0 / 3.0 * young_eff * s * overlap, 2.0 * young_eff * s


def hertz_contact_duration(young_eff, radius_eff, mass_eff, impact_speed):
    """Hertz elastic contact time t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5) [s]."""
    return HERTZ_DURATION_FACTOR * (mass_eff**2 / (radius_eff * young_eff**2 * impact_speed)) ** 0.2


def hertz_max_overlap(young_eff, radius_eff, mass_eff, impact_speed):
    """Hertz elastic maximum overlap delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5) [m]."""
    return (15.0 * mass_eff * impact_speed**2 / (16.0 * young_eff * math.sqrt(radius_eff))) ** 0.4


def hertz_energy_reference(young_eff, radius_eff, overlap):
    """Elastic energy stored in a Hertz contact, U = 8/15 E* sqrt(R*) delta^(5/2) [J]."""
    return 8.0 / 15.0 * young_eff * np.sqrt(radius_eff) * np.maximum(overlap, 0.0) ** 2.5


def _segment_mean_force_reference(spring, x, y):
    a, b = max(x, 0.0), max(y, 0.0)
    if x > 0.0 and y > 0.0:
        sa, sb = math.sqrt(a), math.sqrt(b)
        return 0.4 * spring * (sb**4 + sb**3 * sa + sb**2 * sa**2 + sb * sa**3 + sa**4) / (sa + sb)
    if x <= 0.0 and y <= 0.0:
        return 0.0
    return 0.4 * spring * (b**2.5 - a**2.5) / (y - x)


def normal_impulse_reference(young_eff, radius_eff, mass_eff, damping_ratio, overlap, approach, approach_change,
                             impulse_last, dt):
    """Float64 version of :func:`normal_impulse` from the physical parameters: (impulse [N s], k_n [N/m])."""
    d_minus = overlap - 0.5 * dt * approach
    d_plus = overlap + 0.5 * dt * (approach + approach_change)
    if d_minus <= 0.0 and d_plus <= 0.0 and overlap <= 0.0:
        return 0.0, 0.0
    spring = 4.0 / 3.0 * young_eff * math.sqrt(radius_eff)
    damper = DAMPING_FACTOR * damping_ratio * math.sqrt(2.0 * young_eff * math.sqrt(radius_eff) * mass_eff)
    a, b = max(d_minus, 0.0), max(d_plus, 0.0)
    impulse = 0.5 * dt * (_segment_mean_force_reference(spring, d_minus, overlap)
                          + _segment_mean_force_reference(spring, overlap, d_plus))
    impulse += 0.8 * damper * (b**1.25 - a**1.25)
    kn = 1.5 * spring * math.sqrt(max(overlap, 0.0))
    dj = 0.5 * dt * (0.25 * dt * kn + damper * b**0.25)
    return impulse_last + (impulse - impulse_last) / (1.0 + dj / mass_eff), kn


def corrected_damping_ratio_reference(zeta, resolution):
    b1, b2 = restitution_correction(zeta)
    return zeta + (b1 + b2 * resolution) * resolution


def impact_restitution_reference(damping_ratio, steps_per_contact, phase=0.0, corrected=True):
    """Restitution of a head-on impact integrated exactly as the engine does (1D, no gravity, float64).

    Dimensionless: m* = R* = E* = v = 1, dt = t_c / ``steps_per_contact``; ``phase`` in [0, 1) is where
    in a step the bodies meet. ``corrected`` applies the step correction of the damping ratio (the
    table was made with ``corrected=False``, see tools/restitution_correction.py).
    """
    n = float(steps_per_contact)
    dt = HERTZ_DURATION_FACTOR / n
    zeta = corrected_damping_ratio_reference(damping_ratio, 1.0 / n**2) if corrected else damping_ratio
    gap = dt * (1.0 - phase) + 1e-15
    u, du, impulse, touched = 1.0, 0.0, 0.0, False
    for _ in range(int(60 * n)):
        j, _ = normal_impulse_reference(1.0, 1.0, 1.0, zeta, -gap, u, du, impulse, dt)
        if j == 0.0 and touched:
            return -u
        touched |= j != 0.0
        du, impulse = -j, j
        u -= j
        gap -= dt * u
    return 0.0


def hertz_mindlin_reference(young_eff, shear_eff, damping_ratio, static_friction, radius_eff, mass_eff, overlap,
                            normal, velocity_half, velocity_change, history, impulse_last, dt,
                            tangential_inverse_mass=0.0, force_last=(0.0, 0.0, 0.0)):
    """Float64 version of the base contact function for one contact that is under way (history and impact
    speed given, no step correction of the damping: ``damping_ratio`` is the one used): force on i and the new
    tangential displacement."""
    n = np.asarray(normal, float)
    v_half, dv = np.asarray(velocity_half, float), np.asarray(velocity_change, float)
    approach, approach_change = v_half @ n, dv @ n
    impulse, _ = normal_impulse_reference(young_eff, radius_eff, mass_eff, damping_ratio, overlap, approach,
                                          approach_change, impulse_last, dt)
    fn = impulse / dt
    a = math.sqrt(radius_eff * overlap)
    kt = 8.0 * shear_eff * a
    ct = DAMPING_FACTOR * damping_ratio * math.sqrt(kt * mass_eff)
    slip_half = v_half - approach * n  # at t_n - dt/2
    v = v_half + 0.5 * dv  # predicted at t_n
    slip = v - (v @ n) * n
    f_last = np.asarray(force_last, float)
    f_last = f_last - (f_last @ n) * n
    h = np.asarray(history, float)
    if h @ h > 0:
        h_t = h - (h @ n) * n
        h = h_t * (np.linalg.norm(h) / np.linalg.norm(h_t))
    overlapped = overlap / approach if approach * dt > overlap else dt  # the part of the last step in contact
    h = h + slip_half * overlapped  # the leapfrog's displacement over it
    half_kick = 0.5 * dt * tangential_inverse_mass
    spring = -kt * h  # the dashpot at the kick's mean slip, its own change implicit:
    ft = spring - ct * (slip + half_kick * (spring - f_last)) / (1.0 + ct * half_kick)
    limit = static_friction * max(fn, 0.0)  # (the engine compares squared lengths)
    if np.linalg.norm(ft) > limit:
        ft = ft * limit / np.linalg.norm(ft)
        h = -(ft + ct * (slip + half_kick * (ft - f_last))) / kt
    return ft - fn * n, h, fn
