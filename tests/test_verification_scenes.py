"""Verification against closed forms: Hertz impact, restitution, friction threshold, rolling resistance.

Each case runs a registered verification scene exactly as ``fjfsim +scene=<name>`` does.
"""

import math

import pytest

from fjfsim.materials import ContactPair
from fjfsim.scenes import RunContext, load_scene
from fjfsim.simulation import DEFAULT_RAYLEIGH_FRACTION
from shipped import default_material, default_materials

G = 9.81


def run(scene, params, materials=None, rayleigh_fraction=DEFAULT_RAYLEIGH_FRACTION, **ctx):
    mats = materials or default_materials()
    result = load_scene(scene)(params, RunContext(mats, rayleigh_fraction=rayleigh_fraction, **ctx)).run()
    assert result.complete, result.error
    return result.measurement


def with_pairs(restitution=None, static_friction=None, rolling_friction=None):
    mats = default_materials()
    for a, b in (("fjf", "fjf"), ("fjf", "steel")):
        old = mats.pair(a, b)
        mats.set_pair(a, b, ContactPair(old.name,
                                        old.restitution if restitution is None else restitution,
                                        old.static_friction if static_friction is None else static_friction,
                                        old.rolling_friction if rolling_friction is None else rolling_friction))
    return mats


@pytest.mark.parametrize("target", ["wall", "sphere"])
def test_elastic_impact_matches_hertz_duration_and_overlap(target):
    """e = 1: t_c = 2.868 (m*^2/(R* E*^2 v))^(1/5), delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5), at the default step."""
    m = run("impact", {"target": target, "impact_speed_m_s": 1.0, "radius_m": 0.01}, with_pairs(restitution=1.0, static_friction=0.0))
    assert m["contact_duration_s"] == pytest.approx(m["hertz_contact_duration_s"], rel=0.03)
    assert m["max_overlap_m"] == pytest.approx(m["hertz_max_overlap_m"], rel=0.03)
    assert m["restitution_measured"] == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("target", ["wall", "sphere"])
def test_the_deepest_overlap_a_run_reports_is_the_hertz_impacts(target, tmp_path):
    """results.json's ``overlap_fraction_max``, the deepest overlap / smaller radius the run saw: for an elastic impact
    at 3 m/s delta_max / R, as the scene's own per-step measurement and Hertz's closed form give it."""
    import json

    from fjfsim.runner import run_scene

    params = {"target": target, "impact_speed_m_s": 3.0, "radius_m": 0.01}
    mats = with_pairs(restitution=1.0, static_friction=0.0)
    result = load_scene("impact")(params, RunContext(mats, rayleigh_fraction=DEFAULT_RAYLEIGH_FRACTION)).run()
    seen = result.simulation.max_overlap_fraction_seen
    assert seen == pytest.approx(result.measurement["max_overlap_m"] / 0.01, rel=1e-5)
    assert seen == pytest.approx(result.measurement["hertz_max_overlap_m"] / 0.01, rel=0.03)
    assert seen > 0.1
    run_scene("impact", params, default_material(), tmp_path, rerun=False, final_state=False)
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["overlap_fraction_max"] == pytest.approx(results["max_overlap_m"] / 0.01, rel=1e-5)


@pytest.mark.parametrize("target", ["wall", "sphere"])
@pytest.mark.parametrize("e", [0.1, 0.25, 0.5, 0.9])
def test_restitution_matches_input(target, e):
    """Damping from beta(e) (paper Eq. 7) returns e for Hertz contacts at the default time step (~20 steps per contact)."""
    m = run("impact", {"target": target, "impact_speed_m_s": 1.0}, with_pairs(restitution=e))
    assert m["restitution_measured"] == pytest.approx(e, rel=0.02)


@pytest.mark.parametrize("target, particle", [("wall", "sphere"), ("sphere", "sphere"), ("wall", "triplet"),
                                               ("sphere", "triplet")])
