"""Contact detection: the Verlet list against brute force, and one contact per touched wall surface."""

import numpy as np
import pytest
import trimesh

from fjfsim import shapes
from fjfsim.materials import effective_young, paper_calibrated_materials
from fjfsim.model import ModelBuilder, Wall
from fjfsim.simulation import Simulation, time_step


def random_pile(seed=1, n=150, neighbor_capacity=16, speed=0.2):
    rng = np.random.default_rng(seed)
    b = ModelBuilder(paper_calibrated_materials())
    floor = trimesh.creation.box(extents=(0.3, 0.3, 0.02))
    floor.apply_translation((0, 0, -0.01))
    b.add_wall(Wall.from_trimesh("floor", floor, "steel"))
    for k in range(n):  # a loose jittered lattice, 5 x 5 per layer, that collapses into a pile
        c = np.array([0.034 * (k % 5 - 2), 0.034 * (k // 5 % 5 - 2), 0.02 + 0.034 * (k // 25)]) + rng.uniform(-2e-3, 2e-3, 3)
        if k % 2:
            shape = shapes.sphere(rng.uniform(0.006, 0.011))
        else:
            L = rng.uniform(0.024, 0.032)
            shape = shapes.jujube(L, rng.uniform(0.018, 0.022))
        q = rng.normal(size=4)
        b.add_clump(shape, "fjf", c, orientation=q / np.linalg.norm(q), velocity=rng.normal(0, speed, 3))
    model = b.finalize("cpu")
    return Simulation(model, time_step(model, 0.22), neighbor_capacity=neighbor_capacity)


def sphere_slots(sim):
    """Centres [m], radii [m] and body slots of the sphere slots in use (the lists index these)."""
    m, n = sim.model, sim.model.n_sphere_slots
    return (sim.state.sphere_position.numpy()[:n].astype(float), m.sphere_radius.numpy()[:n].astype(float),
            m.sphere_body.numpy()[:n])


def touching_pairs_brute_force(sim):
    x, r, body = sphere_slots(sim)
    active = sim.model.body_active.numpy()[body] == 1
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    both = active[:, None] & active[None]
    i, j = np.nonzero(np.triu(d < r[:, None] + r[None], 1) & (body[:, None] != body[None]) & both)
    return set(zip(i.tolist(), j.tolist()))


def touching_pairs_from_list(sim):
    c = sim.contacts
    idx, cnt = c.neighbors()
    x, r, _ = sphere_slots(sim)
    pairs = set()
    for i in range(len(r)):
        for j in idx[i, : cnt[i]]:
            if np.linalg.norm(x[i] - x[j]) < r[i] + r[j]:
                pairs.add((min(i, j), max(i, j)))
    return pairs


def test_verlet_list_finds_every_touching_pair_between_rebuilds():
    sim = random_pile()
    sim.step(1500)
    checked = 0
    for _ in range(12):
        sim.step(37)  # uneven stride: checks land between rebuilds too
        # the list in use is the one of the last rebuild; refresh sphere positions as the next step would see them
        brute = touching_pairs_brute_force(sim)
        assert touching_pairs_from_list(sim) == brute
        checked += len(brute)
    assert checked > 100
    assert sim.contacts.n_builds > 3


@pytest.mark.parametrize("speed, settle", [(0.2, 1500), (3.0, 20)], ids=["collapsing pile", "flying fruit"])
def test_the_body_by_body_search_lists_every_sphere_pair_within_the_skin_each_row_sorted(speed, settle):
    """The half list is found body by body (bounding spheres within the skin, then their sphere pairs); at a build
    it must hold exactly the pairs a brute-force search over all sphere pairs gives: other bodies, closer than
    r_i + r_j + s_b + s_c (each body's share of the skin: half the skin, more for a body moving fast at the build),
    each pair once, in the row of the body with the larger share (on a tie the lower slot). Clumps of five spheres
    and single spheres of other sizes, i.e. different reaches; at rest and thrown at 3 m/s (wider shares)."""
    sim = random_pile(speed=speed)
    sim.step(settle)
    for _ in range(3):
        sim.step(53)
        c, m, state = sim.contacts, sim.model, sim.state
        c.rebuild(m, state)  # the list of these positions
        x, r, body = sphere_slots(sim)
        share = c.body_skin.numpy()[body].astype(float)
        assert share.min() == pytest.approx(c.skin / 2, rel=1e-6)
        if speed > 1.0:
            assert (share > 1.5 * share.min()).mean() > 0.2  # the fast bodies' shares are wider
        d = np.linalg.norm(x[:, None] - x[None], axis=-1)
        close = (d < r[:, None] + r[None] + share[:, None] + share[None]) & (body[:, None] != body[None])
        owner = (share[:, None] > share[None]) | ((share[:, None] == share[None]) & (body[:, None] < body[None]))
        i, j = np.nonzero(close & owner)
        idx, cnt = c.neighbors()
        listed = [(a, int(b)) for a in range(len(r)) for b in idx[a, : cnt[a]]]
        assert set(listed) == set(zip(i.tolist(), j.tolist())) and len(listed) == len(i)
        assert all(np.all(np.diff(idx[a, : cnt[a]]) > 0) for a in range(len(r)))  # rows sorted (binary search)


def test_fruit_thrown_into_a_pile_miss_no_contact_at_any_step_while_their_lists_last_longer():
    """Bodies moving fast at a build get a wider share of the skin, and the rebuild test spends each body's own
    share: at every step of a pile thrown at 3 m/s at 0.3 x Rayleigh, every touching sphere pair is in the list and
    every sphere near the floor has wall candidates, while the lists last more steps than a common skin's."""
    sim = random_pile(speed=3.0)
    sim.dt = time_step(sim.model, 0.3)
    c = sim.contacts
    builds, touching, on_floor = c.n_builds, 0, 0
    for _ in range(300):
        sim.step(1)
        brute = touching_pairs_brute_force(sim)
        assert touching_pairs_from_list(sim) == brute
        touching += len(brute)
        x, r, body = sphere_slots(sim)
        above = np.all(np.abs(x[:, :2]) < 0.15 - r[:, None], axis=1)  # (some fly off the 0.3 m floor)
        near_floor = above & (np.abs(x[:, 2] - r) < 2e-4) & (sim.model.body_active.numpy()[body] == 1)
        assert np.all(c.wall_candidate_count.numpy()[:len(r)][near_floor] > 0)
        on_floor += int(near_floor.sum())
    assert touching > 300 and on_floor > 300
    assert 300 / (c.n_builds - builds) > 3.0  # (one build a step with a common skin)


def test_which_body_owns_a_pair_changes_a_step_by_rounding_only(monkeypatch):
    """The same flowing pile, its lists rebuilt from one snapshot with every body at half the skin (pairs in the lower
    slot's rows, the old half list) and with the bodies' own shares (a faster body owns its pairs, their histories
    turned round): one step later every body's velocity and spin agree to float rounding."""
    import fjfsim.contacts as contacts_module

    sim = random_pile(seed=3, n=150, speed=1.0)
    sim.step(400)
    snap = sim.snapshot()
    after = {}
    for steps_ahead in (0.0, contacts_module.STEPS_AHEAD):
        sim.restore(snap)
        monkeypatch.setattr(contacts_module, "STEPS_AHEAD", steps_ahead)
        sim.contacts.needs_build = True
        sim.step(1)
        skin = sim.contacts.body_skin.numpy()[:sim.model.n_slots].copy()  # (copies: on the CPU numpy() is a view)
        after[steps_ahead] = (skin, sim.state.body_velocity.numpy().copy(), sim.state.body_angular_velocity.numpy().copy())
    (skin_a, v_a, w_a), (skin_b, v_b, w_b) = after.values()
    assert np.all(skin_a == skin_a.min()) and np.sum(skin_b > skin_a.min()) > 50  # owners differ for most bodies
    assert np.abs(v_b).max() > 0.1  # (flowing)
    assert np.abs(v_a - v_b).max() < 1e-6 and np.abs(w_a - w_b).max() < 1e-3


def test_a_contact_under_way_with_sphere_slot_0_in_a_later_row_reads_back_as_slot_0():
    """A faster body owns its pairs, so a row may hold a lower slot; a contact under way with slot 0 is stored as
    -1 - 0 = -1, the value that pads the rows Contacts.neighbors returns: it must be decoded, not read as padding."""
    in_later_row = 0
    for fast in (0, 1):
        b = ModelBuilder(paper_calibrated_materials())
        for k in range(2):  # two spheres 0.1 mm into each other, one of them moving fast along the contact plane
            b.add_clump(shapes.sphere(0.01), "fjf", (0.0199 * k, 0.0, 0.5), velocity=(0.0, 3.0 * (k == fast), 0.0))
        model = b.finalize("cpu")
        sim = Simulation(model, time_step(model, 0.3), gravity=(0.0, 0.0, 0.0))
        sim.step(2)
        rows, count = sim.contacts.neighbors()
        assert [rows[i, :count[i]].tolist() for i in (0, 1)] in ([[1], []], [[], [0]])
        assert int(sim.contacts.pair_index.numpy()[0]) < 0  # under way
        in_later_row += int(count[1] == 1)
    assert in_later_row == 1  # one of the two builds put the pair in slot 1's row


@pytest.mark.parametrize("height, speed", [(0.03, 2.0), (0.1, 2.0), (0.1, 5.0), (0.2, 5.0)])
def test_a_sphere_thrown_at_a_floor_always_has_it_among_its_wall_candidates(height, speed):
    """A lone sphere (no pair forces the lists' rebuild) thrown down at 0.3 x Rayleigh from ``height`` [m] at
    ``speed`` [m/s]: the rebuild test spends the sphere's own share of the skin against the wall, so within 0.2 mm
    of the floor it has the floor's triangles among its candidates at every step, and it bounces off."""
    b = ModelBuilder(paper_calibrated_materials())
    floor = trimesh.creation.box(extents=(0.3, 0.3, 0.02))
    floor.apply_translation((0, 0, -0.01))
    b.add_wall(Wall.from_trimesh("floor", floor, "steel"))
    b.add_clump(shapes.sphere(0.01), "fjf", (0.01, -0.02, height), velocity=(0.0, 0.0, -speed))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.3))
    near, lowest, steps = 0, 1.0, int(np.ceil((height / speed) / sim.dt)) + 80
    for _ in range(steps):
        sim.step(1)
        z = float(sim.state.sphere_position.numpy()[0, 2])
        if z - 0.01 < 2e-4:
            assert sim.contacts.wall_candidate_count.numpy()[0] > 0
            near += 1
        lowest = min(lowest, z)
    assert near > 2 and lowest > 0.007
    assert sim.body("velocity")[0, 2] > 0.0  # it bounced


def test_neighbor_lists_grow_when_full_and_keep_results():
    small, large = random_pile(neighbor_capacity=2), random_pile(neighbor_capacity=32)
    small.step(200)
    large.step(200)
    assert small.contacts.neighbor_capacity > 2
    np.testing.assert_allclose(small.body("position"), large.body("position"), atol=1e-6)


def resting_overlap(wall_mesh, centre_xy, radius=0.01, steps=4000, fraction=0.22):
    mats = paper_calibrated_materials()
    b = ModelBuilder(mats)
    b.add_wall(Wall.from_trimesh("floor", wall_mesh, "steel"))
    b.add_clump(shapes.sphere(radius), "fjf", (centre_xy[0], centre_xy[1], radius))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, fraction))
    sim.step(steps)
    fjf, steel = mats.materials[0], mats.materials[1]
    m = shapes.sphere(radius).mass(fjf.density)
    # static Hertz overlap under the weight: 4/3 E* sqrt(R) delta^1.5 = m g
    delta = (m * 9.81 / (4.0 / 3.0 * effective_young(fjf, steel) * np.sqrt(radius))) ** (2.0 / 3.0)
    return radius - sim.body("position")[0, 2], delta, sim


