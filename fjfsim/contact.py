"""The Hertz–Mindlin (no-slip) contact law, assembled from small sub-models.

Slots, evaluated in this fixed order (as in LAMMPS' GRANULAR package):
geometry -> normal (Hertz) -> damping (from restitution) -> cohesion -> Coulomb limit ->
tangential (Mindlin spring with history) -> rolling (constant torque, EDEM type A).
Each slot is a stateless ``@wp.func``; the NumPy functions at the bottom are the
reference implementation the tests compare against.

Four slots take a replaceable sub-model (:class:`SubModel`), chosen per run by the model
extensions (:mod:`fjfsim.extensions`): ``cohesion`` (an attraction subtracted from the normal
force), ``friction`` (the friction coefficient of the Coulomb limit), ``rolling`` (rolling
resistance) and ``restitution`` (the damping ratio). :func:`assemble_contact_law` builds one
contact function from a :class:`ContactLaw`; the force kernels are generated from it
(:func:`fjfsim.kernels.force_kernels`), so an unused sub-model costs nothing and the base law
compiles to exactly the plain Hertz–Mindlin code. Sub-model signatures (``params`` is the
pair's ``wp.vec4`` of extension parameters, packed by the extension):

* cohesion(params, radius_eff, overlap, contact_radius) -> attraction [N] (>= 0)
* friction(params, static_friction, slip_speed) -> friction coefficient [-]
* restitution(params, damping_ratio, impact_speed) -> damping ratio -beta [-]
* rolling(params, rolling_friction, normal_force, normal_stiffness, radius_eff, mass_eff,
  rolling_rate, normal, rolling_state, dt) -> (torque on i [N m], share of the constant
  torque still applied [-], new rolling_state)

Symbols: E* effective Young's modulus [Pa], G* effective shear modulus [Pa],
R* effective radius [m], m* effective mass [kg], delta normal overlap [m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
    # parameters of the sub-model in each replaceable slot, packed by its extension (zeros: base law)
    cohesion_parameters: wp.array(dtype=wp.vec4)
    friction_parameters: wp.array(dtype=wp.vec4)
    rolling_parameters: wp.array(dtype=wp.vec4)
    restitution_parameters: wp.array(dtype=wp.vec4)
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


# ---------------------------------------------------------------------------
# Replaceable slots: the base sub-models and the assembled law.

SLOTS = ("cohesion", "friction", "rolling", "restitution")


@wp.func
def no_cohesion(params: wp.vec4, radius_eff: float, overlap: float, contact_radius: float) -> float:
    """Base cohesion slot: no attraction [N]."""
    return 0.0


@wp.func
def static_friction_coefficient(params: wp.vec4, static_friction: float, slip_speed: float) -> float:
    """Base friction slot: the Coulomb coefficient is mu_s at every slip speed."""
    return static_friction


@wp.func
def constant_restitution(params: wp.vec4, damping_ratio: float, impact_speed: float) -> float:
    """Base restitution slot: -beta of the pair's restitution at every impact speed."""
    return damping_ratio


@wp.func
def constant_torque_rolling(params: wp.vec4, rolling_friction: float, normal_force: float, normal_stiffness: float,
                            radius_eff: float, mass_eff: float, rolling_rate: wp.vec3, normal: wp.vec3,
                            rolling_state: wp.vec3, dt: float):
    """Base rolling slot: no contact torque here; the whole EDEM type-A torque mu_r F_n R is applied
    per body by the integrator (see :func:`rolling_constant_torque`)."""
    return wp.vec3(0.0), 1.0, rolling_state


@dataclass(frozen=True)
class SubModel:
    """The ``@wp.func`` filling a slot; ``stateful`` if it keeps per-contact state (rolling
    torque or impact speed), which the kernels then carry from step to step."""

    name: str
    func: object
    stateful: bool = False


