"""Calibration strategies on cheap synthetic simulators with known answers."""

import math

import numpy as np
import pytest
import yaml

from fjfsim.calibration.bayesian import BayesSettings, Fidelity, bayes
from fjfsim.calibration.factors import design_factor
from fjfsim.calibration.multi_measurement import MultiSettings, multi, observables_for
from fjfsim.calibration.paper_workflow import PaperSettings, paper
from fjfsim.calibration.runs import TargetUnreachable
from fjfsim.calibration.simulator import Simulator
from fjfsim.calibration.synthetic import QuadraticModel, SyntheticSimulator, table2_coding
from fjfsim.calibration.target import Target, load_targets
from fjfsim.checks import ParameterError
from fjfsim.runs.batch import Observable
from fjfsim.runs.errors import CalibrationError
from fjfsim.runs.factors import FactorSpec, shipped_factors
from fjfsim.runs.gp import GaussianProcess
from fjfsim.runs.material_paths import material_at
from fjfsim.shipped import shipped_config
from fjfsim.simulation import DEFAULT_RAYLEIGH_FRACTION

MATERIAL = shipped_config("material/paper_calibrated")
FACTORS = shipped_factors("table2")
ANGLE = Observable("repose", "angle_of_repose_deg")
# The paper's rule (|5-seed mean - 29.85| <= 0.5) and the measured SD the shipped paper assumes.
TARGET = Target("angle_of_repose_deg", 29.85, 0.5, sd=1.0, n=3, confidence=0.0)
CODING = table2_coding()

# Only A, D and G matter (coded Table 2 units); a curved, noisy response.
KNOWN = SyntheticSimulator(
    angle=QuadraticModel(CODING, 33.0, {"A": -1.0, "D": 2.5, "G": 3.0}, {("D", "D"): -0.8, ("A", "D"): 0.4}),
    angle_noise_sd_deg=0.3,
)


class Recording:
    """Wraps a run_fn and records every call."""

    def __init__(self, inner=KNOWN):
        self.inner, self.calls = inner, 0

    def check(self, scene, params):
        self.inner.check(scene, params)

    def __call__(self, *args, **kwargs):
        self.calls += 1
        return self.inner(*args, **kwargs)


def simulator(run_fn, observables=ANGLE, base_seed=0):
    return Simulator(MATERIAL, observables, run_fn=run_fn, n_jobs=1, base_seed=base_seed)


def true_angle(synthetic, result, params=None):
    return synthetic.mean("repose", params or {}, result["material"])


def target(value=29.85, tolerance=0.5, confidence=0.0):
    return Target("angle_of_repose_deg", value, tolerance, sd=1.0, n=3, confidence=confidence)


def test_the_simulator_runs_at_the_engines_default_time_step():
    assert simulator(KNOWN).rayleigh_fraction == DEFAULT_RAYLEIGH_FRACTION


@pytest.mark.quick
def test_paper_workflow_finds_the_factors_and_a_setting_on_the_target():
    run = Recording()
    result = paper(simulator(run), FACTORS, TARGET)
    screening = result["phases"]["screening"]
    assert screening["chosen"] == ["A", "D", "G"] and set(screening["significant"]) == {"A", "D", "G"}
    assert result["phases"]["steepest_ascent"]["direction"] == "descent"  # the centre (33 deg) is above 29.85
    # The optimum lies on the target's level set of the true surface, the screened-out factors at their centres.
    assert true_angle(KNOWN, result) == pytest.approx(TARGET.value, abs=0.3)
    for spec in FACTORS:
        if spec.label not in "ADG":
            assert result["optimum"]["by_label"][spec.label] == pytest.approx(design_factor(spec).center)
    verification = result["verification"]
    assert verification["met"] and len(verification["responses"]) == 5 and verification["sd"] > 0
    # 13 screening + 4 new path runs (its first is the screening centre) + 19 new CCD runs + 5 verification.
    assert result["simulations"]["used"] == run.calls == 41
    assert result["model"]["summary"]["r2"] > 0.9
    material = result["material"]
    assert material["fjf_fjf"]["static_friction"] == pytest.approx(result["optimum"]["actual"]["fjf_fjf.static_friction"])
    assert result["rayleigh_fraction"] == DEFAULT_RAYLEIGH_FRACTION
    # D and G both raise the angle: along the target's level set one is traded for the other.
    trade = next(t for t in result["identifiability"]["trade_offs"] if t["factors"] == ["D", "G"])
    assert trade["iso_slope"] < 0


