"""Contact detection: the Verlet list against brute force, and one contact per touched wall surface."""

import numpy as np
import pytest
import trimesh

from fjfsim import shapes
from fjfsim.materials import effective_young, paper_calibrated_materials
from fjfsim.model import ModelBuilder, Wall
from fjfsim.simulation import Simulation, time_step


def random_pile(seed=1, n=150, neighbor_capacity=16):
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
        b.add_clump(shape, "fjf", c, orientation=q / np.linalg.norm(q), velocity=rng.normal(0, 0.2, 3))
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


def test_the_body_by_body_search_lists_every_sphere_pair_within_the_skin_each_row_sorted():
    """The half list is found body by body (bounding spheres within the skin, then their sphere pairs); at a build
    it must hold exactly the pairs a brute-force search over all sphere pairs gives: j > i, other bodies, closer
    than r_i + r_j + skin (clumps of five spheres and single spheres of other sizes, i.e. different reaches)."""
    sim = random_pile()
    sim.step(1500)
    for _ in range(3):
        sim.step(53)
        c, m, state = sim.contacts, sim.model, sim.state
        c.rebuild(m, state)  # the list of these positions
        x, r, body = sphere_slots(sim)
        d = np.linalg.norm(x[:, None] - x[None], axis=-1)
        i, j = np.nonzero(np.triu(d < r[:, None] + r[None] + c.skin, 1) & (body[:, None] != body[None]))
        idx, cnt = c.neighbors()
        listed = [(a, int(b)) for a in range(len(r)) for b in idx[a, : cnt[a]]]
        assert set(listed) == set(zip(i.tolist(), j.tolist())) and len(listed) == len(i)
        assert all(np.all(np.diff(idx[a, : cnt[a]]) > 0) for a in range(len(r)))  # rows sorted (binary search)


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
