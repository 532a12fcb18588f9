"""The repose and groove scenes on tiny CPU runs: they complete, measure sensibly, reproduce, and reject bad input.

The tiny repose heap (100 fruit) is far smaller than the paper's (2000 fruit), so its angle is not the
paper's 29.85 deg: with the shipped material a heap this small slumps to about two fruit layers. The tests
run one seed; their bounds are the seed-to-seed spread of this heap, about 4 SD either side of its mean
(``python tools/tiny_heap_seeds.py --seeds 20``: mean angle 5.25 deg, SD 1.53; flank angles 5.25, SD 2.35;
heap height 40.2 mm, SD 2.5; with rolling friction 0.2, ``--seeds 12 --rolling-friction 0.2``: 29.9 deg,
SD 5.9, each seed 17-38 deg steeper than the same seed's base heap), so a correct change to the code stays
inside them.
"""

import math

import numpy as np
import pytest

from fjfsim.materials import ContactPair
from fjfsim.scenes import RunContext, load_scene
from shipped import default_materials

TINY_REPOSE = {
    "n_particles": 100,
    "cylinder_inner_diameter_m": 0.09,
    "cylinder_height_m": 0.33,
    "fill_region_height_m": 0.1,
    "generation_rate_per_s": 3000.0,
    "lift_speed_m_s": 0.1,
    "max_fill_settle_s": 1.0,
    "max_final_settle_s": 1.0,
    "allow_unmeasurable": True,  # two fruit layers (40 mm), a mat by the heap-sanity rule: its angle anyway
}

TINY_GROOVE = {
    "n_particles": 40,
    "chute_length_m": 0.45,
    "chute_width_m": 0.08,
    "side_wall_height_m": 0.06,
    "reservoir_length_m": 0.15,
    "reservoir_height_m": 0.15,
    "stall_time_s": 0.3,
    "max_discharge_s": 5.0,
}


def run(scene, params, seed=0, materials=None, progress=None):
    ctx = RunContext(materials or default_materials(), seed=seed, progress=progress)
    return load_scene(scene)(params, ctx).run()


def with_rolling_friction(mu_r):
    """The shipped material with rolling friction ``mu_r`` for both fruit contacts."""
    table = default_materials()
    for a, b in (("fjf", "fjf"), ("fjf", "steel")):
        old = table.pair(a, b)
        table.set_pair(a, b, ContactPair(old.name, old.restitution, old.static_friction, mu_r))
    return table


PROGRESS = []  # (phase, fraction done) of every progress report of the tiny heap


@pytest.fixture(scope="module")
def tiny_heap():
    """The tiny repose run with the shipped material, seed 7 (shared by the tests below)."""
    return run("repose", TINY_REPOSE, seed=7, progress=lambda sim, fraction, phase: PROGRESS.append((phase, fraction)))


def test_tiny_repose_heap_gives_four_angles_and_the_same_seed_reproduces_them_with_fewer_view_pairs(tiny_heap):
    assert tiny_heap.complete, tiny_heap.error
    m = tiny_heap.measurement
    angles = np.asarray(m["angles_deg"])
    assert angles.shape == (4,) and np.all(np.isfinite(angles))
    assert np.all((angles > 0.0) & (angles < 15.0)), angles  # 5.25 +- 2.35 deg over seeds
    assert m["angle_of_repose_deg"] == pytest.approx(angles.mean())
    assert 1.0 < m["angle_of_repose_deg"] < 11.0  # 5.25 +- 1.53 deg over seeds
    assert m["n_generated"] == 100 and m["n_on_disc"] + m["n_removed"] == 100
    assert 0.030 < m["heap_height_m"] < 0.050 and m["settled"]  # 40.2 +- 2.5 mm over seeds: two fruit layers
    assert m["angle_labels"] == ["view0-left", "view0-right", "view90-left", "view90-right"]
    assert m["measurable"] is False and m["heap_height_fruit_widths"] < 2.5  # a mat (test_heap_sanity)
    again = run("repose", {**TINY_REPOSE, "views": 4}, seed=7)  # the same heap, 2 view pairs instead of 18
    assert again.simulation.steps == tiny_heap.simulation.steps
    assert again.measurement["angles_deg"] == m["angles_deg"]  # the paper's pair, bit for bit on CPU
    assert again.measurement["view_pairs_deg"] == [0.0, 45.0]
    assert again.measurement["view_pair_angles_deg"][1] == m["view_pair_angles_deg"][9]  # 45 deg