def test_bayes_hits_the_target_in_fewer_simulations_than_the_paper():
    synthetic = SyntheticSimulator()  # the paper-like surface, noise SD 0.8 deg
    used = {"paper": 0, "bayes": 0}
    for rep in range(3):
        result = bayes(simulator(synthetic, base_seed=1000 * rep), FACTORS, TARGET, settings=BayesSettings(seed=rep))
        assert result["verification"]["met"]
        assert abs(result["verification"]["mean"] - TARGET.value) <= 0.5
        assert true_angle(synthetic, result) == pytest.approx(TARGET.value, abs=1.0)
        used["bayes"] += result["simulations"]["used"]
        used["paper"] += paper(simulator(synthetic, base_seed=1000 * rep), FACTORS, TARGET)["simulations"]["used"]
    assert used["bayes"] < used["paper"] / 2, used


def test_bayes_judges_each_point_once_on_its_first_seeds():
    synthetic = SyntheticSimulator()
    for rep in range(3):
        result = bayes(simulator(synthetic, base_seed=100 * rep), FACTORS, TARGET, settings=BayesSettings(seed=rep))
        checks = result["verifications"]
        # each verified point is judged once, on seeds base + 0..4, whichever steps ran them; only the last passes
        assert len({c["point"] for c in checks}) == len(checks) and checks[-1]["met"]
        assert not any(c["met"] for c in checks[:-1])
        assert all(c["seeds"] == list(range(100 * rep, 100 * rep + 5)) for c in checks)
        assert result["verification"] == {k: v for k, v in checks[-1].items() if k not in ("point", "coded")}
        # the count is what was simulated: the initial design plus one run per seed a step asked for
        steps = result["phases"]["iterations"]
        assert result["simulations"]["used"] == 3 + sum(len(it["new_responses"]) for it in steps)


def test_small_heaps_shape_the_response_and_the_full_heap_is_run_near_the_optimum():
    """Two fidelities: a small heap 3 deg low and 2.5x as noisy at a fifth of the cost. The offset is
    learnt from runs at both, the verification is at full scale, and fewer full-heap runs are needed
    than when every run is a full heap."""
    synthetic = SyntheticSimulator(small_heap_offset_deg=-3.0, small_heap_noise_factor=2.5)
    small, full = Observable("repose", "angle_of_repose_deg", {"n_particles": 300}, "small"), \
        Observable("repose", "angle_of_repose_deg", {"n_particles": 2000}, "full")
    settings = BayesSettings(seed=0, n_init=10, max_simulations=20)
    result = bayes(simulator(synthetic, [small, full]), FACTORS, TARGET, settings=settings,
                   fidelities=[Fidelity("small", 0.2), Fidelity("full", 1.0)])
    assert result["verification"]["met"]
    assert true_angle(synthetic, result, {"n_particles": 2000}) == pytest.approx(TARGET.value, abs=1.0)
    by = result["simulations"]["by_observable"]
    assert by["small"] >= 10 and by["full"] >= 5
    offset = result["offsets"]["full"]
    assert abs(offset["fitted"] - 3.0) < 3 * offset["fitted_sd"] + 0.5
    assert offset["paired_points"] >= 1  # the first full heap ran where a small one had: a direct estimate too
    assert result["model"]["noise_sd"]["small"] > result["model"]["noise_sd"]["full"]
    single = bayes(simulator(synthetic, full), FACTORS, TARGET, settings=settings)
    assert by["full"] < single["simulations"]["used"]


