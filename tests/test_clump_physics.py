"""What makes a clump differ from a sphere, against closed forms: its inertia (parallel-axis theorem) and its
torque-free tumbling, the mass it shows at an end sphere (rotational effective mass), the lever arm of its
rolling resistance, the share of the effective mass its parallel contacts carry, and the time step.

Every test runs one or two bodies through the public engine (shapes, ModelBuilder, Simulation), so it guards the
physics whatever the kernels look like. Gravity is off where it would only blur a closed form.
"""

import math

import numpy as np
import pytest
import trimesh
from scipy import integrate, optimize

from fjfsim import shapes
from fjfsim.contact import damping_ratio
from fjfsim.materials import effective_young, materials_from_config
from fjfsim.model import ModelBuilder, Wall
from fjfsim.rotations import about_axis, multiply, random_quaternions, rotate, rotate_inverse
from fjfsim.simulation import Simulation, time_step

FJF = {"density": 807.87, "poisson": 0.248, "shear_modulus": 4.65e5}  # the paper's fruit (SI)
STEEL = {"density": 7850.0, "poisson": 0.3, "shear_modulus": 7.94e10}


def materials(restitution=0.5, static_friction=0.0, rolling_friction=0.0, fjf=FJF):
    pair = {"restitution": restitution, "static_friction": static_friction, "rolling_friction": rolling_friction}
    return materials_from_config({"fjf": dict(fjf), "steel": dict(STEEL), "fjf_fjf": dict(pair), "fjf_steel": dict(pair)})


def sphere_inertia_tensor(offsets, radii):
    """Inertia per unit density [m^5] of separate spheres about their common centre of mass: each sphere's
    2/5 m r^2 plus the parallel-axis term m (|p|^2 1 - p p^T), p its centre from the centre of mass."""
    offsets, radii = np.asarray(offsets, float), np.asarray(radii, float)
    volumes = 4.0 / 3.0 * math.pi * radii**3
    com = volumes @ offsets / volumes.sum()
    tensor = np.zeros((3, 3))
    for v, r, p in zip(volumes, radii, offsets - com):
        tensor += 0.4 * v * r * r * np.eye(3) + v * (p @ p * np.eye(3) - np.outer(p, p))
    return tensor


def floor(size: float = 1.0, rotation=None) -> Wall:
    """A steel plate whose top face is the plane z = 0, or that plate turned by the 3x3 matrix ``rotation``."""
    mesh = trimesh.creation.box(extents=(size, size, 0.01))
    mesh.apply_translation((0.0, 0.0, -0.005))
    if rotation is not None:
        turn = np.eye(4)
        turn[:3, :3] = rotation
        mesh.apply_transform(turn)
    return Wall.from_trimesh("floor", mesh, "steel")


def dumbbell(radius: float, half_distance: float) -> shapes.ClumpShape:
    """Two separate spheres of ``radius`` at +-``half_distance`` along its body x axis (the least moment)."""
    return shapes.from_spheres([[-half_distance, 0, 0], [half_distance, 0, 0]], [radius, radius], name="dumbbell")


# -- the time step ---------------------------------------------------------------------------------------------


def rayleigh_wave_speed_ratio(poisson: float) -> float:
    """c_R / c_s, the root in (0, 1) of Rayleigh's equation (2 - x^2)^2 = 4 sqrt(1 - x^2) sqrt(1 - k^2 x^2),
    k^2 = c_s^2 / c_p^2 = (1 - 2 nu) / (2 (1 - nu))."""
    k2 = (1.0 - 2.0 * poisson) / (2.0 * (1.0 - poisson))
    return optimize.brentq(lambda x: (2 - x * x) ** 2 - 4 * math.sqrt(1 - x * x) * math.sqrt(1 - k2 * x * x), 0.5, 0.999)