BASE_SUB_MODELS = {
    "cohesion": SubModel("none", no_cohesion),
    "friction": SubModel("static", static_friction_coefficient),
    "rolling": SubModel("constant_torque", constant_torque_rolling),
    "restitution": SubModel("constant", constant_restitution),
}


@dataclass(frozen=True)
class ContactLaw:
    """The sub-model chosen for each replaceable slot (the base law when built with no arguments).
    Hashable: compiled code is cached per law, keyed by the sub-model functions themselves (two plugins
    whose sub-models share a name do not collide)."""

    cohesion: SubModel = BASE_SUB_MODELS["cohesion"]
    friction: SubModel = BASE_SUB_MODELS["friction"]
    rolling: SubModel = BASE_SUB_MODELS["rolling"]
    restitution: SubModel = BASE_SUB_MODELS["restitution"]

    @property
    def stateful(self) -> bool:
        """True if some sub-model keeps per-contact state."""
        return any(getattr(self, slot).stateful for slot in SLOTS)


MIN_IMPACT_SPEED = 1.0e-6
"""Impact speed [m/s] recorded for a contact that starts without approach (marks it as begun)."""


_assembled: dict = {}


def assemble_contact_law(law: ContactLaw = ContactLaw()):
    """The contact function of ``law`` (a ``@wp.func``, cached per sub-model choice).

    ``contact(pairs, pair, radius_eff, mass_eff, overlap, normal, relative_velocity, history,
    state, group_stiffness, dt) -> (force on i, history, normal load F_n, k_n, state)``:
    ``normal`` points from body i to the other body; ``relative_velocity`` is that of i
    relative to it at the contact point [m/s]; ``group_stiffness`` is K_i of the parallel
    contacts (0: no correction). F_n is the compressive load (Hertz + damping) that sets the
    Coulomb and rolling limits; a cohesion attraction lowers the normal force but not F_n.
    ``state`` (per contact, carried only if ``law.stateful``) holds the rolling sub-model's
    state in xyz and the impact speed in w.
    """
    if law in _assembled:
        return _assembled[law]
    cohesion = law.cohesion.func
    friction = law.friction.func
    restitution = law.restitution.func
    track_impact = law.restitution.stateful

    @wp.func
    def contact(
        pairs: PairParameters,
        pair: int,
        radius_eff: float,
        mass_eff: float,
        overlap: float,
        normal: wp.vec3,
        relative_velocity: wp.vec3,
        history: wp.vec3,
        state: wp.vec4,
        group_stiffness: float,
        dt: float,
    ):
        a = contact_radius(radius_eff, overlap)
        fn_elastic, kn = hertz_normal(pairs.young_eff[pair], a, overlap)
        kt = mindlin_stiffness(pairs.shear_eff[pair], a)
        scale = damping_scale(kn, group_stiffness)
        vn = wp.dot(relative_velocity, normal)  # > 0: approaching
        new_state = state
        if wp.static(track_impact):
            if state[3] == 0.0:
                new_state = wp.vec4(state[0], state[1], state[2], wp.max(vn, MIN_IMPACT_SPEED))
        zeta = restitution(pairs.restitution_parameters[pair], pairs.damping_ratio[pair], new_state[3])
        cn = restitution_damping(zeta, kn, mass_eff) * scale
        ct = restitution_damping(zeta, kt, mass_eff) * scale
        fn = fn_elastic + cn * vn
        attraction = cohesion(pairs.cohesion_parameters[pair], radius_eff, overlap, a)
        slip = relative_velocity - vn * normal
        mu = friction(pairs.friction_parameters[pair], pairs.static_friction[pair], wp.length(slip))
        h = rotate_history(history, normal)
        ft, h = mindlin_tangential(h, slip, kt, ct, mu * wp.max(fn, 0.0), dt)
        return ft - (fn - attraction) * normal, h, fn, kn, new_state

    _assembled[law] = contact
    return contact


hertz_mindlin = assemble_contact_law(ContactLaw())
"""The base law: Hertz normal, restitution damping, Mindlin tangential with Coulomb limit."""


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
