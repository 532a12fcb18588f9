"""The tangential spring against its closed form, contact history through list growth, sorting and snapshots."""

import math

import numpy as np
import pytest
import trimesh

from fjfsim import shapes
from fjfsim.materials import ContactPair, effective_shear, effective_young, paper_calibrated_materials
from fjfsim.model import ModelBuilder, Wall
from fjfsim.simulation import Simulation, time_step
from fjfsim_scenes.impact import flat_triplet

G = 9.81


def flat_plate(half=0.1, n=1):
    """A square plate in z = 0 split into an n x n grid of squares, two triangles each."""
    g = np.linspace(-half, half, n + 1)
    xx, yy = np.meshgrid(g, g)
    verts = np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)])
    faces = []
    for i in range(n):
        for j in range(n):
            a, b, c, d = i * (n + 1) + j, i * (n + 1) + j + 1, (i + 1) * (n + 1) + j + 1, (i + 1) * (n + 1) + j
            faces += [[a, b, c], [a, c, d]]
    return trimesh.Trimesh(verts, faces, process=False)


def test_tangential_springs_of_a_clump_held_below_the_friction_angle_carry_its_weight_by_mindlin_stiffness():
    """A flat three-sphere clump resting on steel with gravity tilted 10 deg (below atan mu_s = 17.2 deg): the stored
    tangential displacements d_i of its three contacts balance the downhill weight through the no-slip Mindlin
    stiffness, sum_i 8 G* sqrt(R delta_i) d_i = m g sin theta, and each is near (m g sin theta / 3) / (8 G* a) with
    a = sqrt(R delta) of the equal-load Hertz overlap. Halving k_t in the law doubles every d_i."""
    mats = paper_calibrated_materials()
    radius, theta = 0.008, math.radians(10.0)
    shape = flat_triplet(radius)
    b = ModelBuilder(mats)
    b.add_wall(Wall.from_trimesh("plate", flat_plate(), "steel"))
    fjf, steel = mats.materials[mats.index("fjf")], mats.materials[mats.index("steel")]
    E, Gs = effective_young(fjf, steel), effective_shear(fjf, steel)
    mass = shape.mass(fjf.density)
    load = mass * G * math.cos(theta) / 3.0
    delta = (load / (4.0 / 3.0 * E * math.sqrt(radius))) ** (2.0 / 3.0)
    b.add_clump(shape, "fjf", (0.0, 0.0, radius - delta))
    model = b.finalize("cpu")
    gravity = G * np.array([math.sin(theta), 0.0, -math.cos(theta)])
    sim = Simulation(model, time_step(model, 0.11), gravity=gravity)
    sim.run(0.4)
    assert np.linalg.norm(sim.body("velocity")[0]) < 1e-4  # held, at rest
    x = sim.state.sphere_position.numpy()[:3].astype(float)
    slots = sim.contacts.wall_slot_wall.numpy()[:3, 0]
    spring = sim.contacts.wall_slot_history.numpy()[:3, 0, :3].astype(float)
    assert (slots == 0).all()
    overlaps = radius - x[:, 2]
    stiffness = 8.0 * Gs * np.sqrt(radius * overlaps)
    carried = (stiffness * spring[:, 0]).sum()  # the springs point uphill: displacement of the sphere downhill
    assert carried == pytest.approx(mass * G * math.sin(theta), rel=0.01)
    expected = mass * G * math.sin(theta) / 3.0 / (8.0 * Gs * math.sqrt(radius * delta))
    np.testing.assert_allclose(spring[:, 0], expected, rtol=0.15)
    assert np.abs(spring[:, 1:]).max() < 0.05 * expected


