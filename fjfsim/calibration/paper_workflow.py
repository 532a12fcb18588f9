"""The reference paper's workflow (Shi et al. 2022) on simulations.

Plackett-Burman screening of all factors, ANOVA, a steepest-ascent path along the significant ones, a
rotatable central composite design in the bracket of the target, a second-order response surface, the
setting that hits the target, and verification runs there (:func:`fjfsim.calibration.target.verify`:
the paper's 5 seeds, stated with their confidence).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from fjfsim.calibration.analysis import (
    CodedRegion,
    fit_response_surface,
    main_effects,
    reachable_interval,
    reduce_by_significance,
    screening_anova,
    solve_for_target,
)
from fjfsim.calibration.design import Factor, FactorSpace, central_composite, plackett_burman, steepest_ascent_path
from fjfsim.calibration.factors import factor_table, validate_factors
from fjfsim.calibration.runs import (
    Tally,
    TargetUnreachable,
    check_design_fits,
    count_setting,
    finish,
    observable_dict,
    partial,
    run_design,
    surface_dict,
    verify_at,
)
from fjfsim.calibration import identifiability
from fjfsim.calibration.simulator import Simulator
from fjfsim.calibration.target import Target
from fjfsim.checks import ParameterError
from fjfsim.materials import materials_from_config
from fjfsim.runs.errors import CalibrationError
from fjfsim.runs.factors import FactorSpec
from fjfsim.runs.material_paths import material_at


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


def paper(simulator: Simulator, factors: Sequence[FactorSpec], target: Target, *, observable: str | None = None,
          verification_seeds: int = 5, settings: PaperSettings = PaperSettings()) -> dict:
    """The paper's workflow end to end (see the module docstring); returns the result dict."""
    s = settings
    obs = simulator.observable(observable)
    if target.observable != obs.key:
        raise CalibrationError(f"the target is a {target.observable}, the simulator measures {obs.key}")
    goal = target.value
    space = validate_factors(factors, simulator.base_material, minimum=2)
    paths, labels = [f.path for f in factors], [f.label for f in factors]
    k = len(factors)
    count_setting("verification_seeds", verification_seeds, 2)
    count_setting("screening_replicates", s.screening_replicates, 1)
    count_setting("ccd_replicates", s.ccd_replicates, 1)
    count_setting("ascent_steps", s.ascent_steps, 1)
    if not 0 < s.alpha < 1:
        raise CalibrationError(f"alpha must be in (0, 1), got {s.alpha}")
    if not (math.isfinite(s.ascent_step) and s.ascent_step > 0):
        raise CalibrationError(f"ascent_step must be positive, got {s.ascent_step}")
    count_setting("min_factors", s.min_factors, 2)
    if not s.min_factors <= s.max_factors <= k:
        raise CalibrationError(f"need 2 <= min_factors <= max_factors <= {k} factors, got {s.min_factors}, "
                               f"{s.max_factors}")
    dummies = [f"dummy{i + 1}" for i in range(count_setting("n_dummy", s.n_dummy, 0))]
    try:
        pb = plackett_burman(k, len(dummies), count_setting("n_center_screening", s.n_center_screening, 0))
        ccd_designs = {n: central_composite(n, s.ccd_alpha, count_setting("ccd_center", s.ccd_center, 0))
                       for n in range(s.min_factors, s.max_factors + 1)}
    except ValueError as exc:
        raise CalibrationError(f"bad design settings: {exc}") from None
    check_design_fits(pb, labels + dummies, "screening design (Plackett-Burman)", screening=labels)
    for n, design in ccd_designs.items():
        check_design_fits(design, [f"x{i}" for i in range(n)], f"central composite design of {n} factors")
    pb_actual = space.to_actual(pb[:, :k])
    simulator.check(paths, pb_actual)

    tally = Tally(simulator)
    result = {"strategy": "paper", "observable": observable_dict(obs), "target": target.as_dict(),
              "factors": factor_table(factors, space), "settings": asdict(s), "phases": {}}
    run = _Run(simulator, tally, factors, space, s, result, target.value, target.tolerance)
    screening = _screening(run, pb, dummies)
    path_actual, coded_step, best = _steepest_ascent(run, screening)
    model, ccd_space, idx, alpha = _central_composite(run, screening["chosen"], path_actual[best], coded_step,
                                                      ccd_designs[len(screening["chosen"])])
    solution, optimum = _setting_on_target(run, model, ccd_space, idx, alpha)
    result["verification"] = verify_at(simulator, tally, paths, optimum, verification_seeds, target,
                                       predicted=solution.predicted)
    consistent = identifiability.analyse(identifiability.surface_predictor(model), solution.coded, ccd_space,
                                         [paths[i] for i in idx], target, CodedRegion("box", alpha))
    result["identifiability"] = consistent | {"factors_held": {labels[i]: float(run.centre[i]) for i in range(k)
                                                              if i not in idx}}
    return finish(result, simulator, tally, paths, optimum)


