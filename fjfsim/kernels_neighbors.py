"""Warp kernels of the neighbour search and the spatial sort: the half pair lists with their history carried over
(:func:`pair_list_kernel`, found body by body through a hash grid of the body centres), the spheres' wall-triangle candidates, and the Z-order sort of the body slots.
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})

from .contact import HISTORY_IMPACT_SPEED, HISTORY_TANGENTIAL_FORCE, ContactLaw  # noqa: E402
from .kernels_integration import CONTACT_MARGIN_FACTOR, WALL_REACH_PER_SHARE  # noqa: E402
from .model import ModelArrays, StateArrays  # noqa: E402


_records: dict = {}


def contact_records(hist_t):
    """The per-contact records of history type ``hist_t``, each field listed here once: ``(PairList, WallSlots)``,
    two ``@wp.struct``s (cached per type). Per sphere slot:

    * ``PairList`` -- the half list, compressed (rows one after the other, as LAMMPS' pages): ``index`` (neighbour
      sphere slot j of another body, of the pairs i's body owns (:func:`owns_pair`), or -1 - j for a contact under way, :func:`neighbor_slot`; shape (entries,)), ``history``
      (same shape), ``start`` (sphere i's first entry, (spheres,)) and ``count`` (its entries, (spheres,)): sphere
      i's row is ``index[start[i] : start[i] + count[i]]``, so the histories a step reads lie in one run, not in
      rows as wide as the fullest;
    * ``WallSlots`` -- the sphere's wall contacts of the last step: ``wall`` (-1: empty), ``normal`` (unit, wall to
      sphere), ``history`` (shape (spheres, max wall contacts) each), ``count`` ((spheres,)).
    """
    if hist_t in _records:
        return _records[hist_t]

    @wp.struct
    class PairList:
        index: wp.array(dtype=int)
        history: wp.array(dtype=hist_t)
        start: wp.array(dtype=int)
        count: wp.array(dtype=int)

    @wp.struct
    class WallSlots:
        wall: wp.array2d(dtype=int)
        normal: wp.array2d(dtype=wp.vec3)
        history: wp.array2d(dtype=hist_t)
        count: wp.array(dtype=int)

    _records[hist_t] = (PairList, WallSlots)
    return _records[hist_t]


RECORD_FILL = {"wall": -1}
"""Initial value of a record field (0 where not named)."""


def record_fields(record_type) -> list:
    """Names of a record struct's fields, in their declared order."""
    return list(record_type.vars)


PER_ENTRY = ("index", "history")
"""A ``PairList``'s fields with one element per entry (the others have one per sphere slot)."""


def new_record(record_type, n_spheres: int, width: int, device, arrays: dict | None = None):
    """A record for ``n_spheres`` slots, zero (or :data:`RECORD_FILL`) unless ``arrays`` gives its fields: a
    ``WallSlots`` of ``width`` entries per slot, a ``PairList`` of ``width`` entries in all."""
    r = record_type()
    pair_list = "start" in record_type.vars
    for name, var in record_type.vars.items():
        if arrays is not None:
            a = arrays[name]
        elif pair_list:
            a = wp.full(width if name in PER_ENTRY else n_spheres, RECORD_FILL.get(name, 0), dtype=var.type.dtype,
                        device=device)
        else:
            shape = (n_spheres, width) if var.type.ndim == 2 else n_spheres
            a = wp.full(shape, RECORD_FILL.get(name, 0), dtype=var.type.dtype, device=device)
        setattr(r, name, a)
    return r


_pair_list_kernels: dict = {}


@wp.func
def neighbor_slot(entry: int):
    """The sphere slot j of a pair-list entry (entries of touching pairs are stored as -1 - j)."""
    if entry < 0:
        return -1 - entry
    return entry


@wp.func
def find_in_row(index: wp.array(dtype=int), first: int, count: int, slot: int):
    """Entry of neighbour ``slot`` in the pair-list row ``index[first : first + count]`` sorted by slot (binary
    search), or -1."""
    lo = first
    hi = first + count
    while lo < hi:
        mid = (lo + hi) // 2
        if neighbor_slot(index[mid]) < slot:
            lo = mid + 1
        else:
            hi = mid
    if lo < first + count:
        if neighbor_slot(index[lo]) == slot:
            return lo
    return -1


@wp.func
def owns_pair(b: int, skin_b: float, c: int, skin_c: float):
    """Whether body b's rows hold its sphere pairs with body c: the body with the larger skin owns the pair (its
    search reaches the other), on a tie the lower slot."""
    return skin_b > skin_c or (skin_b == skin_c and b < c)


@wp.kernel
def body_skins(
    dt: float,
    half_skin: float,
    largest: float,
    steps_ahead: float,
    # Model
    model: ModelArrays,
    # State in
    state_in: StateArrays,
    # Contacts out
    body_skin: wp.array(dtype=float),
):
    """Each body's share s_b of the pair skin at a build [m]: s_b = clamp(steps_ahead x CONTACT_MARGIN_FACTOR dt
    (|v_b| + |omega_b| reach_b), half_skin, largest), so a body that moves fast (a pour's falling fruit) gets lists
    that last ~steps_ahead steps, and the rest keep half the common skin (the pair skin s_b + s_c >= the skin)."""
    b = wp.tid()
    speed = wp.length(state_in.body_velocity[b]) + wp.length(state_in.body_angular_velocity[b]) * model.body_reach[b]
    body_skin[b] = wp.clamp(steps_ahead * CONTACT_MARGIN_FACTOR * dt * speed, half_skin, wp.max(largest, half_skin))


@wp.kernel
def find_pairs(
    grid: wp.uint64,
    max_reach: float,
    # Model
    model: ModelArrays,
    # State in
    state_in: StateArrays,
    # Contacts
    body_skin: wp.array(dtype=float),
    # Contacts out
    rows: wp.array2d(dtype=int),
    count: wp.array(dtype=int),
    position_at_build: wp.array(dtype=wp.vec3),
    required: wp.array(dtype=int),
):
    """The neighbours of body b's spheres in the half list of sphere pairs (other body) closer than
    r_i + r_j + s_b + s_c (``body_skin``: each body's share of the skin), each row sorted by j, into ``rows`` (one row
    per sphere, as wide as the fullest may be: the build's scratch; :func:`pair_list_kernel` packs them). A pair of
    bodies is owned by the one with the larger skin, on a tie the lower slot (:func:`owns_pair`): all sphere pairs of
    two bodies sit in the owner's rows. Found body by body (``grid``: the body centres): a body c that b owns, whose
    bounding sphere (``body_reach``) comes within s_b + s_c of b's, may hold such a pair, and only then are its
    spheres tested (|x_i - x_j| <= r_i + r_j + s_b + s_c implies |x_b - x_c| <= reach_b + reach_c + s_b + s_c; b's
    query reaches reach_b + max_reach + 2 s_b, as s_c <= s_b), so the list is the one a sphere-by-sphere search gives,
    at a fifth of the candidates for five-sphere clumps. A row fuller than ``rows`` is wide sets ``required`` to its
    length (the build grows ``rows`` and runs again)."""
    b = wp.tid()
    body_active = model.body_active
    body_sphere_start = model.body_sphere_start
    body_sphere_count = model.body_sphere_count
    body_reach = model.body_reach
    sphere_radius = model.sphere_radius
    body_position_in = state_in.body_position
    sphere_position_in = state_in.sphere_position
    capacity = rows.shape[1]
    s0 = body_sphere_start[b]
    s1 = s0 + body_sphere_count[b]
    for i in range(s0, s1):
        position_at_build[i] = sphere_position_in[i]
        count[i] = 0
    if body_active[b] == 0:
        return
    xb = body_position_in[b]
    skin_b = body_skin[b]
    reach_b = body_reach[b] + skin_b
    query = wp.hash_grid_query(grid, xb, reach_b + max_reach + skin_b)  # (max_reach: the largest body_reach)
    c = int(0)
    while wp.hash_grid_query_next(query, c):
        if c == b:
            continue
        if body_active[c] == 0:
            continue
        skin_c = body_skin[c]
        if not owns_pair(b, skin_b, c, skin_c):
            continue
        dc = body_position_in[c] - xb
        reach = reach_b + body_reach[c] + skin_c
        if wp.dot(dc, dc) > reach * reach:
            continue
        skin = skin_b + skin_c
        t0 = body_sphere_start[c]
        t1 = t0 + body_sphere_count[c]
        for i in range(s0, s1):
            x = sphere_position_in[i]
            r = sphere_radius[i]
            n = count[i]
            for j in range(t0, t1):
                reach_ij = r + sphere_radius[j] + skin
                d = sphere_position_in[j] - x
                if wp.dot(d, d) > reach_ij * reach_ij:
                    continue
                if n < capacity:
                    # insertion into the sorted row
                    k = n
                    while k > 0:
                        if rows[i, k - 1] < j:
                            break
                        rows[i, k] = rows[i, k - 1]
                        k -= 1
                    rows[i, k] = j
                n += 1
            count[i] = n
    for i in range(s0, s1):
        n = count[i]
        if n > capacity:
            wp.atomic_max(required, 0, n)
            count[i] = capacity


def pair_list_kernel(law: ContactLaw):
    """The kernel that packs :func:`find_pairs`' rows into the compressed half list (``built.start`` already holds
    each row's first entry: the running sum of the counts) and carries each pair's history over from the previous
    list, which may be in the slot order before a sort (``previous_of``) and may hold a pair the other way round
    (then its antisymmetric parts -- the tangential spring and the slot states -- change sign)."""
    if law in _pair_list_kernels:
        return _pair_list_kernels[law]
    hist_t = law.history_type
    o_state = law.state_offsets()["cohesion"]
    H = law.history_size
    PairList = contact_records(hist_t)[0]

    @wp.func
    def swapped(h: hist_t):
        out = h
        out[0] = -h[0]
        out[1] = -h[1]
        out[2] = -h[2]
        for c in range(3):  # the last step's tangential force on the first sphere
            out[HISTORY_TANGENTIAL_FORCE + c] = -h[HISTORY_TANGENTIAL_FORCE + c]
        for c in range(wp.static(o_state), wp.static(H)):
            out[c] = -h[c]
        return out

    @wp.kernel(module="unique")
    def pack_pair_list(
        # Model
        model: ModelArrays,
        # Contacts in: the found rows, the previous list (in the slots before the sort) and the map to it
        rows: wp.array2d(dtype=int),
        previous_of: wp.array(dtype=int),
        previous: PairList,
        # Contacts out
        built: PairList,
    ):
        """Body b's rows into ``built`` (its ``count`` and ``start`` set), each entry with the history of the same
        pair in ``previous`` (found by binary search) or none. An entry whose carried-over history is a contact
        under way is stored as -1 - j (:func:`neighbor_slot`), so the force kernel reads no history for the
        others."""
        b = wp.tid()
        index = built.index
        s0 = model.body_sphere_start[b]
        for i in range(s0, s0 + model.body_sphere_count[b]):
            first = built.start[i]
            oi = previous_of[i]
            for k in range(built.count[i]):
                j = rows[i, k]
                e = first + k
                index[e] = j
                h = hist_t()
                oj = previous_of[j]
                if oi >= 0 and oj >= 0:
                    m = find_in_row(previous.index, previous.start[oi], previous.count[oi], oj)
                    if m >= 0:
                        if previous.index[m] < 0:
                            h = previous.history[m]
                    else:
                        m = find_in_row(previous.index, previous.start[oj], previous.count[oj], oi)
                        if m >= 0:
                            if previous.index[m] < 0:
                                h = swapped(previous.history[m])
                built.history[e] = h
                if h[HISTORY_IMPACT_SPEED] != 0.0:
                    index[e] = -1 - j

    _pair_list_kernels[law] = pack_pair_list
    return pack_pair_list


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


@wp.kernel
def build_wall_candidates(
    body_skin: wp.array(dtype=float),
    n_walls: int,
    # Model
    body_active: wp.array(dtype=int),
    sphere_body: wp.array(dtype=int),
    sphere_radius: wp.array(dtype=float),
    wall_mesh: wp.array(dtype=wp.uint64),
    wall_first_triangle: wp.array(dtype=int),
    triangle_v0: wp.array(dtype=wp.vec3),
    triangle_v1: wp.array(dtype=wp.vec3),
    triangle_v2: wp.array(dtype=wp.vec3),
    # State in
    sphere_position_in: wp.array(dtype=wp.vec3),
    wall_position_in: wp.array(dtype=wp.vec3),
    wall_orientation_in: wp.array(dtype=wp.quat),
    # Contacts out
    candidate: wp.array2d(dtype=int),
    candidate_count: wp.array(dtype=int),
    wall_gap: wp.array(dtype=float),
    capacity: int,
    required: wp.array(dtype=int),
):
    """Triangles whose bounding box comes within r + WALL_REACH_PER_SHARE x s_b of each sphere (``body_skin``: its body's
    share of the pair skin; BVH query in each wall's frame), and the
    sphere's gap to them: min over the candidates of (distance to the triangle - r) [m] (1e30: none; the same
    closest point as the force kernel's). Until the next build no candidate is nearer than gap - |x - x_build| - the
    walls' sweep (the force kernel skips the sphere's candidates while that exceeds its contact reach)."""
    s = wp.tid()
    candidate_count[s] = 0
    wall_gap[s] = 1.0e30
    if body_active[sphere_body[s]] == 0:
        return
    r = sphere_radius[s]
    reach = r + WALL_REACH_PER_SHARE * body_skin[sphere_body[s]]
    n = int(0)
    gap = float(1.0e30)
    for w in range(n_walls):
        xl = wp.quat_rotate_inv(wall_orientation_in[w], sphere_position_in[s] - wall_position_in[w])
        query = wp.mesh_query_aabb(wall_mesh[w], xl - wp.vec3(reach), xl + wp.vec3(reach))
        face = int(0)
        while wp.mesh_query_aabb_next(query, face):
            t = wall_first_triangle[w] + face
            if n < capacity:
                candidate[s, n] = t
            n += 1
            cp, on_face = closest_point_on_triangle(xl, triangle_v0[t], triangle_v1[t], triangle_v2[t])
            gap = wp.min(gap, wp.length(xl - cp) - r)
    wall_gap[s] = gap
    if n > capacity:
        wp.atomic_max(required, 0, n)
        n = capacity
    candidate_count[s] = n


# ---------------------------------------------------------------------------
# spatial sort of the body slots


@wp.func
def morton3(x: int, y: int, z: int):
    """Interleave the low 10 bits of x, y, z (a Z-order key, 30 bits)."""
    key = int(0)
    for bit in range(10):
        key = key | (((x >> bit) & 1) << (3 * bit)) | (((y >> bit) & 1) << (3 * bit + 1)) | (((z >> bit) & 1) << (3 * bit + 2))
    return key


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


BODY_SLOT_FIELDS = ("body_mass", "body_inertia", "body_material", "body_active", "body_id", "body_reach",
                    "body_position", "body_orientation", "body_velocity", "body_angular_velocity",
                    "body_angular_momentum", "body_velocity_change", "body_angular_velocity_change",
                    "body_damping_rate")
"""Per-body fields of the model and the state that the spatial sort carries to each body's new slot as they are
(:func:`gather_slots`; ``body_damping_rate``, the last step's summed dashpot rates, sizes the next step's dashpot
limit); the sphere ranges (``body_sphere_start``, ``sphere_body``) are re-laid by :func:`permute_kernel`."""

SPHERE_SLOT_FIELDS = ("sphere_offset", "sphere_radius", "sphere_position")
"""Per-sphere fields carried as they are to each sphere's new slot."""


@wp.kernel
def gather_slots(source: wp.array(dtype=Any), source_slot: wp.array(dtype=int), out: wp.array(dtype=Any)):
    """out[i] = source[source_slot[i]]: one slot field in the new slot order."""
    i = wp.tid()
    out[i] = source[source_slot[i]]


for _dtype in (int, float, wp.vec3, wp.quat):  # declared at import: the module is compiled once, not again mid-run
    wp.overload(gather_slots, {"source": wp.array(dtype=_dtype), "out": wp.array(dtype=_dtype)})


def permute_kernel(hist_t):
    """The new sphere ranges of the sorted body slots and the wall slots carried along (into scratch copies), with
    the old slot of each new sphere; per history type. The plain slot fields follow with :func:`gather_slots`."""
    if hist_t in _permute_kernels:
        return _permute_kernels[hist_t]
    WallSlots = contact_records(hist_t)[1]

    @wp.kernel(module="unique")
    def permute_slots(
        order: wp.array(dtype=int),
        new_start: wp.array(dtype=int),
        # Model in
        body_sphere_start: wp.array(dtype=int),
        body_sphere_count: wp.array(dtype=int),
        # Contacts in
        wall_slots: WallSlots,
        max_wall_contacts: int,
        # Out: scratch copies in the new order, the old slot of each new sphere
        o_body_sphere_start: wp.array(dtype=int),
        o_body_sphere_count: wp.array(dtype=int),
        o_sphere_body: wp.array(dtype=int),
        o_wall_slots: WallSlots,
        previous_of: wp.array(dtype=int),
    ):
        b = wp.tid()
        ob = order[b]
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
            o_wall_slots.count[s] = wall_slots.count[os]
            for m in range(max_wall_contacts):
                o_wall_slots.wall[s, m] = wall_slots.wall[os, m]
                o_wall_slots.normal[s, m] = wall_slots.normal[os, m]
                o_wall_slots.history[s, m] = wall_slots.history[os, m]

    _permute_kernels[hist_t] = permute_slots
    return permute_slots
