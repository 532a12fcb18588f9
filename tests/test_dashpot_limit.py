"""The stability limit of the tangential dashpots (docs/physics.md, "Time step": the dashpots of a body's many
contacts).

An explicit dashpot of rate c/m is stable for dt c/m < 2; a clump in a settled bed has ten to twenty touching
sphere contacts whose tangential dashpots add up on its light rotational modes, and at 0.22 x Rayleigh their sum
passed the limit while the dashpots were explicit: the bed jittered (spins to 11 rad/s, KE 7e-7 J per fruit in a
2000-clump column) while each contact alone was stable. Since stop 36 each contact's dashpot takes its own change
over the kick implicitly, which holds the 600-clump bed below at rest without the limit too; the deep 2000-clump
column still jitters without it (the sum over a body's contacts is explicit), so the limit stays. The force kernel sums D = sum_k c_t,k (1/m + |r_k|^2 / I_min) over each body's contacts
and scales a contact's dashpot by min(1, limit / (dt (D_i + D_j))) at the next step.
"""

import math

import numpy as np
import pytest
import trimesh

from fjfsim import shapes
from fjfsim.contact import DAMPING_FACTOR, contact_resolution_factor, damping_ratio, restitution_correction
from fjfsim.factory import JujubeSizes, jujube_column
from fjfsim.materials import effective_shear, effective_young, materials_from_config, paper_calibrated_materials
from fjfsim.model import ModelBuilder, Wall
from fjfsim.simulation import Simulation, time_step

MIN_IMPACT_SPEED = 1.0e-6  # fjfsim.contact's floor of a first touch's impact speed [m/s]


def settled_bed(fraction, limit, n=600, settle=0.8, watch=0.2, seed=0):
    """A column of ``n`` jujube clumps dropped from a lattice into a steel box, settled ``settle`` s at
    ``fraction`` x Rayleigh with dashpot ``limit``: (kinetic energy per fruit [J], the largest over the last
    ``watch`` s of the fruit's 99th-percentile spin [rad/s], largest dt D of the run). The percentile sees the bed's
    jitter (without the limit ~75 of 600 fruit spin faster than 1 rad/s at every sample) and not one fruit's late
    rearrangement (with it, 0 to 4 fruit briefly reach 3-14 rad/s on some seeds, at 0.11 x Rayleigh too)."""
    rng = np.random.default_rng(seed)
    sizes = JujubeSizes(0.030, 0.002, 0.022, 0.0015, truncate_sd=2.0)  # the scenes' documented assumption
    b = ModelBuilder(paper_calibrated_materials())
    jujube_column(b, n, rng, sizes)
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, fraction, min_radius=sizes.extreme_radii()[0]), damping_rate_limit=limit,
                     check_interval=100)
    sim.run(settle)
    spin = 0.0
    for _ in range(4):
        sim.run(watch / 4)
        spin = max(spin, float(np.quantile(np.linalg.norm(sim.body("angular_velocity"), axis=1), 0.99)))
    return sim.kinetic_energy() / n, spin, sim.max_damping_rate_dt


@pytest.mark.slow
def test_a_bed_of_clumps_at_0_3_rayleigh_rests_with_the_dashpot_limit_and_without_it():
    """With the tangential dashpots explicit (before round three's stop 36) this bed jittered without the limit
    (99th-percentile spin 2.4-2.6 rad/s on seeds 0-2, above 1e-8 J per fruit) and rested with it (0.06-0.68 rad/s).
    Each contact's dashpot now takes its own change over the kick implicitly (fjfsim.contact.mindlin_tangential),
    and the bed rests either way (0.44 rad/s and 3.3e-9 J per fruit without the limit, seed 0), though the summed
    rates still pass an explicit dashpot's 2. (One fruit's late rearrangement may leave up to 1.4e-8 J per fruit
    at the end, so the energy is not the criterion.)"""
    ke, spin, rate = settled_bed(0.3, limit=1.0)
    ke_free, spin_free, rate_free = settled_bed(0.3, limit=1.0e30)
    assert rate > 1.5 and rate_free > 1.5  # the summed dashpots are past an explicit one's limit here
    assert spin < 1.0, (ke, spin)
    assert spin_free < 1.0, (ke_free, spin_free)


def test_the_summed_dashpot_rate_of_a_sphere_resting_on_a_wall_is_c_t_times_seven_halves_over_m():
    """A lone sphere at rest on a plate: D = c_t (1/m + r^2 / (2/5 m R^2)) ~ 3.5 c_t / m (r = R - delta/2), with
    c_t = 2 sqrt(5/6) zeta' sqrt(8 G* a m) at the Hertz resting overlap (a = sqrt(R delta), zeta' the
    step-corrected damping ratio of its first touch)."""
    fjf = {"density": 807.87, "poisson": 0.248, "shear_modulus": 4.65e5}
    steel = {"density": 7850.0, "poisson": 0.3, "shear_modulus": 7.94e10}
    pair = {"restitution": 0.3, "static_friction": 0.5, "rolling_friction": 0.0}
    mats = materials_from_config({"fjf": fjf, "steel": steel, "fjf_fjf": pair, "fjf_steel": pair})
    r, g = 0.01, 9.81
    b = ModelBuilder(mats)
    plate = trimesh.creation.box(extents=(0.2, 0.2, 0.02))
    plate.apply_translation((0, 0, -0.01))
    b.add_wall(Wall.from_trimesh("plate", plate, "steel"))
    b.add_clump(shapes.sphere(r), "fjf", (0.0, 0.0, r))  # touching, at rest: its first touch sees the floor speed
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.11), check_interval=100)
    sim.run(0.3)  # settled
    sim.max_damping_rate_dt = 0.0
    sim.run(0.05)
    measured = sim.max_damping_rate_dt / sim.dt

    m = fjf["density"] * 4.0 / 3.0 * math.pi * r**3
    fruit, plate_steel = (mats.materials[mats.index(name)] for name in ("fjf", "steel"))
    e_star, g_star = effective_young(fruit, plate_steel), effective_shear(fruit, plate_steel)
    delta = (3.0 * m * g / (4.0 * e_star * math.sqrt(r))) ** (2.0 / 3.0)
    zeta = damping_ratio(pair["restitution"])
    b1, b2 = restitution_correction(zeta)
    y = contact_resolution_factor(e_star, r, m, MIN_IMPACT_SPEED, sim.dt)
    zeta_step = zeta + (b1 + b2 * y) * y
    c_t = DAMPING_FACTOR * zeta_step * math.sqrt(8.0 * g_star * math.sqrt(r * delta) * m)
    arm = r - 0.5 * delta  # the contact point from the centre
    assert measured == pytest.approx(c_t * (1.0 / m + arm**2 / (0.4 * m * r * r)), rel=1e-3)


