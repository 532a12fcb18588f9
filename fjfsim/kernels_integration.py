"""Warp kernel of the integration of one step: :func:`integrate_bodies` (leapfrog, the spheres' new centres, the
walls' prescribed motion), with the step's parameters and the running diagnostics both step kernels write.

Arguments are grouped as in :mod:`fjfsim.kernels_forces` (``# Model``, ``# State in`` / ``# State out``, ...).
"""

import warp as wp

from .model import ModelArrays, StateArrays

wp.set_module_options({"enable_backward": False})

SMALL_ROTATION = wp.constant(1.0e-3)
"""Rotation angle per step [rad] below which the exponential map uses its series."""

# diagnostics slots (float array), running maxima since the last check
DIAG_OVERLAP = wp.constant(0)  # largest overlap / smaller radius [-]
DIAG_NONFINITE = wp.constant(1)  # 1 if a body's state became NaN or infinite
DIAG_SPEED = wp.constant(2)  # largest body speed or spin surface speed [m/s]
DIAG_GROUP_OVERFLOW = wp.constant(3)  # most contacts one body had beyond GROUP_CAPACITY (counted as alone)
DIAG_DAMPING_RATE = wp.constant(4)  # largest dt x (summed tangential dashpot rate of a body's contacts) [-]
N_DIAGNOSTICS = 5

# the spheres' displacements since the last list build, at the current positions (float array: reset by the force
# kernel, accumulated by integrate_bodies; at a build zero, and an empty range of each component)
MOVED_LOW = wp.constant(0)  # slots 0-2: smallest x, y, z component of a sphere's displacement [m]
MOVED_HIGH = wp.constant(3)  # slots 3-5: largest x, y, z component [m]
MOVED_SPEED = wp.constant(6)  # largest body point speed [m/s]
MOVED_WALL_SWEEP = wp.constant(7)  # the most any wall point has moved since the build, sum of wall_speed dt [m]
MOVED_PAIR_SLACK = wp.constant(8)  # largest |x_s - x_s,build| + ahead_b - s_b of a sphere [m] (> 0: its skin is used up)
MOVED_WALL_SLACK = wp.constant(9)  # largest |x_s - x_s,build| + ahead_b - WALL_REACH_PER_SHARE s_b [m] (the walls' sweep not in)
N_MOVED = 10

CONTACT_MARGIN_FACTOR = wp.constant(1.1)
"""Pairs closer than this x dt x (largest point speed) are evaluated (a contact may start inside the step); the same
factor bounds how far a body point may move in the step ahead (the lists' rebuild test)."""

WALL_REACH_PER_SHARE = wp.constant(4.0)
"""A sphere's wall triangles are gathered within r + WALL_REACH_PER_SHARE x s_b, its body's share of the pair skin
(a slow body's s_b = skin/2: twice the skin; a triangle costs little more than its closest-point test), so a sphere
may move that far towards a wall before the lists may miss it."""


@wp.struct
class StepParameters:
    dt: float  # [s]
    gravity: wp.vec3  # [m/s^2]
    max_wall_contacts: int  # contacts one sphere may have with walls at once
    wall_speed: float  # largest speed of a wall point [m/s]
    n_walls: int  # walls moved by the integration launch (its first n_walls threads)
    damping_rate_limit: float  # largest dt (D_i + D_j) of a contact's tangential dashpots [-] (kernels_forces)


@wp.struct
class BodyLoads:
    """What the force launch accumulates per body slot and the integration consumes and clears: the contact force [N],
    the torque about the centre of mass [N m], the rolling resistance against the spin [N m]."""

    force: wp.array(dtype=wp.vec3)
    torque: wp.array(dtype=wp.vec3)
    resistance: wp.array(dtype=float)


@wp.func
def rotation_quat(omega: wp.vec3, dt: float):
    """Quaternion of the rotation by omega dt (exponential map; its series below SMALL_ROTATION)."""
    speed = wp.length(omega)
    angle = speed * dt
    if angle < SMALL_ROTATION:
        a2 = 0.25 * angle * angle  # (angle / 2)^2
        v = omega * (0.5 * dt * (1.0 - a2 / 6.0))
        return wp.quat(v[0], v[1], v[2], 1.0 - 0.5 * a2 + a2 * a2 / 24.0)
    return wp.quat_from_axis_angle(omega / speed, angle)


