"""Warp kernels of one DEM step.

Per step: sphere kinematics -> sphere-sphere contacts (half Verlet list) ->
sphere-wall contacts (candidate triangles) -> rigid-body integration.
Kernel arguments are grouped as ``# Model`` (static), ``# State`` (read and
written), ``# Scratch`` (recomputed every step) and ``# Out``.

Contacts that act in parallel between the same two bodies (a flat three-sphere
clump landing on a wall, two clumps touching at two sphere pairs) would add up
their dampers: n equal contacts in parallel have n times the damping of one but
only sqrt(n) times its critical damping, which makes the bulk restitution too
low.  Each contact's dampers are therefore scaled by sqrt(k_i / K_i), with
K_i = sum_j k_j (n_i . n_j)^2 over the contacts of the same body pair (or body and
wall): parallel contacts then share the damping of one contact of stiffness K,
and a lone contact is unchanged.
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})

from .contact import ContactLaw, PairParameters, assemble_contact_law, contact_radius, hertz_normal, rolling_constant_torque
from .model import BodyArrays, SphereArrays, WallArrays


@wp.struct
class NeighborArrays:
    """Half Verlet list of sphere pairs (j > i, different bodies), shape (sphere_capacity, capacity)."""

    index: wp.array2d(dtype=int)  # neighbour sphere j
    count: wp.array(dtype=int)  # entries per sphere, shape (sphere_capacity,)
    history: wp.array2d(dtype=wp.vec3)  # tangential spring displacement of i relative to j [m]
    state: wp.array2d(dtype=wp.vec4)  # sub-model state: rolling torque on i [N m] (xyz), impact speed [m/s] (w)
    stiffness: wp.array2d(dtype=float)  # scratch: k_n of the contact this step, 0 if apart [N/m]
    normal: wp.array2d(dtype=wp.vec3)  # scratch: unit normal from i to j
    group_stiffness: wp.array2d(dtype=float)  # scratch: K_i of the body pair [N/m]


@wp.struct
class WallContactArrays:
    """Sphere-wall candidates (rebuilt with the Verlet list) and contacts, per sphere."""

    candidate: wp.array2d(dtype=int)  # global triangle index, shape (sphere_capacity, n_candidate)
    n_candidate: wp.array(dtype=int)
    # persistent tangential history, shape (sphere_capacity, max_contacts)
    slot_wall: wp.array2d(dtype=int)  # -1: empty
    slot_normal: wp.array2d(dtype=wp.vec3)
    slot_history: wp.array2d(dtype=wp.vec3)  # [m]
    slot_state: wp.array2d(dtype=wp.vec4)  # sub-model state (see NeighborArrays.state)
    # contacts of this step
    n_contact: wp.array(dtype=int)
    wall: wp.array2d(dtype=int)
    normal: wp.array2d(dtype=wp.vec3)  # unit, from the wall towards the sphere centre
    overlap: wp.array2d(dtype=float)  # [m]
    history: wp.array2d(dtype=wp.vec3)  # carried over from the matching slot [m]
    state: wp.array2d(dtype=wp.vec4)  # carried over from the matching slot
    stiffness: wp.array2d(dtype=float)  # k_n [N/m]
    group_stiffness: wp.array2d(dtype=float)  # K_i [N/m]


@wp.struct
class StepParameters:
    dt: float  # [s]
    gravity: wp.vec3  # [m/s^2]
    multisphere: int  # 1: some body has several spheres (parallel-contact damping correction needed)
    n_walls: int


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
    """Quaternion of the rotation by omega dt (exponential map)."""
    angle = wp.length(omega) * dt
    if angle > 1.0e-12:
        return wp.quat_from_axis_angle(omega / wp.length(omega), angle)
    return wp.quat_identity()


@wp.func
def contact_velocity(bodies: BodyArrays, b: int):
    """Velocity and angular velocity of body b at the force evaluation time t_n.

    The stored velocities are those of the last kick (t_n - dt/2); adding half
    of the last step's change extrapolates them to t_n, so the dampers see the
    velocity that belongs with the positions (second-order accurate damping:
    restitution within 1 % at 40 steps per contact instead of 5 %).
    """
    v = bodies.velocity[b] + 0.5 * bodies.velocity_change[b]
    w = bodies.angular_velocity[b] + 0.5 * bodies.angular_velocity_change[b]
    return v, w


# ---------------------------------------------------------------------------
# kinematics and neighbour lists


@wp.kernel
def update_sphere_positions(
    # Model
    bodies: BodyArrays,
    spheres: SphereArrays,
    # Out
    max_displacement_sq: wp.array(dtype=float),
):
    """x_s = x_b + R(q_b) offset_s; tracks the largest squared displacement since the last list build."""
    s = wp.tid()
    b = spheres.body[s]
    if bodies.active[b] == 0:
        return
    x = bodies.position[b] + wp.quat_rotate(bodies.orientation[b], spheres.offset[s])
    spheres.position[s] = x
    d = x - spheres.position_at_build[s]
    wp.atomic_max(max_displacement_sq, 0, wp.dot(d, d))


@wp.kernel
def build_neighbor_list(
    # Model
    grid: wp.uint64,
    bodies: BodyArrays,
    spheres: SphereArrays,
    max_radius: float,
    skin: float,
    # State in: the previous list, whose history carries over
    previous: NeighborArrays,
    # Out
    built: NeighborArrays,
    capacity: int,
    required: wp.array(dtype=int),
):
    """Half list of sphere pairs closer than r_i + r_j + skin, tangential history copied from the old list."""
    i = wp.tid()
    x = spheres.position[i]
    spheres.position_at_build[i] = x
    b = spheres.body[i]
    built.count[i] = 0
    if bodies.active[b] == 0:
        return
    r = spheres.radius[i]
    n = int(0)
    query = wp.hash_grid_query(grid, x, r + max_radius + skin)
    j = int(0)
    while wp.hash_grid_query_next(query, j):
        if j <= i:
            continue
        bj = spheres.body[j]
        if bj == b or bodies.active[bj] == 0:
            continue
        reach = r + spheres.radius[j] + skin
        d = spheres.position[j] - x
        if wp.dot(d, d) > reach * reach:
            continue
        if n < capacity:
            h = wp.vec3(0.0)
            st = wp.vec4(0.0)
            for k in range(previous.count[i]):
                if previous.index[i, k] == j:
                    h = previous.history[i, k]
                    st = previous.state[i, k]
            built.index[i, n] = j
            built.history[i, n] = h
            built.state[i, n] = st
        n += 1
    if n > capacity:
        wp.atomic_max(required, 0, n)
        n = capacity
    built.count[i] = n


@wp.kernel
def build_wall_candidates(
    # Model
    bodies: BodyArrays,
    spheres: SphereArrays,
    walls: WallArrays,
    wall_triangle_offset: wp.array(dtype=int),
    n_walls: int,
    skin: float,
    # Out
    contacts: WallContactArrays,
    capacity: int,
    required: wp.array(dtype=int),
):
    """Triangles whose bounding box comes within r + skin of each sphere (BVH query in each wall's frame)."""
    s = wp.tid()
    contacts.n_candidate[s] = 0
    if bodies.active[spheres.body[s]] == 0:
        return
    reach = spheres.radius[s] + skin
    n = int(0)
    for w in range(n_walls):
        xl = wp.quat_rotate_inv(walls.orientation[w], spheres.position[s] - walls.position[w])
        lower = xl - wp.vec3(reach)
        upper = xl + wp.vec3(reach)
        query = wp.mesh_query_aabb(walls.mesh[w], lower, upper)
        face = int(0)
        while wp.mesh_query_aabb_next(query, face):
            if n < capacity:
                contacts.candidate[s, n] = wall_triangle_offset[w] + face
            n += 1
    if n > capacity:
        wp.atomic_max(required, 0, n)
        n = capacity
    contacts.n_candidate[s] = n


# ---------------------------------------------------------------------------
# sphere-sphere contacts


@wp.kernel
def pair_geometry(
    # Model
    bodies: BodyArrays,
    spheres: SphereArrays,
    pairs: PairParameters,
    # Scratch
    nbr: NeighborArrays,
):
    """Normal stiffness k_n and unit normal of every listed pair (for the parallel-contact damping scale)."""
    i = wp.tid()
    bi = spheres.body[i]
    if bodies.active[bi] == 0:
        return
    xi = spheres.position[i]
    ri = spheres.radius[i]
    mi = bodies.material[bi]
    for k in range(nbr.count[i]):
        j = nbr.index[i, k]
        d = spheres.position[j] - xi
        dist = wp.length(d)
        rj = spheres.radius[j]
        overlap = ri + rj - dist
        kn = float(0.0)
        if overlap > 0.0:
            pair = mi * pairs.n_materials + bodies.material[spheres.body[j]]
            fn, kn = hertz_normal(pairs.young_eff[pair], contact_radius(ri * rj / (ri + rj), overlap), overlap)
            nbr.normal[i, k] = d / dist
        nbr.stiffness[i, k] = kn


@wp.struct
class ContactGroups:
    """Per body, the other bodies it touches and S = sum_j k_j n_j n_j^T of those contacts, shape (body_capacity, capacity)."""

    other: wp.array2d(dtype=int)
    tensor: wp.array2d(dtype=wp.mat33)  # [N/m]
    capacity: int


@wp.func
def find_group(groups: ContactGroups, b: int, n_groups: int, other: int):
    g = int(-1)
    for c in range(n_groups):
        if groups.other[b, c] == other:
            g = c
    return g


@wp.kernel
def pair_group_stiffness(
    # Model
    bodies: BodyArrays,
    spheres: SphereArrays,
    # Scratch
    nbr: NeighborArrays,
    groups: ContactGroups,
):
    """K_i = sum_j k_j (n_i . n_j)^2 = n_i^T S n_i over the contacts between body b and each other body.

    Entries of a body pair are all stored at the lower body's spheres (half list,
    contiguous sphere ranges), so one thread per body sees them all; S is
    accumulated per other body, then read back per contact.  A body touching
    more than ``groups.capacity`` others leaves the extra contacts uncorrected.
    """
    b = wp.tid()
    if bodies.active[b] == 0:
        return
    s0 = bodies.sphere_start[b]
    s1 = s0 + bodies.sphere_count[b]
    n_groups = int(0)
    for i in range(s0, s1):
        for k in range(nbr.count[i]):
            kk = nbr.stiffness[i, k]
            if kk <= 0.0:
                continue
            other = spheres.body[nbr.index[i, k]]
            g = find_group(groups, b, n_groups, other)
            if g < 0 and n_groups < groups.capacity:
                g = n_groups
                groups.other[b, g] = other
                groups.tensor[b, g] = wp.mat33(0.0)
                n_groups += 1
            if g >= 0:
                n = nbr.normal[i, k]
                groups.tensor[b, g] = groups.tensor[b, g] + kk * wp.outer(n, n)
    for i in range(s0, s1):
        for k in range(nbr.count[i]):
            kk = nbr.stiffness[i, k]
            if kk <= 0.0:
                continue
            g = find_group(groups, b, n_groups, spheres.body[nbr.index[i, k]])
            total = kk
            if g >= 0:
                n = nbr.normal[i, k]
                total = wp.dot(n, groups.tensor[b, g] * n)
            nbr.group_stiffness[i, k] = total


# ---------------------------------------------------------------------------
# sphere-wall contacts


@wp.kernel
def wall_detect(
    # Model
    params: StepParameters,
    bodies: BodyArrays,
    spheres: SphereArrays,
    walls: WallArrays,
    pairs: PairParameters,
    max_contacts: int,
    # State in (history slots) / Scratch out (this step's contacts)
    contacts: WallContactArrays,
):
    """One contact per touched surface of each wall.

    Face contacts (closest point inside a triangle) are kept, merging those of
    equal normal (a flat face split into triangles); edge and vertex contacts
    count only where the sphere touches no face of that wall, again merged by
    normal (an edge shared by two triangles).  History is taken from the slot of
    the same wall whose normal is closest.
    """
    s = wp.tid()
    contacts.n_contact[s] = 0
    b = spheres.body[s]
    if bodies.active[b] == 0:
        return
    x = spheres.position[s]
    r = spheres.radius[s]
    # faces fill the slots from the front, edge/vertex contacts from the back
    n_faces = int(0)
    n_edges = int(0)
    w_frame = int(-1)
    xl = wp.vec3(0.0)
    q = wp.quat_identity()
    for c in range(contacts.n_candidate[s]):
        t = contacts.candidate[s, c]
        w = walls.triangle_wall[t]
        if w != w_frame:
            q = walls.orientation[w]
            xl = wp.quat_rotate_inv(q, x - walls.position[w])
            w_frame = w
        cp, on_face = closest_point_on_triangle(xl, walls.v0[t], walls.v1[t], walls.v2[t])
        d = xl - cp
        dist2 = wp.dot(d, d)
        if dist2 >= r * r or dist2 < 1.0e-24:
            continue
        dist = wp.sqrt(dist2)
        normal = wp.quat_rotate(q, d / dist)
        overlap = r - dist
        lo = int(0)
        hi = n_faces
        if on_face == 0:
            lo = max_contacts - n_edges
            hi = max_contacts
        merged = int(0)
        for m in range(lo, hi):
            if contacts.wall[s, m] == w and wp.dot(contacts.normal[s, m], normal) > 0.9999:
                merged = 1  # the same surface seen through another triangle
                if overlap > contacts.overlap[s, m]:
                    contacts.overlap[s, m] = overlap
                    contacts.normal[s, m] = normal
        if merged == 0 and n_faces + n_edges < max_contacts:
            slot = n_faces
            if on_face == 1:
                n_faces += 1
            else:
                n_edges += 1
                slot = max_contacts - n_edges
            contacts.wall[s, slot] = w
            contacts.normal[s, slot] = normal
            contacts.overlap[s, slot] = overlap
    # an edge or vertex contact counts only if no face of the same wall is touched
    n_found = n_faces
    for e in range(max_contacts - n_edges, max_contacts):
        w = contacts.wall[s, e]
        covered = int(0)
        for m in range(n_faces):
            if contacts.wall[s, m] == w:
                covered = 1
        if covered == 0:
            contacts.wall[s, n_found] = w
            contacts.normal[s, n_found] = contacts.normal[s, e]
            contacts.overlap[s, n_found] = contacts.overlap[s, e]
            n_found += 1
    # carry tangential history over from the best-matching slot
    for m in range(n_found):
        w = contacts.wall[s, m]
        h = wp.vec3(0.0)
        st = wp.vec4(0.0)
        best = float(0.7)
        for k in range(max_contacts):
            if contacts.slot_wall[s, k] == w:
                align = wp.dot(contacts.slot_normal[s, k], contacts.normal[s, m])
                if align > best:
                    best = align
                    h = contacts.slot_history[s, k]
                    st = contacts.slot_state[s, k]
        contacts.history[s, m] = h
        contacts.state[s, m] = st
        if params.multisphere != 0:
            pair = bodies.material[b] * pairs.n_materials + walls.material[w]
            fn, kn = hertz_normal(pairs.young_eff[pair], contact_radius(r, contacts.overlap[s, m]), contacts.overlap[s, m])
            contacts.stiffness[s, m] = kn
    contacts.n_contact[s] = n_found


@wp.kernel
def wall_group_stiffness(
    # Model
    bodies: BodyArrays,
    # Scratch
    contacts: WallContactArrays,
):
    """K_i = sum_j k_j (n_i . n_j)^2 over the contacts of body b with the same wall."""
    b = wp.tid()
    if bodies.active[b] == 0:
        return
    s0 = bodies.sphere_start[b]
    s1 = s0 + bodies.sphere_count[b]
    for s in range(s0, s1):
        for m in range(contacts.n_contact[s]):
            w = contacts.wall[s, m]
            ni = contacts.normal[s, m]
            total = float(0.0)
            for s2 in range(s0, s1):
                for m2 in range(contacts.n_contact[s2]):
                    if contacts.wall[s2, m2] == w:
                        c = wp.dot(ni, contacts.normal[s2, m2])
                        total += contacts.stiffness[s2, m2] * c * c
            contacts.group_stiffness[s, m] = total


# ---------------------------------------------------------------------------
# force kernels, generated per contact law


_force_kernels: dict = {}


def force_kernels(law: ContactLaw = ContactLaw()):
    """``(pair_forces, wall_forces)`` kernels of ``law``, compiled once per sub-model choice.

    The slot functions are captured at code generation (``wp.static``), so the base law's
    kernels contain no extension code, and per-contact sub-model state is read and written
    only when some sub-model keeps it.
    """
    if law in _force_kernels:
        return _force_kernels[law]
    contact = assemble_contact_law(law)
    rolling = law.rolling.func
    stateful = law.stateful
    contact_torque = law.rolling.stateful

    @wp.func
    def rolling_slot(pairs: PairParameters, pair: int, fn: float, kn: float, radius_eff: float, mass_eff: float,
                     rolling_rate: wp.vec3, n: wp.vec3, state: wp.vec4, dt: float):
        """The rolling sub-model's contact torque on i, the share of the constant torque left, and the state."""
        m_roll = wp.vec3(0.0)
        share = float(1.0)
        if wp.static(contact_torque):
            rs = wp.vec3(state[0], state[1], state[2])
            m_roll, share, rs = rolling(pairs.rolling_parameters[pair], pairs.rolling_friction[pair], fn, kn, radius_eff,
                                        mass_eff, rolling_rate, n, rs, dt)
            state = wp.vec4(rs[0], rs[1], rs[2], state[3])
        return m_roll, share, state

    @wp.kernel(module="unique")
    def pair_forces(
        # Model
        params: StepParameters,
        pairs: PairParameters,
        spheres: SphereArrays,
        # State (bodies: read kinematics, accumulate force/torque)
        bodies: BodyArrays,
        nbr: NeighborArrays,
    ):
        """Contact forces of the sphere pairs in sphere i's half list, added to both bodies."""
        i = wp.tid()
        bi = spheres.body[i]
        if bodies.active[bi] == 0:
            return
        xi = spheres.position[i]
        ri = spheres.radius[i]
        xbi = bodies.position[bi]
        vbi, wbi = contact_velocity(bodies, bi)
        mass_i = bodies.mass[bi]
        mat_i = bodies.material[bi]
        f_i = wp.vec3(0.0)
        t_i = wp.vec3(0.0)
        roll_i = float(0.0)
        for k in range(nbr.count[i]):
            j = nbr.index[i, k]
            d = spheres.position[j] - xi
            dist = wp.length(d)
            rj = spheres.radius[j]
            overlap = ri + rj - dist
            if overlap <= 0.0:
                nbr.history[i, k] = wp.vec3(0.0)
                if wp.static(stateful):
                    nbr.state[i, k] = wp.vec4(0.0)
                continue
            bj = spheres.body[j]
            n = d / dist
            pair = mat_i * pairs.n_materials + bodies.material[bj]
            mass_j = bodies.mass[bj]
            p = xi + n * (ri - 0.5 * overlap)
            arm_i = p - xbi
            arm_j = p - bodies.position[bj]
            vbj, wbj = contact_velocity(bodies, bj)
            v_rel = (vbi + wp.cross(wbi, arm_i)) - (vbj + wp.cross(wbj, arm_j))
            group = float(0.0)
            if params.multisphere != 0:
                group = nbr.group_stiffness[i, k]
            radius_eff = ri * rj / (ri + rj)
            mass_eff = mass_i * mass_j / (mass_i + mass_j)
            state = wp.vec4(0.0)
            if wp.static(stateful):
                state = nbr.state[i, k]
            f, h, fn, kn, state = contact(pairs, pair, radius_eff, mass_eff, overlap, n, v_rel, nbr.history[i, k],
                                          state, group, params.dt)
            nbr.history[i, k] = h
            f_i += f
            t_i += wp.cross(arm_i, f)
            wp.atomic_add(bodies.force, bj, -f)
            wp.atomic_add(bodies.torque, bj, wp.cross(arm_j, -f))
            mu_r = pairs.rolling_friction[pair]
            m_roll, share, state = rolling_slot(pairs, pair, fn, kn, radius_eff, mass_eff, wbi - wbj, n, state, params.dt)
            if wp.static(contact_torque):
                t_i += m_roll
                wp.atomic_add(bodies.torque, bj, -m_roll)
            if wp.static(stateful):
                nbr.state[i, k] = state
            if mu_r > 0.0 and share > 0.0:
                roll_i += share * rolling_constant_torque(mu_r, fn, wp.length(arm_i))
                wp.atomic_add(bodies.rolling_torque, bj, share * rolling_constant_torque(mu_r, fn, wp.length(arm_j)))
        wp.atomic_add(bodies.force, bi, f_i)
        wp.atomic_add(bodies.torque, bi, t_i)
        if roll_i > 0.0:
            wp.atomic_add(bodies.rolling_torque, bi, roll_i)

    @wp.kernel(module="unique")
    def wall_forces(
        # Model
        params: StepParameters,
        pairs: PairParameters,
        spheres: SphereArrays,
        walls: WallArrays,
        max_contacts: int,
        # State
        bodies: BodyArrays,
        contacts: WallContactArrays,
    ):
        """Contact forces between sphere s and the walls it touches (walls are infinitely massive)."""
        s = wp.tid()
        b = spheres.body[s]
        n_found = contacts.n_contact[s]
        if bodies.active[b] == 0:
            return
        x = spheres.position[s]
        r = spheres.radius[s]
        xb = bodies.position[b]
        vb, wb = contact_velocity(bodies, b)
        mass = bodies.mass[b]
        f_b = wp.vec3(0.0)
        t_b = wp.vec3(0.0)
        roll = float(0.0)
        for m in range(n_found):
            w = contacts.wall[s, m]
            n = -contacts.normal[s, m]  # from the sphere towards the wall
            overlap = contacts.overlap[s, m]
            pair = bodies.material[b] * pairs.n_materials + walls.material[w]
            p = x + n * (r - 0.5 * overlap)
            arm = p - xb
            v_wall = walls.velocity[w] + wp.cross(walls.angular_velocity[w], p - walls.position[w])
            v_rel = vb + wp.cross(wb, arm) - v_wall
            group = float(0.0)
            if params.multisphere != 0:
                group = contacts.group_stiffness[s, m]
            state = wp.vec4(0.0)
            if wp.static(stateful):
                state = contacts.state[s, m]
            f, h, fn, kn, state = contact(pairs, pair, r, mass, overlap, n, v_rel, contacts.history[s, m], state,
                                          group, params.dt)
            contacts.slot_wall[s, m] = w
            contacts.slot_normal[s, m] = -n
            contacts.slot_history[s, m] = h
            f_b += f
            t_b += wp.cross(arm, f)
            mu_r = pairs.rolling_friction[pair]
            m_roll, share, state = rolling_slot(pairs, pair, fn, kn, r, mass, wb - walls.angular_velocity[w], n, state,
                                                params.dt)
            t_b += m_roll
            if wp.static(stateful):
                contacts.slot_state[s, m] = state
            if mu_r > 0.0 and share > 0.0:
                roll += share * rolling_constant_torque(mu_r, fn, wp.length(arm))
        for m in range(n_found, max_contacts):
            contacts.slot_wall[s, m] = -1
        if n_found > 0:
            wp.atomic_add(bodies.force, b, f_b)
            wp.atomic_add(bodies.torque, b, t_b)
            if roll > 0.0:
                wp.atomic_add(bodies.rolling_torque, b, roll)

    _force_kernels[law] = (pair_forces, wall_forces)
    return pair_forces, wall_forces


# ---------------------------------------------------------------------------
# integration


@wp.func
def inverse_inertia_world(R: wp.mat33, inertia: wp.vec3):
    """I_w^-1 = R diag(1/I) R^T for principal moments I and rotation matrix R (body -> world)."""
    D = wp.diag(wp.vec3(1.0 / inertia[0], 1.0 / inertia[1], 1.0 / inertia[2]))
    return R * D * wp.transpose(R)


@wp.kernel
def integrate_bodies(params: StepParameters, bodies: BodyArrays):
    """Symplectic Euler for translation; rotation through the world angular momentum L.

    v += dt (F/m + g);  x += dt v.
    L += dt tau (exact for torque-free motion: L is conserved, gyroscopic
    precession follows from omega = I_w(q)^-1 L);  q advanced with the midpoint
    angular velocity omega(q_half), q_new = exp(omega_half dt) q.  The rolling
    torque -T omega_hat is applied last and limited so that it can stop, but
    never reverse, the spin along omega_hat.  Spheres (isotropic inertia) take
    the exact shortcut omega = L / I.  Clears the force accumulators.
    """
    b = wp.tid()
    if bodies.active[b] == 0:
        return
    dt = params.dt
    m = bodies.mass[b]
    dv = dt * (bodies.force[b] / m + params.gravity)
    v = bodies.velocity[b] + dv
    bodies.velocity[b] = v
    bodies.velocity_change[b] = dv
    bodies.position[b] = bodies.position[b] + dt * v

    q = bodies.orientation[b]
    inertia = bodies.inertia[b]
    omega = bodies.angular_velocity[b]
    L = bodies.angular_momentum[b] + dt * bodies.torque[b]
    isotropic = inertia[0] == inertia[1] and inertia[1] == inertia[2]
    R = wp.quat_to_matrix(q)
    inv_inertia = wp.diag(wp.vec3(1.0 / inertia[0]))
    if not isotropic:
        inv_inertia = inverse_inertia_world(R, inertia)
    omega1 = inv_inertia * L
    T = bodies.rolling_torque[b]
    spin = wp.length(omega)
    if T > 0.0 and spin > 1.0e-12:
        u = omega / spin
        d_omega = inv_inertia * u * (T * dt)
        along = wp.dot(u, d_omega)
        current = wp.dot(u, omega1)
        fraction = float(0.0)
        if current > 0.0 and along > 0.0:
            fraction = wp.min(1.0, current / along)
        omega1 = omega1 - fraction * d_omega
        L = L - fraction * (T * dt) * u
    omega_new = omega1
    if isotropic:
        bodies.orientation[b] = wp.normalize(rotation_quat(omega1, dt) * q)
    else:
        # midpoint: q_half to first order, then the exact exponential map with omega(q_half)
        q_half = wp.normalize(q + wp.quat(0.25 * dt * omega1, 0.0) * q)
        omega_half = inverse_inertia_world(wp.quat_to_matrix(q_half), inertia) * L
        q_new = wp.normalize(rotation_quat(omega_half, dt) * q)
        bodies.orientation[b] = q_new
        omega_new = inverse_inertia_world(wp.quat_to_matrix(q_new), inertia) * L
    bodies.angular_momentum[b] = L
    bodies.angular_velocity[b] = omega_new
    bodies.angular_velocity_change[b] = omega_new - omega

    bodies.force[b] = wp.vec3(0.0)
    bodies.torque[b] = wp.vec3(0.0)
    bodies.rolling_torque[b] = 0.0


@wp.kernel
def integrate_walls(params: StepParameters, walls: WallArrays):
    """Prescribed kinematics: x_w += v_w dt; q_w <- exp(omega_w dt) q_w."""
    w = wp.tid()
    walls.position[w] = walls.position[w] + params.dt * walls.velocity[w]
    walls.orientation[w] = wp.normalize(rotation_quat(walls.angular_velocity[w], params.dt) * walls.orientation[w])
