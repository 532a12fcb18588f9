"""Warp kernels of one DEM step, the neighbour search and the spatial sort.

A step is two launches over body slots: :func:`force_kernel` (every contact of the body: sphere pairs
of its spheres' half lists and the walls they touch, forces accumulated on both bodies) and
:func:`integrate_bodies` (leapfrog, the spheres' new centres), plus :func:`integrate_walls`.
Signatures group arguments as ``# Model`` (static), ``# State in`` / ``# State out``, ``# Control``,
``# Contacts`` (history read and written), ``# Scratch`` and ``# Out``; arrays read from a state end in
``_in``, arrays written to one in ``_out``.

A pair of bodies is handled by the thread of the one with the lower slot: the half lists keep j > i and
a body's spheres are contiguous, so every sphere pair of two bodies sits in that body's rows. That
thread sees all the parallel contacts of the pair and gives each its share of the effective mass
(:mod:`fjfsim.contact`). Forces on the other body are added atomically: on the CPU in a fixed order
(one thread after the other); on a GPU the float additions of several threads to one body happen in
an order that varies from run to run, so results agree to rounding, not bit for bit. The solver's
``deterministic`` option compiles the force kernel with Warp's deterministic atomics
(``wp.DeterministicMode.RUN_TO_RUN``: the additions to one body are sorted by thread and summed in that
order), which fixes it at some cost on a GPU and changes nothing on the CPU.
"""


import warp as wp

wp.set_module_options({"enable_backward": False})

from .contact import (  # noqa: E402
    BASE_HISTORY_SIZE,
    COLINEAR_WALL_NORMALS,
    HISTORY_IMPACT_SPEED,
    MIN_CONTACT_DISTANCE,
    WALL_HISTORY_MATCH,
    ContactLaw,
    PairParameters,
    assemble_contact_law,
)

GROUP_CAPACITY = 32
"""Touching contacts per body remembered for the parallel-contact share; beyond it a contact counts as alone."""

SMALL_ROTATION = wp.constant(1.0e-3)
"""Rotation angle per step [rad] below which the exponential map uses its series."""

OVERLAP_REPORTED = wp.constant(0.05)
"""Overlaps above this fraction of the smaller radius are recorded in the diagnostics (blow-up check)."""

CONTACT_MARGIN_FACTOR = wp.constant(1.1)
"""Pairs closer than this x dt x (largest point speed) are evaluated (a contact may start inside the step)."""

# diagnostics slots (float array), running maxima since the last check
DIAG_OVERLAP = wp.constant(0)  # largest overlap / smaller radius [-]
DIAG_NONFINITE = wp.constant(1)  # 1 if a body's state became NaN or infinite
DIAG_SPEED = wp.constant(2)  # largest body speed or spin surface speed [m/s]
DIAG_GROUP_OVERFLOW = wp.constant(3)  # most contacts one body had beyond GROUP_CAPACITY (counted as alone)
N_DIAGNOSTICS = 4


@wp.struct
class StepParameters:
    dt: float  # [s]
    gravity: wp.vec3  # [m/s^2]
    max_wall_contacts: int  # contacts one sphere may have with walls at once
    wall_speed: float  # largest speed of a wall point [m/s]


# ---------------------------------------------------------------------------
# geometry helpers