def two_triangle_floor():
    verts = np.array([[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]], float)
    return trimesh.Trimesh(verts, [[0, 1, 2], [0, 2, 3]], process=False)


@pytest.mark.parametrize("where", ["face", "shared edge", "shared vertex"])
def test_sphere_on_triangulated_floor_feels_one_contact(where):
    """Resting overlap equals the Hertz static overlap for its weight: one contact, not two or six."""
    if where == "face":
        mesh, xy = two_triangle_floor(), (0.05, -0.03)
    elif where == "shared edge":
        mesh, xy = two_triangle_floor(), (0.02, 0.02)  # on the diagonal
    else:
        mesh = trimesh.creation.box(extents=(0.2, 0.2, 0.02)).subdivide().subdivide()
        mesh.apply_translation((0, 0, -0.01))
        top = mesh.vertices[np.isclose(mesh.vertices[:, 2], 0.0)]
        xy = top[np.argmin(np.linalg.norm(top[:, :2], axis=1)), :2]  # a vertex shared by several triangles
    overlap, delta, _ = resting_overlap(mesh, xy)
    assert overlap == pytest.approx(delta, rel=0.03)


@pytest.mark.quick
def test_sphere_in_concave_corner_touches_both_faces():
    """A sphere pushed into the corner of an L-shaped mesh is held by the floor and the wall: two contacts."""
    corner = trimesh.util.concatenate([
        trimesh.Trimesh([[0, -0.1, 0], [0.2, -0.1, 0], [0.2, 0.1, 0], [0, 0.1, 0]], [[0, 1, 2], [0, 2, 3]], process=False),
        trimesh.Trimesh([[0, -0.1, 0], [0, 0.1, 0], [0, 0.1, 0.2], [0, -0.1, 0.2]], [[0, 1, 2], [0, 2, 3]], process=False),
    ])
    mats = paper_calibrated_materials()
    b = ModelBuilder(mats)
    b.add_wall(Wall.from_trimesh("corner", corner, "steel"))
    r = 0.01
    b.add_clump(shapes.sphere(r), "fjf", (r + 0.001, 0.0, r + 0.001))
    model = b.finalize("cpu")
    gravity = 9.81 * np.array([-np.sin(np.radians(30)), 0.0, -np.cos(np.radians(30))])  # towards the corner
    sim = Simulation(model, time_step(model, 0.22), gravity=gravity)
    sim.run(0.5)
    assert (sim.contacts.wall_slot_wall.numpy()[0] >= 0).sum() == 2
    x = sim.body("position")[0]
    assert 0.95 * r < x[0] < r and 0.95 * r < x[2] < r  # overlapping both faces a little, at rest
    assert np.linalg.norm(sim.body("velocity")[0]) < 1e-3