@pytest.mark.quick
def test_the_time_step_is_the_rayleigh_time_of_the_smallest_sphere():
    """dt = f T_R, T_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766) (Li, Xu & Thornton 2005) with R the smallest
    sphere element; that fit's denominator is the Rayleigh wave's speed over the shear wave's within 0.35 % for
    every Poisson's ratio, so T_R is the time a Rayleigh wave takes over half the sphere's circumference."""
    r_small = 0.004
    for poisson in (0.0, 0.248, 0.45):
        fjf = {**FJF, "poisson": poisson}
        b = ModelBuilder(materials(fjf=fjf))
        b.add_clump(shapes.from_spheres([[0, 0, 0], [0.03, 0, 0]], [0.01, r_small]), "fjf", (0, 0, 0))
        dt = time_step(b.finalize("cpu"), 0.2)
        shear_wave_speed = math.sqrt(fjf["shear_modulus"] / fjf["density"])
        fit = math.pi * r_small / shear_wave_speed / (0.1631 * poisson + 0.8766)
        assert dt == pytest.approx(0.2 * fit, rel=1e-9)
        exact = math.pi * r_small / (rayleigh_wave_speed_ratio(poisson) * shear_wave_speed)
        assert dt == pytest.approx(0.2 * exact, rel=3.5e-3)


# -- inertia and free rotation ---------------------------------------------------------------------------------


@pytest.mark.quick
def test_a_clump_of_separate_spheres_has_the_inertia_of_the_parallel_axis_theorem():
    offsets, radii = [[0, 0, 0], [0.02, 0, 0], [0, 0.015, 0.005]], [0.008, 0.006, 0.005]
    shape = shapes.from_spheres(offsets, radii)
    assert shape.volume == pytest.approx(4.0 / 3.0 * math.pi * np.sum(np.array(radii) ** 3), rel=1e-12)
    assert shape.inertia_per_density == pytest.approx(np.linalg.eigvalsh(sphere_inertia_tensor(offsets, radii)), rel=1e-9)
    # the body frame is the principal frame: the offsets keep every distance and centre on the centre of mass
    volumes = np.array(radii) ** 3
    assert np.linalg.norm(volumes @ shape.offsets) < 1e-12
    assert np.linalg.norm(shape.offsets[1] - shape.offsets[0]) == pytest.approx(0.02, rel=1e-12)


def euler_free_rotation(moments, omega0, duration):
    """Body-frame angular velocity after ``duration`` [s] of torque-free rotation (Euler's equations
    I1 w1' = (I2 - I3) w2 w3 and cyclic), integrated to 1e-11."""
    i1, i2, i3 = moments

    def rhs(_, w):
        return [(i2 - i3) * w[1] * w[2] / i1, (i3 - i1) * w[2] * w[0] / i2, (i1 - i2) * w[0] * w[1] / i3]

    return integrate.solve_ivp(rhs, (0.0, duration), omega0, rtol=1e-11, atol=1e-11).y[:, -1]


def test_an_asymmetric_clump_tumbles_at_the_rate_of_its_true_inertia():
    """Torque-free, an asymmetric body's spin moves in its own frame as Euler's equations with its principal
    moments say, keeping L and E: the engine's body-frame spin after 0.25 s (half a precession) matches them
    integrated with the moments summed by hand (separate spheres: parallel-axis theorem)."""
    offsets, radii = [[0, 0, 0], [0.02, 0, 0], [0, 0.015, 0.005]], [0.008, 0.006, 0.005]
    moments = np.linalg.eigvalsh(sphere_inertia_tensor(offsets, radii))
    assert np.min(np.diff(moments)) > 0.2 * moments[0]  # three distinct moments: an asymmetric top
    b = ModelBuilder(materials())
    omega0 = np.array([30.0, 10.0, 10.0])  # about the least axis, off it: the spin precesses (period ~0.42 s)
    b.add_clump(shapes.from_spheres(offsets, radii), "fjf", (0, 0, 0), angular_velocity=omega0)
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.2), gravity=(0, 0, 0))
    L0, E0 = sim.angular_momentum(), sim.kinetic_energy()
    steps = int(round(0.25 / sim.dt))
    sim.step(steps)
    q, w = sim.body("orientation")[0].astype(float), sim.body("angular_velocity")[0].astype(float)
    spin = rotate_inverse(q, w)  # the body starts unrotated: its frame is the principal frame of ``moments``
    expected = euler_free_rotation(moments, omega0, steps * sim.dt)
    assert np.linalg.norm(expected - omega0) > 10.0  # it tumbled: the spin moved far in the body frame
    assert np.linalg.norm(spin - expected) < 0.02 * np.linalg.norm(omega0)
    assert np.linalg.norm(sim.angular_momentum() - L0) < 1e-4 * np.linalg.norm(L0)
    assert sim.kinetic_energy() == pytest.approx(E0, rel=1e-3)