@pytest.mark.parametrize("noise_factor, cost, expected", [(1.0, 0.05, "small"), (10.0, 0.9, "full")])
def test_an_exploration_run_goes_where_it_tells_most_about_the_full_heap_per_cost(noise_factor, cost, expected):
    """Where the shape of the response, not the offset, is what is uncertain, a small heap as precise as
    the full one at 1/20 of the cost is the place to explore; one ten times noisier at nearly the full
    cost is not."""
    from fjfsim.calibration.bayesian import _explore

    rng = np.random.default_rng(0)
    x_small, x_full = rng.uniform(-1, 1, (6, 2)), rng.uniform(-0.3, 0.3, (12, 2))  # the offset is known
    y = np.concatenate([30 + 2 * x_small[:, 0] - 3 + rng.normal(0, 0.3 * noise_factor, 6),
                        30 + 2 * x_full[:, 0] + rng.normal(0, 0.3, 12)])
    gp = GaussianProcess(restarts=1).fit(np.vstack([x_small, x_full]), y, [0] * 6 + [1] * 12)
    fidelities = [Fidelity("small", cost), Fidelity("full", 1.0)]
    points = list(np.vstack([x_small, x_full]))
    requests = _explore(gp, points, None, fidelities, rng.uniform(-1, 1, (256, 2)), 31.5, BayesSettings(batch=2),
                        lambda x: 0.0 * np.sum(np.atleast_2d(x), axis=1), rng)
    assert [fidelities[f].observable for _, f, _ in requests] == [expected, expected]


def test_a_second_strategy_reuses_the_first_ones_simulations(tmp_path):
    from fjfsim.runs.store import ResultStore

    store = ResultStore(tmp_path / "r.sqlite")
    run = Recording()
    first = paper(Simulator(MATERIAL, ANGLE, run_fn=run, n_jobs=1, store=store), FACTORS, TARGET)
    calls = run.calls
    again = paper(Simulator(MATERIAL, ANGLE, run_fn=run, n_jobs=1, store=store), FACTORS, TARGET)
    assert run.calls == calls and again["simulations"]["from_store"] == first["simulations"]["used"]
    second = bayes(Simulator(MATERIAL, ANGLE, run_fn=run, n_jobs=1, store=store), FACTORS, TARGET)
    assert second["simulations"]["from_store"] >= 1  # the centre run (seed 0) is the screening's centre run


def measured_file(tmp_path, truth: dict, inclines=(25, 30, 35), angle=None) -> str:
    """A measured-data file (the diagnosis' format) made from the known synthetic surface at ``truth``."""
    material = material_at(MATERIAL, [CODING[k][0] for k in truth], list(truth.values()))
    rows = [{"name": "angle", "scene": "repose", "observable": "angle_of_repose_deg",
             "mean": KNOWN.mean("repose", {}, material) if angle is None else angle, "sd": 1.0, "n": 4}]
    rows += [{"name": f"flow_{a}", "scene": "groove", "conditions": {"incline_deg": a},
              "observable": "mass_flow_rate_kg_s", "mean": KNOWN.mean("groove", {"incline_deg": a}, material),
              "sd": 0.02, "n": 4} for a in inclines]
    path = tmp_path / "measured.yaml"
    path.write_text(yaml.safe_dump({"dataset": "synthetic test", "synthetic": True,
                                    "provenance": "the known synthetic surface of this test", "measurements": rows}))
    return str(path)