def test_repose_reports_its_phases_in_order_with_fractions_only_where_the_work_left_is_known(tiny_heap):
    phases = list(dict.fromkeys(phase for phase, _ in PROGRESS))
    assert phases == ["fill", "settle before the lift", "lift", "settle the heap"]
    fractions = {p: [f for q, f in PROGRESS if q == p] for p in phases}
    assert fractions["settle before the lift"] == [None] * len(fractions["settle before the lift"])
    assert fractions["settle the heap"] == [None] * len(fractions["settle the heap"])
    fill, lift = np.array(fractions["fill"]), np.array(fractions["lift"])
    assert np.all(np.diff(fill) >= 0) and fill[-1] == 1.0  # (fruit inserted / n)^2
    assert lift[0] < 0.1 and 0.95 < lift[-1] < 1.0  # the rim's height over the heap top it must clear


def test_repose_heap_is_steeper_when_rolling_is_resisted(tiny_heap):
    rough = run("repose", TINY_REPOSE, seed=7, materials=with_rolling_friction(0.2))
    assert rough.complete, rough.error
    angle = rough.measurement["angle_of_repose_deg"]
    assert 10.0 < angle < 50.0  # 29.9 +- 5.9 deg over seeds
    assert angle > tiny_heap.measurement["angle_of_repose_deg"] + 7.0  # 17-38 deg steeper, seed for seed


def test_tiny_groove_flow_rate_is_positive_and_grows_with_the_incline():
    rates = {}
    for incline in (20.0, 35.0):
        result = run("groove", {**TINY_GROOVE, "incline_deg": incline})
        assert result.complete, result.error
        m = result.measurement
        assert m["n_discharged"] == 40 and m["n_retained"] == 0 and m["n_spilled"] == 0
        assert m["mass_flow_rate_kg_s"] > 0 and math.isfinite(m["flow_rate_sd_kg_s"])
        start, end = m["flow_window_s"]
        assert 0 < start < end and m["flow_window_duration_s"] == pytest.approx(end - start)
        assert m["discharged_mass_kg"] == pytest.approx(m["batch_mass_kg"])
        rates[incline] = m["mass_flow_rate_kg_s"]
    assert rates[35.0] > 1.2 * rates[20.0], rates


@pytest.mark.parametrize(
    "scene, params, message",
    [
        ("groove", {"incline_deg": 70}, "scene.incline_deg = 70 is outside the allowed range [0, 60]"),
        ("groove", {"incline_deg": -5}, "scene.incline_deg"),
        ("groove", {"n_particles": 0}, "scene.n_particles = 0"),
        ("groove", {"chute_width_m": 0.02}, "narrower than a fruit"),
        ("repose", {"n_particles": 0}, "scene.n_particles = 0"),
        ("repose", {"n_particles": 2.5}, "whole number"),
        ("repose", {"cylinder_inner_diameter_m": 0.02}, "narrower than a fruit"),
        ("repose", {"cylinder_inner_diameter_m": 0.5}, "smaller than scene.disc_diameter_m"),
        ("repose", {"n_particles": 5000}, "fill about"),
        ("repose", {"lift_speed_m_s": 0.0}, "scene.lift_speed_m_s"),
        ("repose", {"sizes": {"length_mean_m": 0.03, "colour": 1}}, "scene.sizes has no parameter(s) ['colour']"),
        ("groove", {"sizes": 0.03}, "scene.sizes = 0.03 must be a mapping"),
        ("repose", {"sizes": {"n_spheres": 2.5}}, "scene.sizes.n_spheres = 2.5 must be a whole number"),
    ],
)
def test_bad_scene_input_is_rejected_before_simulating(scene, params, message):
    ctx = RunContext(default_materials())
    with pytest.raises(ValueError) as err:
        load_scene(scene)(params, ctx)
    assert message in str(err.value)
    assert ctx.simulation is None  # nothing was built


def test_a_plug_jammed_in_the_cylinder_stops_the_lift_at_once_as_incomplete():
    """Fruit glued to the cylinder wall and to each other (strong cohesion) ride up with it: the run stops,
    incomplete and saying why, once their top has risen an inner diameter above the fill, not after lifting the
    whole cylinder (it used to lift on to the end: a range-end run cost 5-40 x a heap)."""
    from fjfsim.extensions import material_with_extensions
    from fjfsim.materials import materials_from_config
    from fjfsim.shipped import shipped_config

    sticky = materials_from_config(material_with_extensions(shipped_config("material/paper_calibrated"),
                                                            {"cohesion": {"energy_density": 1.0e5}}))
    params = {"n_particles": 30, "cylinder_inner_diameter_m": 0.07, "cylinder_height_m": 0.4, "disc_diameter_m": 0.2}
    result = run("repose", params, materials=sticky)
    assert not result.complete
    assert "carried up with it" in result.error and "jammed" in result.error
    sim = result.simulation
    lift_to_the_end = params["cylinder_height_m"] / 0.02  # the default lift speed, 20 mm/s
    assert sim.time < 0.4 * lift_to_the_end