@dataclass
class _Run:
    """What every step of one run of the workflow shares."""

    simulator: Simulator
    tally: Tally
    factors: Sequence[FactorSpec]
    space: FactorSpace
    settings: PaperSettings
    result: dict
    goal: float
    tolerance: float = 0.0
    """The target's tolerance: a path run this close to the goal counts as on it (:func:`_steepest_ascent`)."""

    @property
    def paths(self) -> list[str]:
        return [f.path for f in self.factors]

    @property
    def labels(self) -> list[str]:
        return [f.label for f in self.factors]

    @property
    def centre(self) -> np.ndarray:
        return np.array([f.center for f in self.space.factors])


def _screening(run: _Run, pb: np.ndarray, dummies: list[str]) -> dict:
    """1. Plackett-Burman screening: ANOVA and main effects; the factors carried on (the significant ones, between
    min_factors and max_factors, in the table's order). Its phase record."""
    s, labels, k = run.settings, run.labels, len(run.factors)
    design_run = run_design(run.simulator, run.tally, run.paths, run.space.to_actual(pb[:, :k]), s.screening_replicates)
    ok = np.isfinite(design_run["mean"])
    design_labels = labels + dummies
    try:
        anova = screening_anova(pb[ok], design_run["mean"][ok], design_labels, labels)
    except ValueError as exc:
        raise CalibrationError(f"screening analysis failed after {len(design_run['failed_runs'])} failed runs: {exc}"
                               + shared_levels(pb[:, :k], design_run["failed_runs"], run.factors, run.space),
                               partial(run.result, run.tally)) from None
    factorial = ok & np.any(pb != 0, axis=1)
    effects = main_effects(pb[factorial], design_run["mean"][factorial], design_labels)
    p_values = {row["source"]: row["p_value"] for row in anova}
    ranked = sorted(labels, key=lambda lab: (p_values[lab] if p_values[lab] is not None else 0.0, -abs(effects[lab])))
    significant = [lab for lab in ranked if p_values[lab] is not None and p_values[lab] < s.alpha]
    chosen = ranked[: max(s.min_factors, min(len(significant), s.max_factors))]
    chosen = [lab for lab in labels if lab in chosen]  # keep the table order
    phase = {"design": "Plackett-Burman", "labels": design_labels, "coded": pb, **design_run, "anova": anova,
             "main_effects": effects, "significant": significant, "chosen": chosen}
    run.result["phases"]["screening"] = phase
    return phase