def test_a_second_measurement_narrows_the_settings_that_fit(tmp_path):
    truth = {"A": 0.3, "D": 0.5, "G": 0.45}
    measurements = load_targets(measured_file(tmp_path, truth), {"angle": 0.5, "flow_25": 0.02, "flow_30": 0.02,
                                                                "flow_35": 0.02}, 0.0)
    sim = simulator(KNOWN, observables_for(measurements, lambda scene: {}))
    factors = [f for f in FACTORS if f.label in truth]
    result = multi(sim, factors, measurements)
    stages = result["identifiability"]["stages"]
    angle_only, joint = stages[0], stages[-1]
    assert angle_only["measurements"] == ["angle"] and len(joint["measurements"]) == 4
    assert angle_only["volume_fraction"] > 3 * joint["volume_fraction"] > 0
    assert result["identifiability"]["narrowing_factor"] > 3
    # The angle alone leaves the friction on steel (G) free over much of its range; the flow rates pin it.
    width = {name: s["actual_max"]["G"] - s["actual_min"]["G"] for name, s in (("angle", angle_only), ("all", joint))}
    assert width["all"] < 0.5 * width["angle"]
    for label, value in truth.items():
        assert joint["actual_min"][label] - 0.04 <= value <= joint["actual_max"][label] + 0.04  # a region of one noise draw
    assert result["optimum"]["by_label"]["G"] == pytest.approx(truth["G"], abs=0.03)
    assert set(result["verification"]) == {m.name for m in measurements}
    assert result["simulations"]["used"] == 4 * 20 + 4 * 5


def test_without_a_tolerance_each_measurement_is_held_to_its_standard_error(tmp_path):
    rows = load_targets(measured_file(tmp_path, {"A": 0.3, "D": 0.5, "G": 0.45}), None, 0.9)
    assert [t.tolerance for t in rows] == pytest.approx([1.0 / 2, 0.02 / 2, 0.02 / 2, 0.02 / 2])


# -- bad input: a clear message before any simulation ----------------------------------------------


@pytest.mark.quick
def test_factor_range_outside_physical_limits():
    run = Recording()
    bad = [FactorSpec("A", "fjf.poisson", 0.2, 0.6)] + FACTORS[1:]
    with pytest.raises(ParameterError, match=r"factor A \(fjf.poisson\) high: material.fjf.poisson = 0.6 is outside"):
        paper(simulator(run), bad, TARGET)
    with pytest.raises(ParameterError, match="restitution"):
        bayes(simulator(run), [FactorSpec("C", "fjf_fjf.restitution", 0.0, 0.4)], TARGET)
    with pytest.raises(KeyError, match="no field 'poison'"):
        bayes(simulator(run), [FactorSpec("A", "fjf.poison", 0.2, 0.4)], TARGET)
    assert run.calls == 0


def test_design_with_fewer_runs_than_model_terms(tmp_path):
    run = Recording()
    measurements = load_targets(measured_file(tmp_path, {"A": 0.3, "D": 0.5, "G": 0.45}), None, 0.0)
    sim = simulator(run, observables_for(measurements, lambda scene: {}))
    with pytest.raises(CalibrationError, match="8 runs cannot fit the model .* needs at least 11 runs"):
        multi(sim, FACTORS[:1] + FACTORS[3:4] + FACTORS[6:7], measurements,
              settings=MultiSettings(design="lhs", n_runs=8, n_center=0))
    with pytest.raises(CalibrationError, match="min_factors"):
        paper(simulator(run), FACTORS, TARGET, settings=PaperSettings(min_factors=4, max_factors=3))
    assert run.calls == 0


def test_target_outside_the_observable_domain_and_bad_settings():
    run = Recording()
    with pytest.raises(ParameterError, match=r"target for angle_of_repose_deg = 95 is outside the allowed range \(0, 90\)"):
        target(95)
    with pytest.raises(ParameterError, match="tolerance"):
        target(tolerance=0)
    with pytest.raises(ParameterError, match="confidence"):
        target(confidence=1.0)
    with pytest.raises(CalibrationError, match="verify_ratio"):
        bayes(simulator(run), FACTORS, TARGET, settings=BayesSettings(verify_ratio=2))
    with pytest.raises(CalibrationError, match="the target is a mass_flow_rate_kg_s"):
        paper(simulator(run), FACTORS, Target("mass_flow_rate_kg_s", 1.0, 0.1))
    with pytest.raises(CalibrationError, match="cost must be 1"):
        bayes(simulator(run), FACTORS, TARGET, fidelities=[Fidelity("angle_of_repose_deg", 0.5)])
    with pytest.raises(KeyError, match="unknown scene 'heap'"):
        bayes(simulator(run, Observable("heap", "angle_of_repose_deg")), FACTORS, TARGET)
    assert run.calls == 0