# -- contacts of a clump ---------------------------------------------------------------------------------------


@pytest.mark.quick
def test_an_end_sphere_impact_spins_the_clump_as_its_rotational_effective_mass_says():
    """A tilted dumbbell hits a frictionless floor with its lower sphere only. The contact point (lever r from the
    centre of mass, normal n) shows the mass 1/m* = 1/m + (r x n) . I^-1 (r x n); the contact keeps its
    restitution e on the contact point's normal speed, so the impulse is J = (1 + e) m* u and the rebound spin
    omega = I^-1 (r x n) J: |omega| = (1 + e) m* u d cos(theta) / I_perp."""
    r, d, theta, u, e = 0.01, 0.015, math.radians(30.0), 0.5, 0.5
    shape = dumbbell(r, d)
    stiff = {**FJF, "shear_modulus": 4.65e7}  # a short contact: the dumbbell turns < 0.2 deg during it
    b = ModelBuilder(materials(restitution=e, fjf=stiff))
    b.add_wall(floor())
    q = about_axis((0.0, 1.0, 0.0), theta)  # body x -> (cos, 0, -sin): the +x sphere is the lower one
    gap = 1e-4
    b.add_clump(shape, "fjf", (0.0, 0.0, d * math.sin(theta) + r + gap), orientation=q, velocity=(0.0, 0.0, -u))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.05), gravity=(0, 0, 0))  # ~30 steps per contact
    m = shape.mass(stiff["density"])
    i_perp = 2 * m / 2 * (0.4 * r * r + d * d)  # two spheres of m/2: own moment plus parallel-axis term
    assert shape.inertia(stiff["density"])[1:] == pytest.approx([i_perp, i_perp], rel=1e-9)
    mass_eff = 1.0 / (1.0 / m + (d * math.cos(theta)) ** 2 / i_perp)
    assert mass_eff < 0.65 * m  # the rotational term matters here
    sim.step(int(round((gap / u + 5e-3) / sim.dt)))  # touch, rebound, 4 ms more (< 1/10 of a turn)
    v, w = sim.body("velocity")[0].astype(float), sim.body("angular_velocity")[0].astype(float)
    impulse = (1 + e) * mass_eff * u
    assert w[1] == pytest.approx(-impulse * d * math.cos(theta) / i_perp, rel=0.02)
    assert v[2] == pytest.approx(-u + impulse / m, abs=0.02 * u)
    assert abs(w[0]) + abs(w[2]) < 1e-3 * abs(w[1]) and abs(v[0]) + abs(v[1]) < 1e-4  # frictionless: no slip


def generic_frame(seed: int):
    """A rotation of the whole set-up, drawn so that no contact normal lies along an axis (its float32 unit normals
    then have |n|^2 rounding to either side of 1): its quaternion (x, y, z, w) and matrix."""
    q = random_quaternions(np.random.default_rng(seed), 1)[0]
    return q, np.column_stack([rotate(q, axis) for axis in np.eye(3)])


