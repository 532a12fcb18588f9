"""The repose and groove scenes on tiny CPU runs: they complete, measure sensibly, reproduce, and reject bad input.

The tiny repose heap (100 fruit) is far smaller than the paper's (2000 fruit), so its angle is not the
paper's 29.85 deg: with the paper-calibrated materials (rolling friction 0.045 / 0.035) a heap this small
slumps to about two fruit layers and reads a few degrees to about 10 deg (a 600-fruit heap lifted at
the paper's 20 mm/s reads 29 deg, see configs/scene/repose.yaml).  The tests check what must hold at
any size: four finite flank angles of a heap (positive, well below a column's 90 deg), the same seed
giving the same numbers, and a steeper heap when rolling is resisted more.
"""

import math

import numpy as np
import pytest

from fjfsim.materials import ContactPair, paper_calibrated_materials
from fjfsim.scenes import RunContext, load_scene

TINY_REPOSE = {
    "n_particles": 100,
    "cylinder_inner_diameter_m": 0.09,
    "cylinder_height_m": 0.33,
    "fill_region_height_m": 0.1,
    "generation_rate_per_s": 3000.0,
    "lift_speed_m_s": 0.1,
    "max_fill_settle_s": 1.0,
    "max_final_settle_s": 1.0,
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


def run(scene, params, seed=0, materials=None):
    ctx = RunContext(materials or paper_calibrated_materials(), seed=seed)
    return load_scene(scene)(params, ctx).run()


def with_rolling_friction(mu_r):
    table = paper_calibrated_materials()
    table.set_pair("fjf", "fjf", ContactPair("fjf_fjf", 0.25, 0.480, mu_r))
    table.set_pair("fjf", "steel", ContactPair("fjf_steel", 0.35, 0.309, mu_r))
    return table


@pytest.fixture(scope="module")
def tiny_heap():
    """The tiny repose run with the paper-calibrated materials, seed 7 (shared by the tests below)."""
    return run("repose", TINY_REPOSE, seed=7)


def test_tiny_repose_heap_gives_four_angles_and_the_same_seed_reproduces_them_with_fewer_view_pairs(tiny_heap):
    assert tiny_heap.complete, tiny_heap.error
    m = tiny_heap.measurement
    angles = np.asarray(m["angles_deg"])
    assert angles.shape == (4,) and np.all(np.isfinite(angles))
    assert np.all((angles > 0.5) & (angles < 60.0)), angles
    assert m["angle_of_repose_deg"] == pytest.approx(angles.mean())
    assert m["n_generated"] == 100 and m["n_on_disc"] + m["n_removed"] == 100
    assert m["heap_height_m"] > 0.02 and m["settled"]
    assert m["angle_labels"] == ["view0-left", "view0-right", "view90-left", "view90-right"]
    again = run("repose", {**TINY_REPOSE, "views": 4}, seed=7)  # the same heap, 2 view pairs instead of 18
    assert again.simulation.steps == tiny_heap.simulation.steps
    assert again.measurement["angles_deg"] == m["angles_deg"]  # the paper's pair, bit for bit on CPU
    assert again.measurement["view_pairs_deg"] == [0.0, 45.0]
    assert again.measurement["view_pair_angles_deg"][1] == m["view_pair_angles_deg"][9]  # 45 deg


def test_repose_heap_is_steeper_when_rolling_is_resisted(tiny_heap):
    rough = run("repose", TINY_REPOSE, seed=7, materials=with_rolling_friction(0.2))
    assert rough.complete, rough.error
    angle = rough.measurement["angle_of_repose_deg"]
    assert 15.0 < angle < 50.0  # 34 deg at the time of writing (27-34 deg over seeds 1, 2, 7)
    assert angle > tiny_heap.measurement["angle_of_repose_deg"] + 5.0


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
        ("repose", {"sizes": {"length_mean_m": 0.03, "colour": 1}}, "unknown keys"),
    ],
)
def test_bad_scene_input_is_rejected_before_simulating(scene, params, message):
    ctx = RunContext(paper_calibrated_materials())
    with pytest.raises(ValueError) as err:
        load_scene(scene)(params, ctx)
    assert message in str(err.value)
    assert ctx.simulation is None  # nothing was built