def test_a_measurement_not_in_the_data_file_is_named(tmp_path):
    path = measured_file(tmp_path, {"A": 0.3})
    with pytest.raises(KeyError, match=r"has no measurement\(s\) \['angle_of_repos'\]; it holds \['angle', 'flow_25'"):
        load_targets(path, 0.5, 0.9, ["angle_of_repos"])
    with pytest.raises(KeyError, match=r"no tolerance for measurement\(s\) \['flow_25'"):
        load_targets(path, {"angle": 0.5}, 0.9)


def test_the_shipped_paper_measurement_is_the_default_target_and_its_sd_is_labelled_assumed():
    (shipped,) = load_targets("paper", 0.5, 0.9)
    assert (shipped.value, shipped.n, shipped.scene) == (29.85, 3, "repose")
    assert shipped.sd_assumed and "ASSUMED" in shipped.describe()


def test_unreachable_target_stops_before_the_central_composite_design():
    run = Recording()
    with pytest.raises(TargetUnreachable, match=r"not reached along the steepest-ascent path .* span \[") as info:
        paper(simulator(run), FACTORS, target(60.0))
    low, high = info.value.reachable
    assert 20 < low < high < 45
    assert run.calls == 17  # screening and path only
    assert "ccd" not in info.value.partial["phases"] and info.value.partial["simulations"]["used"] == 17


@pytest.mark.quick
def test_bayes_gives_up_on_an_unreachable_target():
    run = Recording()
    with pytest.raises(TargetUnreachable, match="looks unreachable") as info:
        bayes(simulator(run), FACTORS, target(60.0))
    assert info.value.reachable[1] < 55 and run.calls <= 25


@pytest.mark.quick
def test_multi_names_the_unreachable_measurement_and_its_interval(tmp_path):
    measurements = load_targets(measured_file(tmp_path, {"A": 0.3, "D": 0.5, "G": 0.45}, angle=60.0),
                                {"angle": 0.5, "flow_25": 0.02, "flow_30": 0.02, "flow_35": 0.02}, 0.0)
    run = Recording()
    with pytest.raises(TargetUnreachable, match=r"measurement angle = 60 is unreachable .* spans \[") as info:
        multi(simulator(run, observables_for(measurements, lambda scene: {})), FACTORS[:1] + FACTORS[3:4] + FACTORS[6:7],
              measurements)
    low, high = info.value.reachable
    assert 20 < low < high < 45 and "design" in info.value.partial["phases"]
    assert "verification" not in info.value.partial  # stopped before verifying anything


class Timed(Recording):
    """Records when each simulation ran (a short sleep stands in for a real one)."""

    def __init__(self, inner=KNOWN):
        super().__init__(inner)
        self.spans = []

    def __call__(self, *args, **kwargs):
        import time

        start = time.perf_counter()
        time.sleep(0.4)  # long beside thread start-up, even on a loaded machine
        out = super().__call__(*args, **kwargs)
        self.spans.append((start, time.perf_counter()))
        return out