@wp.func
def closest_point_on_triangle(p: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3):
    """Closest point of triangle abc to p, and 1 if it lies inside the face, 0 on an edge or vertex (Ericson 5.1.5)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = wp.dot(ab, ap)
    d2 = wp.dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return a, 0
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return b, 0
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        return a + ab * (d1 / (d1 - d3)), 0
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return c, 0
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        return a + ac * (d2 / (d2 - d6)), 0
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))), 0
    denom = 1.0 / (va + vb + vc)
    return a + ab * (vb * denom) + ac * (vc * denom), 1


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


@wp.func
def morton3(x: int, y: int, z: int):
    """Interleave the low 10 bits of x, y, z (a Z-order key, 30 bits)."""
    key = int(0)
    for bit in range(10):
        key = key | (((x >> bit) & 1) << (3 * bit)) | (((y >> bit) & 1) << (3 * bit + 1)) | (((z >> bit) & 1) << (3 * bit + 2))
    return key


# ---------------------------------------------------------------------------
# integration


@wp.kernel
def integrate_bodies(
    params: StepParameters,
    # Model
    body_mass: wp.array(dtype=float),
    body_inertia: wp.array(dtype=wp.vec3),
    body_active: wp.array(dtype=int),
    body_sphere_start: wp.array(dtype=int),
    body_sphere_count: wp.array(dtype=int),
    body_reach: wp.array(dtype=float),
    sphere_offset: wp.array(dtype=wp.vec3),
    # State in
    body_position_in: wp.array(dtype=wp.vec3),
    body_orientation_in: wp.array(dtype=wp.quat),
    body_velocity_in: wp.array(dtype=wp.vec3),
    body_angular_velocity_in: wp.array(dtype=wp.vec3),
    body_angular_momentum_in: wp.array(dtype=wp.vec3),
    # Contacts
    position_at_build: wp.array(dtype=wp.vec3),
    max_displacement_sq: wp.array(dtype=float),
    # Scratch (read, then cleared)
    body_force: wp.array(dtype=wp.vec3),
    body_torque: wp.array(dtype=wp.vec3),
    body_resistance: wp.array(dtype=float),
    # State out
    body_position_out: wp.array(dtype=wp.vec3),
    body_orientation_out: wp.array(dtype=wp.quat),
    body_velocity_out: wp.array(dtype=wp.vec3),
    body_angular_velocity_out: wp.array(dtype=wp.vec3),
    body_angular_momentum_out: wp.array(dtype=wp.vec3),
    body_velocity_change_out: wp.array(dtype=wp.vec3),
    body_angular_velocity_change_out: wp.array(dtype=wp.vec3),
    sphere_position_out: wp.array(dtype=wp.vec3),
    max_point_speed_out: wp.array(dtype=float),
    # Out
    diagnostics: wp.array(dtype=float),
):
    """Leapfrog for translation; rotation through the world angular momentum L.

    v += dt (F/m + g);  x += dt v.  L += dt tau (torque-free L is conserved exactly; gyroscopic motion
    follows from omega = I_w(q)^-1 L), q advanced with the midpoint angular velocity omega(q_half),
    q_new = exp(omega_half dt) q (spheres, with isotropic inertia, take omega = L / I). The rolling
    resistance T acts along -omega_hat and may stop, but never reverse, the spin along omega_hat.
    Then the spheres' world centres x_s = x + R(q) offset_s, and the running maximum of their
    displacement since the last neighbour-list build.
    """
    b = wp.tid()
    if body_active[b] == 0:
        return
    dt = params.dt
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

    s0 = body_sphere_start[b]
    moved = float(0.0)
    for s in range(s0, s0 + body_sphere_count[b]):
        xs = x + wp.quat_rotate(q, sphere_offset[s])
        sphere_position_out[s] = xs
        d = xs - position_at_build[s]
        moved = wp.max(moved, wp.dot(d, d))
    wp.atomic_max(max_displacement_sq, 0, moved)
    speed = wp.length(v)
    surface = wp.length(omega) * body_reach[b]
    wp.atomic_max(max_point_speed_out, 0, speed + surface)
    finite = wp.isfinite(x) and wp.isfinite(v) and wp.isfinite(omega)
    if not finite:
        wp.atomic_max(diagnostics, DIAG_NONFINITE, 1.0)
        wp.atomic_max(max_point_speed_out, 0, 1.0e30)
    wp.atomic_max(diagnostics, DIAG_SPEED, wp.max(speed, surface))


@wp.kernel
def integrate_walls(
    params: StepParameters,
    # State in
    wall_position_in: wp.array(dtype=wp.vec3),
    wall_orientation_in: wp.array(dtype=wp.quat),
    # Control
    wall_velocity: wp.array(dtype=wp.vec3),
    wall_angular_velocity: wp.array(dtype=wp.vec3),
    # State out
    wall_position_out: wp.array(dtype=wp.vec3),
    wall_orientation_out: wp.array(dtype=wp.quat),
):
    """Prescribed kinematics: x_w += v_w dt; q_w <- exp(omega_w dt) q_w."""
    w = wp.tid()
    wall_position_out[w] = wall_position_in[w] + params.dt * wall_velocity[w]
    wall_orientation_out[w] = wp.normalize(rotation_quat(wall_angular_velocity[w], params.dt) * wall_orientation_in[w])



@wp.func
def pair_point(x: wp.vec3, r: float, d: wp.vec3, dist: float, rj: float, xb: wp.vec3, xbj: wp.vec3):
    """Normal (i to j), overlap [m] and the contact point's lever arms from both centres of mass [m] of spheres i
    (centre x, radius r) and j (at x + d, distance dist, radius rj)."""
    overlap = r + rj - dist
    n = d * (1.0 / dist)
    p = x + n * (r - 0.5 * overlap)
    return n, overlap, p - xb, p - xbj


@wp.func
def point_velocity(v: wp.vec3, w: wp.vec3, dv: wp.vec3, dw: wp.vec3, arm: wp.vec3):
    """Velocity at t - dt/2 of a body point at lever ``arm``, and its change over the last step."""
    return v + wp.cross(w, arm), dv + wp.cross(dw, arm)


@wp.func
def inverse_mass_at(mass: float, inertia: wp.vec3, q: wp.quat, arm: wp.vec3, n: wp.vec3):
    """1/m + (r x n) . I_w^-1 (r x n): the inverse of the mass a body shows at lever ``arm`` along ``n`` [1/kg]."""
    c = wp.cross(arm, n)
    if inertia[0] == inertia[1] and inertia[1] == inertia[2]:
        return 1.0 / mass + wp.dot(c, c) / inertia[0]
    return 1.0 / mass + wp.dot(c, world_inverse_inertia_times(q, inertia, c))


@wp.func
def deepest_overlap(overlap: float, approach: float, approach_change: float, dt: float):
    """Largest overlap the kick t -+ dt/2 sees: max(delta_-, delta, delta_+) (sizes the parallel-contact share)."""
    return wp.max(overlap + 0.5 * dt * wp.max(approach + approach_change, -approach), overlap)


# ---------------------------------------------------------------------------
# forces, generated per contact law


_force_kernels: dict = {}


def force_kernel(law: ContactLaw, parallel: bool, deterministic: bool = False):
    """The per-body contact-force kernel of ``law``; ``parallel`` compiles in the effective mass a contact carries
    (models with clumps): the parallel-contact share, and for a lone contact the mass its bodies show at the contact
    point with their rotation; without it every contact has the translational m* (as codes without the
    correction). ``deterministic``: Warp's deterministic atomics (module docstring). The slot functions are
    captured at code generation (``wp.static``), so the base law's kernel contains no extension code. Cached per
    (law, parallel, deterministic)."""
    key = (law, bool(parallel), bool(deterministic))
    if key in _force_kernels:
        return _force_kernels[key]
    contact = assemble_contact_law(law)
    hist_t = law.history_type
    H = law.history_size
    o_roll = law.state_offsets()["rolling"]
    n_roll = law.rolling.state_size

    @wp.func
    def group_share(group_other: wp.array2d(dtype=int), group_stiffness: wp.array2d(dtype=float),
                    group_normal: wp.array2d(dtype=wp.vec3), b: int, n_group: int, other: int, kn: float,
                    normal: wp.vec3):
        """k_i / K_i with K_i = sum_j k_j (n_i . n_j)^2 over the recorded contacts of body b with ``other``."""
        total = float(0.0)
        for g in range(wp.min(n_group, wp.static(GROUP_CAPACITY))):
            if group_other[b, g] == other:
                c = wp.dot(normal, group_normal[b, g])
                total += group_stiffness[b, g] * c * c
        if total > kn:
            return kn / total
        return 1.0

    @wp.func
    def record(group_other: wp.array2d(dtype=int), group_stiffness: wp.array2d(dtype=float),
               group_normal: wp.array2d(dtype=wp.vec3), diagnostics: wp.array(dtype=float), b: int, n_group: int,
               other: int, kn: float, normal: wp.vec3):
        """Append a touching contact to body b's group table; past its capacity only the count grows."""
        if n_group < wp.static(GROUP_CAPACITY):
            group_other[b, n_group] = other
            group_stiffness[b, n_group] = kn
            group_normal[b, n_group] = normal
        else:
            wp.atomic_max(diagnostics, DIAG_GROUP_OVERFLOW, float(n_group + 1 - wp.static(GROUP_CAPACITY)))
        return n_group + 1

    options = {"deterministic": wp.DeterministicMode.RUN_TO_RUN} if deterministic else None

    @wp.kernel(module="unique", module_options=options)
    def body_forces(
        params: StepParameters,
        # Model
        pairs: PairParameters,
        body_mass: wp.array(dtype=float),
        body_inertia: wp.array(dtype=wp.vec3),
        body_material: wp.array(dtype=int),
        body_sphere_start: wp.array(dtype=int),
        body_sphere_count: wp.array(dtype=int),
        body_active: wp.array(dtype=int),
        sphere_body: wp.array(dtype=int),
        sphere_radius: wp.array(dtype=float),
        triangle_v0: wp.array(dtype=wp.vec3),
        triangle_v1: wp.array(dtype=wp.vec3),
        triangle_v2: wp.array(dtype=wp.vec3),
        triangle_wall: wp.array(dtype=int),
        wall_material: wp.array(dtype=int),
        # State in
        body_position_in: wp.array(dtype=wp.vec3),
        body_orientation_in: wp.array(dtype=wp.quat),
        body_velocity_in: wp.array(dtype=wp.vec3),
        body_angular_velocity_in: wp.array(dtype=wp.vec3),
        body_velocity_change_in: wp.array(dtype=wp.vec3),
        body_angular_velocity_change_in: wp.array(dtype=wp.vec3),
        sphere_position_in: wp.array(dtype=wp.vec3),
        wall_position_in: wp.array(dtype=wp.vec3),
        wall_orientation_in: wp.array(dtype=wp.quat),
        max_point_speed_in: wp.array(dtype=float),
        # Control
        wall_velocity: wp.array(dtype=wp.vec3),
        wall_angular_velocity: wp.array(dtype=wp.vec3),
        # Contacts (history read and written)
        pair_index: wp.array2d(dtype=int),
        pair_count: wp.array(dtype=int),
        pair_history: wp.array2d(dtype=hist_t),
        wall_candidate: wp.array2d(dtype=int),
        wall_candidate_count: wp.array(dtype=int),
        wall_slot_wall: wp.array2d(dtype=int),
        wall_slot_normal: wp.array2d(dtype=wp.vec3),
        wall_slot_history: wp.array2d(dtype=hist_t),
        wall_slot_count: wp.array(dtype=int),
        # Scratch
        hit_wall: wp.array2d(dtype=int),
        hit_normal: wp.array2d(dtype=wp.vec3),
        hit_overlap: wp.array2d(dtype=float),
        hit_history: wp.array2d(dtype=hist_t),
        hit_count: wp.array(dtype=int),
        group_other: wp.array2d(dtype=int),
        group_stiffness: wp.array2d(dtype=float),
        group_normal: wp.array2d(dtype=wp.vec3),
        # Out
        body_force: wp.array(dtype=wp.vec3),
        body_torque: wp.array(dtype=wp.vec3),
        body_resistance: wp.array(dtype=float),
        max_point_speed_out: wp.array(dtype=float),
        diagnostics: wp.array(dtype=float),
    ):
        """Every contact of body b's spheres: the pairs of their half lists and their wall contacts."""
        b = wp.tid()
        if b == 0:
            max_point_speed_out[0] = 0.0  # integrate_bodies of this step accumulates into it
        if body_active[b] == 0:
            return
        dt = params.dt
        margin = CONTACT_MARGIN_FACTOR * dt * max_point_speed_in[0]
        xb = body_position_in[b]
        vb = body_velocity_in[b]
        wb = body_angular_velocity_in[b]
        dvb = body_velocity_change_in[b]
        dwb = body_angular_velocity_change_in[b]
        mb = body_mass[b]
        ib = body_inertia[b]
        qb = body_orientation_in[b]
        row = body_material[b] * pairs.n_materials
        s0 = body_sphere_start[b]
        s1 = s0 + body_sphere_count[b]
        max_walls = params.max_wall_contacts

        # pass 1: the wall contacts of each sphere (one per touched surface), and the stiffness and normal of
        # every touching contact for the parallel-contact share
        n_group = int(0)
        for s in range(s0, s1):
            x = sphere_position_in[s]
            r = sphere_radius[s]
            if wp.static(parallel):
                for k in range(pair_count[s]):
                    j = pair_index[s, k]
                    xj = sphere_position_in[j]
                    rj = sphere_radius[j]
                    d = xj - x
                    dist2 = wp.dot(d, d)
                    reach = r + rj + margin
                    if dist2 > reach * reach or dist2 < MIN_CONTACT_DISTANCE * MIN_CONTACT_DISTANCE:
                        continue
                    dist = wp.sqrt(dist2)
                    bj = sphere_body[j]
                    n, overlap, arm_i, arm_j = pair_point(x, r, d, dist, rj, xb, body_position_in[bj])
                    vi, dvi = point_velocity(vb, wb, dvb, dwb, arm_i)
                    vj, dvj = point_velocity(body_velocity_in[bj], body_angular_velocity_in[bj],
                                             body_velocity_change_in[bj], body_angular_velocity_change_in[bj], arm_j)
                    deepest = deepest_overlap(overlap, wp.dot(vi - vj, n), wp.dot(dvi - dvj, n), dt)
                    if deepest > 0.0:
                        young = pairs.young_eff[row + body_material[bj]]
                        kn = 2.0 * young * wp.sqrt(r * rj / (r + rj) * deepest)
                        n_group = record(group_other, group_stiffness, group_normal, diagnostics, b, n_group, bj, kn, n)
            # faces fill the hit slots from the front, edge/vertex contacts from the back
            n_faces = int(0)
            n_edges = int(0)
            w_frame = int(-1)
            xl = wp.vec3(0.0)
            q = wp.quat_identity()
            reach = r + margin + CONTACT_MARGIN_FACTOR * dt * params.wall_speed
            for c in range(wall_candidate_count[s]):
                t = wall_candidate[s, c]
                w = triangle_wall[t]
                if w != w_frame:
                    q = wall_orientation_in[w]
                    xl = wp.quat_rotate_inv(q, x - wall_position_in[w])
                    w_frame = w
                cp, on_face = closest_point_on_triangle(xl, triangle_v0[t], triangle_v1[t], triangle_v2[t])
                dl = xl - cp
                dist2 = wp.dot(dl, dl)
                if dist2 >= reach * reach or dist2 < MIN_CONTACT_DISTANCE * MIN_CONTACT_DISTANCE:
                    continue
                dist = wp.sqrt(dist2)
                normal = wp.quat_rotate(q, dl / dist)  # from the wall towards the sphere centre
                overlap = r - dist
                lo = int(0)
                hi = n_faces
                if on_face == 0:
                    lo = max_walls - n_edges
                    hi = max_walls
                merged = int(0)
                for m in range(lo, hi):
                    if hit_wall[s, m] == w and wp.dot(hit_normal[s, m], normal) > COLINEAR_WALL_NORMALS:
                        merged = 1  # the same surface seen through another triangle
                        if overlap > hit_overlap[s, m]:
                            hit_overlap[s, m] = overlap
                            hit_normal[s, m] = normal
                if merged == 0 and n_faces + n_edges < max_walls:
                    slot = n_faces
                    if on_face == 1:
                        n_faces += 1
                    else:
                        n_edges += 1
                        slot = max_walls - n_edges
                    hit_wall[s, slot] = w
                    hit_normal[s, slot] = normal
                    hit_overlap[s, slot] = overlap
            # an edge or vertex contact counts only if no face of the same wall is touched
            n_hits = n_faces
            for e in range(max_walls - n_edges, max_walls):
                w = hit_wall[s, e]
                covered = int(0)
                for m in range(n_faces):
                    if hit_wall[s, m] == w:
                        covered = 1
                if covered == 0:
                    hit_wall[s, n_hits] = w
                    hit_normal[s, n_hits] = hit_normal[s, e]
                    hit_overlap[s, n_hits] = hit_overlap[s, e]
                    n_hits += 1
            # history from the stored slot of the same wall whose normal is closest
            for m in range(n_hits):
                w = hit_wall[s, m]
                h = hist_t()
                best = float(WALL_HISTORY_MATCH)
                for k in range(wall_slot_count[s]):
                    if wall_slot_wall[s, k] == w:
                        align = wp.dot(wall_slot_normal[s, k], hit_normal[s, m])
                        if align > best:
                            best = align
                            h = wall_slot_history[s, k]
                hit_history[s, m] = h
                if wp.static(parallel):
                    overlap = hit_overlap[s, m]
                    n = -hit_normal[s, m]
                    arm = x + n * (r - 0.5 * overlap) - xb
                    vi, dvi = point_velocity(vb, wb, dvb, dwb, arm)
                    v_wall = wall_velocity[w] + wp.cross(wall_angular_velocity[w], xb + arm - wall_position_in[w])
                    deepest = deepest_overlap(overlap, wp.dot(vi - v_wall, n), wp.dot(dvi, n), dt)
                    if deepest > 0.0:
                        young = pairs.young_eff[row + wall_material[w]]
                        n_group = record(group_other, group_stiffness, group_normal, diagnostics, b, n_group, -1 - w,
                                         2.0 * young * wp.sqrt(r * deepest), hit_normal[s, m])
            if n_hits != hit_count[s]:
                hit_count[s] = n_hits

        # pass 2: forces
        f_b = wp.vec3(0.0)
        t_b = wp.vec3(0.0)
        resist_b = float(0.0)
        largest = float(0.0)
        n_active = int(0)
        for s in range(s0, s1):
            x = sphere_position_in[s]
            r = sphere_radius[s]
            for k in range(pair_count[s]):
                j = pair_index[s, k]
                xj = sphere_position_in[j]
                rj = sphere_radius[j]
                d = xj - x
                dist2 = wp.dot(d, d)
                reach = r + rj + margin
                if dist2 > reach * reach or dist2 < MIN_CONTACT_DISTANCE * MIN_CONTACT_DISTANCE:
                    old = pair_history[s, k]
                    if old[HISTORY_IMPACT_SPEED] != 0.0:
                        pair_history[s, k] = hist_t()
                    continue
                dist = wp.sqrt(dist2)
                bj = sphere_body[j]
                n, overlap, arm_i, arm_j = pair_point(x, r, d, dist, rj, xb, body_position_in[bj])
                wj = body_angular_velocity_in[bj]
                dwj = body_angular_velocity_change_in[bj]
                vi, dvi = point_velocity(vb, wb, dvb, dwb, arm_i)
                vj, dvj = point_velocity(body_velocity_in[bj], wj, body_velocity_change_in[bj], dwj, arm_j)
                w_half = vi - vj
                w_change = dvi - dvj
                approach = wp.dot(w_half, n)
                approach_change = wp.dot(w_change, n)
                mj = body_mass[bj]
                radius_eff = r * rj / (r + rj)
                share = float(1.0)
                if wp.static(parallel):
                    deepest = deepest_overlap(overlap, approach, approach_change, dt)
                    if deepest > 0.0:
                        kn = 2.0 * pairs.young_eff[row + body_material[bj]] * wp.sqrt(radius_eff * deepest)
                        share = group_share(group_other, group_stiffness, group_normal, b, n_group, bj, kn, n)
                # a lone contact: the mass the two bodies show at the contact point, rotation included; contacts in
                # parallel share the translational one (together they hold the rotation the lone one would let go)
                mass_eff = mb * mj / (mb + mj)
                if wp.static(parallel):  # (a sphere's r x n is zero: models without clumps need none of this)
                    if share >= 1.0:
                        mass_eff = 1.0 / (inverse_mass_at(mb, ib, qb, arm_i, n)
                                          + inverse_mass_at(mj, body_inertia[bj], body_orientation_in[bj], arm_j, n))
                f, tq, res_i, res_j, h, active = contact(
                    pairs, row + body_material[bj], radius_eff, mass_eff, share, overlap, n,
                    w_half + 0.5 * w_change, approach, approach_change,
                    (wb + 0.5 * dwb) - (wj + 0.5 * dwj), arm_i, arm_j, pair_history[s, k], dt)
                pair_history[s, k] = h
                if active == 0:
                    continue
                f_b += f
                t_b += wp.cross(arm_i, f) + tq
                resist_b += res_i
                n_active += 1
                wp.atomic_add(body_force, bj, -f)
                wp.atomic_add(body_torque, bj, wp.cross(arm_j, -f) - tq)
                if res_j > 0.0:
                    wp.atomic_add(body_resistance, bj, res_j)
                if overlap > OVERLAP_REPORTED * wp.min(r, rj):
                    largest = wp.max(largest, overlap / wp.min(r, rj))
            n_hits = hit_count[s]
            for m in range(n_hits):
                w = hit_wall[s, m]
                n = -hit_normal[s, m]  # from the sphere towards the wall
                overlap = hit_overlap[s, m]
                arm = x + n * (r - 0.5 * overlap) - xb
                vi, dvi = point_velocity(vb, wb, dvb, dwb, arm)
                w_half = vi - (wall_velocity[w] + wp.cross(wall_angular_velocity[w], xb + arm - wall_position_in[w]))
                approach = wp.dot(w_half, n)
                approach_change = wp.dot(dvi, n)
                share = float(1.0)
                if wp.static(parallel):
                    deepest = deepest_overlap(overlap, approach, approach_change, dt)
                    if deepest > 0.0:
                        kn = 2.0 * pairs.young_eff[row + wall_material[w]] * wp.sqrt(r * deepest)
                        share = group_share(group_other, group_stiffness, group_normal, b, n_group, -1 - w, kn, -n)
                mass_eff = mb
                if wp.static(parallel):
                    if share >= 1.0:
                        mass_eff = 1.0 / inverse_mass_at(mb, ib, qb, arm, n)
                f, tq, res_i, res_j, h, active = contact(
                    pairs, row + wall_material[w], r, mass_eff, share, overlap, n, w_half + 0.5 * dvi, approach,
                    approach_change, wb + 0.5 * dwb - wall_angular_velocity[w], arm, wp.vec3(0.0), hit_history[s, m],
                    dt)
                wall_slot_wall[s, m] = w
                wall_slot_normal[s, m] = -n
                wall_slot_history[s, m] = h
                if active == 0:
                    wall_slot_wall[s, m] = -1
                    continue
                n_active += 1
                f_b += f
                t_b += wp.cross(arm, f) + tq
                resist_b += res_i
                if overlap > OVERLAP_REPORTED * r:
                    largest = wp.max(largest, overlap / r)
            n_slots = wall_slot_count[s]
            if n_slots != n_hits:
                for m in range(n_hits, n_slots):
                    wall_slot_wall[s, m] = -1
                wall_slot_count[s] = n_hits
        if largest > 0.0:
            wp.atomic_max(diagnostics, DIAG_OVERLAP, largest)
        if n_active > 0:
            wp.atomic_add(body_force, b, f_b)
            wp.atomic_add(body_torque, b, t_b)
            if resist_b > 0.0:
                wp.atomic_add(body_resistance, b, resist_b)

    _force_kernels[key] = body_forces
    return body_forces