def oblique_bounce(limit, restitution=0.05, fraction=0.22):
    """A sphere thrown at 1 m/s, 45 deg, onto a steel plate, gravity on, 0.1 s: (final state, largest dt D)."""
    fjf = {"density": 807.87, "poisson": 0.248, "shear_modulus": 4.65e5}
    steel = {"density": 7850.0, "poisson": 0.3, "shear_modulus": 7.94e10}
    pair = {"restitution": restitution, "static_friction": 0.5, "rolling_friction": 0.0}
    mats = materials_from_config({"fjf": fjf, "steel": steel, "fjf_fjf": pair, "fjf_steel": pair})
    b = ModelBuilder(mats)
    plate = trimesh.creation.box(extents=(0.4, 0.4, 0.02))
    plate.apply_translation((0, 0, -0.01))
    b.add_wall(Wall.from_trimesh("plate", plate, "steel"))
    b.add_clump(shapes.sphere(0.01), "fjf", (-0.1, 0.0, 0.0105), velocity=(0.707, 0.0, -0.707))
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, fraction), damping_rate_limit=limit, check_interval=50)
    sim.run(0.1)
    return np.concatenate([sim.body("position"), sim.body("velocity"), sim.body("angular_velocity")]), \
        sim.max_damping_rate_dt


def test_a_lone_contact_of_the_shipped_fruit_on_steel_is_untouched_by_the_limit():
    """e = 0.35 (material/paper_calibrated's fjf-steel), 0.22 x Rayleigh: one sphere's own dt c_t w stays below
    L = 1, so the bounce is bit for bit the one without the limit; at e = 0.05 it is 1.6 and the limit acts (an
    explicit dashpot at dt c/m = 1.6 turns the slip back by 0.6 of itself per step where the exact decay keeps
    e^-1.6 = 0.2 of it; limited to 1, it stops it)."""
    limited, rate = oblique_bounce(1.0, restitution=0.35)
    free, _ = oblique_bounce(1.0e30, restitution=0.35)
    assert 0.3 < rate < 1.0
    np.testing.assert_array_equal(limited, free)
    soft_limited, soft_rate = oblique_bounce(1.0, restitution=0.05)
    soft_free, _ = oblique_bounce(1.0e30, restitution=0.05)
    assert soft_rate > 1.2 and not np.array_equal(soft_limited, soft_free)


def test_the_dashpot_limit_moves_with_its_body_when_the_slots_are_sorted():
    """The limit at a step reads each body's summed dashpot rate D of the step before, kept per body slot. The
    contact search re-sorts the slots every few list builds; the rates must go along with their bodies (they were
    zeroed instead, which let every dashpot of the step after a sort act unlimited: 0.11 rad/s kicks on 150 clumps
    landing at 0.3 x Rayleigh, once every fourth build). A pile landing at 0.3 x Rayleigh,
    its lists rebuilt from one snapshot with and without the sort: one step later every body moves the same."""
    import fjfsim.contacts as contacts_module
    from fjfsim.factory import jujube_column

    sizes = JujubeSizes(0.030, 0.002, 0.022, 0.0015, truncate_sd=2.0)
    b = ModelBuilder(paper_calibrated_materials())
    jujube_column(b, 150, np.random.default_rng(0), sizes)
    model = b.finalize("cpu")
    sim = Simulation(model, time_step(model, 0.3, min_radius=sizes.extreme_radii()[0]), check_interval=100)
    sim.run(0.3)
    assert sim.dt * sim.state.body_damping_rate.numpy().max() > 1.0  # the limit acts on some bodies
    snap = sim.snapshot()
    after = {}
    for sort in (False, True):
        sim.restore(snap)
        c = sim.contacts
        c.needs_build, c.sort = True, sort
        c.builds_since_sort = contacts_module.SORT_EVERY if sort else 0
        sim.step(1)
        assert c.builds_since_sort == (0 if sort else 1)  # sorted at this build, or not
        c.sort = True
        after[sort] = sim.body("velocity").copy(), sim.body("angular_velocity").copy()
    (v, w), (v_sorted, w_sorted) = after[False], after[True]
    assert np.abs(w).max() > 5.0  # (tumbling)
    np.testing.assert_allclose(v_sorted, v, rtol=0, atol=1e-6)
    np.testing.assert_allclose(w_sorted, w, rtol=0, atol=1e-4)
