"""Calibration strategies on cheap synthetic simulators with known answers."""

import pytest

from fjfsim.batch import Observable
from fjfsim.calibration.simulator import Simulator, material_at
from fjfsim.calibration.strategies import (
    BayesSettings,
    CalibrationError,
    FactorSpec,
    MultiSettings,
    PaperSettings,
    TargetUnreachable,
    bayes,
    load_measurements,
    multi,
    observables_for,
    paper,
)
from fjfsim.calibration.synthetic import TABLE2, QuadraticModel, SyntheticSimulator
from fjfsim.materials import ParameterError

MATERIAL = {
    "fjf": {"density": 807.87, "poisson": 0.248, "shear_modulus": 4.65e5},
    "steel": {"density": 7850.0, "poisson": 0.3, "shear_modulus": 7.94e10},
    "fjf_fjf": {"restitution": 0.25, "static_friction": 0.48, "rolling_friction": 0.045},
    "fjf_steel": {"restitution": 0.35, "static_friction": 0.309, "rolling_friction": 0.035},
}
# The paper's Table 2, with Poisson's ratio kept below the incompressible limit 0.5 (configs/calibration/factors).
FACTORS = [FactorSpec(label, path, low, 0.49 if label == "A" else high, 0.35 if label == "A" else None)
           for label, (path, low, high) in TABLE2.items()]
ANGLE = Observable("repose", "angle_of_repose_deg")
TARGET = 29.85