@pytest.mark.parametrize("target", ["floor", "ball"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_lone_end_sphere_impact_has_the_rotational_effective_mass_in_every_orientation(target, seed):
    """The end-sphere impact above, turned as a whole into a generic frame, on the floor or on a free ball (mass M,
    at rest: 1/m* = 1/m + (d cos(theta))^2 / I_perp + 1/M). A lone contact is not a parallel group whatever the
    rounding of its normal: the rebound spin is (1 + e) m* u d cos(theta) / I_perp within 0.5 % in each frame
    (the unturned set-up gives 0.02 %; a lone contact taken for a group of one, share 1 - 1e-7, with the
    translational mass on some steps, reads 1-2 % low)."""
    r, d, theta, u, e = 0.01, 0.015, math.radians(30.0), 0.5, 0.5
    q_frame, rot = generic_frame(seed)
    shape = dumbbell(r, d)
    stiff = {**FJF, "shear_modulus": 4.65e7}
    b = ModelBuilder(materials(restitution=e, fjf=stiff))
    gap = 1e-4
    lower = np.array([d * math.cos(theta), 0.0, -d * math.sin(theta)])  # the lower sphere's centre from the COM
    inverse_mass_target = 0.0
    if target == "floor":
        b.add_wall(floor(rotation=rot))
        com = np.array([0.0, 0.0, d * math.sin(theta) + r + gap])
    else:
        big = 0.05
        ball = shapes.sphere(big)
        b.add_clump(ball, "fjf", (0.0, 0.0, 0.0))
        inverse_mass_target = 1.0 / ball.mass(stiff["density"])
        com = np.array([0.0, 0.0, big + r + gap]) - lower
    q = multiply(q_frame, about_axis((0.0, 1.0, 0.0), theta))
    clump = b.add_clump(shape, "fjf", tuple(rot @ com), orientation=tuple(q), velocity=tuple(rot @ [0.0, 0.0, -u]))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.05), gravity=(0, 0, 0))
    m = shape.mass(stiff["density"])
    i_perp = m * (0.4 * r * r + d * d)
    mass_eff = 1.0 / (1.0 / m + (d * math.cos(theta)) ** 2 / i_perp + inverse_mass_target)
    sim.step(int(round((gap / u + 5e-3) / sim.dt)))
    spin = rot.T @ sim.body("angular_velocity")[clump].astype(float)
    assert spin[1] == pytest.approx(-(1 + e) * mass_eff * u * d * math.cos(theta) / i_perp, rel=5e-3)


def rebound_ratio(sim: Simulation, speed: float, steps: int) -> float:
    """Vertical speed after the landing over the speed before (body 0)."""
    sim.step(steps)
    return float(sim.body("velocity")[0][2]) / speed


