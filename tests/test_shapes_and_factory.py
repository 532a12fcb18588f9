"""Clump templates (jujube, mesh, sphere union) and the particle factory."""

import math

import numpy as np
import pytest
import trimesh

from fjfsim import shapes
from fjfsim.factory import BoxRegion, JujubeSizes, ParticleFactory
from fjfsim.materials import paper_calibrated_materials
from fjfsim.model import ModelBuilder, Wall
from fjfsim.simulation import Simulation, time_step


@pytest.mark.quick
def test_jujube_spheres_fill_the_spheroid_tip_to_tip():
    L, W = 0.030, 0.022
    s = shapes.jujube(L, W, n_spheres=5)
    a, b = L / 2, W / 2
    x = s.offsets[:, 0]
    assert s.n_spheres == 5 and np.allclose(s.offsets[:, 1:], 0)
    assert (x + s.radii).max() == pytest.approx(a) and (x - s.radii).min() == pytest.approx(-a)  # reaches the tips
    assert s.radii.max() == pytest.approx(b)  # the middle sphere touches the equator
    assert s.radii[0] == pytest.approx(b * b / a)  # end spheres: the tip's radius of curvature
    # every sphere lies inside the spheroid: sample its surface
    for c, r in zip(x, s.radii):
        t = np.linspace(0, np.pi, 400)
        assert np.all(np.hypot(a * np.cos(t) - c, b * np.sin(t)) >= r - 1e-12)
    v = 4 / 3 * math.pi * a * b * b
    assert s.volume == pytest.approx(v)
    np.testing.assert_allclose(s.inertia_per_density, [0.4 * v * b * b, 0.2 * v * (a * a + b * b), 0.2 * v * (a * a + b * b)])


def ellipsoid_mesh(a, b, c):
    m = trimesh.creation.icosphere(subdivisions=5)
    m.apply_scale((a, b, c))
    return m


def test_mesh_template_mass_properties_match_trimesh():
    """Our tetrahedral integration of volume and inertia against trimesh's mass properties (within 1 %)."""
    mesh = ellipsoid_mesh(0.016, 0.011, 0.010)
    R = trimesh.transformations.random_rotation_matrix(np.random.default_rng(0).random(3))
    mesh.apply_transform(R)
    mesh.apply_translation((0.3, -0.2, 0.1))
    s = shapes.from_mesh(mesh, n_spheres=5)
    assert s.volume == pytest.approx(mesh.volume, rel=0.01)
    np.testing.assert_allclose(np.sort(s.inertia_per_density), np.sort(mesh.principal_inertia_components), rtol=0.01)
    # and against the analytic ellipsoid the mesh approximates
    a, b, c = 0.016, 0.011, 0.010
    v = 4 / 3 * math.pi * a * b * c
    assert s.volume == pytest.approx(v, rel=0.01)
    np.testing.assert_allclose(s.inertia_per_density, v / 5 * np.array([b * b + c * c, a * a + c * c, a * a + b * b]), rtol=0.01)


def test_mesh_template_places_spheres_along_the_long_axis_inside_the_mesh():
    mesh = ellipsoid_mesh(0.016, 0.011, 0.011)
    s = shapes.from_mesh(mesh, n_spheres=5)
    assert np.allclose(s.offsets[:, 1:], 0, atol=1e-4)
    assert (s.offsets[:, 0] + s.radii).max() == pytest.approx(0.016, rel=0.03)
    assert np.all(s.radii > 0) and s.radii.max() == pytest.approx(0.011, rel=0.02)


def test_mesh_template_reads_an_stl_file(tmp_path):
    path = tmp_path / "fruit.stl"
    ellipsoid_mesh(0.015, 0.011, 0.011).export(path)
    assert shapes.from_mesh(path, n_spheres=3).n_spheres == 3