# Only A, D and G matter (coded Table 2 units); a curved, noisy response.
KNOWN = SyntheticSimulator(
    angle=QuadraticModel(TABLE2, 33.0, {"A": -1.0, "D": 2.5, "G": 3.0}, {("D", "D"): -0.8, ("A", "D"): 0.4}),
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


def true_angle(synthetic, result):
    return synthetic.mean("repose", {}, result["material"])


def test_paper_workflow_finds_the_factors_and_a_setting_on_the_target():
    run = Recording()
    result = paper(simulator(run), FACTORS, TARGET)
    screening = result["phases"]["screening"]
    assert screening["chosen"] == ["A", "D", "G"] and set(screening["significant"]) == {"A", "D", "G"}
    assert result["phases"]["steepest_ascent"]["direction"] == "descent"  # the centre (33 deg) is above 29.85
    # The optimum lies on the target's level set of the true surface, the screened-out factors at their centres.
    assert true_angle(KNOWN, result) == pytest.approx(TARGET, abs=0.3)
    for spec in FACTORS:
        if spec.label not in "ADG":
            assert result["optimum"]["by_label"][spec.label] == pytest.approx(spec.factor().center)
    verification = result["verification"]
    assert verification["met"] and len(verification["responses"]) == 5 and verification["sd"] > 0
    # 13 screening + 4 new path runs (its first is the screening centre) + 19 new CCD runs + 5 verification.
    assert result["simulations"]["used"] == run.calls == 41
    assert result["model"]["summary"]["r2"] > 0.9
    material = result["material"]
    assert material["fjf_fjf"]["static_friction"] == pytest.approx(result["optimum"]["actual"]["fjf_fjf.static_friction"])


def test_bayes_hits_the_target_in_fewer_simulations_than_the_paper():
    synthetic = SyntheticSimulator()  # the paper-like surface, noise SD 0.8 deg
    used = {"paper": 0, "bayes": 0}
    for rep in range(3):
        result = bayes(simulator(synthetic, base_seed=1000 * rep), FACTORS, TARGET, settings=BayesSettings(seed=rep))
        assert result["verification"]["met"]
        assert abs(result["verification"]["mean"] - TARGET) <= 0.5
        assert true_angle(synthetic, result) == pytest.approx(TARGET, abs=1.0)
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


def test_a_second_strategy_reuses_the_first_ones_simulations(tmp_path):
    from fjfsim.calibration.store import ResultStore

    store = ResultStore(tmp_path / "r.sqlite")
    run = Recording()
    first = paper(Simulator(MATERIAL, ANGLE, run_fn=run, n_jobs=1, store=store), FACTORS, TARGET)
    calls = run.calls
    again = paper(Simulator(MATERIAL, ANGLE, run_fn=run, n_jobs=1, store=store), FACTORS, TARGET)
    assert run.calls == calls and again["simulations"]["from_store"] == first["simulations"]["used"]
    second = bayes(Simulator(MATERIAL, ANGLE, run_fn=run, n_jobs=1, store=store), FACTORS, TARGET)
    assert second["simulations"]["from_store"] >= 1  # the centre run (seed 0) is the screening's centre run


def measured(truth: dict, inclines=(25, 30, 35)) -> list[str]:
    material = material_at(MATERIAL, [TABLE2[k][0] for k in truth], list(truth.values()))
    angle = KNOWN.mean("repose", {}, material)
    rows = ["name,scene,observable,scene.incline_deg,value,tolerance",
            f"angle,repose,angle_of_repose_deg,,{angle},0.5"]
    rows += [f"flow_{a},groove,mass_flow_rate_kg_s,{a},{KNOWN.mean('groove', {'incline_deg': a}, material)},0.02"
             for a in inclines]
    return rows


def test_a_second_measurement_narrows_the_settings_that_fit(tmp_path):
    truth = {"A": 0.3, "D": 0.5, "G": 0.45}
    path = tmp_path / "measured.csv"
    path.write_text("# synthetic measurements\n" + "\n".join(measured(truth)) + "\n")
    measurements = load_measurements(path)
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
        assert joint["actual_min"][label] - 0.02 <= value <= joint["actual_max"][label] + 0.02
    assert result["optimum"]["by_label"]["G"] == pytest.approx(truth["G"], abs=0.03)
    assert set(result["verification"]) == {m.name for m in measurements}
    assert result["simulations"]["used"] == 4 * 20 + 4 * 5


# -- bad input: a clear message before any simulation ----------------------------------------------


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
    path = tmp_path / "m.csv"
    path.write_text("\n".join(measured({"A": 0.3, "D": 0.5, "G": 0.45})) + "\n")
    measurements = load_measurements(path)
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
        paper(simulator(run), FACTORS, 95)
    with pytest.raises(ParameterError, match="tolerance"):
        bayes(simulator(run), FACTORS, TARGET, tolerance=0)
    with pytest.raises(CalibrationError, match="verify_ratio"):
        bayes(simulator(run), FACTORS, TARGET, settings=BayesSettings(verify_ratio=2))
    with pytest.raises(KeyError, match="unknown scene 'heap'"):
        bayes(simulator(run, Observable("heap", "angle_of_repose_deg")), FACTORS, TARGET)
    assert run.calls == 0


@pytest.mark.parametrize("text, message", [
    ("", "is empty"),
    ("# only a comment\n", "is empty"),
    ("scene,observable,value,tolerance\n", "has a header but no measurements"),
    ("scene,observable,value\nrepose,angle_of_repose_deg,29.85\n", r"missing column\(s\) \['tolerance'\]"),
    ("scene,observable,value,tolerance\nrepose,angle_of_repose_deg,thirty,0.5\n", "row 2, column value: 'thirty' is not a number"),
    ("scene,observable,value,tolerance\nrepose,angle_of_repose_deg,29.85,-1\n", "tolerance must be > 0"),
    ("scene,observable,value,tolerance\nrepose,angle_of_repose_deg,120,0.5\n", r"outside the allowed range \(0, 90\)"),
    ("scene,observable,value,tolerance,colour\nrepose,angle_of_repose_deg,29.85,0.5,red\n", "unknown column"),
    ("scene,observable,value,tolerance\nrepose,angle_of_repose_deg,29.85,0.5,7\n", "more cells than columns"),
])
def test_empty_or_malformed_data_file(tmp_path, text, message):
    path = tmp_path / "m.csv"
    path.write_text(text)
    with pytest.raises(CalibrationError, match=message):
        load_measurements(path)


def test_missing_data_file(tmp_path):
    with pytest.raises(CalibrationError, match="cannot be read"):
        load_measurements(tmp_path / "nope.csv")


def test_unreachable_target_stops_before_the_central_composite_design():
    run = Recording()
    with pytest.raises(TargetUnreachable, match=r"not reached along the steepest-ascent path .* span \[") as info:
        paper(simulator(run), FACTORS, 60.0)
    low, high = info.value.reachable
    assert 20 < low < high < 45
    assert run.calls == 17  # screening and path only
    assert "ccd" not in info.value.partial["phases"] and info.value.partial["simulations"]["used"] == 17


def test_bayes_gives_up_on_an_unreachable_target():
    run = Recording()
    with pytest.raises(TargetUnreachable, match="looks unreachable") as info:
        bayes(simulator(run), FACTORS, 60.0)
    assert info.value.reachable[1] < 55 and run.calls <= 25


def test_multi_names_the_unreachable_measurement_and_its_interval(tmp_path):
    path = tmp_path / "m.csv"
    rows = measured({"A": 0.3, "D": 0.5, "G": 0.45})
    rows[1] = "angle,repose,angle_of_repose_deg,,60,0.5"  # far above anything the ranges give
    path.write_text("\n".join(rows) + "\n")
    measurements = load_measurements(path)
    run = Recording()
    with pytest.raises(TargetUnreachable, match=r"measurement angle = 60 is unreachable .* spans \[") as info:
        multi(simulator(run, observables_for(measurements, lambda scene: {})), FACTORS[:1] + FACTORS[3:4] + FACTORS[6:7],
              measurements)
    low, high = info.value.reachable
    assert 20 < low < high < 45 and "design" in info.value.partial["phases"]
    assert "verification" not in info.value.partial  # stopped before verifying anything