def test_a_bayes_step_runs_its_simulations_side_by_side_on_every_core():
    """A step of two one-seed explorations at two different points fills both workers at once (it used to run the
    points one after the other, leaving a core idle): every step is one wave of overlapping simulations."""
    from concurrent.futures import ThreadPoolExecutor

    run = Timed()
    with ThreadPoolExecutor(2) as pool:
        sim = Simulator(MATERIAL, ANGLE, run_fn=run, n_jobs=2, executor=pool)
        result = bayes(sim, FACTORS, TARGET, settings=BayesSettings(seed=0, n_init=3, batch=2, max_simulations=12))
    waves, end = [], -np.inf
    for start, stop in sorted(run.spans)[3:]:  # after the initial design's three
        if start >= end:
            waves.append(0)
        waves[-1] += 1
        end = max(end, stop)
    steps = result["phases"]["iterations"]
    assert any(len(s["new_responses"]) == 2 and s["also"] for s in steps)  # a step with two points
    assert len(waves) == len(steps)  # one wave per step
    assert max(waves) == 2


def test_bayes_too_noisy_for_the_tolerance_works_to_what_the_noise_allows_and_says_so():
    """A heap scattering 2 deg between seeds cannot show +/- 0.5 deg at 90 % with at most 10 seeds (a point on
    target would pass with probability 0.00): instead of spending its whole budget fishing for a pass, the search
    works to the smallest tolerance 10 seeds can show, stops once a verification supports it, and reports the
    verification as NOT met with the reason (it used to run seeds at one hopeless point until the budget ran out)."""
    from fjfsim.calibration.target import achievable_tolerance

    noisy = SyntheticSimulator(angle=KNOWN.angle, angle_noise_sd_deg=2.0)
    strict = target(confidence=0.9)
    settings = BayesSettings(seed=0, max_simulations=120, max_verification_seeds=10)
    result = bayes(simulator(noisy), FACTORS, strict, verification_seeds="auto", settings=settings)
    limited, v = result["noise_limited"], result["verification"]
    assert limited is not None and limited["seeds"] == 10
    assert limited["working_tolerance"] == pytest.approx(achievable_tolerance(0.9, limited["noise_sd"], 10))
    # (1.83 + 1.28) x 2 / sqrt(10) = 2 deg at the true noise; the fitted noise of one draw is lower or higher
    assert limited["working_tolerance"] > 2 * strict.tolerance
    assert not v["met"] and v["tolerance_allowed"] <= limited["working_tolerance"]
    assert result["stopped"].startswith("noise-limited")
    assert result["simulations"]["used"] < 0.6 * settings.max_simulations
    assert true_angle(noisy, result) == pytest.approx(strict.value, abs=limited["working_tolerance"])


def test_the_achievable_tolerance_is_the_one_at_which_a_point_on_target_passes_with_the_stated_power():
    from fjfsim.calibration.target import achievable_tolerance, pass_probability_on_target

    for confidence, sd, seeds in [(0.9, 2.0, 10), (0.0, 0.8, 5), (0.95, 1.0, 20)]:
        tol = achievable_tolerance(confidence, sd, seeds)
        assert pass_probability_on_target(tol, confidence, sd, seeds) == pytest.approx(0.8, abs=1e-9)



def test_screening_runs_that_fail_at_one_factor_level_are_traced_to_that_level():
    """A soft fruit (shear modulus at the paper's 0.03 MPa) that cannot be simulated trustworthily: half the
    Plackett-Burman runs fail, the screening cannot be analysed, and the error names the level that every
    failed run (and no completed one) shares, with the setting that moves it."""

    def soft_fails(scene, scene_params, material, output_dir=None, **kw):
        if material["fjf"]["shear_modulus"] < 1e5:
            return {"complete": False, "error": "blown up: an overlap of 0.55 sphere radii"}
        return KNOWN(scene, scene_params, material, output_dir, **kw)

    soft_fails.check = KNOWN.check
    with pytest.raises(CalibrationError) as caught:
        paper(simulator(soft_fails), FACTORS, TARGET)
    message = str(caught.value)
    assert "screening analysis failed after 6 failed runs" in message
    assert "B (fjf.shear_modulus) = 30000, its low level" in message and "calibration.factors.B.low=" in message
    assert "D (" not in message  # a factor the failures do not share is not blamed
    assert caught.value.partial["simulations"]["used"] == 13