# ---------------------------------------------------------------------------
# neighbour lists


_pair_list_kernels: dict = {}


def pair_list_kernel(law: ContactLaw):
    """The half-list build kernel for ``law``'s history type; history is carried over from the previous list, which
    may be in the slot order before a sort (``previous_of``) and may hold a pair the other way round (then its
    antisymmetric parts -- the tangential spring and the slot states -- change sign)."""
    if law in _pair_list_kernels:
        return _pair_list_kernels[law]
    hist_t = law.history_type
    o_state = law.state_offsets()["cohesion"]
    H = law.history_size

    @wp.func
    def swapped(h: hist_t):
        out = h
        out[0] = -h[0]
        out[1] = -h[1]
        out[2] = -h[2]
        for c in range(wp.static(o_state), wp.static(H)):
            out[c] = -h[c]
        return out

    @wp.kernel(module="unique")
    def build_pair_list(
        grid: wp.uint64,
        max_radius: float,
        skin: float,
        # Model
        body_active: wp.array(dtype=int),
        sphere_body: wp.array(dtype=int),
        sphere_radius: wp.array(dtype=float),
        # State in
        sphere_position_in: wp.array(dtype=wp.vec3),
        # Contacts in: the previous list (in the slots before the sort) and the map to it
        previous_of: wp.array(dtype=int),
        previous_index: wp.array2d(dtype=int),
        previous_count: wp.array(dtype=int),
        previous_history: wp.array2d(dtype=hist_t),
        # Contacts out
        index: wp.array2d(dtype=int),
        count: wp.array(dtype=int),
        history: wp.array2d(dtype=hist_t),
        position_at_build: wp.array(dtype=wp.vec3),
        capacity: int,
        required: wp.array(dtype=int),
    ):
        """Half list of sphere pairs (j > i, other body) closer than r_i + r_j + skin."""
        i = wp.tid()
        x = sphere_position_in[i]
        position_at_build[i] = x
        count[i] = 0
        b = sphere_body[i]
        if body_active[b] == 0:
            return
        r = sphere_radius[i]
        oi = previous_of[i]
        n = int(0)
        query = wp.hash_grid_query(grid, x, r + max_radius + skin)
        j = int(0)
        while wp.hash_grid_query_next(query, j):
            if j <= i:
                continue
            bj = sphere_body[j]
            if bj == b or body_active[bj] == 0:
                continue
            reach = r + sphere_radius[j] + skin
            d = sphere_position_in[j] - x
            if wp.dot(d, d) > reach * reach:
                continue
            if n < capacity:
                h = hist_t()
                oj = previous_of[j]
                if oi >= 0 and oj >= 0:
                    found = int(0)
                    for k in range(previous_count[oi]):
                        if previous_index[oi, k] == oj:
                            h = previous_history[oi, k]
                            found = 1
                    if found == 0:
                        for k in range(previous_count[oj]):
                            if previous_index[oj, k] == oi:
                                h = swapped(previous_history[oj, k])
                index[i, n] = j
                history[i, n] = h
            n += 1
        if n > capacity:
            wp.atomic_max(required, 0, n)
            n = capacity
        count[i] = n

    _pair_list_kernels[law] = build_pair_list
    return build_pair_list