def test_a_dumbbell_landing_in_a_vee_shares_its_mass_by_the_squared_cosine_of_its_contact_normals():
    """A dumbbell lands in a frictionless V-groove (faces at alpha = 30 deg, normals 2 alpha apart): four contacts
    with one wall, two normals. Each carries the share m_i = m k / K_i of the mass, K_i = sum_j k_j (n_i . n_j)^2
    = 2 k (1 + c^2), c = cos(2 alpha); along the vertical the four act as one contact of mass m / (2 (1 + c)), so
    its damping ratio is that of one contact times sqrt(m_i / (m / (2 (1 + c)))) = sqrt((1 + c) / (1 + c^2)).
    The rebound is then that of a flat landing (two parallel contacts: share 1/2, exact) whose restitution has
    that damping ratio."""
    r, d, alpha, u, e = 0.01, 0.015, math.radians(30.0), 0.5, 0.5
    c = math.cos(2 * alpha)
    zeta_vee = damping_ratio(e) * math.sqrt((1 + c) / (1 + c * c))
    e_vee = optimize.brentq(lambda x: damping_ratio(x) - zeta_vee, 0.01, 0.99)
    assert e_vee < 0.95 * e  # the share matters
    along_y = about_axis((0.0, 0.0, 1.0), math.pi / 2)  # the dumbbell lies along the groove

    def land(restitution: float, wall: Wall, height: float) -> float:
        b = ModelBuilder(materials(restitution=restitution))
        b.add_wall(wall)
        b.add_clump(dumbbell(r, d), "fjf", (0.0, 0.0, height), orientation=along_y, velocity=(0.0, 0.0, -u))
        model = b.finalize("cpu")
        sim = Simulation(model, time_step(model, 0.02), gravity=(0, 0, 0))  # ~25 steps per contact
        return rebound_ratio(sim, u, int(round((1e-4 / u + 0.02) / sim.dt)))

    half = 0.1  # the V: two faces along y meeting in the line x = z = 0
    s, k = math.sin(alpha), math.cos(alpha)
    vertices = np.array([[-half * k, -half, half * s], [-half * k, half, half * s], [0, -half, 0], [0, half, 0],
                         [half * k, -half, half * s], [half * k, half, half * s]])
    vee = Wall("vee", vertices, np.array([[0, 2, 1], [1, 2, 3], [2, 4, 3], [3, 4, 5]]), "steel")
    measured_vee = land(e, vee, r / k + 1e-4)  # touches both faces when its centre is r / cos(alpha) up
    measured_flat = land(e_vee, floor(), r + 1e-4)
    assert measured_flat == pytest.approx(e_vee, rel=0.01)
    assert measured_vee == pytest.approx(measured_flat, rel=0.01)


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("incline_deg", [10.0, 25.0])
def test_a_dumbbell_on_an_incline_in_any_frame_sticks_below_the_friction_angle_and_slides_at_its_coulomb_rate(
        seed, incline_deg):
    """A dumbbell lies on a plane with its axis down the slope (it cannot roll), the whole set-up turned into a
    generic frame and gravity tilted by theta in the plane's frame. With mu = 0.3 (friction angle 16.7 deg) its two
    parallel contacts hold it at 10 deg and let it slide at 25 deg with a = g (sin theta - mu cos theta): measured
    between 0.1 and 0.3 s, within 1e-3 of g."""
    r, d, g, mu = 0.01, 0.015, 9.81, 0.3
    theta = math.radians(incline_deg)
    q_frame, rot = generic_frame(seed)
    shape = dumbbell(r, d)
    mats = materials(restitution=0.5, static_friction=mu)
    b = ModelBuilder(mats)
    b.add_wall(floor(2.0, rotation=rot))
    m = shape.mass(FJF["density"])
    young = effective_young(mats.materials[mats.index("fjf")], mats.materials[mats.index("steel")])
    sink = (0.5 * m * g * math.cos(theta) / (4.0 / 3.0 * young * math.sqrt(r))) ** (2.0 / 3.0)  # Hertz, each sphere
    b.add_clump(shape, "fjf", tuple(rot @ [0.0, 0.0, r - sink]), orientation=tuple(q_frame))  # its axis: x, the slope
    model = b.finalize("cpu")
    gravity = rot @ [g * math.sin(theta), 0.0, -g * math.cos(theta)]
    sim = Simulation(model, time_step(model, 0.2), gravity=tuple(gravity))
    sim.run(0.1)
    v0, t0 = (rot.T @ sim.body("velocity")[0].astype(float))[0], sim.time
    sim.run(0.2)
    v1, t1 = (rot.T @ sim.body("velocity")[0].astype(float))[0], sim.time
    expected = max(0.0, g * (math.sin(theta) - mu * math.cos(theta)))
    assert (v1 - v0) / (t1 - t0) == pytest.approx(expected, abs=1e-3 * g)
    if expected == 0.0:
        assert abs(v1) < 1e-4  # stuck, not creeping


