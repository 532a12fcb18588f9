"""Warp kernel of the contact forces of one step: :func:`force_kernel`, generated per contact law.

One launch over body slots: every contact of the body -- sphere pairs of its spheres' half lists and the walls
they touch --, forces accumulated on both bodies. Signatures group arguments as ``# Model`` (static),
``# State in``, ``# Control``, ``# Contacts`` (history read and written), ``# Scratch`` and ``# Out``; the model's
and a state's arrays come as one struct each (:class:`fjfsim.model.ModelArrays`, :class:`fjfsim.model.StateArrays`),
the per-body loads as :class:`fjfsim.kernels_integration.BodyLoads`, unpacked at the kernel's top into names whose
``_in`` / ``_out`` says which state they belong to.

A pair of bodies is handled by the thread of the one that owns it (the larger share of the skin, on a tie the
lower slot: :func:`fjfsim.kernels_neighbors.owns_pair`): every sphere pair of two bodies sits in that body's
rows. That thread sees all the parallel contacts of the pair and gives each its share of the effective mass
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
    COLINEAR_WALL_NORMALS,
    MIN_CONTACT_DISTANCE,
    WALL_HISTORY_MATCH,
    ContactLaw,
    PairParameters,
    assemble_contact_law,
)
from .kernels_integration import (  # noqa: E402
    DIAG_GROUP_OVERFLOW,
    DIAG_OVERLAP,
    MOVED_HIGH,
    MOVED_LOW,
    MOVED_PAIR_SLACK,
    MOVED_SPEED,
    MOVED_WALL_SLACK,
    MOVED_WALL_SWEEP,
    CONTACT_MARGIN_FACTOR,
    BodyLoads,
    StepParameters,
)
from .model import ModelArrays, StateArrays  # noqa: E402
from .kernels_neighbors import closest_point_on_triangle, contact_records, neighbor_slot  # noqa: E402

GROUP_CAPACITY = 32
"""Touching contacts per body remembered for the parallel-contact share; beyond it a contact counts as alone."""

OVERLAP_REPORTED = wp.constant(0.05)
"""Overlaps above this fraction of the smaller radius are recorded in the diagnostics (blow-up check)."""

WALL_GAP_TOLERANCE = wp.constant(1.0e-6)
"""[m] a sphere's wall candidates are skipped only when its bound on the gap exceeds the reach by this much (the gap
at the build and the step's distance are float32 closest points in the wall's frame at two different poses)."""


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
    """1/m + (r x n) . I_w^-1 (r x n): the inverse of the mass a body shows at lever ``arm`` along ``n`` [1/kg].

    With I_w^-1 = R diag(1/I) R^T, (r x n) . I_w^-1 (r x n) = sum_a c_a^2 / I_a for c = R^T (r x n) (one rotation)."""
    c = wp.cross(arm, n)
    if inertia[0] == inertia[1] and inertia[1] == inertia[2]:
        return 1.0 / mass + wp.dot(c, c) / inertia[0]
    cb = wp.quat_rotate_inv(q, c)
    return 1.0 / mass + cb[0] * cb[0] / inertia[0] + cb[1] * cb[1] / inertia[1] + cb[2] * cb[2] / inertia[2]


@wp.func
def deepest_overlap(overlap: float, approach: float, approach_change: float, dt: float):
    """Largest overlap the kick t -+ dt/2 sees: max(delta_-, delta, delta_+) (sizes the parallel-contact share)."""
    return wp.max(overlap + 0.5 * dt * wp.max(approach + approach_change, -approach), overlap)


@wp.func
def tangential_inverse_mass_bound(mass: float, inertia: wp.vec3, arm: wp.vec3):
    """1/m + |r|^2 / I_min >= 1/m + (r x u) . I_w^-1 (r x u) for every direction u [1/kg]: the most a tangential
    force at lever ``arm`` can accelerate the body's point (exact for a sphere: 7/(2m))."""
    return 1.0 / mass + wp.dot(arm, arm) / wp.min(wp.min(inertia[0], inertia[1]), inertia[2])


