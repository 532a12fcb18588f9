"""Calibration strategies on a :class:`~fjfsim.calibration.simulator.Simulator`.

* :func:`paper` -- the reference paper's workflow: Plackett-Burman screening of all factors,
  ANOVA, a steepest-ascent path along the significant ones, a rotatable central composite design
  in the bracket of the target, a second-order response surface, the setting that hits the target,
  verification runs there.
* :func:`bayes` -- Bayesian optimisation of the same problem with a Gaussian-process surrogate of
  the mean response and a fitted noise term (:mod:`fjfsim.calibration.gp`). Every run at a point is
  one of that point's verification seeds; each step adds a seed where a 5-seed verification is most
  likely to pass per simulation still needed (or explores), stopping when a verification passes.
* :func:`multi` -- several measurements at once (angle of repose plus groove flow rates at several
  inclines, from a measured-data file, :func:`load_measurements`): one design simulated for each
  measurement, a response surface each, the joint best fit, and an identifiability report (the set
  of settings that fit the angle alone, and how each further measurement narrows it).

Every strategy validates its inputs before the first simulation: factor ranges inside the engine's
physical limits (:class:`~fjfsim.materials.ParameterError`), designs with more runs than model
terms, the target inside its observable's domain, the data file. A target that turns out to be
unreachable once responses are known raises :class:`TargetUnreachable` with the reachable
interval, before any further simulation, carrying the phases run so far as ``partial``.

A strategy returns a JSON-ready dict (see :mod:`fjfsim.calibration.report` for the files written
from it): factors, phases (designs in coded and actual units, seeds, responses, analyses), the
fitted model, the optimum, the verification, the calibrated material and simulation counts.
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
from scipy import stats
from scipy.stats import qmc

from fjfsim.calibration.analysis import (
    CodedRegion,
    ResponseSurface,
    actual_coefficients,
    fit_response_surface,
    main_effects,
    reachable_interval,
    reduce_by_significance,
    screening_anova,
    solve_for_target,
)
from fjfsim.calibration.design import (
    Factor,
    FactorSpace,
    box_behnken,
    central_composite,
    plackett_burman,
    steepest_ascent_path,
)
from fjfsim.calibration.gp import GaussianProcess
from fjfsim.io.jsonable import json_ready as plain
from fjfsim.batch import Observable
from fjfsim.calibration.simulator import Simulator, material_at
from fjfsim.materials import ParameterError, check_count, check_range, materials_from_config

OBSERVABLE_DOMAINS = {
    "angle_of_repose_deg": {"low": 0.0, "high": 90.0, "low_open": True, "high_open": True},
    "mass_flow_rate_kg_s": {"low": 0.0, "low_open": True},
}
"""Physically possible values of known observables (check_range arguments)."""

_RNG_SAMPLES = 20000
"""Uniform samples of the region for feasible-set volumes."""


class CalibrationError(ValueError):
    """A calibration cannot proceed; ``partial`` holds the phases run so far (JSON-ready) or None."""

    def __init__(self, message: str, partial: dict | None = None):
        super().__init__(message)
        self.partial = partial


class TargetUnreachable(CalibrationError):
    """The target lies outside what the factor region gives; ``reachable`` is that interval."""

    def __init__(self, message: str, reachable: tuple[float, float], partial: dict | None = None):
        super().__init__(message, partial)
        self.reachable = tuple(float(v) for v in reachable)


# -- inputs ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FactorSpec:
    """A calibrated factor: a one-letter ``label`` (the paper's A-H), the material ``path`` it
    sets, and its screening range [low, high] (actual units) with an optional centre."""

    label: str
    path: str
    low: float
    high: float
    center: float | None = None

    def factor(self) -> Factor:
        center = None if self.center is None else float(self.center)
        return Factor(self.label, float(self.low), float(self.high), center)


def factors_from_config(section: Mapping, use: Sequence[str] | None = None) -> list[FactorSpec]:
    """Factors from a ``{label: {path, low, high[, center]}}`` mapping, in its order or in ``use``'s."""
    section = {str(k): dict(v) for k, v in dict(section).items()}
    labels = list(section) if use is None else [str(u) for u in use]
    unknown = [label for label in labels if label not in section]
    if unknown:
        raise CalibrationError(f"factors {unknown} are not in the factor table {list(section)}")
    specs = []
    for label in labels:
        entry = section[label]
        extra = set(entry) - {"path", "low", "high", "center"}
        if extra or not {"path", "low", "high"} <= set(entry):
            raise CalibrationError(f"factor {label}: needs path, low, high (and optionally center), "
                                   f"got {sorted(entry)}")
        specs.append(FactorSpec(label, str(entry["path"]), float(entry["low"]), float(entry["high"]),
                                None if entry.get("center") is None else float(entry["center"])))
    return specs


def validate_factors(factors: Sequence[FactorSpec], base_material: Mapping, minimum: int = 1) -> FactorSpace:
    """The factors' space, after checking their ranges against the engine's physical limits."""
    if len(factors) < minimum:
        raise CalibrationError(f"this strategy needs at least {minimum} factors, got {len(factors)}")
    paths = [f.path for f in factors]
    if len(set(paths)) != len(paths) or len({f.label for f in factors}) != len(factors):
        raise CalibrationError(f"factor labels and paths must be unique, got {[(f.label, f.path) for f in factors]}")
    try:
        space = FactorSpace(tuple(f.factor() for f in factors))
    except ValueError as exc:
        raise CalibrationError(f"bad factor range: {exc}") from None
    for spec, factor in zip(factors, space.factors):
        for level, value in (("low", factor.low), ("center", factor.center), ("high", factor.high)):
            check_physical(base_material, {spec.path: value}, f"factor {spec.label} ({spec.path}) {level}")
    return space


def check_physical(base_material: Mapping, values: Mapping[str, float], what: str) -> None:
    """Raise ParameterError (the engine's message, prefixed by ``what``) if the material with
    ``values`` set is outside physical limits; KeyError for an unknown path."""
    try:
        materials_from_config(material_at(base_material, list(values), list(values.values())))
    except ParameterError as exc:
        raise ParameterError(f"{what}: {exc}") from None


def check_target(observable_key: str, target: float, tolerance: float) -> tuple[float, float]:
    """Check a target and tolerance before any simulation; return them as floats."""
    domain = OBSERVABLE_DOMAINS.get(observable_key, {})
    target = check_range(f"target for {observable_key}", target, **domain)
    tolerance = check_range("tolerance", tolerance, 0.0, low_open=True)
    return target, tolerance


def _check_count(name: str, value, minimum: int) -> int:
    return check_count(name, value, minimum, CalibrationError)


def _check_design_fits(design: np.ndarray, labels: Sequence[str], what: str, screening: Sequence[str] | None = None):
    """Dry-run the analysis on a random response so a design with too few runs (or aliased terms)
    fails with the analysis library's own message, before simulating it."""
    response = 30.0 + np.random.default_rng(0).standard_normal(len(design))
    try:
        if screening is None:
            fit_response_surface(design, response, labels)
        else:
            screening_anova(design, response, labels, screening)
    except ValueError as exc:
        raise CalibrationError(f"{what}: {exc}") from None


# -- bookkeeping -----------------------------------------------------------------------------------


class _Tally:
    """Simulation counts of one strategy run on a simulator that may be shared."""

    def __init__(self, simulator: Simulator):
        self.simulator = simulator
        self.keys0 = set(simulator.used_keys)
        self.new0, self.hits0, self.failed0 = simulator.new_simulations, simulator.store_hits, len(simulator.failures)

    def counts(self) -> dict:
        s = self.simulator
        return {
            "used": len(s.used_keys - self.keys0),
            "new": s.new_simulations - self.new0,
            "from_store": s.store_hits - self.hits0,
            "failed": len(s.failures) - self.failed0,
        }

    def failures(self) -> list[dict]:
        return [asdict(f) for f in self.simulator.failures[self.failed0:]]


def _run(simulator: Simulator, paths, actual: np.ndarray, replicates: int, observable: str | None = None,
         seed_offset: int = 0) -> dict:
    result = simulator.evaluate(paths, actual, replicates, observable, seed_offset)
    responses = result["responses"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all replicates of a run failed: NaN mean
        mean = np.nanmean(responses, axis=1)
    return {"actual": actual, "seeds": result["seeds"], "responses": responses, "mean": mean,
            "failed_runs": [int(i) for i in np.flatnonzero(np.isnan(mean))]}


def _verification(simulator: Simulator, paths, point: np.ndarray, seeds: int, target: float, tolerance: float,
                  observable: str | None = None, predicted: float | None = None) -> dict:
    run = simulator.evaluate(paths, point[None, :], seeds, observable)
    values = run["responses"][0]
    ok = values[np.isfinite(values)]
    if len(ok) < 2:
        raise CalibrationError(f"verification failed: only {len(ok)} of {seeds} runs at the optimum completed "
                               f"({[f.error for f in run['failures']]})")
    mean, sd = float(ok.mean()), float(ok.std(ddof=1))
    error = mean - target
    return {
        "seeds": run["seeds"][0], "responses": values, "completed": int(len(ok)), "mean": mean, "sd": sd,
        "error": error, "relative_error_pct": 100 * error / target, "predicted": predicted,
        "target": target, "tolerance": tolerance, "met": bool(abs(error) <= tolerance and len(ok) == seeds),
    }


def _factor_table(factors: Sequence[FactorSpec], space: FactorSpace) -> list[dict]:
    return [{"label": s.label, "path": s.path, "low": f.low, "center": f.center, "high": f.high}
            for s, f in zip(factors, space.factors)]


def _surface_dict(surface: ResponseSurface, space: FactorSpace | None = None) -> dict:
    out = {"terms": list(surface.term_names), "coefficients_coded": surface.coded_coefficients,
           "anova": surface.anova, "summary": surface.summary}
    if space is not None:
        out["coefficients_actual"] = actual_coefficients(surface, space)
    return out


# -- (a) the paper's workflow ----------------------------------------------------------------------


@dataclass(frozen=True)
class PaperSettings:
    """Settings of :func:`paper` (the ``calibration`` config section, less the shared keys)."""

    n_dummy: int = 3
    """Dummy columns of the Plackett-Burman design (the paper: I, J, K)."""
    n_center_screening: int = 1
    screening_replicates: int = 1
    alpha: float = 0.05
    """Significance level of the screening ANOVA and of the model reduction."""
    min_factors: int = 2
    max_factors: int = 3
    ascent_step: float = 0.25
    """Coded step of the steepest-ascent path for the factor with the largest effect."""
    ascent_steps: int = 4
    ccd_alpha: str | float = "rotatable"
    ccd_center: int = 6
    ccd_replicates: int = 1
    reduce_model: bool = True
    """Backward elimination of non-significant terms (hierarchical) before solving for the target."""


def paper(simulator: Simulator, factors: Sequence[FactorSpec], target: float, *, tolerance: float = 0.5,
          observable: str | None = None, verification_seeds: int = 5,
          settings: PaperSettings = PaperSettings()) -> dict:
    """The paper's workflow end to end (see the module docstring); returns the result dict."""
    s = settings
    obs = simulator.observable(observable)
    target, tolerance = check_target(obs.key, target, tolerance)
    space = validate_factors(factors, simulator.base_material, minimum=2)
    paths, labels = [f.path for f in factors], [f.label for f in factors]
    k = len(factors)
    _check_count("verification_seeds", verification_seeds, 2)
    _check_count("screening_replicates", s.screening_replicates, 1)
    _check_count("ccd_replicates", s.ccd_replicates, 1)
    _check_count("ascent_steps", s.ascent_steps, 1)
    if not 0 < s.alpha < 1:
        raise CalibrationError(f"alpha must be in (0, 1), got {s.alpha}")
    if not (math.isfinite(s.ascent_step) and s.ascent_step > 0):
        raise CalibrationError(f"ascent_step must be positive, got {s.ascent_step}")
    _check_count("min_factors", s.min_factors, 2)
    if not s.min_factors <= s.max_factors <= k:
        raise CalibrationError(f"need 2 <= min_factors <= max_factors <= {k} factors, got {s.min_factors}, "
                               f"{s.max_factors}")
    dummies = [f"dummy{i + 1}" for i in range(_check_count("n_dummy", s.n_dummy, 0))]
    try:
        pb = plackett_burman(k, len(dummies), _check_count("n_center_screening", s.n_center_screening, 0))
        ccd_designs = {n: central_composite(n, s.ccd_alpha, _check_count("ccd_center", s.ccd_center, 0))
                       for n in range(s.min_factors, s.max_factors + 1)}
    except ValueError as exc:
        raise CalibrationError(f"bad design settings: {exc}") from None
    _check_design_fits(pb, labels + dummies, "screening design (Plackett-Burman)", screening=labels)
    for n, design in ccd_designs.items():
        _check_design_fits(design, [f"x{i}" for i in range(n)], f"central composite design of {n} factors")
    pb_actual = space.to_actual(pb[:, :k])
    simulator.check(paths, pb_actual)

    tally = _Tally(simulator)
    result = {"strategy": "paper", "observable": _observable_dict(obs), "target": target, "tolerance": tolerance,
              "factors": _factor_table(factors, space), "settings": asdict(s), "phases": {}}
    centre = np.array([f.center for f in space.factors])

    def partial() -> dict:
        return plain(result | {"simulations": tally.counts(), "failures": tally.failures()})

    # 1. screening
    run = _run(simulator, paths, pb_actual, s.screening_replicates)
    ok = np.isfinite(run["mean"])
    design_labels = labels + dummies
    try:
        anova = screening_anova(pb[ok], run["mean"][ok], design_labels, labels)
    except ValueError as exc:
        raise CalibrationError(f"screening analysis failed after {len(run['failed_runs'])} failed runs: {exc}",
                               partial()) from None
    factorial = ok & np.any(pb != 0, axis=1)
    effects = main_effects(pb[factorial], run["mean"][factorial], design_labels)
    p_values = {row["source"]: row["p_value"] for row in anova}
    ranked = sorted(labels, key=lambda lab: (p_values[lab] if p_values[lab] is not None else 0.0, -abs(effects[lab])))
    significant = [lab for lab in ranked if p_values[lab] is not None and p_values[lab] < s.alpha]
    chosen = ranked[: max(s.min_factors, min(len(significant), s.max_factors))]
    chosen = [lab for lab in labels if lab in chosen]  # keep the table order
    result["phases"]["screening"] = {
        "design": "Plackett-Burman", "labels": design_labels, "coded": pb, **run, "anova": anova,
        "main_effects": effects, "significant": significant, "chosen": chosen,
    }

    # 2. steepest ascent from the centre, toward the target
    centre_rows = ok & np.all(pb == 0, axis=1)
    centre_response = float(run["mean"][centre_rows].mean()) if centre_rows.any() else float(run["mean"][ok].mean())
    direction = 1.0 if centre_response < target else -1.0
    idx = [labels.index(lab) for lab in chosen]
    effect = np.array([effects[lab] for lab in chosen])
    unit = effect / np.max(np.abs(effect))
    coded_step = np.zeros(k)
    coded_step[idx] = direction * s.ascent_step * unit
    path_coded = steepest_ascent_path(np.zeros(k), coded_step, s.ascent_steps)
    path_actual = space.to_actual(path_coded)
    run_path = _run(simulator, paths, path_actual, s.screening_replicates)
    y_path = run_path["mean"]
    ascent = {"direction": "ascent" if direction > 0 else "descent", "centre_response": centre_response,
              "coded_step": coded_step, "coded": path_coded, **run_path}
    result["phases"]["steepest_ascent"] = ascent
    finite = np.flatnonzero(np.isfinite(y_path))
    crossing = next((int(a) for a, b in zip(finite, finite[1:]) if (y_path[a] - target) * (y_path[b] - target) <= 0),
                    None)
    if crossing is None:
        seen = np.concatenate([run["mean"][ok], y_path[finite]])
        interval = (float(seen.min()), float(seen.max()))
        raise TargetUnreachable(
            f"target {target:g} is not reached along the steepest-ascent path over the factor ranges: the "
            f"screening and path responses span [{interval[0]:.4g}, {interval[1]:.4g}]; widen the ranges of "
            f"{', '.join(chosen)} or check the target", interval, partial())
    pair = [crossing, int(finite[list(finite).index(crossing) + 1])]
    best = min(pair, key=lambda j: abs(y_path[j] - target))
    ascent |= {"bracket": pair, "ccd_centre_run": best}

    # 3. central composite design around the best path point, one path step either side
    step_actual = np.abs(coded_step[idx]) * np.array([space.factors[i].half_range for i in idx])
    min_half = 0.25 * s.ascent_step * np.array([space.factors[i].half_range for i in idx])
    ccd_centre = path_actual[best, idx]
    ccd_half = np.maximum(step_actual, min_half)
    design = ccd_designs[len(chosen)]
    alpha = float(np.max(np.abs(design)))
    notes = []
    for n, i in enumerate(idx):
        half = _largest_physical_half_range(simulator.base_material, paths[i], ccd_centre[n], ccd_half[n], alpha)
        if half < ccd_half[n]:
            notes.append(f"{labels[i]}: half range cut from {ccd_half[n]:.4g} to {half:.4g} so that the axial runs "
                         f"(+/-{alpha:.3g}) stay within physical limits")
            ccd_half[n] = half
    ccd_space = FactorSpace(tuple(Factor(labels[i], c - h, c + h, c) for i, c, h in zip(idx, ccd_centre, ccd_half)))
    ccd_actual = np.tile(centre, (len(design), 1))
    ccd_actual[:, idx] = ccd_space.to_actual(design)
    run_ccd = _run(simulator, paths, ccd_actual, s.ccd_replicates)
    ok_ccd = np.isfinite(run_ccd["mean"])
    ccd_phase = {"design": f"central composite ({s.ccd_alpha}, alpha {alpha:.4g}, {s.ccd_center} centre runs)",
                 "labels": chosen, "coded": design, "levels": _levels(ccd_space, alpha), "notes": notes, **run_ccd}
    result["phases"]["ccd"] = ccd_phase
    try:
        full = fit_response_surface(design[ok_ccd], run_ccd["mean"][ok_ccd], chosen)
    except ValueError as exc:
        raise CalibrationError(f"response-surface fit failed ({len(run_ccd['failed_runs'])} failed runs): {exc}",
                               partial()) from None
    model = full
    if s.reduce_model and full.summary["std_dev"] > 0:
        reduced = reduce_by_significance(full, s.alpha)
        model = reduced if reduced.terms else full
    ccd_phase |= {"full_quadratic": _surface_dict(full, ccd_space),
                  "model": _surface_dict(model, ccd_space) | {"reduced": model is not full}}
    result["model"] = ccd_phase["model"]

    # 4. the setting that hits the target: inside the factorial cube, else out to the axial runs
    solution = None
    for region in (CodedRegion("box", 1.0), CodedRegion("box", alpha)):
        try:
            solution = solve_for_target(model, target, region)
            break
        except ValueError:
            continue
    if solution is None:
        interval = reachable_interval(model, CodedRegion("box", alpha))
        raise TargetUnreachable(
            f"target {target:g} is unreachable in the central composite region (|x_i| <= {alpha:.3g}): the response "
            f"surface spans [{interval[0]:.4g}, {interval[1]:.4g}]", interval, partial())
    optimum = centre.copy()
    optimum[idx] = ccd_space.to_actual(solution.coded)
    result["optimum"] = {
        "coded": dict(zip(chosen, solution.coded)), "actual": dict(zip(paths, optimum)),
        "by_label": dict(zip(labels, optimum)), "predicted": solution.predicted, "region": solution.region,
        "reachable_interval": solution.reachable,
    }
    result["verification"] = _verification(simulator, paths, optimum, verification_seeds, target, tolerance,
                                           predicted=solution.predicted)
    result["material"] = material_at(simulator.base_material, paths, optimum)
    result["simulations"] = tally.counts()
    result["failures"] = tally.failures()
    return plain(result)


def _levels(space: FactorSpace, alpha: float) -> dict:
    coded = np.array([-alpha, -1.0, 0.0, 1.0, alpha])
    return {"coded": coded, **{f.name: f.to_actual(coded) for f in space.factors}}


def _largest_physical_half_range(base: Mapping, path: str, centre: float, half: float, alpha: float) -> float:
    """``half``, or the largest h < half with centre +/- alpha h physically valid (bisection)."""

    def valid(h: float) -> bool:
        try:
            for value in (centre - alpha * h, centre + alpha * h):
                materials_from_config(material_at(base, [path], [value]))
            return True
        except ParameterError:
            return False

    if valid(half):
        return float(half)
    low, high = 0.0, half
    for _ in range(40):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if valid(mid) else (low, mid)
    return float(low * 0.999)


# -- (b) Bayesian optimisation ---------------------------------------------------------------------


@dataclass(frozen=True)
class BayesSettings:
    """Settings of :func:`bayes`."""

    n_init: int = 3
    """Initial runs: the centre twice (two seeds: a first estimate of the noise, and the first two
    verification seeds there), then a Latin hypercube of ``n_init - 2`` points over the coded box."""
    replicates: int = 1
    """Seeds per exploration run."""
    max_simulations: int = 60
    verify_ratio: float = 0.5
    """Add verification seeds at a point once P(its verification passes) >= verify_ratio x the best
    P(pass) the noise allows for the seeds it still needs."""
    centre_weight: float = 0.02
    """Preference for settings near the centre of the ranges among equally good ones."""
    candidates: int = 2048
    noise_sd: float | None = None
    """Seed-to-seed SD of the response; None: fitted by the Gaussian process."""
    verify_batch: int = 1
    """Verification seeds added to a point at a time (2 keeps both local cores busy, at the price of
    a seed more where a verification turns out to fail)."""
    seed: int = 0
    """Seed of the initial design and of the candidate points (not of the simulations)."""


def bayes(simulator: Simulator, factors: Sequence[FactorSpec], target: float, *, tolerance: float = 0.5,
          observable: str | None = None, verification_seeds: int = 5,
          settings: BayesSettings = BayesSettings()) -> dict:
    """Gaussian-process Bayesian optimisation of |mean response - target| (see the module docstring).

    Every point x keeps the simulator's seed sequence: its j-th run uses seed ``base_seed + j``, so
    its first ``verification_seeds`` (n) runs are its verification, whatever the step that asked for
    them; it is judged once, when it has n runs: passed (the search ends) or failed (never verified
    again, its runs stay in the surrogate). Each step fits the GP to every run so far and scores, for
    each point with m < n runs (sum S) and for the best new point, the probability that its n-seed
    verification passes,

        P = Phi((T + tol - M) / s) - Phi((T - tol - M) / s),
        M = (S + r mu) / n,  s^2 = (r^2 sigma^2 + r sigma_n^2) / n^2,  r = n - m

    (mu, sigma: the GP's latent mean and SD there; sigma_n: its noise SD), less ``centre_weight``
    |x|^2 / k for a new point. Points whose P reaches ``verify_ratio`` times its noise-limited
    ceiling 2 Phi(n tol / (sigma_n sqrt(r))) - 1 are eligible; the one with the largest P / r (chance
    of a pass per simulation still needed) gets ``verify_batch`` more seeds. Without an eligible
    point, the search explores: ``replicates`` runs where the expected gain in closeness to the
    target is largest.
    """
    s = settings
    obs = simulator.observable(observable)
    target, tolerance = check_target(obs.key, target, tolerance)
    space = validate_factors(factors, simulator.base_material, minimum=1)
    paths, labels, k = [f.path for f in factors], [f.label for f in factors], len(factors)
    n_verify = _check_count("verification_seeds", verification_seeds, 2)
    _check_count("replicates", s.replicates, 1)
    _check_count("n_init", s.n_init, 3)
    _check_count("candidates", s.candidates, 16)
    if _check_count("max_simulations", s.max_simulations, 1) < s.n_init * s.replicates + n_verify:
        raise CalibrationError(f"max_simulations {s.max_simulations} cannot hold the initial design "
                               f"({s.n_init} x {s.replicates}) and one verification ({n_verify})")
    _check_count("verify_batch", s.verify_batch, 1)
    if not 0 < s.verify_ratio <= 1:
        raise CalibrationError(f"verify_ratio must be in (0, 1], got {s.verify_ratio}")
    if s.noise_sd is not None:
        check_range("noise_sd", s.noise_sd, 0.0, low_open=True)
    rng = np.random.default_rng(s.seed)
    init = np.vstack([np.zeros((2, k)), 2 * qmc.LatinHypercube(d=k, rng=rng).random(s.n_init - 2) - 1])
    simulator.check(paths, space.to_actual(np.vstack([init, -np.ones(k), np.ones(k)])))

    tally = _Tally(simulator)
    result = {"strategy": "bayes", "observable": _observable_dict(obs), "target": target, "tolerance": tolerance,
              "factors": _factor_table(factors, space), "settings": asdict(s), "phases": {}}

    def partial() -> dict:
        return plain(result | {"simulations": tally.counts(), "failures": tally.failures()})

    points: list[np.ndarray] = []       # coded points run, one entry per distinct point
    runs: list[list[float]] = []        # responses at each point in seed order (NaN: failed)
    judged: dict[int, dict] = {}        # verifications of points with n runs, by point

    def index_of(coded: np.ndarray) -> int | None:
        return next((i for i, q in enumerate(points) if np.max(np.abs(q - coded)) < 1e-9), None)

    def simulate(coded: np.ndarray, count: int) -> tuple[int, np.ndarray]:
        at = index_of(coded)
        if at is None:
            points.append(coded)
            runs.append([])
            at = len(points) - 1
        values = simulator(paths, space.to_actual(points[at][None, :]), count, seed_offset=len(runs[at]))[0]
        runs[at].extend(float(v) for v in values)
        return at, values

    def judge(at: int, predicted: float) -> dict | None:
        if at in judged or len(runs[at]) < n_verify or not np.all(np.isfinite(runs[at][:n_verify])):
            return None  # not yet, already, or never: a failed run there means its verification cannot pass
        judged[at] = _verification(simulator, paths, space.to_actual(points[at]), n_verify, target, tolerance,
                                   predicted=predicted)  # its n runs are done: read back, nothing simulated
        return judged[at]

    run0 = _run(simulator, paths, space.to_actual(init), s.replicates)
    for coded, ys in zip(init, run0["responses"]):
        at = index_of(coded)
        if at is None:
            points.append(coded)
            runs.append([])
            at = len(points) - 1
        runs[at].extend(float(v) for v in ys)  # a repeated row ran with the next seeds
    result["phases"]["initial_design"] = {"design": "centre x 2 + Latin hypercube", "coded": init, **run0}
    iterations: list[dict] = []
    result["phases"]["iterations"] = iterations
    verification, verified_at = None, None
    gp = None
    while True:
        used = tally.counts()["used"]
        obs_x = np.array([p for p, ys in zip(points, runs) for y in ys if np.isfinite(y)])
        obs_y = np.array([y for ys in runs for y in ys if np.isfinite(y)])
        if len(obs_y) < 2:
            raise CalibrationError(f"only {len(obs_y)} simulations completed; cannot fit the surrogate", partial())
        gp = GaussianProcess(noise_sd=s.noise_sd, seed=s.seed).fit(obs_x, obs_y,
                                                                    theta0=None if gp is None else gp.theta_)
        noise = max(gp.fitted_noise_sd, 1e-9)
        candidates = np.vstack([2 * qmc.Sobol(d=k, rng=rng).random(s.candidates) - 1, np.array(points)])
        mean_c, sd_c = gp.predict(candidates)
        if len(obs_y) >= 2 * k + 2 and _log_p_within(mean_c, 2 * sd_c, target, tolerance).max() < math.log(1e-6):
            interval = (float(mean_c.min()), float(mean_c.max()))
            raise TargetUnreachable(
                f"target {target:g} looks unreachable over the factor ranges: after {used} simulations the "
                f"surrogate's mean spans [{interval[0]:.4g}, {interval[1]:.4g}], and even with its uncertainty "
                f"doubled P(|response - target| <= {tolerance:g}) < 1e-6 everywhere", interval, partial())

        def ceiling(remaining: int) -> float:
            return 2 * stats.norm.cdf(tolerance * n_verify / (noise * math.sqrt(remaining))) - 1

        penalty = lambda x: s.centre_weight * np.sum(np.atleast_2d(x) ** 2, axis=1) / k  # noqa: E731

        def pass_score(x: np.ndarray) -> np.ndarray:
            m, sd = gp.predict(x)
            return _log_p_within(m, np.sqrt(sd**2 + noise**2 / n_verify), target, tolerance) - penalty(x)

        # options: (P(pass), runs still needed, point index or None for a new point, coded point)
        options = []
        for at, ys in enumerate(runs):
            values = np.array(ys[:n_verify])
            if len(values) >= n_verify or not np.all(np.isfinite(values)):
                continue  # judged, or a failed run there: its verification cannot pass
            r = n_verify - len(values)
            m, sd = gp.predict(points[at])
            p = _p_within((values.sum() + r * m) / n_verify, np.sqrt(r * r * sd**2 + r * noise**2) / n_verify,
                          target, tolerance)
            options.append((float(p[0]), r, at, points[at]))
        fresh = _maximise(pass_score, candidates[np.argsort(pass_score(candidates))[-8:]], rng)
        if index_of(fresh) is None:
            m, sd = gp.predict(fresh)
            p = _p_within(m, np.sqrt(sd**2 + noise**2 / n_verify), target, tolerance)
            options.append((float(p[0]), n_verify, None, fresh))
        eligible = [o for o in options if o[0] >= s.verify_ratio * ceiling(o[1])]
        if eligible:
            p_pass, remaining, at, proposal = max(eligible, key=lambda o: o[0] / o[1])
            kind, count, p_ceiling = "verify", min(s.verify_batch, remaining), ceiling(remaining)
        else:
            best_distance = float(np.min(np.abs(gp.predict(np.array(points))[0] - target)))

            def improvement_score(x: np.ndarray) -> np.ndarray:
                m, sd = gp.predict(x)
                return np.log(_expected_improvement(m - target, sd, best_distance) + 1e-300) - penalty(x)

            proposal = _maximise(improvement_score, candidates[np.argsort(improvement_score(candidates))[-8:]], rng)
            at = index_of(proposal)
            remaining = n_verify - (0 if at is None else min(len(runs[at]), n_verify))
            m, sd = gp.predict(proposal)
            p_pass = float(_p_within(m, np.sqrt(sd**2 + noise**2 / n_verify), target, tolerance)[0])
            kind, count, p_ceiling = "explore", s.replicates, ceiling(max(remaining, 1))
        if used + count > s.max_simulations:
            break
        m, sd = gp.predict(proposal)
        step = {"simulations_before": used, "coded": dict(zip(labels, proposal)), "gp_mean": float(m[0]),
                "gp_sd": float(sd[0]), "noise_sd": noise, "p_pass": p_pass, "p_pass_ceiling": p_ceiling, "kind": kind}
        at, values = simulate(proposal, count)
        step |= {"point": at, "runs_at_point": len(runs[at]), "responses": values, "new_responses": values}
        judged_now = judge(at, float(m[0]))
        if judged_now is not None:
            step |= {"verification_mean": judged_now["mean"], "met": judged_now["met"]}
        iterations.append(step)
        if judged_now is not None and judged_now["met"]:
            verification, verified_at = judged_now, points[at]
            break
    if verification is None:
        result["stopped"] = f"simulation budget of {s.max_simulations} reached before a verification passed"
        if judged:  # report the closest verification that was made
            at = min(judged, key=lambda i: abs(judged[i]["error"]))
            verification, verified_at = judged[at], points[at]
    result["verifications"] = [{"point": at, "coded": dict(zip(labels, points[at])), **v} for at, v in judged.items()]
    optimum_coded = (verified_at if verified_at is not None
                     else np.array(points)[np.argmin(np.abs(gp.predict(np.array(points))[0] - target))])
    optimum = space.to_actual(optimum_coded)
    near_set = _gp_near_optimal(gp, space, labels, target, tolerance, rng)
    result["model"] = {"kind": "gaussian process", "kernel": "constant + ARD linear + ARD Matern 5/2 + white noise",
                       "length_scales_coded": dict(zip(labels, gp.length_scales)),
                       "linear_weights": dict(zip(labels, gp.linear_weights)), "noise_sd": gp.fitted_noise_sd,
                       "training_simulations": int(sum(np.isfinite(y) for ys in runs for y in ys)),
                       "near_optimal_set": near_set}
    result["optimum"] = {"coded": dict(zip(labels, optimum_coded)), "actual": dict(zip(paths, optimum)),
                         "by_label": dict(zip(labels, optimum)), "predicted": float(gp.predict(optimum_coded)[0][0])}
    result["verification"] = verification
    result["material"] = material_at(simulator.base_material, paths, optimum)
    result["simulations"] = tally.counts()
    result["failures"] = tally.failures()
    return plain(result)


def _expected_improvement(offset: np.ndarray, sd: np.ndarray, best: float) -> np.ndarray:
    """E[max(0, best - |Z|)] for Z ~ N(offset, sd^2): the expected gain in closeness to the target.

    = best (Phi(b+) - Phi(b-)) - (E[Z; 0 < Z < best] - E[Z; -best < Z < 0]), with
    E[Z; u < Z < v] = m (Phi(bv) - Phi(bu)) + s (phi(bu) - phi(bv)) and b. = (. - m) / s."""
    m = np.asarray(offset, dtype=float)
    sd = np.maximum(np.asarray(sd, dtype=float), 1e-12)
    z = {v: (v - m) / sd for v in (-best, 0.0, best)}
    cdf = {v: stats.norm.cdf(b) for v, b in z.items()}
    pdf = {v: stats.norm.pdf(b) for v, b in z.items()}

    def partial_mean(u, v):
        return m * (cdf[v] - cdf[u]) + sd * (pdf[u] - pdf[v])

    value = best * (cdf[best] - cdf[-best]) - (partial_mean(0.0, best) - partial_mean(-best, 0.0))
    return np.maximum(value, 0.0)


def _p_within(mean: np.ndarray, sd: np.ndarray, target: float, tolerance: float) -> np.ndarray:
    """P(|Z - target| <= tolerance) for Z ~ N(mean, sd^2)."""
    return np.exp(_log_p_within(mean, sd, target, tolerance))


def _log_p_within(mean: np.ndarray, sd: np.ndarray, target: float, tolerance: float) -> np.ndarray:
    """log P(|Z - target| <= tolerance), accurate far in the tails (where P underflows)."""
    sd = np.maximum(np.asarray(sd, dtype=float), 1e-12)
    a = (target - tolerance - np.asarray(mean, dtype=float)) / sd
    b = (target + tolerance - np.asarray(mean, dtype=float)) / sd
    upper = a > 0  # both bounds above the mean: P = sf(a) - sf(b)
    lower = b < 0  # both below: P = cdf(b) - cdf(a)
    with np.errstate(divide="ignore"):
        log_p = np.log(np.maximum(stats.norm.cdf(b) - stats.norm.cdf(a), 1e-300))
        hi = stats.norm.logsf(a) + np.log1p(-np.exp(np.minimum(stats.norm.logsf(b) - stats.norm.logsf(a), -1e-300)))
        lo = stats.norm.logcdf(b) + np.log1p(-np.exp(np.minimum(stats.norm.logcdf(a) - stats.norm.logcdf(b), -1e-300)))
    return np.where(upper, hi, np.where(lower, lo, log_p))


def _maximise(score: Callable, starts: np.ndarray, rng: np.random.Generator, radius: float = 1.0,
              per_start: int = 64) -> np.ndarray:
    """Best point of ``score`` (vectorised over rows) in the box |x_i| <= radius: a pattern search
    from each start with Gaussian steps of shrinking size, all points of a round scored at once."""
    starts = np.atleast_2d(starts)
    values = score(starts)
    for step in (0.3, 0.1, 0.03, 0.01):
        trial = np.clip(np.repeat(starts, per_start, axis=0) + step * rng.standard_normal(
            (len(starts) * per_start, starts.shape[1])), -radius, radius)
        trial_values = score(trial).reshape(len(starts), per_start)
        best = np.argmax(trial_values, axis=1)
        better = trial_values[np.arange(len(starts)), best] > values
        starts = np.where(better[:, None], trial.reshape(len(starts), per_start, -1)[np.arange(len(starts)), best],
                          starts)
        values = np.maximum(values, trial_values[np.arange(len(starts)), best])
    return starts[int(np.argmax(values))]


def _gp_near_optimal(gp: GaussianProcess, space: FactorSpace, labels, target, tolerance, rng) -> dict:
    """The spread of settings the surrogate's mean puts within the tolerance of the target."""
    x = CodedRegion("box", 1.0).sample(_RNG_SAMPLES, len(labels), rng)
    mean, _ = gp.predict(x)
    return _spread(x[np.abs(mean - target) <= tolerance], space, labels)


def _spread(coded: np.ndarray, space: FactorSpace, labels) -> dict:
    """Volume fraction of the coded box and per-factor ranges (actual units) of sampled points."""
    out = {"volume_fraction": len(coded) / _RNG_SAMPLES, "sample_count": int(len(coded))}
    if len(coded):
        actual = space.to_actual(coded)
        out |= {"actual_min": dict(zip(labels, actual.min(axis=0))),
                "actual_max": dict(zip(labels, actual.max(axis=0))),
                "coded_sd": dict(zip(labels, coded.std(axis=0)))}
    return out


# -- (c) several measurements at once --------------------------------------------------------------


@dataclass(frozen=True)
class Measurement:
    """One measured value: ``observable`` (results key) of ``scene`` run with ``scene_params``
    (overrides of the scene's defaults), measured ``value`` and the accepted mismatch ``tolerance``."""

    name: str
    scene: str
    observable: str
    value: float
    tolerance: float
    scene_params: dict = field(default_factory=dict)


REQUIRED_COLUMNS = ("scene", "observable", "value", "tolerance")


def load_measurements(path: str | Path) -> list[Measurement]:
    """Measurements from a CSV file (``#`` lines are comments).

    Columns: ``scene``, ``observable``, ``value``, ``tolerance`` (absolute, in the observable's
    units), optionally ``name`` and any number of ``scene.<param>`` columns (numbers; an empty cell
    leaves the scene default), e.g. ``scene.incline_deg``. Raises CalibrationError naming the file,
    row and column of the first problem."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise CalibrationError(f"measured-data file {path} cannot be read: {exc.strerror or exc}") from None
    lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise CalibrationError(f"measured-data file {path} is empty: it needs a header row "
                               f"({', '.join(REQUIRED_COLUMNS)}, ...) and at least one measurement")
    reader = csv.DictReader(io.StringIO("\n".join(lines)))
    columns = [c.strip() for c in (reader.fieldnames or [])]
    missing = [c for c in REQUIRED_COLUMNS if c not in columns]
    if missing:
        raise CalibrationError(f"measured-data file {path}: missing column(s) {missing}; found {columns}")
    unknown = [c for c in columns if c not in REQUIRED_COLUMNS + ("name",) and not c.startswith("scene.")]
    if unknown:
        raise CalibrationError(f"measured-data file {path}: unknown column(s) {unknown}; allowed: "
                               f"{list(REQUIRED_COLUMNS)}, name, scene.<param>")
    measurements = []
    for number, raw in enumerate(reader, start=2):
        row = {k.strip(): (v or "").strip() for k, v in raw.items() if k is not None}
        if None in raw:
            raise CalibrationError(f"measured-data file {path}, row {number}: more cells than columns")
        where = f"measured-data file {path}, row {number}"
        if not row["scene"] or not row["observable"]:
            raise CalibrationError(f"{where}: scene and observable must be given")
        numbers = {}
        for column in ("value", "tolerance"):
            numbers[column] = _number(row[column], f"{where}, column {column}")
        if numbers["tolerance"] <= 0:
            raise CalibrationError(f"{where}: tolerance must be > 0, got {numbers['tolerance']}")
        try:
            check_target(row["observable"], numbers["value"], numbers["tolerance"])
        except ParameterError as exc:
            raise CalibrationError(f"{where}: {exc}") from None
        params = {c[len("scene."):]: _number(row[c], f"{where}, column {c}") for c in columns
                  if c.startswith("scene.") and row.get(c)}
        name = row.get("name") or "_".join([row["observable"]] + [f"{k}{v:g}" for k, v in params.items()])
        measurements.append(Measurement(name, row["scene"], row["observable"], numbers["value"],
                                        numbers["tolerance"], params))
    if not measurements:
        raise CalibrationError(f"measured-data file {path} has a header but no measurements")
    names = [m.name for m in measurements]
    if len(set(names)) != len(names):
        raise CalibrationError(f"measured-data file {path}: measurement names must be unique, got {names}")
    return measurements


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise CalibrationError(f"{where}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise CalibrationError(f"{where}: {text!r} is not finite")
    return value


def observables_for(measurements: Sequence[Measurement], scene_defaults: Callable[[str], Mapping]) -> list[Observable]:
    """One observable per measurement: its scene's defaults (``scene_defaults(scene)``) with its overrides."""
    return [Observable(m.scene, m.observable, {**dict(scene_defaults(m.scene)), **m.scene_params}, m.name)
            for m in measurements]


@dataclass(frozen=True)
class MultiSettings:
    """Settings of :func:`multi`."""

    design: str = "ccd"
    """"ccd" (rotatable central composite, inscribed: axial runs at the range limits), "box_behnken"
    or "lhs" (Latin hypercube of ``n_runs`` points in the cube, plus ``n_center`` centre runs)."""
    n_center: int = 6
    n_runs: int = 20
    """Runs of the "lhs" design."""
    replicates: int = 1
    reduce_model: bool = False
    weight_centre: float = 1e-3
    """Tie-break toward the centre when minimising the joint misfit."""
    seed: int = 0


def multi(simulator: Simulator, factors: Sequence[FactorSpec], measurements: Sequence[Measurement], *,
          verification_seeds: int = 5, settings: MultiSettings = MultiSettings()) -> dict:
    """Calibrate against all measurements at once and report identifiability.

    ``simulator`` must have one observable per measurement, named by the measurement
    (:func:`observables_for`). Each measurement m gets a full quadratic response surface yhat_m over
    one design in the factor ranges. The feasible set of m is {x in the cube: |yhat_m(x) - value_m| <=
    tolerance_m}; the report gives its volume fraction and spread for the first measurement alone, then
    intersected with each further one. The calibrated setting minimises
    sum_m ((yhat_m - value_m) / tolerance_m)^2 (+ ``weight_centre`` |x|^2) in the cube and is verified
    with ``verification_seeds`` seeds per measurement.
    """
    s = settings
    if not measurements:
        raise CalibrationError("multi-measurement calibration needs at least one measurement")
    for m in measurements:
        simulator.observable(m.name)
    space = validate_factors(factors, simulator.base_material, minimum=2)
    paths, labels, k = [f.path for f in factors], [f.label for f in factors], len(factors)
    _check_count("verification_seeds", verification_seeds, 2)
    _check_count("replicates", s.replicates, 1)
    try:
        if s.design == "ccd":
            design = central_composite(k, "rotatable", _check_count("n_center", s.n_center, 0))  # scaled below
        elif s.design == "box_behnken":
            design = box_behnken(k, _check_count("n_center", s.n_center, 0))
        elif s.design == "lhs":
            lhs = qmc.LatinHypercube(d=k, rng=np.random.default_rng(s.seed)).random(_check_count("n_runs", s.n_runs, 1))
            design = np.vstack([2 * lhs - 1, np.zeros((_check_count("n_center", s.n_center, 0), k))])
        else:
            raise CalibrationError(f"design must be 'ccd', 'box_behnken' or 'lhs', got {s.design!r}")
    except ValueError as exc:
        raise CalibrationError(f"bad design settings: {exc}") from None
    design = design / max(float(np.max(np.abs(design))), 1.0)  # inscribed: every run inside the ranges
    _check_design_fits(design, labels, f"{s.design} design of {k} factors")
    design_space = FactorSpace(tuple(Factor(f.name, f.low, f.high, f.linear_center) for f in space.factors))
    actual = design_space.to_actual(design)
    for i, spec in enumerate(factors):
        for value in (actual[:, i].min(), actual[:, i].max()):
            check_physical(simulator.base_material, {spec.path: value}, f"factor {spec.label} ({spec.path}) design run")
    simulator.check(paths, actual)

    tally = _Tally(simulator)
    result = {"strategy": "multi", "measurements": [asdict(m) for m in measurements],
              "factors": _factor_table(factors, design_space), "settings": asdict(s), "phases": {}}

    def partial() -> dict:
        return plain(result | {"simulations": tally.counts(), "failures": tally.failures()})

    surfaces: dict[str, ResponseSurface] = {}
    runs = {}
    for m in measurements:
        run = _run(simulator, paths, actual, s.replicates, observable=m.name)
        ok = np.isfinite(run["mean"])
        try:
            surface = fit_response_surface(design[ok], run["mean"][ok], labels)
        except ValueError as exc:
            raise CalibrationError(f"response surface of {m.name} failed: {exc}", partial()) from None
        if s.reduce_model and surface.summary["std_dev"] > 0:
            reduced = reduce_by_significance(surface)
            surface = reduced if reduced.terms else surface
        surfaces[m.name] = surface
        low, high = reachable_interval(surface, CodedRegion("box", 1.0))
        runs[m.name] = run | {"model": _surface_dict(surface, design_space), "reachable_interval": [low, high],
                              "reachable": bool(low - m.tolerance <= m.value <= high + m.tolerance)}
    result["phases"]["design"] = {"design": s.design, "coded": design, "labels": labels, "actual": actual,
                                  "runs": runs}
    unreachable = [m for m in measurements if not runs[m.name]["reachable"]]
    if unreachable:
        m = unreachable[0]
        interval = runs[m.name]["reachable_interval"]
        raise TargetUnreachable(
            f"measurement {m.name} = {m.value:g} is unreachable in the factor ranges: its response surface spans "
            f"[{interval[0]:.4g}, {interval[1]:.4g}] (tolerance {m.tolerance:g})", interval, partial())

    # identifiability: feasible sets, the first measurement alone, then adding the others in turn
    rng = np.random.default_rng(s.seed)
    sample = CodedRegion("box", 1.0).sample(_RNG_SAMPLES, k, rng)
    within = {m.name: np.abs(surfaces[m.name].predict(sample) - m.value) <= m.tolerance for m in measurements}
    stages, mask = [], np.ones(len(sample), dtype=bool)
    for n, m in enumerate(measurements):
        mask = mask & within[m.name]
        stages.append({"measurements": [q.name for q in measurements[: n + 1]], **_spread(sample[mask], design_space,
                                                                                        labels)})
    alone = {m.name: _spread(sample[within[m.name]], design_space, labels) for m in measurements}
    first, last = stages[0]["volume_fraction"], stages[-1]["volume_fraction"]
    result["identifiability"] = {
        "region": "factorial cube |x_i| <= 1 of the factor ranges", "samples": _RNG_SAMPLES, "stages": stages,
        "each_alone": alone, "narrowing_factor": (first / last) if last > 0 else None,
        "feasible_points_coded": {"first": sample[within[measurements[0].name]][:2000], "all": sample[mask][:2000]},
    }

    # joint best fit and verification
    def misfit(x):
        x = np.atleast_2d(x)
        total = sum(((surfaces[m.name].predict(x) - m.value) / m.tolerance) ** 2 for m in measurements)
        return total + s.weight_centre * np.sum(x * x, axis=1)

    best = _maximise(lambda x: -misfit(x), np.vstack([np.zeros(k), sample[np.argsort(misfit(sample))[:8]]]), rng)
    optimum = design_space.to_actual(best)
    result["optimum"] = {"coded": dict(zip(labels, best)), "actual": dict(zip(paths, optimum)),
                         "by_label": dict(zip(labels, optimum)),
                         "predicted": {m.name: float(surfaces[m.name].predict(best)[0]) for m in measurements},
                         "misfit": float(misfit(best)[0])}
    result["verification"] = {
        m.name: _verification(simulator, paths, optimum, verification_seeds, m.value, m.tolerance, m.name,
                              predicted=result["optimum"]["predicted"][m.name]) for m in measurements
    }
    result["verification_met"] = all(v["met"] for v in result["verification"].values())
    result["material"] = material_at(simulator.base_material, paths, optimum)
    result["simulations"] = tally.counts()
    result["failures"] = tally.failures()
    return plain(result)


def _observable_dict(obs: Observable) -> dict:
    return {"scene": obs.scene, "key": obs.key, "scene_params": dict(obs.scene_params), "name": obs.label}


STRATEGIES = {"paper": (paper, PaperSettings), "bayes": (bayes, BayesSettings), "multi": (multi, MultiSettings)}


def settings_from_config(strategy: str, section: Mapping):
    """The settings dataclass of ``strategy`` from a mapping; unknown keys are named."""
    if strategy not in STRATEGIES:
        raise CalibrationError(f"unknown strategy {strategy!r}; strategies: {sorted(STRATEGIES)}")
    cls = STRATEGIES[strategy][1]
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(section) - names)
    if unknown:
        raise CalibrationError(f"unknown {strategy} setting(s) {unknown}; allowed: {sorted(names)}")
    return cls(**dict(section))


__all__ = [
    "CalibrationError", "TargetUnreachable", "FactorSpec", "Measurement", "PaperSettings", "BayesSettings",
    "MultiSettings", "paper", "bayes", "multi", "load_measurements", "observables_for", "factors_from_config",
    "validate_factors", "check_target", "settings_from_config", "STRATEGIES", "OBSERVABLE_DOMAINS",
]