def test_a_target_just_beyond_the_factor_ranges_ends_with_the_factors_at_their_ends_named():
    """24.5 deg lies just below the known surface's lowest corner, 25.3 deg (A high, D and G low): too close for the
    surrogate to call it unreachable early, so the budget runs out; the stop then says which factors the
    closest point has at their range ends and that the target may lie outside the ranges."""
    result = bayes(simulator(Recording()), FACTORS, target(26.0), settings=BayesSettings(max_simulations=30))
    assert result["verification"]["met"] or "outside the factor ranges" not in (result.get("stopped") or "")
    result = bayes(simulator(Recording()), FACTORS, target(24.5), settings=BayesSettings(max_simulations=30))
    stopped = result["stopped"]
    assert stopped.startswith("simulation budget of 30 reached"), stopped
    assert "A at its high end" in stopped and "D at its low end" in stopped  # two of the three that lower it
    assert "the target may lie outside the factor ranges" in stopped


def test_a_point_the_surrogate_cannot_tell_from_a_part_done_verification_is_run_as_that_point():
    from fjfsim.calibration.bayesian import verification_twin

    # runs at the centre and at four corners of +/- 0.5: the surrogate knows the response near them
    x = np.vstack([np.zeros((4, 2)), [[0.5, 0.5], [-0.5, 0.5], [0.5, -0.5], [-0.5, -0.5]]])
    gp = GaussianProcess(noise_sd=0.3).fit(x, np.array([30.1, 29.8, 30.2, 29.9, 30.3, 29.7, 30.0, 30.1]))
    centre = (3, np.zeros(2), 20, 5)  # point 3, a 20-seed verification with 5 runs done
    # threshold: the SE of the difference of two 20-seed means, 0.3 sqrt(2 / 20) = 0.095
    assert verification_twin(gp, np.array([0.01, 0.0]), [centre], 0.3) == 3
    # the same predicted mean (within 0.04) far outside the runs: the surrogate cannot vouch for it (SD 0.23)
    far = np.array([2.0, 2.0])
    mu, cov = gp.predict(np.vstack([far, np.zeros(2)]), full_cov=True)
    assert abs(mu[0] - mu[1]) < 0.3 * math.sqrt(2 / 20)
    assert verification_twin(gp, far, [centre], 0.3) is None
    # with two twins, the verification nearest done takes it
    assert verification_twin(gp, np.array([0.01, 0.0]), [centre, (5, np.array([0.0, 0.01]), 20, 9)], 0.3) == 5
    # a larger verification resolves smaller differences: (0.2, 0.2) differs by 0.03 with its SD, within 20 seeds'
    # 0.095, beyond 2000 seeds' 0.0095
    assert verification_twin(gp, np.array([0.2, 0.2]), [centre], 0.3) == 3
    assert verification_twin(gp, np.array([0.2, 0.2]), [(3, np.zeros(2), 2000, 5)], 0.3) is None