@wp.kernel
def build_wall_candidates(
    skin: float,
    n_walls: int,
    # Model
    body_active: wp.array(dtype=int),
    sphere_body: wp.array(dtype=int),
    sphere_radius: wp.array(dtype=float),
    wall_mesh: wp.array(dtype=wp.uint64),
    wall_first_triangle: wp.array(dtype=int),
    # State in
    sphere_position_in: wp.array(dtype=wp.vec3),
    wall_position_in: wp.array(dtype=wp.vec3),
    wall_orientation_in: wp.array(dtype=wp.quat),
    # Contacts out
    candidate: wp.array2d(dtype=int),
    candidate_count: wp.array(dtype=int),
    capacity: int,
    required: wp.array(dtype=int),
):
    """Triangles whose bounding box comes within r + skin of each sphere (BVH query in each wall's frame)."""
    s = wp.tid()
    candidate_count[s] = 0
    if body_active[sphere_body[s]] == 0:
        return
    reach = sphere_radius[s] + skin
    n = int(0)
    for w in range(n_walls):
        xl = wp.quat_rotate_inv(wall_orientation_in[w], sphere_position_in[s] - wall_position_in[w])
        query = wp.mesh_query_aabb(wall_mesh[w], xl - wp.vec3(reach), xl + wp.vec3(reach))
        face = int(0)
        while wp.mesh_query_aabb_next(query, face):
            if n < capacity:
                candidate[s, n] = wall_first_triangle[w] + face
            n += 1
    if n > capacity:
        wp.atomic_max(required, 0, n)
        n = capacity
    candidate_count[s] = n