@pytest.mark.quick
@pytest.mark.parametrize("shape", [shapes.sphere(0.01), shapes.jujube(0.03, 0.02)], ids=["sphere", "clump"])
def test_a_body_that_leaves_the_wall_forgets_its_wall_contact(shape):
    """A body sliding off a plate upwards: its wall contact is stored while it touches (the tangential spring
    loaded by the slip) and cleared once it has left (slot -1, count 0), so a later touch starts unloaded."""
    b = ModelBuilder(paper_calibrated_materials())
    floor = trimesh.creation.box(extents=(0.3, 0.3, 0.02))
    floor.apply_translation((0, 0, -0.01))
    b.add_wall(Wall.from_trimesh("floor", floor, "steel"))
    lowest = float((np.asarray(shape.offsets)[:, 2] - np.asarray(shape.radii)).min())
    b.add_clump(shape, "fjf", (0.0, 0.0, -lowest - 2e-6), velocity=(0.3, 0.0, 0.4))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.11))
    n = len(shape.radii)
    sim.step(1)
    touching = sim.contacts.wall_slot_wall.numpy()[:n, 0] == 0
    assert touching.any()
    assert np.abs(sim.contacts.wall_slot_history.numpy()[:n, 0, :3][touching]).max() > 0.0
    sim.step(20)
    assert sim.body("position")[0, 2] > -lowest + 1e-4  # well clear of the plate
    assert (sim.contacts.wall_slot_wall.numpy()[:n] == -1).all()
    assert (sim.contacts.wall_slots.count.numpy()[:n] == 0).all()