def test_a_verification_the_noise_no_longer_lets_pass_is_resized_and_p_zero_never_takes_seeds():
    """The full-scale search (docs/calibration.md) began a 5-seed verification while its fitted noise was low; at
    the heap's 1.8 deg a 5-seed verification cannot show +/- 1.22 at 90 % (its e = 1.22 - t 1.8 / sqrt 5 < 0: P = 0,
    ceiling 0), yet "P >= 0.5 x ceiling" held (0 >= 0) and it took 3 more heaps. Here the surface is flat at 28.4 deg,
    1.45 below the target: a new 20-seed verification is not worth its seeds either (P ~ 0.05), so the part-done
    one was the only "eligible" option."""
    from fjfsim.calibration.bayesian import _Decision, _SearchState, _Seeds

    tgt = Target("angle_of_repose_deg", 29.85, 1.22, sd=1.0, n=3, confidence=0.9)
    rng = np.random.default_rng(0)
    x = 2 * rng.random((12, 2)) - 1
    gp = GaussianProcess(noise_sd=1.8).fit(x, 28.4 + 0.05 * rng.standard_normal(12))
    candidates = 2 * rng.random((64, 2)) - 1

    def search(seeds: _Seeds):
        state = _SearchState(None, None, [], None, [Fidelity("full")], tgt)
        at = state.index_of(np.zeros(2))
        state.runs[at][0].extend([28.3, 28.6])
        state.verify_count[at] = 5
        decision = _Decision(gp, state, BayesSettings(batch=2), tgt, seeds, 1.22, 1.8, candidates, rng)
        assert decision.tolerance(5) < 0  # a 5-seed verification cannot pass
        return state, decision

    # verification_seeds=auto: re-sized to the m of one begun now, then weighed as that
    state, decision = search(_Seeds(None, 5, 20))
    assert decision.new_seeds == 20 and state.resize(decision.tolerance, decision.new_seeds) == {0: [5, 20]}
    assert state.verify_count[0] == 20 and state.resize(decision.tolerance, 20) == {}  # once
    plan = decision.plan()
    assert plan.kind == "explore" or plan.p_pass > 0
    # verification_seeds=5 fixed: nothing to re-size to; a P of 0 is never eligible
    state, decision = search(_Seeds(5, 5, 5))
    assert state.resize(decision.tolerance, decision.new_seeds) == {}
    plan = decision.plan()
    assert plan.kind == "explore" and plan.p_pass == 0.0


def test_pooled_verification_runs_a_twin_as_the_part_done_point_it_cannot_be_told_from():
    # the 90 %-confidence search of docs/calibration_synthetic, which without pooling started a second verification
    # at a point 0.02 coded away from one with 18 of its 20 seeds done, and ended without a verification met
    small = Observable("repose", "angle_of_repose_deg", {"n_particles": 300}, "small")
    full = Observable("repose", "angle_of_repose_deg", {}, "full")
    synthetic = SyntheticSimulator(small_heap_offset_deg=-3.0, small_heap_noise_factor=2.5)
    result = bayes(simulator(synthetic, [small, full]), FACTORS, target(confidence=0.9),
                   fidelities=[Fidelity("small", 0.15), Fidelity("full")], verification_seeds="auto",
                   settings=BayesSettings(batch=2, candidates=512))
    steps = result["phases"]["iterations"]
    pooled = [s for s in steps if s["pooled_into"]]
    assert pooled
    runs_at = {}
    for step in steps:  # a pooled request ran at its twin's point, as that point's next seeds
        ran = [step["point"]] + [a["point"] for a in step["also"] if a["fidelity"] == "full"]
        for q in step["pooled_into"]:
            assert q in ran and runs_at.get(q, 0) > 0  # the twin's verification was part done
        for at in ran:
            runs_at[at] = runs_at.get(at, 0) + 1
    assert result["verification"]["met"]


def test_a_path_ending_within_the_tolerance_of_the_target_without_bracketing_it_goes_on_to_the_ccd():
    """The steepest ascent reaching its range's edge a little short of the target: within the target's tolerance
    that run is the central composite design's centre (the paper takes the path run nearest the target); outside it
    the target is unreachable."""
    with pytest.raises(TargetUnreachable) as info:
        paper(simulator(Recording()), FACTORS, target(60.0))
    path = np.asarray(info.value.partial["phases"]["steepest_ascent"]["mean"], float)
    top = float(np.nanmax(path))
    run = Recording()
    result = paper(simulator(run), FACTORS, target(top + 0.3, tolerance=0.5))
    ascent = result["phases"]["steepest_ascent"]
    assert ascent["bracket"] is None and ascent["ccd_centre_run"] == int(np.nanargmax(path))
    assert "within its tolerance 0.5" in ascent["reached_within_tolerance"]
    assert "ccd" in result["phases"] and run.calls > 17
    with pytest.raises(TargetUnreachable, match="not reached along the steepest-ascent path"):
        paper(simulator(Recording()), FACTORS, target(top + 0.3, tolerance=0.2))