def test_overlapping_sphere_union_mass_properties_by_integration():
    s = shapes.from_spheres([[0, 0, 0], [0.01, 0, 0]], [0.01, 0.01])
    # two unit spheres at distance d = r: union volume = 2 V - lens, lens = pi (4r + d)(2r - d)^2 / 12
    r, d = 0.01, 0.01
    union = 2 * 4 / 3 * math.pi * r**3 - math.pi * (4 * r + d) * (2 * r - d) ** 2 / 12
    assert s.volume == pytest.approx(union, rel=0.01)
    assert np.allclose(s.offsets.mean(0), 0, atol=1e-4)


@pytest.mark.quick
def test_size_distribution_mean_sd_truncation_and_seed():
    sizes = JujubeSizes(0.030, 0.002, 0.022, 0.0015, truncate_sd=2.0)
    L, W = sizes.sample(np.random.default_rng(5), 20000)
    assert L.mean() == pytest.approx(0.030, abs=1e-4) and W.mean() == pytest.approx(0.022, abs=1e-4)
    assert L.std() == pytest.approx(0.002 * 0.88, rel=0.05)  # SD of a normal truncated at +-2 SD
    assert L.min() >= 0.026 - 1e-12 and L.max() <= 0.034 + 1e-12 and np.all(L >= W)
    L2, _ = sizes.sample(np.random.default_rng(5), 20000)
    assert np.array_equal(L, L2)
    r_min, r_max = sizes.extreme_radii()
    assert r_min == pytest.approx((0.019 / 2) ** 2 / (0.034 / 2)) and r_max == pytest.approx(0.025 / 2)


def make_factory_sim(seed, rate=1000.0, total=60):
    mats = paper_calibrated_materials()
    sizes = JujubeSizes(0.030, 0.002, 0.022, 0.0015)
    b = ModelBuilder(mats)
    floor = trimesh.creation.box(extents=(0.4, 0.4, 0.02))
    floor.apply_translation((0, 0, -0.01))
    b.add_wall(Wall.from_trimesh("floor", floor, "steel"))
    factory = ParticleFactory(sizes, BoxRegion((-0.08, -0.08, 0.05), (0.08, 0.08, 0.15)), rate, total, "fjf",
                              np.random.default_rng(seed))
    nb, ns = factory.capacity()
    model = b.finalize("cpu", body_capacity=nb, sphere_capacity=ns)
    sim = Simulation(model, time_step(model, 0.22, materials=["fjf"], min_radius=sizes.extreme_radii()[0]))
    return sim, factory


@pytest.mark.quick
def test_factory_inserts_at_rate_without_overlap_and_reproducibly():
    sim, factory = make_factory_sim(seed=11)
    counts = []
    while sim.time < 0.03:
        factory.update(sim)
        counts.append((sim.time, sim.model.n_bodies))
        sim.step(10)
    # rate 1000/s: about 30 by t = 0.03 s (one due at t = 0)
    assert abs(sim.model.n_bodies - 31) <= 2
    # no two inserted clumps overlap at insertion: the first steps see no contact force spike
    x, r, body = sim.active_spheres()
    x = x.astype(float)
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    other = body[:, None] != body[None]
    assert np.all(d[other] >= (r[:, None] + r[None])[other] - 1e-3)  # at most tiny contact from falling
    sim2, factory2 = make_factory_sim(seed=11)
    while sim2.time < 0.03:
        factory2.update(sim2)
        sim2.step(10)
    np.testing.assert_array_equal(sim.body("position"), sim2.body("position"))


def test_removed_particles_leave_the_simulation():
    sim, factory = make_factory_sim(seed=2, total=5)
    factory.update(sim)
    sim.step(5)
    n = sim.model.n_bodies
    sim.remove_bodies([0])
    sim.step(5)
    assert sim.model.active_mask().sum() == n - 1
    assert sim.kinetic_energy() >= 0