def _steepest_ascent(run: _Run, screening: dict) -> tuple[np.ndarray, np.ndarray, int]:
    """2. Steepest ascent from the centre toward the target along the chosen factors' effects, until the path
    brackets the target (or, not bracketing it, comes within the target's tolerance of it): the path (actual), its
    coded step, and the index of the path run nearest the target."""
    s, labels, goal, k = run.settings, run.labels, run.goal, len(run.factors)
    pb, means, effects, chosen = (screening["coded"], screening["mean"], screening["main_effects"],
                                  screening["chosen"])
    ok = np.isfinite(means)
    centre_rows = ok & np.all(pb == 0, axis=1)
    centre_response = float(means[centre_rows].mean()) if centre_rows.any() else float(means[ok].mean())
    direction = 1.0 if centre_response < goal else -1.0
    idx = [labels.index(lab) for lab in chosen]
    effect = np.array([effects[lab] for lab in chosen])
    unit = effect / np.max(np.abs(effect))
    coded_step = np.zeros(k)
    coded_step[idx] = direction * s.ascent_step * unit
    path_coded = steepest_ascent_path(np.zeros(k), coded_step, s.ascent_steps)
    path_actual = run.space.to_actual(path_coded)
    run_path = run_design(run.simulator, run.tally, run.paths, path_actual, s.screening_replicates)
    y_path = run_path["mean"]
    ascent = {"direction": "ascent" if direction > 0 else "descent", "centre_response": centre_response,
              "coded_step": coded_step, "coded": path_coded, **run_path}
    run.result["phases"]["steepest_ascent"] = ascent
    finite = np.flatnonzero(np.isfinite(y_path))
    crossing = next((int(a) for a, b in zip(finite, finite[1:]) if (y_path[a] - goal) * (y_path[b] - goal) <= 0),
                    None)
    if crossing is None and len(finite):
        # no two path runs bracket the goal, but one lies within the tolerance of it (a path ending at its
        # range's edge just short of the target, within the noise): it is the run nearest the target
        nearest = int(finite[np.argmin(np.abs(y_path[finite] - goal))])
        if abs(y_path[nearest] - goal) <= run.tolerance:
            ascent |= {"bracket": None, "ccd_centre_run": nearest,
                       "reached_within_tolerance": f"no two path runs bracket the target {goal:g}; run {nearest} "
                                                   f"({y_path[nearest]:.4g}) is within its tolerance "
                                                   f"{run.tolerance:g}, so the central composite design is "
                                                   f"centred there"}
            return path_actual, coded_step, nearest
    if crossing is None:
        seen = np.concatenate([means[ok], y_path[finite]])
        interval = (float(seen.min()), float(seen.max()))
        raise TargetUnreachable(
            f"target {goal:g} is not reached along the steepest-ascent path over the factor ranges: the "
            f"screening and path responses span [{interval[0]:.4g}, {interval[1]:.4g}]; widen the ranges of "
            f"{', '.join(chosen)} or check the target", interval, partial(run.result, run.tally))
    pair = [crossing, int(finite[list(finite).index(crossing) + 1])]
    best = min(pair, key=lambda j: abs(y_path[j] - goal))
    ascent |= {"bracket": pair, "ccd_centre_run": best}
    return path_actual, coded_step, best