def test_a_dumbbell_rolling_on_its_side_slows_with_the_lever_arm_from_its_centre():
    """EDEM type A: each contact resists the spin with mu_r F_n |r|, r from the clump's centre of mass to the
    contact point (here sqrt(d^2 + R^2), not the sphere's R). Rolling without slip on both spheres,
    7/5 m v a = -mu_r m g sqrt(d^2 + R^2) v / R (I = 2/5 m R^2 about its axis), so
    a = -5/7 mu_r g sqrt(d^2 + R^2) / R."""
    r, d, mu_r, v0, g = 0.01, 0.015, 0.05, 0.5, 9.81
    shape = dumbbell(r, d)  # axis along x; it rolls along y
    mats = materials(restitution=0.5, static_friction=0.5, rolling_friction=mu_r)
    b = ModelBuilder(mats)
    b.add_wall(floor())
    m = shape.mass(FJF["density"])
    young = effective_young(mats.materials[mats.index("fjf")], mats.materials[mats.index("steel")])
    sink = (0.5 * m * g / (4.0 / 3.0 * young * math.sqrt(r))) ** (2.0 / 3.0)  # Hertz static overlap under m g / 2
    b.add_clump(shape, "fjf", (0.0, 0.0, r - sink), velocity=(0.0, v0, 0.0), angular_velocity=(-v0 / r, 0.0, 0.0))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.2))
    times, speeds = [], []
    while sim.time < 0.4:
        sim.step(10)
        times.append(sim.time)
        speeds.append(float(sim.body("velocity")[0][1]))
    t, v = np.array(times), np.array(speeds)
    late = t > 0.05
    slope = np.polyfit(t[late], v[late], 1)[0]
    assert slope == pytest.approx(-5.0 / 7.0 * mu_r * g * math.hypot(d, r) / r, rel=0.03)
    w = sim.body("angular_velocity")[0]
    assert float(w[0]) * r == pytest.approx(-v[-1], rel=0.01)  # still rolling, not sliding


def raft(radius: float, nx: int, ny: int) -> shapes.ClumpShape:
    """A flat clump of nx x ny separate spheres of ``radius`` on a square grid of pitch 2.2 radius (body z up)."""
    grid = [[2.2 * radius * (i - (nx - 1) / 2), 2.2 * radius * (k - (ny - 1) / 2), 0.0] for i in range(nx) for k in range(ny)]
    return shapes.from_spheres(grid, [radius] * len(grid), name=f"raft{nx}x{ny}")


def test_a_raft_of_twelve_spheres_rests_on_every_sphere_at_the_hertz_overlap_of_its_share_of_the_weight():
    """A flat 3 x 4 clump lying on a steel floor carries its weight m g on 12 equal Hertz contacts:
    m g / 12 = 4/3 E* sqrt(r) delta^(3/2), so its centre rests at z = r - delta. One raft is there from the start,
    a second is added after the first steps (the CPU's per-body scratch of wall hits must grow for bodies with
    more spheres than any before: each sphere's wall contact counts)."""
    r = 0.01
    mats = materials(restitution=0.3, static_friction=0.5)
    b = ModelBuilder(mats)
    b.add_wall(floor())
    b.add_clump(shapes.sphere(r), "fjf", (-0.15, 0.0, r))
    b.add_clump(raft(r, 3, 4), "fjf", (0.0, 0.0, r + 2e-4))
    model = b.finalize("cpu", body_capacity=3, sphere_capacity=40)
    sim = Simulation(model, time_step(model, 0.2))
    sim.step(50)
    second = raft(r, 4, 4)
    sim.add_bodies([second], "fjf", [(0.15, 0.0, r + 2e-4)])
    sim.run(0.4)
    young = effective_young(mats.materials[mats.index("fjf")], mats.materials[mats.index("steel")])
    for body, shape in ((1, raft(r, 3, 4)), (2, second)):
        weight = shape.mass(FJF["density"]) * 9.81
        delta = (weight / shape.n_spheres / (4.0 / 3.0 * young * math.sqrt(r))) ** (2.0 / 3.0)
        z = float(sim.body("position")[body][2])
        assert r - z == pytest.approx(delta, rel=0.02), (body, shape.n_spheres)
        assert np.abs(sim.body("velocity")[body]).max() < 1e-3