@wp.func
def damping_scale(limit: float, dt: float, rate_i: float, rate_j: float):
    """Factor on a contact's tangential dashpot: 1 while dt (D_i + D_j) <= ``limit``, else limit / (dt (D_i + D_j)),
    D the summed dashpot rates sum_k c_k w_k [1/s] of each body's contacts at the last step (walls: 0)."""
    rate = dt * (rate_i + rate_j)
    if rate > limit:
        return limit / rate
    return 1.0


_force_kernels: dict = {}


@wp.struct
class ContactGroups:
    """Per body slot, the touching contacts of one step (shape (body slots, GROUP_CAPACITY)): what the parallel-contact
    share needs (the other body -- a body slot, or -1 - wall --, k_n [N/m] at the deepest overlap of the kick, the
    normal) and, for a sphere pair, the geometry found by the first pass, so the second evaluates the law without
    traversing the lists again: sphere slot and list entry, R* [m], overlap [m], lever arms from both centres of
    mass [m], relative point velocity at t - dt/2 and its change over the last step [m/s]."""

    other: wp.array2d(dtype=int)
    stiffness: wp.array2d(dtype=float)
    normal: wp.array2d(dtype=wp.vec3)
    sphere: wp.array2d(dtype=int)
    slot: wp.array2d(dtype=int)
    radius_eff: wp.array2d(dtype=float)
    overlap: wp.array2d(dtype=float)
    arm_i: wp.array2d(dtype=wp.vec3)
    arm_j: wp.array2d(dtype=wp.vec3)
    velocity: wp.array2d(dtype=wp.vec3)
    velocity_change: wp.array2d(dtype=wp.vec3)


def contact_groups(n_bodies: int, capacity: int, device) -> ContactGroups:
    """Zeroed :class:`ContactGroups` for ``n_bodies`` slots of ``capacity`` contacts each."""
    g = ContactGroups()
    for name, dtype in (("other", int), ("stiffness", float), ("normal", wp.vec3), ("sphere", int), ("slot", int),
                        ("radius_eff", float), ("overlap", float), ("arm_i", wp.vec3), ("arm_j", wp.vec3),
                        ("velocity", wp.vec3), ("velocity_change", wp.vec3)):
        setattr(g, name, wp.zeros((n_bodies, capacity), dtype=dtype, device=device))
    return g