def rolling_onto_a_fine_mesh(capacity):
    """A sphere with EPSD rolling (a stateful rolling spring) rolling from a coarse plate onto a finely triangulated
    one, where it has many candidate triangles."""
    from fjfsim.extensions import material_with_extensions
    from fjfsim.materials import materials_from_config

    from fjfsim.diagnosis.synthetic import shipped_material

    mats = materials_from_config(material_with_extensions(shipped_material(),
                                                          {"epsd_rolling": {"compliance": 2.0, "damping_ratio": 0.3}}))
    coarse = flat_plate(0.05, 1)
    coarse.apply_translation((-0.05, 0.0, 0.0))
    fine = flat_plate(0.05, 40)
    fine.apply_translation((0.05, 0.0, 0.0))
    b = ModelBuilder(mats)
    b.add_wall(Wall.from_trimesh("coarse", coarse, "steel"))
    b.add_wall(Wall.from_trimesh("fine", fine, "steel"))
    r = 0.01
    b.add_clump(shapes.sphere(r), "fjf", (-0.02, 0.0, r - 5e-6), velocity=(0.15, 0.0, 0.0), angular_velocity=(0.0, 15.0, 0.0))
    model = b.finalize("cpu")
    return Simulation(model, time_step(model, 0.11), wall_candidate_capacity=capacity)


def test_wall_candidate_lists_growing_mid_contact_keep_the_contact_history():
    """The candidate list overflows while the sphere is in contact (its tangential spring and EPSD rolling spring
    loaded); growing it must not lose either: the run matches one that never had to grow, bit for bit."""
    small, large = rolling_onto_a_fine_mesh(2), rolling_onto_a_fine_mesh(64)
    for sim in (small, large):
        sim.run(0.3)
    assert small.contacts.wall_candidate_capacity > 2
    assert small.body("position")[0, 0] > 0.005  # it reached the fine mesh
    np.testing.assert_array_equal(small.body("position"), large.body("position"))
    np.testing.assert_array_equal(small.body("angular_velocity"), large.body("angular_velocity"))