@wp.func
def world_inverse_inertia_times(q: wp.quat, inertia: wp.vec3, x: wp.vec3):
    """I_w^-1 x = R diag(1/I) R^T x for principal moments I and orientation q (body -> world)."""
    xb = wp.quat_rotate_inv(q, x)
    return wp.quat_rotate(q, wp.vec3(xb[0] / inertia[0], xb[1] / inertia[1], xb[2] / inertia[2]))


@wp.kernel
def integrate_bodies(
    params: StepParameters,
    # Model
    model: ModelArrays,
    # State in
    state_in: StateArrays,
    # Control
    wall_velocity: wp.array(dtype=wp.vec3),
    wall_angular_velocity: wp.array(dtype=wp.vec3),
    # Contacts
    position_at_build: wp.array(dtype=wp.vec3),
    body_skin: wp.array(dtype=float),
    moved: wp.array(dtype=float),
    # Scratch (read, then cleared)
    loads: BodyLoads,
    # State out
    state_out: StateArrays,
    # Out
    diagnostics: wp.array(dtype=float),
):
    """Leapfrog for translation; rotation through the world angular momentum L.

    v += dt (F/m + g);  x += dt v.  L += dt tau (torque-free L is conserved exactly; gyroscopic motion
    follows from omega = I_w(q)^-1 L), q advanced with the midpoint angular velocity omega(q_half),
    q_new = exp(omega_half dt) q (spheres, with isotropic inertia, take omega = L / I). The rolling
    resistance T acts along -omega_hat and may stop, but never reverse, the spin along omega_hat.
    Then the spheres' world centres x_s = x + R(q) offset_s, and the statistics of their
    displacement at these centres since the last neighbour-list build (:data:`MOVED_LOW` ...), how much of its
    body's own skin a sphere has used (:data:`MOVED_PAIR_SLACK`, :data:`MOVED_WALL_SLACK`: the displacement plus the
    step ahead's reach CONTACT_MARGIN_FACTOR dt (|v| + |omega| reach), less the skin), and the walls'
    sweep since it (:data:`MOVED_WALL_SWEEP`). The first ``params.n_walls``
    threads also move the walls (prescribed: x_w += v_w dt; q_w <- exp(omega_w dt) q_w), so a step is two launches.
    """
    body_mass = model.body_mass
    body_inertia = model.body_inertia
    body_active = model.body_active
    body_sphere_start = model.body_sphere_start
    body_sphere_count = model.body_sphere_count
    body_reach = model.body_reach
    sphere_offset = model.sphere_offset
    body_position_in = state_in.body_position
    body_orientation_in = state_in.body_orientation
    body_velocity_in = state_in.body_velocity
    body_angular_velocity_in = state_in.body_angular_velocity
    body_angular_momentum_in = state_in.body_angular_momentum
    wall_position_in = state_in.wall_position
    wall_orientation_in = state_in.wall_orientation
    body_damping_rate_in = state_in.body_damping_rate  # cleared here: the next step's force launch accumulates into it
    body_force = loads.force
    body_torque = loads.torque
    body_resistance = loads.resistance
    body_position_out = state_out.body_position
    body_orientation_out = state_out.body_orientation
    body_velocity_out = state_out.body_velocity
    body_angular_velocity_out = state_out.body_angular_velocity
    body_angular_momentum_out = state_out.body_angular_momentum
    body_velocity_change_out = state_out.body_velocity_change
    body_angular_velocity_change_out = state_out.body_angular_velocity_change
    sphere_position_out = state_out.sphere_position
    max_point_speed_out = state_out.max_point_speed
    wall_position_out = state_out.wall_position
    wall_orientation_out = state_out.wall_orientation
    body_damping_rate_out = state_out.body_damping_rate
    b = wp.tid()
    dt = params.dt
    if b == 0:
        moved[MOVED_WALL_SWEEP] = moved[MOVED_WALL_SWEEP] + params.wall_speed * dt
    if b < params.n_walls:
        wall_position_out[b] = wall_position_in[b] + dt * wall_velocity[b]
        wall_orientation_out[b] = wp.normalize(rotation_quat(wall_angular_velocity[b], dt) * wall_orientation_in[b])
    if b >= body_active.shape[0]:
        return
    if body_active[b] == 0:
        return
    m = body_mass[b]
    v0 = body_velocity_in[b]
    v = v0 + dt * (body_force[b] / m + params.gravity)
    x = body_position_in[b] + dt * v

    q = body_orientation_in[b]
    inertia = body_inertia[b]
    omega0 = body_angular_velocity_in[b]
    L = body_angular_momentum_in[b] + dt * body_torque[b]
    isotropic = inertia[0] == inertia[1] and inertia[1] == inertia[2]
    omega1 = L / inertia[0]
    if not isotropic:
        omega1 = world_inverse_inertia_times(q, inertia, L)
    T = body_resistance[b]
    spin = wp.length(omega0)
    if T > 0.0 and spin > 1.0e-12:
        u = omega0 / spin
        d_omega = u * (T * dt / inertia[0])
        if not isotropic:
            d_omega = world_inverse_inertia_times(q, inertia, u * (T * dt))
        along = wp.dot(u, d_omega)
        current = wp.dot(u, omega1)
        fraction = float(0.0)
        if current > 0.0 and along > 0.0:
            fraction = wp.min(1.0, current / along)
        omega1 = omega1 - fraction * d_omega
        L = L - fraction * (T * dt) * u
    omega = omega1
    if isotropic:
        q = wp.normalize(rotation_quat(omega1, dt) * q)
    else:
        # midpoint: q_half to first order, then the exact exponential map with omega(q_half)
        q_half = wp.normalize(q + wp.quat(0.25 * dt * omega1, 0.0) * q)
        omega_half = world_inverse_inertia_times(q_half, inertia, L)
        q = wp.normalize(rotation_quat(omega_half, dt) * q)
        omega = world_inverse_inertia_times(q, inertia, L)

    body_position_out[b] = x
    body_orientation_out[b] = q
    body_velocity_out[b] = v
    body_angular_velocity_out[b] = omega
    body_angular_momentum_out[b] = L
    body_velocity_change_out[b] = v - v0
    body_angular_velocity_change_out[b] = omega - omega0
    body_force[b] = wp.vec3(0.0)
    body_torque[b] = wp.vec3(0.0)
    body_resistance[b] = 0.0
    body_damping_rate_in[b] = 0.0  # the next step's force launch accumulates into it (the states alternate)
    wp.atomic_max(diagnostics, DIAG_DAMPING_RATE, dt * body_damping_rate_out[b])

    s0 = body_sphere_start[b]
    far = float(0.0)
    low = wp.vec3(1.0e30)
    high = wp.vec3(-1.0e30)
    for s in range(s0, s0 + body_sphere_count[b]):
        xs = x + wp.quat_rotate(q, sphere_offset[s])
        sphere_position_out[s] = xs
        d = xs - position_at_build[s]
        far = wp.max(far, wp.dot(d, d))
        low = wp.min(low, d)
        high = wp.max(high, d)
    for a in range(3):
        wp.atomic_min(moved, MOVED_LOW + a, low[a])
        wp.atomic_max(moved, MOVED_HIGH + a, high[a])
    speed = wp.length(v)
    surface = wp.length(omega) * body_reach[b]
    wp.atomic_max(max_point_speed_out, 0, speed + surface)
    wp.atomic_max(moved, MOVED_SPEED, speed + surface)
    used = wp.sqrt(far) + CONTACT_MARGIN_FACTOR * dt * (speed + surface)  # how far the body's spheres may have gone
    skin_b = body_skin[b]  # by the end of the step ahead, against its own skin at the build
    wp.atomic_max(moved, MOVED_PAIR_SLACK, used - skin_b)
    wp.atomic_max(moved, MOVED_WALL_SLACK, used - WALL_REACH_PER_SHARE * skin_b)
    finite = wp.isfinite(x) and wp.isfinite(v) and wp.isfinite(omega)
    if not finite:
        wp.atomic_max(diagnostics, DIAG_NONFINITE, 1.0)
        wp.atomic_max(max_point_speed_out, 0, 1.0e30)
    wp.atomic_max(diagnostics, DIAG_SPEED, wp.max(speed, surface))