def test_lifting_plate_carries_a_resting_sphere():
    """A kinematic wall moving up at v drives the sphere on it to the same velocity."""
    mats = paper_calibrated_materials()
    b = ModelBuilder(mats)
    b.add_wall(Wall.from_trimesh("plate", two_triangle_floor(), "steel"))
    b.add_clump(shapes.sphere(0.01), "fjf", (0, 0, 0.0099))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.22))
    sim.step(2000)
    sim.set_wall_motion("plate", velocity=(0, 0, 0.05))
    sim.run(0.5)
    assert sim.body("velocity")[0, 2] == pytest.approx(0.05, rel=0.02)
    assert sim.wall_pose("plate")[0][2] == pytest.approx(0.05 * 0.5, rel=0.01)


def test_turntable_carries_a_resting_clump_around():
    """A wall rotating at omega about z: static friction makes a clump that cannot roll move at omega x r.

    (A sphere would not: a ball on a turntable rolls on circles at 2/7 omega.)
    """
    from fjfsim_scenes.impact import flat_triplet

    mats = paper_calibrated_materials()
    b = ModelBuilder(mats)
    b.add_wall(Wall.from_trimesh("turntable", two_triangle_floor(), "steel"))
    r_orbit = 0.05
    b.add_clump(flat_triplet(0.008), "fjf", (r_orbit, 0, 0.0079))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.11))
    sim.run(0.05)
    omega = 2.0
    sim.set_wall_motion("turntable", angular_velocity=(0, 0, omega))
    sim.run(0.3)
    x, v = sim.body("position")[0], sim.body("velocity")[0]
    assert np.linalg.norm(x[:2]) == pytest.approx(r_orbit, rel=0.02)
    np.testing.assert_allclose(v[:2], np.cross([0, 0, omega], x)[:2], atol=0.02 * omega * r_orbit)
    assert sim.body("angular_velocity")[0, 2] == pytest.approx(omega, rel=0.02)
    q = sim.wall_pose("turntable")[1]
    assert 2 * np.arctan2(q[2], q[3]) == pytest.approx(omega * 0.3, rel=0.01)  # the wall turned by omega t


