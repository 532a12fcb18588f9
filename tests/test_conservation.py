"""Conservation laws: energy of an elastic frictionless gas, angular momentum of a free clump."""

import numpy as np
import trimesh

from fjfsim import shapes
from fjfsim.contact import hertz_energy_reference
from fjfsim.materials import ContactPair, effective_young, paper_calibrated_materials
from fjfsim.model import ModelBuilder, Wall
from fjfsim.simulation import Simulation, time_step


def elastic_frictionless_materials():
    mats = paper_calibrated_materials()
    mats.set_pair("fjf", "fjf", ContactPair("fjf_fjf", restitution=1.0, static_friction=0.0, rolling_friction=0.0))
    mats.set_pair("fjf", "steel", ContactPair("fjf_steel", restitution=1.0, static_friction=0.0, rolling_friction=0.0))
    return mats


def total_energy(sim: Simulation, half_box: float) -> float:
    """Kinetic energy + Hertz elastic energy U = 8/15 E* sqrt(R*) delta^(5/2) of every contact (box walls at +-half_box)."""
    mats = sim.model.materials
    fjf, steel = mats.materials[mats.index("fjf")], mats.materials[mats.index("steel")]
    e_ff, e_fs = effective_young(fjf, fjf), effective_young(fjf, steel)
    x, r, body = sim.active_spheres()
    x, r = x.astype(float), r.astype(float)
    u = 0.0
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    overlap = r[:, None] + r[None] - d
    i, j = np.nonzero(np.triu(overlap > 0, 1) & (body[:, None] != body[None]))
    u += hertz_energy_reference(e_ff, r[i] * r[j] / (r[i] + r[j]), overlap[i, j]).sum()
    wall_overlap = r[:, None] - (half_box - np.abs(x))
    wi, _ = np.nonzero(wall_overlap > 0)
    u += hertz_energy_reference(e_fs, r[wi], wall_overlap[wall_overlap > 0]).sum()
    return sim.kinetic_energy() + u


def test_elastic_frictionless_clump_gas_conserves_energy():
    rng = np.random.default_rng(3)
    mats = elastic_frictionless_materials()
    half = 0.06
    b = ModelBuilder(mats)
    b.add_wall(Wall.from_trimesh("box", trimesh.creation.box(extents=(2 * half,) * 3), "steel"))
    # 27 clumps on a lattice, jujubes and spheres, random orientation and velocity
    grid = np.linspace(-0.035, 0.035, 3)
    for k, c in enumerate(np.array(np.meshgrid(grid, grid, grid)).reshape(3, -1).T):
        shape = shapes.jujube(0.026, 0.018) if k % 3 else shapes.sphere(0.008)
        q = rng.normal(size=4)
        b.add_clump(shape, "fjf", c, orientation=q / np.linalg.norm(q), velocity=rng.normal(0, 0.5, 3),
                    angular_velocity=rng.normal(0, 20, 3))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.05), gravity=(0, 0, 0), check_interval=1000)
    e0 = total_energy(sim, half)
    energies = []
    for _ in range(20):
        sim.step(500)
        energies.append(total_energy(sim, half))
    assert sim.steps == 10_000
    drift = np.max(np.abs(np.array(energies) / e0 - 1.0))
    assert drift < 5e-3, f"energy drift {drift:.2e}"


def test_free_asymmetric_clump_keeps_angular_momentum():
    """Torque-free rigid body: L = I_w omega constant, and kinetic energy 1/2 omega.L constant.

    An asymmetric clump spun about a non-principal axis tumbles (omega
    precesses); only an integrator with the gyroscopic term keeps L fixed.
    """
    shape = shapes.from_spheres([[0, 0, 0], [0.012, 0, 0], [0, 0.008, 0.003]], [0.008, 0.006, 0.005])
    assert len(set(np.round(shape.inertia_per_density / shape.inertia_per_density.max(), 3))) == 3
    mats = paper_calibrated_materials()
    b = ModelBuilder(mats)
    b.add_clump(shape, "fjf", (0, 0, 0), angular_velocity=(30.0, 5.0, -12.0))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.22), gravity=(0, 0, 0))
    L0, E0 = sim.angular_momentum(), sim.kinetic_energy()
    w0 = sim.body("angular_velocity")[0].copy()
    sim.step(10_000)
    L, E = sim.angular_momentum(), sim.kinetic_energy()
    assert np.linalg.norm(L - L0) / np.linalg.norm(L0) < 1e-4
    assert abs(E / E0 - 1.0) < 1e-3
    # the body really tumbled: omega itself changed direction
    w = sim.body("angular_velocity")[0]
    assert np.degrees(np.arccos(w @ w0 / np.linalg.norm(w) / np.linalg.norm(w0))) > 5.0