def clump_pile(seed=5, n=30):
    rng = np.random.default_rng(seed)
    b = ModelBuilder(paper_calibrated_materials())
    b.add_wall(Wall.from_trimesh("floor", flat_plate(0.15, 2), "steel"))
    for k in range(n):
        c = np.array([0.034 * (k % 3 - 1), 0.034 * (k // 3 % 3 - 1), 0.02 + 0.034 * (k // 9)]) + rng.uniform(-2e-3, 2e-3, 3)
        q = rng.normal(size=4)
        b.add_clump(shapes.jujube(0.03, 0.022), "fjf", c, orientation=q / np.linalg.norm(q), velocity=rng.normal(0, 0.3, 3))
    model = b.finalize("cpu")
    return Simulation(model, time_step(model, 0.22), check_interval=50)


@pytest.mark.quick
def test_restoring_a_snapshot_replays_the_run_exactly():
    """A snapshot holds the state, the contact lists with their histories and the slot order (slots are re-sorted at
    every list build): restoring it and stepping again gives the same result bit for bit."""
    sim = clump_pile()
    sim.step(400)
    snap = sim.snapshot()
    sim.step(300)
    first = sim.body("position").copy(), sim.body("angular_velocity").copy()
    assert sim.contacts.n_builds > 2
    sim.restore(snap)
    sim.step(300)
    np.testing.assert_array_equal(sim.body("position"), first[0])
    np.testing.assert_array_equal(sim.body("angular_velocity"), first[1])


def test_sorting_the_slots_does_not_change_the_physics():
    """The spatial sort permutes bodies, spheres and histories; with it off the run agrees to rounding (the force
    summation order changes, nothing else)."""
    a = clump_pile()
    b_ = clump_pile()
    b_.contacts.sort = False
    a.step(250)
    b_.step(250)
    assert a.contacts.n_builds > 2  # several sorts happened
    np.testing.assert_allclose(a.body("position"), b_.body("position"), atol=2e-5)


def test_the_sort_carries_every_per_body_and_per_sphere_field_of_the_state():
    """A state field the sort leaves behind belongs to another body after it (the dashpot limit's rates were zeroed
    instead until fjfsim 0.3.3): every ``body_*`` and ``sphere_*`` field of the state is one the sort gathers."""
    from fjfsim import kernels_neighbors as N
    from fjfsim.model import State

    per_body = {k for k in State.FIELDS if k.startswith("body_")}
    per_sphere = {k for k in State.FIELDS if k.startswith("sphere_")}
    assert per_body and per_sphere
    assert per_body <= set(N.BODY_SLOT_FIELDS), per_body - set(N.BODY_SLOT_FIELDS)
    assert per_sphere <= set(N.SPHERE_SLOT_FIELDS), per_sphere - set(N.SPHERE_SLOT_FIELDS)


def test_deterministic_force_summation_compiles_and_leaves_cpu_results_unchanged():
    """solver.deterministic (Warp's deterministic atomics, for GPUs) is the same physics: on the CPU, where threads
    run in order, the results are bit-identical."""
    from fjfsim.solver import Solver

    a = clump_pile()
    b_ = clump_pile()
    b_.solver = Solver(b_.model, deterministic=True)
    a.step(200)
    b_.step(200)
    np.testing.assert_array_equal(a.body("position"), b_.body("position"))


def test_a_pair_whose_order_the_sort_flips_keeps_its_history_with_the_sign_of_its_new_first_sphere():
    """History is kept per pair in its owner's row (equal shares of the skin: the lower slot's); after a sort that swaps two spheres' slots, the old entry (0 -> 1) becomes the
    new (0 -> 1) seen from the other sphere: its tangential spring (displacement of i relative to j), its last
    tangential force (on i) and its slot states change sign, the impact speed and the rest carry over unchanged."""
    import warp as wp

    from fjfsim.kernels_neighbors import contact_records, find_pairs, new_record, pair_list_kernel
    from fjfsim.model import ModelArrays, StateArrays
    from fjfsim.contact import HISTORY_TANGENTIAL_FORCE, ContactLaw
    from fjfsim.extensions import contact_law, extension_settings

    law = contact_law(extension_settings({"epsd_rolling": {}}))  # a rolling state too
    assert law.rolling.state_size == 3
    hist_t, H = law.history_type, law.history_size
    old = np.arange(1.0, H + 1.0)  # distinct values: tangential 1, 2, 3, impact speed 4, ..., rolling state last 3
    PairList = contact_records(hist_t)[0]
    previous = new_record(PairList, 2, 1, "cpu", {  # slot 0's entry of slot 1, a contact under way (-1 - j)
        "index": wp.array([-1 - 1], dtype=int), "history": wp.array(old[None, :], dtype=hist_t),
        "start": wp.array([0, 1], dtype=int), "count": wp.array([1, 0], dtype=int)})
    positions = wp.array([[0.0, 0, 0], [0.015, 0, 0]], dtype=wp.vec3)
    grid = wp.HashGrid(8, 8, 8)
    grid.build(positions, 0.05)
    built = new_record(PairList, 2, 4, "cpu")
    model, state = ModelArrays(), StateArrays()  # two bodies of one sphere each: active, one sphere
    model.body_active = model.body_sphere_count = wp.array([1, 1], dtype=int)
    model.body_sphere_start = wp.array([0, 1], dtype=int)
    model.body_reach = model.sphere_radius = wp.array([0.01, 0.01], dtype=float)
    state.body_position = state.sphere_position = positions
    rows = wp.zeros((2, 4), dtype=int)
    wp.launch(find_pairs, dim=2, inputs=[
        grid.id, 0.01, model, state, wp.full(2, 0.001, dtype=float), rows, built.count,  # equal shares of a 2 mm skin
        wp.zeros(2, dtype=wp.vec3), wp.zeros(1, dtype=int)])
    wp.utils.array_scan(built.count, built.start, inclusive=False)
    wp.launch(pair_list_kernel(law), dim=2, inputs=[
        model, rows, wp.array([1, 0], dtype=int),  # new sphere 0 was slot 1, new 1 was slot 0
        previous, built])
    assert built.count.numpy().tolist() == [1, 0] and built.index.numpy()[0] == -1 - 1  # still under way
    new = built.history.numpy()[0]
    flipped = old.copy()
    flipped[:3] *= -1.0
    flipped[HISTORY_TANGENTIAL_FORCE:HISTORY_TANGENTIAL_FORCE + 3] *= -1.0  # the last step's tangential force on it
    flipped[law.state_offsets()["rolling"]:] *= -1.0
    np.testing.assert_array_equal(new, flipped)
    assert ContactLaw().history_size < H