def test_wall_from_a_cad_file_in_millimetres(tmp_path):
    path = tmp_path / "plate.stl"
    plate = trimesh.creation.box(extents=(200.0, 200.0, 10.0))
    plate.apply_translation((0, 0, -5.0))
    plate.export(path)
    wall = Wall.from_file("plate", path, "steel", scale=0.001)
    assert np.allclose(wall.vertices.max(0), [0.1, 0.1, 0.0]) and len(wall.faces) == 12
    overlap, delta, _ = resting_overlap(trimesh.Trimesh(wall.vertices, wall.faces), (0.02, 0.01))
    assert overlap == pytest.approx(delta, rel=0.03)


def test_spheres_falling_together_onto_a_floor_land_on_it():
    """Spheres released at once fall together: they do not close in on each other (the pair lists stay valid), but
    every one of them approaches the floor, so the lists are rebuilt for the walls and all land at z = r."""
    mats = paper_calibrated_materials()
    b = ModelBuilder(mats)
    floor = trimesh.creation.box(extents=(0.4, 0.4, 0.02))
    floor.apply_translation((0, 0, -0.01))
    b.add_wall(Wall.from_trimesh("floor", floor, "steel"))
    r = 0.01
    for x in (-0.1, -0.03, 0.04, 0.11):
        b.add_clump(shapes.sphere(r), "fjf", (x, 0.0, 0.06))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.22))
    sim.run(0.4)  # a 5 cm fall takes 0.1 s
    z = sim.body("position")[:, 2]
    assert np.all((z > 0.95 * r) & (z < r)), z
    assert sim.contacts.n_builds > 1


def wall_scene_without_gap_skip(sim):
    """``sim`` with its wall gaps forced to -inf at every build: every candidate triangle is tested at every step."""
    contacts = sim.contacts
    build = contacts._build_wall_candidates

    def build_and_forget(*args, **kwargs):
        build(*args, **kwargs)
        contacts.wall_gap.fill_(-1.0e30)

    contacts._build_wall_candidates = build_and_forget
    return sim


@pytest.mark.parametrize("moving", ["spheres", "wall"])
def test_skipping_far_wall_candidates_by_the_gap_at_the_build_changes_no_contact(moving):
    """The force kernel skips a sphere's wall candidates while its gap at the last build, less its own displacement
    and the walls' sweep since, exceeds its reach. That must be exact: spheres thrown at a wall between rebuilds
    (their displacement counts) and a plate rising into resting clumps (the sweep counts) move bit for bit as with
    every candidate tested."""
    def scene():
        b = ModelBuilder(paper_calibrated_materials())
        b.add_wall(Wall.from_trimesh("plate", two_triangle_floor(), "steel"))
        rng = np.random.default_rng(3)
        for k in range(12):
            c = (rng.uniform(-0.06, 0.06), rng.uniform(-0.06, 0.06), 0.012 + 0.03 * (k % 3))
            v = (0.0, 0.0, -2.5) if moving == "spheres" else (0.0, 0.0, 0.0)
            b.add_clump(shapes.jujube(0.028, 0.02), "fjf", c, velocity=v, orientation=rng.normal(size=4))
        model = b.finalize("cpu")
        gravity = (0.0, 0.0, 0.0) if moving == "spheres" else (0.0, 0.0, -9.81)
        sim = Simulation(model, time_step(model, 0.22), gravity=gravity)
        if moving == "wall":
            sim.set_wall_motion("plate", velocity=(0, 0, 0.4))
        return sim

    with_skip, without = scene(), wall_scene_without_gap_skip(scene())
    for sim in (with_skip, without):
        sim.run(0.12)
    assert with_skip.contacts.n_builds == without.contacts.n_builds > 3
    touched = np.abs(with_skip.body("velocity")[:, 2]).max()
    assert touched > 0.3  # the wall was hit (or carried them)
    for name in ("position", "velocity", "angular_velocity"):
        np.testing.assert_array_equal(with_skip.body(name), without.body(name), err_msg=name)