def force_kernel(law: ContactLaw, parallel: bool, deterministic: bool = False):
    """The per-body contact-force kernel of ``law``; ``parallel`` compiles in the effective mass a contact carries
    (models with clumps): the parallel-contact share, and for a lone contact the mass its bodies show at the contact
    point with their rotation; without it every contact has the translational m* (as codes without the
    correction). ``deterministic``: Warp's deterministic atomics (module docstring). The slot functions are
    captured at code generation (``wp.static``), so the base law's kernel contains no extension code. Cached per
    (law, parallel, deterministic).

    Each list entry's geometry is computed once: without ``parallel`` the law is evaluated at once; with it, a first
    pass records every touching contact of the body (:class:`ContactGroups`) and a second evaluates those from the
    record, with the share of the complete group."""
    key = (law, bool(parallel), bool(deterministic))
    if key in _force_kernels:
        return _force_kernels[key]
    contact = assemble_contact_law(law)
    hist_t = law.history_type
    PairList, WallSlots = contact_records(hist_t)

    @wp.func
    def group_share(groups: ContactGroups, b: int, n_group: int, other: int, kn: float, normal: wp.vec3, own: int):
        """k_i / K_i with K_i = k_i + sum_(j != i) k_j (n_i . n_j)^2 over the recorded contacts of body b with
        ``other``; ``own`` is contact i's row of the table (-1: past its capacity, not in it). The contact's own
        term is k_i exactly: (n_i . n_i)^2 rounds above 1 for about a quarter of float32 unit normals, which would
        make a lone contact look shared (1 - 1e-7) and lose its rotational effective mass."""
        total = kn
        for g in range(wp.min(n_group, wp.static(GROUP_CAPACITY))):
            if groups.other[b, g] == other and g != own:
                c = wp.dot(normal, groups.normal[b, g])
                total += groups.stiffness[b, g] * c * c
        if total > kn:
            return kn / total
        return 1.0

    @wp.func
    def record(groups: ContactGroups, diagnostics: wp.array(dtype=float), b: int, n_group: int, other: int, kn: float,
               normal: wp.vec3):
        """Append a touching contact to body b's group table; past its capacity only the count grows."""
        if n_group < wp.static(GROUP_CAPACITY):
            groups.other[b, n_group] = other
            groups.stiffness[b, n_group] = kn
            groups.normal[b, n_group] = normal
        else:
            wp.atomic_max(diagnostics, DIAG_GROUP_OVERFLOW, float(n_group + 1 - wp.static(GROUP_CAPACITY)))
        return n_group + 1

    @wp.func
    def pair_contact(params: StepParameters, pairs: PairParameters, body_mass: wp.array(dtype=float),
                     body_inertia: wp.array(dtype=wp.vec3), body_material: wp.array(dtype=int),
                     body_orientation_in: wp.array(dtype=wp.quat), body_angular_velocity_in: wp.array(dtype=wp.vec3),
                     body_angular_velocity_change_in: wp.array(dtype=wp.vec3), pair_index: wp.array(dtype=int),
                     pair_history: wp.array(dtype=hist_t), body_force: wp.array(dtype=wp.vec3),
                     body_torque: wp.array(dtype=wp.vec3), body_resistance: wp.array(dtype=float),
                     body_damping_rate_in: wp.array(dtype=float), body_damping_rate_out: wp.array(dtype=float),
                     e: int, bj: int, row: int, mb: float, ib: wp.vec3, qb: wp.quat, spin_b: wp.vec3,
                     rate_b: float, radius_eff: float, share: float, overlap: float, n: wp.vec3, arm_i: wp.vec3,
                     arm_j: wp.vec3, w_half: wp.vec3, w_change: wp.vec3):
        """The law at one sphere pair (entry e of the compressed list, the other body bj): writes its history (and the
        entry's touching mark), the reaction on bj and bj's dashpot rate; returns the force [N], torque [N m] and
        rolling resistance [N m] on body b, 1 if the bodies touch, and b's dashpot rate c_t w_b [1/s]."""
        entry = pair_index[e]
        touching = entry < 0  # a contact under way: its history is read (and reset when it ends)
        j = neighbor_slot(entry)
        mj = body_mass[bj]
        ij = body_inertia[bj]
        # a lone contact: the mass the two bodies show at the contact point, rotation included; contacts in
        # parallel share the translational one (together they hold the rotation the lone one would let go)
        mass_eff = mb * mj / (mb + mj)
        if wp.static(parallel):  # (a sphere's r x n is zero: models without clumps need none of this)
            if share >= 1.0:
                mass_eff = 1.0 / (inverse_mass_at(mb, ib, qb, arm_i, n)
                                  + inverse_mass_at(mj, ij, body_orientation_in[bj], arm_j, n))
        h = hist_t()
        if touching:
            h = pair_history[e]
        spin_j = body_angular_velocity_in[bj] + 0.5 * body_angular_velocity_change_in[bj]
        scale = damping_scale(params.damping_rate_limit, params.dt, rate_b, body_damping_rate_in[bj])
        wt_i = tangential_inverse_mass_bound(mb, ib, arm_i)
        wt_j = tangential_inverse_mass_bound(mj, ij, arm_j)
        f, tq, res_i, res_j, h, active, ct = contact(
            pairs, row + body_material[bj], radius_eff, mass_eff, share, scale, overlap, n, w_half, w_change,
            wt_i + wt_j, spin_b - spin_j, arm_i, arm_j, h, params.dt)
        if active == 0:
            if touching:  # the contact ended: its history is reset (the law returned zero)
                pair_history[e] = h
                pair_index[e] = j
            return wp.vec3(0.0), wp.vec3(0.0), 0.0, 0, 0.0
        pair_history[e] = h
        if not touching:
            pair_index[e] = -1 - j
        wp.atomic_add(body_force, bj, -f)
        wp.atomic_add(body_torque, bj, wp.cross(arm_j, -f) - tq)
        if res_j > 0.0:
            wp.atomic_add(body_resistance, bj, res_j)
        rate_i = float(0.0)
        if ct > 0.0:
            wp.atomic_add(body_damping_rate_out, bj, ct * wt_j)
            rate_i = ct * wt_i
        return f, wp.cross(arm_i, f) + tq, res_i, 1, rate_i

    options = {"deterministic": wp.DeterministicMode.RUN_TO_RUN} if deterministic else None

    @wp.kernel(module="unique", module_options=options)
    def body_forces(
        params: StepParameters,
        # Model
        pairs: PairParameters,
        model: ModelArrays,
        # State in
        state_in: StateArrays,
        # Control
        wall_velocity: wp.array(dtype=wp.vec3),
        wall_angular_velocity: wp.array(dtype=wp.vec3),
        # Contacts (history read and written)
        pair_list: PairList,
        wall_candidate: wp.array2d(dtype=int),
        wall_candidate_count: wp.array(dtype=int),
        wall_gap: wp.array(dtype=float),
        position_at_build: wp.array(dtype=wp.vec3),
        wall_slots: WallSlots,
        moved: wp.array(dtype=float),
        # Scratch
        hit_wall: wp.array2d(dtype=int),
        hit_normal: wp.array2d(dtype=wp.vec3),
        hit_overlap: wp.array2d(dtype=float),
        hit_history: wp.array2d(dtype=hist_t),
        hit_count: wp.array(dtype=int),
        groups: ContactGroups,
        # Out
        loads: BodyLoads,
        state_out: StateArrays,
        diagnostics: wp.array(dtype=float),
    ):
        """Every contact of body b's spheres: the pairs of their half lists and their wall contacts."""
        body_mass = model.body_mass
        body_inertia = model.body_inertia
        body_material = model.body_material
        body_sphere_start = model.body_sphere_start
        body_sphere_count = model.body_sphere_count
        body_active = model.body_active
        sphere_body = model.sphere_body
        sphere_radius = model.sphere_radius
        triangle_v0 = model.triangle_v0
        triangle_v1 = model.triangle_v1
        triangle_v2 = model.triangle_v2
        triangle_wall = model.triangle_wall
        wall_material = model.wall_material
        body_position_in = state_in.body_position
        body_orientation_in = state_in.body_orientation
        body_velocity_in = state_in.body_velocity
        body_angular_velocity_in = state_in.body_angular_velocity
        body_velocity_change_in = state_in.body_velocity_change
        body_angular_velocity_change_in = state_in.body_angular_velocity_change
        sphere_position_in = state_in.sphere_position
        wall_position_in = state_in.wall_position
        wall_orientation_in = state_in.wall_orientation
        max_point_speed_in = state_in.max_point_speed
        body_damping_rate_in = state_in.body_damping_rate
        body_force = loads.force
        body_torque = loads.torque
        body_resistance = loads.resistance
        max_point_speed_out = state_out.max_point_speed
        body_damping_rate_out = state_out.body_damping_rate
        b = wp.tid()
        gb = wp.min(b, groups.other.shape[0] - 1)  # the group table's row: one per body, or one shared by a CPU's sequential threads
        pair_index = pair_list.index
        pair_count = pair_list.count
        pair_start = pair_list.start
        pair_history = pair_list.history
        wall_slot_wall = wall_slots.wall
        wall_slot_normal = wall_slots.normal
        wall_slot_history = wall_slots.history
        wall_slot_count = wall_slots.count
        if b == 0:  # integrate_bodies of this step accumulates into these
            max_point_speed_out[0] = 0.0
            moved[MOVED_SPEED] = 0.0
            moved[MOVED_PAIR_SLACK] = -1.0e30
            moved[MOVED_WALL_SLACK] = -1.0e30
            for a in range(3):
                moved[MOVED_LOW + a] = 1.0e30
                moved[MOVED_HIGH + a] = -1.0e30
        if body_active[b] == 0:
            return
        dt = params.dt
        margin = CONTACT_MARGIN_FACTOR * dt * max_point_speed_in[0]
        xb = body_position_in[b]
        vb = body_velocity_in[b]
        wb = body_angular_velocity_in[b]
        dvb = body_velocity_change_in[b]
        dwb = body_angular_velocity_change_in[b]
        spin_b = wb + 0.5 * dwb
        mb = body_mass[b]
        ib = body_inertia[b]
        qb = body_orientation_in[b]
        rate_b = body_damping_rate_in[b]
        row = body_material[b] * pairs.n_materials
        s0 = body_sphere_start[b]
        s1 = s0 + body_sphere_count[b]
        hit_base = int(0)  # the wall-hit scratch's row of sphere s is s - hit_base: one row per sphere slot, or on the
        if hit_count.shape[0] < sphere_radius.shape[0]:  # CPU one block of rows every body's thread reuses in turn
            hit_base = s0
        max_walls = params.max_wall_contacts

        f_b = wp.vec3(0.0)
        t_b = wp.vec3(0.0)
        resist_b = float(0.0)
        damping_b = float(0.0)  # this step's sum_k c_k w_k of body b's contacts [1/s]
        largest = float(0.0)
        n_active = int(0)
        # pass 1: the geometry of every sphere pair in the lists (without parallel: the law at once; with it: the
        # touching ones recorded for the parallel-contact share), and the wall contacts of each sphere (one per
        # touched surface)
        n_group = int(0)
        for s in range(s0, s1):
            x = sphere_position_in[s]
            r = sphere_radius[s]
            e0 = pair_start[s]
            for e in range(e0, e0 + pair_count[s]):
                entry = pair_index[e]
                j = neighbor_slot(entry)
                xj = sphere_position_in[j]
                rj = sphere_radius[j]
                d = xj - x
                dist2 = wp.dot(d, d)
                reach = r + rj + margin
                if dist2 > reach * reach or dist2 < MIN_CONTACT_DISTANCE * MIN_CONTACT_DISTANCE:
                    if entry < 0:  # a contact that ended: reset its history
                        pair_history[e] = hist_t()
                        pair_index[e] = j
                    continue
                dist = wp.sqrt(dist2)
                bj = sphere_body[j]
                n, overlap, arm_i, arm_j = pair_point(x, r, d, dist, rj, xb, body_position_in[bj])
                vi, dvi = point_velocity(vb, wb, dvb, dwb, arm_i)
                vj, dvj = point_velocity(body_velocity_in[bj], body_angular_velocity_in[bj],
                                         body_velocity_change_in[bj], body_angular_velocity_change_in[bj], arm_j)
                w_half = vi - vj
                w_change = dvi - dvj
                radius_eff = r * rj / (r + rj)
                share = float(1.0)
                if wp.static(parallel):
                    deepest = deepest_overlap(overlap, wp.dot(w_half, n), wp.dot(w_change, n), dt)
                    if deepest <= 0.0:  # apart over the whole kick: the law gives nothing (and resets the history)
                        if entry < 0:
                            pair_history[e] = hist_t()
                            pair_index[e] = j
                        continue
                    kn = 2.0 * pairs.young_eff[row + body_material[bj]] * wp.sqrt(radius_eff * deepest)
                    if n_group < wp.static(GROUP_CAPACITY):
                        groups.sphere[gb, n_group] = s
                        groups.slot[gb, n_group] = e
                        groups.radius_eff[gb, n_group] = radius_eff
                        groups.overlap[gb, n_group] = overlap
                        groups.arm_i[gb, n_group] = arm_i
                        groups.arm_j[gb, n_group] = arm_j
                        groups.velocity[gb, n_group] = w_half
                        groups.velocity_change[gb, n_group] = w_change
                        n_group = record(groups, diagnostics, gb, n_group, bj, kn, n)
                        continue
                    # past the table's capacity: evaluated now, with the share of the (full) table
                    n_group = record(groups, diagnostics, gb, n_group, bj, kn, n)
                    share = group_share(groups, gb, n_group, bj, kn, n, -1)
                f, tq, res, active, rate = pair_contact(
                    params, pairs, body_mass, body_inertia, body_material, body_orientation_in,
                    body_angular_velocity_in, body_angular_velocity_change_in, pair_index, pair_history, body_force,
                    body_torque, body_resistance, body_damping_rate_in, body_damping_rate_out, e, bj, row, mb, ib,
                    qb, spin_b, rate_b, radius_eff, share, overlap, n, arm_i, arm_j, w_half, w_change)
                if active != 0:
                    damping_b += rate
                    f_b += f
                    t_b += tq
                    resist_b += res
                    n_active += 1
                    if overlap > OVERLAP_REPORTED * wp.min(r, rj):
                        largest = wp.max(largest, overlap / wp.min(r, rj))
            # faces fill the hit slots from the front, edge/vertex contacts from the back
            n_faces = int(0)
            n_edges = int(0)
            w_frame = int(-1)
            xl = wp.vec3(0.0)
            q = wp.quat_identity()
            reach = r + margin + CONTACT_MARGIN_FACTOR * dt * params.wall_speed
            n_candidates = int(wall_candidate_count[s])
            if n_candidates > 0:  # none is within reach while the gap at the build, less the sphere's and the walls'
                # displacements since, exceeds it (most spheres with candidates touch no wall)
                free = wall_gap[s] - moved[MOVED_WALL_SWEEP] - (reach - r) - WALL_GAP_TOLERANCE
                moved_since = x - position_at_build[s]
                if free > 0.0 and free * free > wp.dot(moved_since, moved_since):
                    n_candidates = 0
            for c in range(n_candidates):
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
                    if hit_wall[s - hit_base, m] == w and wp.dot(hit_normal[s - hit_base, m], normal) > COLINEAR_WALL_NORMALS:
                        merged = 1  # the same surface seen through another triangle
                        if overlap > hit_overlap[s - hit_base, m]:
                            hit_overlap[s - hit_base, m] = overlap
                            hit_normal[s - hit_base, m] = normal
                if merged == 0 and n_faces + n_edges < max_walls:
                    slot = n_faces
                    if on_face == 1:
                        n_faces += 1
                    else:
                        n_edges += 1
                        slot = max_walls - n_edges
                    hit_wall[s - hit_base, slot] = w
                    hit_normal[s - hit_base, slot] = normal
                    hit_overlap[s - hit_base, slot] = overlap
            # an edge or vertex contact counts only if no face of the same wall is touched
            n_hits = n_faces
            for e in range(max_walls - n_edges, max_walls):
                w = hit_wall[s - hit_base, e]
                covered = int(0)
                for m in range(n_faces):
                    if hit_wall[s - hit_base, m] == w:
                        covered = 1
                if covered == 0:
                    hit_wall[s - hit_base, n_hits] = w
                    hit_normal[s - hit_base, n_hits] = hit_normal[s - hit_base, e]
                    hit_overlap[s - hit_base, n_hits] = hit_overlap[s - hit_base, e]
                    n_hits += 1
            # history from the stored slot of the same wall whose normal is closest
            for m in range(n_hits):
                w = hit_wall[s - hit_base, m]
                h = hist_t()
                best = float(WALL_HISTORY_MATCH)
                for k in range(wall_slot_count[s]):
                    if wall_slot_wall[s, k] == w:
                        align = wp.dot(wall_slot_normal[s, k], hit_normal[s - hit_base, m])
                        if align > best:
                            best = align
                            h = wall_slot_history[s, k]
                hit_history[s - hit_base, m] = h
                if wp.static(parallel):
                    overlap = hit_overlap[s - hit_base, m]
                    n = -hit_normal[s - hit_base, m]
                    arm = x + n * (r - 0.5 * overlap) - xb
                    vi, dvi = point_velocity(vb, wb, dvb, dwb, arm)
                    v_wall = wall_velocity[w] + wp.cross(wall_angular_velocity[w], xb + arm - wall_position_in[w])
                    deepest = deepest_overlap(overlap, wp.dot(vi - v_wall, n), wp.dot(dvi, n), dt)
                    if deepest > 0.0:
                        young = pairs.young_eff[row + wall_material[w]]
                        n_group = record(groups, diagnostics, gb, n_group, -1 - w, 2.0 * young * wp.sqrt(r * deepest),
                                         hit_normal[s - hit_base, m])
            if n_hits != hit_count[s - hit_base]:
                hit_count[s - hit_base] = n_hits

        # pass 2: the recorded sphere pairs, each with the share of its group
        if wp.static(parallel):
            for g in range(wp.min(n_group, wp.static(GROUP_CAPACITY))):
                bj = groups.other[gb, g]
                if bj < 0:
                    continue  # a wall contact (below)
                n = groups.normal[gb, g]
                share = group_share(groups, gb, n_group, bj, groups.stiffness[gb, g], n, g)
                overlap = groups.overlap[gb, g]
                s = groups.sphere[gb, g]
                f, tq, res, active, rate = pair_contact(
                    params, pairs, body_mass, body_inertia, body_material, body_orientation_in,
                    body_angular_velocity_in, body_angular_velocity_change_in, pair_index, pair_history, body_force,
                    body_torque, body_resistance, body_damping_rate_in, body_damping_rate_out, groups.slot[gb, g],
                    bj, row, mb, ib, qb, spin_b, rate_b, groups.radius_eff[gb, g], share, overlap, n,
                    groups.arm_i[gb, g], groups.arm_j[gb, g], groups.velocity[gb, g], groups.velocity_change[gb, g])
                if active != 0:
                    damping_b += rate
                    f_b += f
                    t_b += tq
                    resist_b += res
                    n_active += 1
                    r = sphere_radius[s]
                    rj = sphere_radius[neighbor_slot(pair_index[groups.slot[gb, g]])]
                    if overlap > OVERLAP_REPORTED * wp.min(r, rj):
                        largest = wp.max(largest, overlap / wp.min(r, rj))

        # the wall contacts
        n_rows = wp.min(n_group, wp.static(GROUP_CAPACITY))
        wall_row = int(0)
        for s in range(s0, s1):
            x = sphere_position_in[s]
            r = sphere_radius[s]
            n_hits = hit_count[s - hit_base]
            for m in range(n_hits):
                w = hit_wall[s - hit_base, m]
                n = -hit_normal[s - hit_base, m]  # from the sphere towards the wall
                overlap = hit_overlap[s - hit_base, m]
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
                        # its row: pass 1 recorded the wall contacts with deepest > 0 in this order
                        while wall_row < n_rows and groups.other[gb, wall_row] >= 0:
                            wall_row += 1
                        own = int(-1)
                        if wall_row < n_rows:
                            own = wall_row
                            wall_row += 1
                        share = group_share(groups, gb, n_group, -1 - w, kn, -n, own)
                mass_eff = mb
                if wp.static(parallel):
                    if share >= 1.0:
                        mass_eff = 1.0 / inverse_mass_at(mb, ib, qb, arm, n)
                w_i = tangential_inverse_mass_bound(mb, ib, arm)
                f, tq, res_i, res_j, h, active, ct = contact(
                    pairs, row + wall_material[w], r, mass_eff, share,
                    damping_scale(params.damping_rate_limit, dt, rate_b, 0.0), overlap, n, w_half, dvi, w_i,
                    spin_b - wall_angular_velocity[w], arm, wp.vec3(0.0),
                    hit_history[s - hit_base, m], dt)
                wall_slot_wall[s, m] = w
                wall_slot_normal[s, m] = -n
                wall_slot_history[s, m] = h
                if active == 0:
                    wall_slot_wall[s, m] = -1
                    continue
                n_active += 1
                damping_b += ct * w_i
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
            if damping_b > 0.0:
                wp.atomic_add(body_damping_rate_out, b, damping_b)

    _force_kernels[key] = body_forces
    return body_forces