# ---------------------------------------------------------------------------
# spatial sort of the body slots


@wp.kernel
def body_sort_keys(
    cell: float,
    origin: wp.vec3,
    # Model
    body_active: wp.array(dtype=int),
    # State in
    body_position_in: wp.array(dtype=wp.vec3),
    # Out
    keys: wp.array(dtype=int),
    values: wp.array(dtype=int),
):
    """Z-order key of each body's grid cell; removed bodies sort last."""
    b = wp.tid()
    values[b] = b
    if body_active[b] == 0:
        keys[b] = 2147483647
        return
    g = (body_position_in[b] - origin) / cell
    keys[b] = morton3(wp.clamp(int(g[0]), 0, 1023), wp.clamp(int(g[1]), 0, 1023), wp.clamp(int(g[2]), 0, 1023))


@wp.kernel
def sorted_sphere_counts(order: wp.array(dtype=int), body_sphere_count: wp.array(dtype=int), counts: wp.array(dtype=int)):
    b = wp.tid()
    counts[b] = body_sphere_count[order[b]]


_permute_kernels: dict = {}


def permute_kernel(hist_t):
    """Gather body and sphere slots into the sorted order (into scratch copies); per history type."""
    if hist_t in _permute_kernels:
        return _permute_kernels[hist_t]

    @wp.kernel(module="unique")
    def permute_slots(
        order: wp.array(dtype=int),
        new_start: wp.array(dtype=int),
        # Model in
        body_mass: wp.array(dtype=float),
        body_inertia: wp.array(dtype=wp.vec3),
        body_material: wp.array(dtype=int),
        body_sphere_start: wp.array(dtype=int),
        body_sphere_count: wp.array(dtype=int),
        body_active: wp.array(dtype=int),
        body_id: wp.array(dtype=int),
        body_reach: wp.array(dtype=float),
        sphere_offset: wp.array(dtype=wp.vec3),
        sphere_radius: wp.array(dtype=float),
        # State in
        body_position: wp.array(dtype=wp.vec3),
        body_orientation: wp.array(dtype=wp.quat),
        body_velocity: wp.array(dtype=wp.vec3),
        body_angular_velocity: wp.array(dtype=wp.vec3),
        body_angular_momentum: wp.array(dtype=wp.vec3),
        body_velocity_change: wp.array(dtype=wp.vec3),
        body_angular_velocity_change: wp.array(dtype=wp.vec3),
        sphere_position: wp.array(dtype=wp.vec3),
        # Contacts in
        wall_slot_wall: wp.array2d(dtype=int),
        wall_slot_normal: wp.array2d(dtype=wp.vec3),
        wall_slot_history: wp.array2d(dtype=hist_t),
        wall_slot_count: wp.array(dtype=int),
        max_wall_contacts: int,
        # Out (scratch copies in the new order, and the old slot of each new sphere)
        o_body_mass: wp.array(dtype=float),
        o_body_inertia: wp.array(dtype=wp.vec3),
        o_body_material: wp.array(dtype=int),
        o_body_sphere_start: wp.array(dtype=int),
        o_body_sphere_count: wp.array(dtype=int),
        o_body_active: wp.array(dtype=int),
        o_body_id: wp.array(dtype=int),
        o_body_reach: wp.array(dtype=float),
        o_sphere_body: wp.array(dtype=int),
        o_sphere_offset: wp.array(dtype=wp.vec3),
        o_sphere_radius: wp.array(dtype=float),
        o_body_position: wp.array(dtype=wp.vec3),
        o_body_orientation: wp.array(dtype=wp.quat),
        o_body_velocity: wp.array(dtype=wp.vec3),
        o_body_angular_velocity: wp.array(dtype=wp.vec3),
        o_body_angular_momentum: wp.array(dtype=wp.vec3),
        o_body_velocity_change: wp.array(dtype=wp.vec3),
        o_body_angular_velocity_change: wp.array(dtype=wp.vec3),
        o_sphere_position: wp.array(dtype=wp.vec3),
        o_wall_slot_wall: wp.array2d(dtype=int),
        o_wall_slot_normal: wp.array2d(dtype=wp.vec3),
        o_wall_slot_history: wp.array2d(dtype=hist_t),
        o_wall_slot_count: wp.array(dtype=int),
        previous_of: wp.array(dtype=int),
    ):
        b = wp.tid()
        ob = order[b]
        o_body_mass[b] = body_mass[ob]
        o_body_inertia[b] = body_inertia[ob]
        o_body_material[b] = body_material[ob]
        o_body_active[b] = body_active[ob]
        o_body_id[b] = body_id[ob]
        o_body_reach[b] = body_reach[ob]
        o_body_position[b] = body_position[ob]
        o_body_orientation[b] = body_orientation[ob]
        o_body_velocity[b] = body_velocity[ob]
        o_body_angular_velocity[b] = body_angular_velocity[ob]
        o_body_angular_momentum[b] = body_angular_momentum[ob]
        o_body_velocity_change[b] = body_velocity_change[ob]
        o_body_angular_velocity_change[b] = body_angular_velocity_change[ob]
        count = body_sphere_count[ob]
        start = new_start[b]
        o_body_sphere_start[b] = start
        o_body_sphere_count[b] = count
        old = body_sphere_start[ob]
        for c in range(count):
            s = start + c
            os = old + c
            previous_of[s] = os
            o_sphere_body[s] = b
            o_sphere_offset[s] = sphere_offset[os]
            o_sphere_radius[s] = sphere_radius[os]
            o_sphere_position[s] = sphere_position[os]
            o_wall_slot_count[s] = wall_slot_count[os]
            for m in range(max_wall_contacts):
                o_wall_slot_wall[s, m] = wall_slot_wall[os, m]
                o_wall_slot_normal[s, m] = wall_slot_normal[os, m]
                o_wall_slot_history[s, m] = wall_slot_history[os, m]

    _permute_kernels[hist_t] = permute_slots
    return permute_slots