def _central_composite(run: _Run, chosen: list[str], best_point: np.ndarray, coded_step: np.ndarray,
                       design: np.ndarray):
    """3. Central composite design around the best path point, one path step either side (cut where an axial run
    would leave the physical range), and its quadratic response surface (reduced if asked): the model, the CCD's
    factor space, the chosen factors' indices and the axial distance."""
    s, labels, space = run.settings, run.labels, run.space
    idx = [labels.index(lab) for lab in chosen]
    step_actual = np.abs(coded_step[idx]) * np.array([space.factors[i].half_range for i in idx])
    min_half = 0.25 * s.ascent_step * np.array([space.factors[i].half_range for i in idx])
    ccd_centre = best_point[idx]
    ccd_half = np.maximum(step_actual, min_half)
    alpha = float(np.max(np.abs(design)))
    notes = []
    for n, i in enumerate(idx):
        half = _largest_physical_half_range(run.simulator.base_material, run.paths[i], ccd_centre[n], ccd_half[n],
                                            alpha)
        if half < ccd_half[n]:
            notes.append(f"{labels[i]}: half range cut from {ccd_half[n]:.4g} to {half:.4g} so that the axial runs "
                         f"(+/-{alpha:.3g}) stay within physical limits")
            ccd_half[n] = half
    ccd_space = FactorSpace(tuple(Factor(labels[i], c - h, c + h, c) for i, c, h in zip(idx, ccd_centre, ccd_half)))
    ccd_actual = np.tile(run.centre, (len(design), 1))
    ccd_actual[:, idx] = ccd_space.to_actual(design)
    run_ccd = run_design(run.simulator, run.tally, run.paths, ccd_actual, s.ccd_replicates)
    ok_ccd = np.isfinite(run_ccd["mean"])
    ccd_phase = {"design": f"central composite ({s.ccd_alpha}, alpha {alpha:.4g}, {s.ccd_center} centre runs)",
                 "labels": chosen, "coded": design, "levels": _levels(ccd_space, alpha), "notes": notes, **run_ccd}
    run.result["phases"]["ccd"] = ccd_phase
    try:
        full = fit_response_surface(design[ok_ccd], run_ccd["mean"][ok_ccd], chosen)
    except ValueError as exc:
        raise CalibrationError(f"response-surface fit failed ({len(run_ccd['failed_runs'])} failed runs): {exc}",
                               partial(run.result, run.tally)) from None
    model = full
    if s.reduce_model and full.summary["std_dev"] > 0:
        reduced = reduce_by_significance(full, s.alpha)
        model = reduced if reduced.terms else full
    ccd_phase |= {"full_quadratic": surface_dict(full, ccd_space),
                  "model": surface_dict(model, ccd_space) | {"reduced": model is not full}}
    run.result["model"] = ccd_phase["model"]
    return model, ccd_space, idx, alpha


def _setting_on_target(run: _Run, model, ccd_space: FactorSpace, idx: list[int], alpha: float):
    """4. The setting that hits the target: inside the factorial cube, else out to the axial runs (the others at
    their centres); the solution and the full setting (actual)."""
    goal, chosen = run.goal, [run.labels[i] for i in idx]
    solution = None
    for region in (CodedRegion("box", 1.0), CodedRegion("box", alpha)):
        try:
            solution = solve_for_target(model, goal, region)
            break
        except ValueError:
            continue
    if solution is None:
        interval = reachable_interval(model, CodedRegion("box", alpha))
        raise TargetUnreachable(
            f"target {goal:g} is unreachable in the central composite region (|x_i| <= {alpha:.3g}): the response "
            f"surface spans [{interval[0]:.4g}, {interval[1]:.4g}]", interval, partial(run.result, run.tally))
    optimum = run.centre.copy()
    optimum[idx] = ccd_space.to_actual(solution.coded)
    run.result["optimum"] = {
        "coded": dict(zip(chosen, solution.coded)), "actual": dict(zip(run.paths, optimum)),
        "by_label": dict(zip(run.labels, optimum)), "predicted": solution.predicted, "region": solution.region,
        "reachable_interval": solution.reachable,
    }
    return solution, optimum


def shared_levels(coded: np.ndarray, failed: Sequence[int], factors: Sequence[FactorSpec], space: FactorSpace) -> str:
    """What every failed run of a two-level design has in common: the factors at one level in all of them
    and in no completed run, as a sentence for the error message ('' if none)."""
    if not failed:
        return ""
    ok = np.setdiff1d(np.arange(len(coded)), failed)
    shared = []  # (label, path, value, side)
    for j, f in enumerate(factors):
        level = coded[failed[0], j]
        if level != 0 and np.all(coded[failed, j] == level) and not np.any(coded[ok, j] == level):
            side = "low" if level < 0 else "high"
            shared.append((f.label, f.path, getattr(space.factors[j], side), side))
    if not shared:
        return ""
    which = " and ".join(f"{label} ({path}) = {value:g}, its {side} level" for label, path, value, side in shared)
    label, _, _, side = shared[0]
    return (f". Every failed run, and no completed one, has {which}: nothing trustworthy is simulated there "
            f"(the failures say why); move that level inward (calibration.factors.{label}.{side}=...) or change "
            f"the scene")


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