def test_particles_leaving_the_domain_are_removed():
    mats = paper_calibrated_materials()
    b = ModelBuilder(mats)
    b.add_clump(shapes.sphere(0.01), "fjf", (0, 0, 0.05))
    b.add_clump(shapes.sphere(0.01), "fjf", (0.2, 0, 0.05), velocity=(2.0, 0, 0))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.11), check_interval=50, domain=((-0.5, -0.5, -1.0), (0.5, 0.5, 1.0)))
    sim.run(0.3)
    assert sim.removed == 1 and sim.model.active_mask().tolist() == [True, False]


def test_factory_fruit_from_a_scanned_mesh_scaled_to_the_sampled_length(tmp_path):
    path = tmp_path / "scan.stl"
    ellipsoid_mesh(0.016, 0.011, 0.010).export(path)
    sizes = JujubeSizes(0.030, 0.002, 0.022, 0.0015, n_spheres=4, mesh_file=str(path))
    template = shapes.from_mesh(path, n_spheres=4)
    L, W = sizes.sample(np.random.default_rng(0), 3)
    for length in L:
        s = sizes.shape(length, 0.0)
        assert s.n_spheres == 4
        assert shapes.length_along_x(s) == pytest.approx(length)
        factor = length / shapes.length_along_x(template)
        assert s.volume == pytest.approx(template.volume * factor**3)
        np.testing.assert_allclose(s.inertia_per_density, template.inertia_per_density * factor**5)


def test_a_placed_fruit_rests_where_its_lowest_sphere_first_touches_the_highest_sphere_below():
    """PlacedFill's lay height: over a sphere of radius a_j at height z_j and horizontal distance d < a + a_j, a
    sphere of radius a comes to z_j + sqrt((a + a_j)^2 - d^2) (touching), plus the clearance; over nothing, the
    floor plus its radius; the settled flag is that of the sphere it rests on."""
    from types import SimpleNamespace

    from scipy.spatial import cKDTree

    from fjfsim.factory import PlacedFill

    sizes = JujubeSizes(0.030, 0.002, 0.022, 0.0015)
    fill = PlacedFill(sizes, (0.0, 0.0), 0.1, 0.0, 100.0, 10, "fjf", np.random.default_rng(0), clearance=0.001)
    ball = SimpleNamespace(offsets=np.zeros((1, 3)), radii=np.array([0.01]))
    below = np.array([[0.0, 0.0, 0.02], [0.012, 0.0, 0.05], [0.5, 0.0, 0.3]])  # the middle one is the highest touched
    radii = np.array([0.01, 0.008, 0.01])
    settled = np.array([True, False, True])
    q = np.array([0.0, 0.0, 0.0, 1.0])
    z, _, still = fill._lay(ball, q, np.array([0.004, 0.0]), cKDTree(below[:, :2]), below, radii, settled, [], [], 0.01)
    assert z == pytest.approx(0.05 + math.sqrt(0.018**2 - 0.008**2) + 0.001, rel=1e-12)
    assert still is False
    z, _, still = fill._lay(ball, q, np.array([-0.004, 0.0]), cKDTree(below[:, :2]), below, radii, settled[[0, 0, 0]],
                            [], [], 0.01)  # d = 0.016 from the middle sphere: out of its reach (0.018) only just not
    assert z == pytest.approx(max(0.02 + math.sqrt(0.02**2 - 0.004**2), 0.05 + math.sqrt(0.018**2 - 0.016**2)) + 0.001)
    assert still is True
    # a sphere laid in this call counts, and is never settled
    z, _, still = fill._lay(ball, q, np.array([0.3, 0.0]), cKDTree(below[:, :2]), below, radii, settled,
                            [np.array([0.3, 0.0, 0.1])], [0.01], 0.01)
    assert z == pytest.approx(0.1 + 0.02 + 0.001) and still is False
    z, _, still = fill._lay(ball, q, np.array([-0.3, 0.0]), None, np.zeros((0, 3)), np.zeros(0), np.zeros(0, bool),
                            [], [], 0.01)
    assert z == pytest.approx(0.01 + 0.001) and still is True