@pytest.mark.parametrize("e", [0.05, 0.25, 0.5, 0.95])
def test_restitution_is_exact_at_the_papers_time_step_for_every_contact_phase(target, particle, e):
    """At 0.22 x Rayleigh an impact is resolved by ~10 steps; the step-consistent damping (fjfsim.contact) returns the
    input e within 1 % wherever in a step the bodies meet (the initial gap sets that phase), for sphere-wall and
    sphere-sphere impacts and for a flat clump landing on three contacts at once (the parallel-contact share). The
    plain scheme gave -17 % (e = 0.1) here and scattered +-5 % with the phase."""
    for gap in (0.013, 0.047, 0.081):
        m = run("impact", {"target": target, "particle": particle, "impact_speed_m_s": 1.0, "gap_fraction": gap},
                with_pairs(restitution=e), rayleigh_fraction=0.22)
        assert m["steps_in_contact"] <= 19
        assert m["restitution_measured"] == pytest.approx(e, rel=0.01), gap


@pytest.mark.parametrize("speed", [0.3, 3.0])
def test_restitution_does_not_depend_on_impact_speed(speed):
    m = run("impact", {"target": "wall", "impact_speed_m_s": speed}, with_pairs(restitution=0.5))
    assert m["restitution_measured"] == pytest.approx(0.5, rel=0.02)


@pytest.mark.parametrize("target", ["wall", "sphere"])
def test_flat_three_sphere_clump_keeps_bulk_restitution(target):
    """Three contacts at once (a flat clump landing flat; two flat clumps meeting face to face) bounce with e (5 %)."""
    m = run("impact", {"target": target, "particle": "triplet"}, with_pairs(restitution=0.5))
    assert m["restitution_measured"] == pytest.approx(0.5, rel=0.05)


def test_flat_clump_without_parallel_damping_correction_is_overdamped():
    """The pitfall the correction removes: uncorrected, three parallel dampers give sqrt(3) x the damping ratio."""
    m = run("impact", {"target": "wall", "particle": "triplet"}, with_pairs(restitution=0.5),
            solver_options={"parallel_contact_damping": False})
    assert m["restitution_measured"] < 0.5 * 0.85


MU_S = default_materials().pair("fjf", "steel").static_friction  # of the shipped default material


@pytest.mark.quick
def test_clump_below_friction_angle_stays():
    theta = math.degrees(math.atan(MU_S)) - 2.0
    m = run("incline", {"incline_deg": theta, "duration_s": 1.0})
    assert not m["slid"]
    assert abs(m["drift_m"]) < 1e-3


def test_clump_above_friction_angle_slides_with_coulomb_acceleration():
    """a = g (sin theta - mu_s cos theta) once sliding."""
    theta = math.degrees(math.atan(MU_S)) + 5.0
    m = run("incline", {"incline_deg": theta, "duration_s": 1.0})
    t = math.radians(theta)
    assert m["slid"]
    assert m["acceleration_m_s2"] == pytest.approx(G * (math.sin(t) - MU_S * math.cos(t)), rel=0.03)


MU_R = default_materials().pair("fjf", "steel").rolling_friction  # of the shipped default material


def test_sphere_rolls_down_incline_with_rolling_resistance():
    """Rolling without slip against the torque mu_r F_n R: a = 5/7 g (sin theta - mu_r cos theta)."""
    theta = 10.0
    m = run("roll", {"incline_deg": theta, "initial_speed_m_s": 0.0, "duration_s": 1.0})
    t = math.radians(theta)
    assert m["acceleration_m_s2"] == pytest.approx(5.0 / 7.0 * G * (math.sin(t) - MU_R * math.cos(t)), rel=0.03)


def test_rolling_sphere_stops_after_constant_torque_distance():
    """On a level plate: a = -5/7 mu_r g, so it stops after d = v0^2 / (2 |a|) and stays stopped."""
    v0 = 0.5
    m = run("roll", {"incline_deg": 0.0, "initial_speed_m_s": v0, "duration_s": 3.0})
    a = -5.0 / 7.0 * MU_R * G
    assert m["acceleration_m_s2"] == pytest.approx(a, rel=0.03)
    assert m["distance_m"] == pytest.approx(v0**2 / (2 * abs(a)), rel=0.03)
    assert m["stopped"]


def test_no_rolling_friction_means_no_deceleration():
    m = run("roll", {"incline_deg": 0.0, "initial_speed_m_s": 0.5, "duration_s": 1.0}, with_pairs(rolling_friction=0.0))
    assert abs(m["acceleration_m_s2"]) < 0.01 * 5.0 / 7.0 * MU_R * G  # 1 % of the deceleration with the shipped mu_r
    assert not m["stopped"]
