"""Diagnose a model against measured data: what it gets wrong, which causes explain it, the gain.

1. **What is wrong.** The base model runs at every measured condition (:meth:`.problem.Problem.run_base`:
   one seed in a deterministic scene, ``replicates`` in a stochastic one). Per condition: simulated and
   measured mean +- SD, the residual r = y - mu, t = r / sqrt(v) with v = s^2/n + v_sim, its two-sided
   p (Student t, Welch-Satterthwaite dof) and its chi^2 term (:mod:`.statistics`: one chi^2
   throughout); the goodness of fit (chi^2 on N dof); per (scene, observable) the mean residual and the
   weighted trend of the residual against each condition variable with >= 3 values (others fixed).
2. **The causes.** Candidates are the uncertain base parameters (by default the calibration factors of
   ``configs/calibration/factors/table2.yaml``, in their ranges) and the registered model extensions
   (:mod:`.candidates`); the null model refits nothing. Stepwise selection (:func:`.selection.select`)
   with adaptive designs names a cause only on a likelihood-ratio test at a Bonferroni level and a lower
   held-out chi^2; a mis-set parameter beats an extension that cannot be told from it; each extension
   must beat the base model with its parameters refitted. The causes are *named* only if the final model
   fits (goodness of fit not rejected at alpha); otherwise the report says what remains unexplained, and
   only a mis-set base parameter is still named (a recalibration the data support even if something else
   is also wrong; a new effect is claimed only if it explains the data).
3. **What they say.** Each cause's fitted value with its profile-likelihood 95 % interval (a
   multimodal profile flagged), its own gain -- the held-out error (RMS held-out standardised residual)
   of the final model against the same model without it -- and the rivals the data cannot tell apart
   from it, with the measurement that would (:mod:`.separation`).
"""

from __future__ import annotations

import copy
import math
import time
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields

import numpy as np
from scipy import stats

from fjfsim.checks import check_count
from fjfsim.materials import materials_from_config
from fjfsim.runs.errors import CalibrationError
from fjfsim.runs.measured import DataError, Dataset, check_conditions, scene_config

from . import statistics as st
from .candidates import Candidate, candidates_for, factor_table, model_material, physical_end
from .fitting import Fit
from .problem import Problem
from .selection import select
from .separation import separate
from .simulations import ConditionRunner


SEARCH_SHARE = 0.1
"""Share of the diagnosis's time up to the end of the selection that the searches after it may take."""
SEARCH_FLOOR_S = 5.0
"""Seconds the searches after the selection may always take (a diagnosis of a few seconds)."""


class DiagnosisFailed(RuntimeError):
    """No verdict can be made (every base-model simulation failed); ``result`` holds what is known."""

    def __init__(self, message: str, result: dict):
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class DiagnosisSettings:
    """Settings of :func:`diagnose` (``diagnosis.*`` in configs/task/diagnose.yaml)."""

    replicates: int = 3
    """Seeds per condition of a stochastic scene, >= 2 (a deterministic one runs one seed)."""
    alpha: float = 0.05
    candidates: tuple | None = None
    """Extension names; None: every registered extension; (): none."""
    parameters: object = "table2"
    """Base-parameter candidates: a calibration factor table by name (configs/calibration/factors/<name>.yaml),
    a ``{label: {path, low, high}}`` mapping, or None for none."""
    use: tuple | None = None
    """Labels of the factor table to use (None: all)."""
    max_points: int = 12
    """Most simulated values per candidate profile (the range ends and the null value included)."""
    beyond_range: int = 2
    """Range widths a base parameter whose profile is lowest at a range end is profiled past it, within its
    physical bounds (:meth:`.design.ProfileDesign.beyond_range`); 0: the ranges' ends are walls."""
    refine_rounds: int = 4
    refine_top: int = 3
    max_causes: int = 3
    pair_alpha_fraction: float = 0.2
    loo_up_to: int = 20
    folds: int = 10
    max_particles: int | None = None
    """Largest ``n_particles`` a data row may ask of a scene; None: twice the scene's default size. A row above it
    is refused before any simulation (a lab-size heap of 10 000 fruit would run for hours a point)."""
    min_conditions: int = 3
    """Fewer valid conditions than this: residuals and goodness of fit only, no cause analysis."""
    search_budget_s: float | None = None
    """Seconds the searches after the selection (rival fits, the separating measurement, each cause's own gain)
    may take; None: SEARCH_SHARE of the diagnosis's time up to then, at least SEARCH_FLOOR_S. They return the
    best found when it runs out."""
    separation: Mapping = field(default_factory=dict)
    """Search for the measurement that tells indistinguishable causes apart (:mod:`.separation`)."""
    fidelity: Mapping = field(default_factory=dict)
    """Per scene, its cheap twin's parameters: a row asking for at least twice the twin's fruit runs every candidate
    on the twin, corrected by runs at the data's size (:mod:`.fidelity`); {}: every row at its own size."""

    def __post_init__(self):
        from .fidelity import fidelity_settings
        from .separation import separation_settings

        object.__setattr__(self, "separation", separation_settings(self.separation))
        object.__setattr__(self, "fidelity", fidelity_settings(self.fidelity))


def settings_from_mapping(section: Mapping | None) -> DiagnosisSettings:
    section = dict(section or {})
    known = {f.name for f in fields(DiagnosisSettings)}
    unknown = sorted(set(section) - known)
    if unknown:
        raise ValueError(f"diagnosis: unknown setting(s) {unknown}; known: {sorted(known)}")
    for key in ("candidates", "use"):
        if section.get(key) is not None:
            if isinstance(section[key], str) or not hasattr(section[key], "__iter__"):
                raise ValueError(f"diagnosis.{key} = {section[key]!r} must be a list of names")
            section[key] = tuple(str(c) for c in section[key])
    s = DiagnosisSettings(**section)
    for name in ("loo_up_to", "folds", "min_conditions", "refine_top", "max_causes"):
        check_count(f"diagnosis.{name}", getattr(s, name), 1)
    check_count("diagnosis.replicates", s.replicates, 2)  # a stochastic scene's scatter needs two seeds
    check_count("diagnosis.max_points", s.max_points, 3)
    check_count("diagnosis.refine_rounds", s.refine_rounds, 0)
    check_count("diagnosis.beyond_range", s.beyond_range, 0)
    if s.max_particles is not None:
        check_count("diagnosis.max_particles", s.max_particles, 1)
    if isinstance(s.alpha, bool) or not isinstance(s.alpha, (int, float)) or not 0 < float(s.alpha) < 1:
        raise ValueError(f"diagnosis.alpha = {s.alpha!r} must be in (0, 1)")
    if isinstance(s.pair_alpha_fraction, bool) or not isinstance(s.pair_alpha_fraction, (int, float)) \
            or not 0 <= float(s.pair_alpha_fraction) < 1:
        raise ValueError(f"diagnosis.pair_alpha_fraction = {s.pair_alpha_fraction!r} must be in [0, 1)")
    if s.search_budget_s is not None and (isinstance(s.search_budget_s, bool) or not isinstance(
            s.search_budget_s, (int, float)) or not 0 < float(s.search_budget_s) < math.inf):
        raise ValueError(f"diagnosis.search_budget_s = {s.search_budget_s!r} must be a number of seconds > 0 or null")
    if s.parameters is not None and not isinstance(s.parameters, (str, Mapping)):
        raise ValueError(f"diagnosis.parameters = {s.parameters!r}: a factor table name, a mapping or null")
    return s


def check_inputs(dataset: Dataset, base_material: dict, settings: DiagnosisSettings):
    """Everything that can be wrong before a simulation: the material, the conditions' ranges, the candidates."""
    check_sizes(dataset, settings.max_particles)
    materials = materials_from_config(copy.deepcopy(dict(base_material)))
    check_conditions(dataset, materials)
    try:
        parameters = [] if settings.parameters is None else factor_table(settings.parameters, settings.use)
    except (CalibrationError, FileNotFoundError, OSError) as exc:
        raise ValueError(f"diagnosis.parameters: {exc}") from None
    candidates, skipped = candidates_for(settings.candidates, parameters, dict(base_material))
    for c in candidates:
        for value in (c.low, c.high):  # a range end the engine refuses stops here, named
            materials_from_config(model_material(base_material, (c,), (value,)))
    return candidates, skipped


def check_sizes(dataset: Dataset, max_particles: int | None) -> None:
    """Refuse, naming the row, a row whose ``n_particles`` exceeds ``max_particles`` (None: twice its scene's
    default size; a scene without ``n_particles`` is one body)."""
    for r in dataset.rows:
        default = scene_config(r.scene).get("n_particles")
        size = r.conditions.get("n_particles", default)
        if default is None or size is None:
            continue
        limit = max_particles if max_particles is not None else 2 * int(default)
        if float(size) > limit:
            why = "" if max_particles is not None else f" (default: the {r.scene} scene's {int(default)} x 2)"
            raise DataError(f"measured-data file {dataset.source}, measurement {r.name!r}: n_particles = {size:g} makes "
                            f"a run larger than diagnosis.max_particles = {limit}{why}; raise it to diagnose this row")


def diagnose(dataset: Dataset, base_material: dict, runner: ConditionRunner,
             settings: DiagnosisSettings = DiagnosisSettings(), log=print) -> dict:
    """The diagnosis of ``base_material`` against ``dataset`` (see the module docstring) as a JSON-ready dict.
    Raises :class:`DiagnosisFailed` when every base-model simulation failed."""
    t0 = time.perf_counter()
    session = runner.session()
    s = settings
    candidates, skipped = check_inputs(dataset, base_material, s)
    rows = list(dataset.rows)
    params = [{**scene_config(r.scene), **r.conditions} for r in rows]
    problem = Problem(rows, params, runner, s, log)
    log(f"[diagnose] base model at {len(rows)} conditions")
    problem.run_base()
    table = _condition_table(problem)
    valid = [i for i, c in enumerate(table) if c["simulated_mean"] is not None]
    failed = [table[i]["name"] for i in range(len(rows)) if i not in valid]
    out = {
        "complete": True,
        "dataset": {"name": dataset.name, "source": dataset.source, "synthetic": dataset.synthetic,
                    "provenance": dataset.provenance, "description": dataset.description, "n_conditions": len(rows),
                    "assumed_sd": [r.name for r in rows if r.sd_assumed]},
        "settings": _settings_dict(s),
        "conditions": table, "failed_conditions": failed, "cause": None, "causes": [], "candidates": [],
        "skipped_candidates": skipped, "steps": [], "ambiguity": [], "unexplained": None,
        "reported_errors": [_reported(e) for e in dataset.reported_errors],
        "reported_errors_conclusion": _reported_conclusion(dataset.reported_errors),
        "error_definition": "held-out RMS of standardised residuals, sqrt(sum chi2_cv / N) (dimensionless)",
    }
    if not valid:
        why = sorted({f for c in table for f in c["failures"]})
        out.update(complete=False, goodness_of_fit=None, patterns=[], error_before=math.nan, error_after=math.nan,
                   gain_pct=0.0)
        out["verdict"] = ("no diagnosis: every simulation of the base model failed, so nothing can be compared "
                          f"with the data. Why: {'; '.join(why[:5]) or 'unknown'}")
        _finish(out, problem, session, t0, log)
        raise DiagnosisFailed(out["verdict"], out)
    problem.restrict(valid)
    n = problem.N
    base, gof = _base_statistics(out, problem, table, valid)
    out["acceptable_chi2"] = st.acceptable_chi2(n, 0, s.alpha)
    out["acceptable_chi2_one"] = st.acceptable_chi2(n, 1, s.alpha)
    out["gain_pct"] = 0.0
    if n < s.min_conditions or not candidates:
        why = (f"{n} valid condition(s): naming a cause needs at least {s.min_conditions} (cross-validation)"
               if n < s.min_conditions else "no candidate cause to test")
        out["verdict"] = _verdict_without_candidates(gof, s.alpha, why, out)
        return _finish(out, problem, session, t0, log)

    selection = select(problem, candidates, s, log)
    candidates = selection["candidates"]  # a base parameter profiled past its range is its widened candidate
    final: Fit = selection["final"]
    final, out["at_data_size"] = problem.check_at_size(final)  # twinned rows: the fit run at the data's size
    if out["at_data_size"]:
        g = out["at_data_size"]["goodness_of_fit"]
        log(f"[diagnose] checked at the data's size: {', '.join(out['at_data_size']['model'])} = "
            f"{', '.join(f'{v:.4g}' for v in final.values)}, chi2 {g['chi2']:.3g} on {g['dof']} dof (p = {g['p']:.2g})")
    # the selection refined the noise estimate of the stochastic conditions: the base model's statistics again
    for j, entry in zip(valid, _condition_table(problem)):
        table[j] = entry
    base, gof = _base_statistics(out, problem, table, valid)
    out["candidates"] = _candidate_table(problem, candidates, selection, base)
    out["steps"] = [_step_dict(st_) for st_ in selection["steps"]]
    out["replaced_extensions"] = selection["replaced"]
    final_gof = st.goodness_of_fit(final.chi2, n, len(final.model))
    if out["at_data_size"]:  # runs at the data's size judge the fit, not the corrected twins
        out["goodness_of_fit_final_twins"] = final_gof
        final_gof = out["at_data_size"]["goodness_of_fit"]
    out["goodness_of_fit_final"] = final_gof
    final_at_size = problem.at_size_means(final.means)  # a twinned row's prediction at the data's size
    held_at_size = None if final.held_out is None else problem.at_size_means(final.held_out)
    for j, i in enumerate(valid):
        table[i]["final_mean"] = float(final_at_size[j])
        table[i]["final_z"] = float((problem.y[j] - final.means[j])
                                    / math.sqrt(problem.measured_variance[j] + final.variances[j]))
        if held_at_size is not None:
            table[i]["held_out_mean"] = float(held_at_size[j])
    budget = s.search_budget_s if s.search_budget_s is not None else \
        max(SEARCH_SHARE * (time.perf_counter() - t0), SEARCH_FLOOR_S)
    problem.deadline = time.perf_counter() + budget
    out["search_budget_s"] = budget
    if final.model:
        intervals = problem.intervals(final)
        causes = []
        for j, cand in enumerate(final.model):
            without = problem.cross_validate(problem.fit(tuple(c for c in final.model if c is not cand),
                                                          start=np.delete(final.u, j)))
            causes.append(_cause_dict(cand, final, intervals[j], without, problem))
        rivals = _rivals(problem, final, selection["steps"], s)
        out["ambiguity"] = [separate(problem, final, cand, rival_fit, s.separation, log, problem.deadline)
                            for cand, rival_fit in rivals]
        for cause in causes:
            cause["indistinguishable_from"] = [a["rival"] for a in out["ambiguity"] if a["cause"] == cause["name"]]
        out["error_after"] = math.sqrt(final.cv_chi2 / n)
        out["gain_pct"] = 100.0 * (1.0 - out["error_after"] / out["error_before"]) if out["error_before"] > 0 else 0.0
        named = causes if final_gof["p"] >= s.alpha else [c for c in causes if c["kind"] == "parameter"]
        if final_gof["p"] < s.alpha:
            out["unexplained"] = _unexplained(problem, final, [table[i] for i in valid], causes, final_gof)
        if named:
            out["causes"] = named
            out["cause"] = named[0]["name"]
        else:
            out["error_after"], out["gain_pct"] = out["error_before"], 0.0
    elif gof["p"] < s.alpha:
        out["unexplained"] = _unexplained(problem, final, [table[i] for i in valid], [], gof)
    reach = final.chi2 + float(stats.chi2.isf(s.alpha, 1))  # as good as the final model: a rival
    by_name = {c.name: c for c in candidates}
    out["range_limited"] = [
        {"name": c["name"], "end": c["at_range_end"], "range": c["range"], "fitted_alone": c["fitted"], "test": c["test"],
         "value_needed": _beyond_range(problem, by_name[c["name"]], c["at_range_end"], reach)}
        for c in out["candidates"] if c["kind"] == "parameter" and c.get("at_range_end") and c["test"]
        and c["test"]["p"] < s.alpha and c["name"] not in {x["name"] for x in out["causes"]}]
    out["verdict"] = _verdict(out, problem, s)
    return _finish(out, problem, session, t0, log)


def _base_statistics(out: dict, problem: Problem, table, valid) -> tuple[Fit, dict]:
    """The base model's fit, goodness of fit, patterns and held-out error into ``out``, at the current
    noise estimate (``table``: the condition table, ``valid`` its simulated rows)."""
    base = problem.null_fit()
    gof = st.goodness_of_fit(base.chi2, problem.N)
    out["goodness_of_fit"] = gof
    out["patterns"] = _patterns(problem, [table[i] for i in valid], problem.s.alpha)
    out["error_before"] = out["error_after"] = math.sqrt(base.chi2 / problem.N)
    return base, gof


# -- per condition ------------------------------------------------------------------------------

def _condition_table(problem: Problem) -> list[dict]:
    table = []
    for i, (r, run) in enumerate(zip(problem.rows, problem.base_runs)):
        reps = run["responses"][0]
        ok = reps[np.isfinite(reps)]
        entry = {"name": r.name, "scene": r.scene, "observable": r.observable, "conditions": dict(r.conditions),
                 "label": r.label(), "measured_mean": r.mean, "measured_sd": r.sd, "measured_n": r.n,
                 "sd_assumed": r.sd_assumed, "provenance": r.provenance, "simulated_mean": None, "simulated_sd": None,
                 "simulated_replicates": int(ok.size), "failed_replicates": int(reps.size - ok.size),
                 "deterministic": bool(not problem.stochastic[i]), "seeds": [int(x) for x in run["seeds"][0]],
                 "failures": [f.error.splitlines()[0] for f in run["failures"]]}
        if problem.twinned[i]:
            _twinned_entry(problem, i, entry)
        elif ok.size:
            var_sim = float(problem.base_variances[i]) if np.isfinite(problem.base_variances[i]) else 0.0
            variance = float(problem.measured_variance[i] + var_sim)
            dof = float(st.welch_dof(r.sd, r.n, var_sim, problem.sim_dof[i]))
            residual = r.mean - float(ok.mean())
            sig = st.residual_significance(residual, variance, dof)
            noise = float(problem.noise_variance[i])
            entry.update(simulated_mean=float(ok.mean()),
                         simulated_sd=0.0 if ok.size < 2 else float(np.std(ok, ddof=1)),
                         noise_sd=math.sqrt(noise) if np.isfinite(noise) else None,
                         noise_dof=int(problem.sim_dof[i]) if problem.stochastic[i] and np.isfinite(problem.sim_dof[i]) else None,
                         residual=residual, standard_error=math.sqrt(variance), variance=variance, dof=dof,
                         z=float(sig["z"]), p=float(sig["p"]), chi2=float(sig["chi2"]),
                         significant=bool(sig["p"] < problem.s.alpha))
        table.append(entry)
    return table


def _twinned_entry(problem: Problem, i: int, entry: dict) -> None:
    """A twinned row's entry (:mod:`.fidelity`): the base model at the data's size, and the residual's
    significance on the corrected twin scale that every chi^2 of the diagnosis uses (its SE counts the data,
    the base runs at the data's size and the twin's base runs)."""
    run = problem.size_runs[i]
    reps = run["responses"][0]
    ok = reps[np.isfinite(reps)]
    entry.update(seeds=[int(x) for x in run["seeds"][0]], simulated_replicates=int(ok.size),
                 failed_replicates=int(reps.size - ok.size),
                 failures=entry["failures"] + [f.error.splitlines()[0] for f in run["failures"]],
                 twin={k: v for k, v in problem.sim_params[i].items() if problem.params[i].get(k) != v},
                 twin_simulated_mean=None if not np.isfinite(problem.base_means[i]) else float(problem.base_means[i]),
                 twin_slope=float(problem.slope[i]))
    if not ok.size or not np.isfinite(problem.base_means[i]):
        return
    var_sim = float(problem.base_variances[i])
    variance = float(problem.measured_variance[i] + var_sim)
    dof = float(problem.dof(problem.base_variances)[i])
    b = float(problem.slope[i])
    sig = st.residual_significance(problem.y[i] - problem.base_means[i], variance, dof)
    noise = float(problem.size_noise_variance[i]) if problem.stochastic[i] else 0.0
    twin_noise = float(problem.noise_variance[i])
    entry.update(simulated_mean=float(ok.mean()), simulated_sd=0.0 if ok.size < 2 else float(np.std(ok, ddof=1)),
                 noise_sd=math.sqrt(noise) if np.isfinite(noise) else None,
                 noise_dof=int(problem._size_df[i]) if problem.stochastic[i] else None,
                 twin_noise_sd=math.sqrt(twin_noise) if np.isfinite(twin_noise) else None,
                 residual=float(entry["measured_mean"] - ok.mean()), standard_error=b * math.sqrt(variance),
                 variance=b * b * variance, dof=dof, z=float(sig["z"]), p=float(sig["p"]), chi2=float(sig["chi2"]),
                 significant=bool(sig["p"] < problem.s.alpha))


def _patterns(problem: Problem, table, alpha) -> list[dict]:
    groups = defaultdict(list)
    for j, r in enumerate(problem.rows):
        groups[(r.scene, r.observable)].append(j)
    out = []
    for (scene, observable), idx in groups.items():
        r = np.array([table[j]["residual"] for j in idx])
        se = np.array([table[j]["standard_error"] for j in idx])
        dof = np.array([table[j]["dof"] for j in idx])
        entry = {"scene": scene, "observable": observable, "n": len(idx), **st.bias(r, se, dof), "trends": []}
        entry["systematic_offset"] = bool(entry["p"] < alpha)
        params = [problem.params[j] for j in idx]
        variables = sorted({k for p in params for k, val in p.items() if _is_number(val)})
        for var in variables:
            subsets = defaultdict(list)
            for pos, p in enumerate(params):  # hold the other condition variables fixed
                subsets[repr(sorted((k, val) for k, val in p.items() if k != var))].append(pos)
            sub = max(subsets.values(), key=len)
            x = np.array([float(params[pos][var]) for pos in sub])
            if len(np.unique(x)) < 3:
                continue
            t = st.trend(x, r[sub], se[sub])
            t.update(variable=var, conditions=[problem.rows[idx[pos]].name for pos in sub],
                     significant=bool(np.isfinite(t["p"]) and t["p"] < alpha))
            entry["trends"].append(t)
        out.append(entry)
    return out


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# -- causes -------------------------------------------------------------------------------------

def _cause_dict(cand: Candidate, final: Fit, interval: dict, without: Fit, problem: Problem) -> dict:
    value = float(final.values[list(final.model).index(cand)])
    gain = 100.0 * (1.0 - math.sqrt(final.cv_chi2 / without.cv_chi2)) if without.cv_chi2 > 0 else 0.0
    lo, hi = interval["interval"]
    return {"kind": cand.kind, "name": cand.name, "path": cand.path, "parameter": cand.parameter,
            "units": cand.units, "base_value": cand.null if cand.kind == "parameter" else None,
            "neutral": cand.null if cand.kind == "extension" else None,
            "fitted": {cand.parameter: value}, "interval": {cand.parameter: [lo, hi]},
            "interval_pieces": interval["pieces"], "multimodal": interval["multimodal"],
            "local_minima": interval["local_minima"], "at_range_end": interval["at_range_end"],
            "range": [cand.low, cand.high], "open_low": interval["open_low"], "open_high": interval["open_high"],
            "calibration_range": None if cand.calibration_range is None else list(cand.calibration_range),
            "outside_range": _outside(cand, value),
            "at_physical_bound": bool(interval["at_range_end"]) and cand.kind == "parameter"
            and physical_end(cand, interval["at_range_end"]),
            "gain_pct": gain, "cv_chi2_without": without.cv_chi2, "cv_chi2_with": final.cv_chi2,
            "test_without": st.likelihood_ratio_test(without.chi2, final.chi2, 1), "profile": interval["profile"]}


def _outside(cand: Candidate, value: float) -> str | None:
    """'below' or 'above' where a widened base parameter's fitted value lies outside the range it was given."""
    if cand.calibration_range is None:
        return None
    low, high = cand.calibration_range
    return "below" if value < low else "above" if value > high else None


def _candidate_table(problem: Problem, candidates, selection, base: Fit) -> list[dict]:
    """Every candidate on its own against the base model: its fit, interval and whether it informs."""
    out = []
    for cand in candidates:
        prof = problem.profile(cand)
        u, c = problem.profile_chi2(prof)
        theta = problem.actual(cand, u)
        informative = cand in selection["informative"]
        fit = selection["singles"].get(cand)
        entry = {**cand.describe(), "informative": informative, "simulated_values": len(prof.u),
                 "sensitive_conditions": [problem.rows[i].name for i in np.flatnonzero(prof.sensitive)],
                 "profile": {"theta": theta.tolist(), "chi2": c.tolist()},
                 "grid": problem.actual(cand, prof.u).tolist()}
        if informative and fit is not None:
            interval = st.profile_interval(theta, c)
            test = st.likelihood_ratio_test(base.chi2, fit.chi2, 1)
            test["local_minima"] = problem.local_minima(cand)
            test["p_adjusted"] = min(1.0, test["local_minima"] * test["p"])
            entry.update(fitted={cand.parameter: float(fit.values[-1])}, chi2=fit.chi2, test=test,
                         interval={cand.parameter: interval["interval"]}, multimodal=interval["multimodal"],
                         interval_pieces=interval["pieces"],
                         at_range_end=_range_end(cand, float(fit.values[-1]), c, u))
        else:
            entry.update(fitted=None, interval=None, chi2=base.chi2, test=None, multimodal=False,
                         note="uninformative: its whole range moves the chi^2 by less than 1; the data do not "
                              "constrain it")
        out.append(entry)
    out.sort(key=lambda e: (not e["informative"], e["chi2"]))
    return out


EXTRAPOLATE = 1.0
"""Range widths beyond its end that a parameter's responses are extrapolated (linearly) for a range note."""


def _beyond_range(problem: Problem, cand, end: str, reach: float) -> float | None:
    """The value beyond ``cand``'s ``end`` at which its responses, extrapolated linearly from the end of its
    profile (slope over the last 5 % of the range), first fit within chi^2 ``reach`` -- as well as the named
    causes -- up to ``EXTRAPOLATE`` range widths out; None if they never do (it cannot rival them)."""
    if physical_end(cand, end):  # nothing lies beyond a physical bound
        return None
    prof = problem.profile(cand)
    u0, out = (0.0, -1.0) if end == "low" else (1.0, 1.0)
    h = 0.05
    m_end, v_end = prof.predict([u0])
    m_in, _ = prof.predict([u0 - out * h])
    slope = (m_end[0] - m_in[0]) / h
    t = np.linspace(0.0, EXTRAPOLATE, 201)[1:]
    chi2 = problem.chi2(m_end[0][None, :] + t[:, None] * slope[None, :], np.repeat(v_end, t.size, axis=0))
    hit = np.flatnonzero(chi2 <= reach)
    return None if not hit.size else float(cand.actual(u0 + out * t[hit[0]]))


def _range_end(cand, value, chi2, u) -> str | None:
    j = int(np.argmin(chi2))
    if j == 0 and u[0] <= 1e-9:
        return "low"
    if j == len(u) - 1 and u[-1] >= 1 - 1e-9:
        return "high"
    return None


def _rivals(problem: Problem, final: Fit, steps, s) -> list[tuple]:
    """(cause, fitted rival model) for each rival the data cannot tell from a cause of the final model."""
    limit = float(stats.chi2.isf(s.alpha, 1))
    out = []
    for step in steps:
        if step.get("kind") != "single" or not step.get("accepted") or step["candidate"] not in final.model:
            continue
        cand = step["candidate"]
        j = list(final.model).index(cand)
        for rival in step["rivals"]:
            rc = next(c for c in problem.profiles if c.name == rival["name"])
            if rc in final.model:
                continue
            model = tuple(rc if c is cand else c for c in final.model)
            if any(a is not b and a.slot and a.slot == b.slot for a in model for b in model):
                continue
            start = final.u.copy()
            start[j] = problem._axis_optimum((rc,))[0]
            fit = problem.fit(model, start=start)
            if fit.chi2 - final.chi2 < limit:
                out.append((cand, fit))
    return out


def _unexplained(problem: Problem, fit: Fit, table, causes, gof) -> dict:
    z = (problem.y - fit.means) / np.sqrt(problem.variance(fit.variances))
    worst = np.argsort(-np.abs(z))[: min(5, problem.N)]
    return {"best_model": [c["name"] for c in causes], "goodness_of_fit": gof,
            "partial_causes": causes,
            "conditions": [{"name": table[j]["name"], "label": table[j]["label"], "z": float(z[j])}
                           for j in worst if abs(z[j]) >= 2]}


def _step_dict(step: dict) -> dict:
    out = {k: v for k, v in step.items() if not k.startswith("_") and k not in ("candidate", "candidates", "rivals")}
    if "rivals" in step:
        out["rivals"] = [{"name": r["name"], "kind": r["kind"], "chi2": r["chi2"]} for r in step["rivals"]]
    if "candidates" in step:
        out["names"] = [c.name for c in step["candidates"]]
    return out


# -- verdicts -----------------------------------------------------------------------------------

def _value(x: float) -> str:
    return f"{x:.3g}"


def _cause_text(c: dict) -> str:
    value = c["fitted"][c["parameter"]]
    lo, hi = c["interval"][c["parameter"]]
    units = "" if c["units"] in ("", "-") else f" {c['units']}"
    span = f"{_value(value)}{units} ({_value(lo)}-{_value(hi)})"
    extra = ""
    if c["multimodal"]:
        extra += f"; its profile has {len(c['interval_pieces'])} separate minima: " + ", ".join(
            f"{_value(a)}-{_value(b)}" for a, b in c["interval_pieces"])
    if c.get("outside_range"):
        lo_c, hi_c = c["calibration_range"]
        extra += f"; {c['outside_range']} the calibration's range [{_value(lo_c)}, {_value(hi_c)}]"
    if c["at_range_end"]:
        where = "physical bound" if c.get("at_physical_bound") else "end of its range"
        extra += f"; at the {c['at_range_end']} {where} [{_value(c['range'][0])}, {_value(c['range'][1])}]" + \
            ("" if c.get("at_physical_bound") else ": the data may want a value beyond it")
    if c["kind"] == "parameter":
        return f"recalibrate {c['name']}: {span} instead of {_value(c['base_value'])}{extra}"
    return f"add {c['name']} with {c['parameter']} = {span}{extra}"


def _verdict(out: dict, problem: Problem, s) -> str:
    gof, n = out["goodness_of_fit"], problem.N
    if out["causes"]:
        parts = [_cause_text(c) for c in out["causes"]]
        kinds = {c["kind"] for c in out["causes"]}
        head = ("the data say a base parameter is mis-set, no extension needed" if kinds == {"parameter"}
                else "the data say the model misses a physical effect" if kinds == {"extension"}
                else "the data say the model misses a physical effect and a base parameter is mis-set")
        text = f"{head}: {'; '.join(parts)}."
        g = out["goodness_of_fit_final"]
        fits = "fits" if not out["unexplained"] else "still does not fit"
        text += (f" Held-out error {out['error_before']:.3g} -> {out['error_after']:.3g} "
                 f"({out['gain_pct']:.0f} % lower); each cause's own gain: "
                 + ", ".join(f"{c['name']} {c['gain_pct']:.0f} %" for c in out["causes"])
                 + f"; the fitted model {fits} (chi^2 = {g['chi2']:.3g} on {g['dof']} dof, p = {g['p']:.2g}).")
        if out["unexplained"]:
            u = out["unexplained"]
            others = [n for n in u["best_model"] if n not in {c["name"] for c in out["causes"]}]
            text += (" A discrepancy remains" + (f" (the best model found adds {', '.join(others)}, not named: it "
                                                  "does not explain the data)" if others else "")
                     + ": still off " + (", ".join(f"{c['name']} ({c['z']:+.1f} SE)" for c in u["conditions"])
                                        or "no single condition") + ".")
        for r in out.get("range_limited", []) if "extension" in kinds else []:
            if r["value_needed"] is None:  # even extrapolated a range width out, it does not fit as well
                continue
            lo, hi = r["range"]
            text += (f" Note: {r['name']} fitted alone sits at the {r['end']} end of its range [{_value(lo)}, "
                     f"{_value(hi)}] with the data pulling beyond it; extrapolated, it would fit as well near "
                     f"{_value(r['value_needed'])}: if such a value is possible, recalibrating it may explain the data "
                     "instead (widen its range in diagnosis.parameters to test that).")
        if out.get("at_data_size"):
            text += " " + _at_size_text(out["at_data_size"])
        for a in out["ambiguity"]:
            text += " " + _ambiguity_text(a, out["causes"])
        return text
    if out["unexplained"]:
        u = out["unexplained"]
        best = u["best_model"]
        worst = ", ".join(f"{c['name']} ({c['z']:+.1f} SE)" for c in u["conditions"]) or "no single condition"
        if best:
            return (f"a discrepancy no candidate explains: the best model found (base + {', '.join(best)}) still does "
                    f"not fit (chi^2 = {u['goodness_of_fit']['chi2']:.3g} on {u['goodness_of_fit']['dof']} dof, p = "
                    f"{u['goodness_of_fit']['p']:.2g}); still off: {worst}. Base model: {_gof_text(gof)}.")
        return (f"a significant discrepancy ({_gof_text(gof)}) that no candidate explains: {_selection_text(out)}; "
                f"most off: {worst}.")
    return (f"no significant discrepancy: the base model agrees with the data ({_gof_text(gof)}); "
            f"{_selection_text(out)}; no recalibration or extension named.")


def _at_size_text(check: dict) -> str:
    """The fitted model run at the data's size where the diagnosis simulated cheap twins (:mod:`.fidelity`)."""
    g = check["goodness_of_fit"]
    rows = check["conditions"]
    measured = [f"{r['name']} {r['slope']:.2f}" for r in rows if r["slope_measured"]]
    worst = max(rows, key=lambda r: abs(r["z"] or 0.0))
    miss = "" if worst["z"] is None else f" (largest miss {worst['name']}, {worst['z']:+.1f} SE)"
    return (f"Checked at the data's size ({len(rows)} conditions were simulated on cheap twins, corrected by runs at "
            f"their own size): the fitted model there gives chi^2 = {g['chi2']:.3g} on {g['dof']} dof, p = {g['p']:.2g}"
            f"{miss}; the twins' sensitivity relative to the data's size"
            + (f" measured at the fit: {', '.join(measured)}" if measured else ": not measurable at the fit, taken as 1")
            + ".")


def _selection_text(out: dict) -> str:
    """What the selection's first step found, from its own statistics (a candidate that passed its test is
    said to, with what happened next)."""
    step = next((x for x in out["steps"] if x.get("kind") == "single" and x.get("name")), None)
    if step is None:
        return "no candidate is informative (none moves the chi^2 by 1 across its range)"
    text = _test_text(step["name"], step["chi2_before"], step["chi2"], step["test"], step["threshold"],
                      step["cv_chi2_before"], step["cv_chi2"])
    yielded = step.get("preferred_over_test")
    if yielded is not None:
        ext = step["preferred_over"]
        ext_text = _test_text(ext, step["chi2_before"], yielded["chi2"], yielded, step["threshold"],
                              step["cv_chi2_before"], yielded["cv_chi2"])
        text = (f"{ext_text}; but {step['name']} fits within {step['rival_limit']:.3g} of it (chi^2 {step['chi2']:.3g} "
                f"against {yielded['chi2']:.3g}) and a mis-set parameter is preferred over a new effect the data "
                f"cannot tell from it: {text}" + (f"; so the data cannot tell {ext} from a mis-set {step['name']}, "
                                                  "and neither is named" if yielded["passed"] else ""))
    return text


def _test_text(name, before, after, test, threshold, cv_before, cv_after) -> str:
    """One candidate's step test in words, from its numbers."""
    p = test["p_adjusted"]
    minima = f" x {test['local_minima']} minima" if test.get("local_minima", 1) > 1 else ""
    text = f"{name} lowers chi^2 {before:.3g} -> {after:.3g} (p = {test['p']:.2g}{minima}, needs < {threshold:.2g})"
    if p >= threshold:
        return text + ": not significant"
    if cv_after >= cv_before:
        return text + f": significant, but its held-out chi^2 does not fall ({cv_before:.3g} -> {cv_after:.3g})"
    return text + ": it passes its test"


def _ambiguity_text(a: dict, causes) -> str:
    """Two explanations the data cannot tell apart: both fits, and the separating measurement found so far."""
    cause = next((c for c in causes if c["name"] == a["cause"]), None)
    fitted = "" if cause is None else ", ".join(f"{k} = {_value(v)}" for k, v in cause["fitted"].items()) + ", "
    rival = ", ".join(f"{k} = {_value(v)}" for k, v in a["rival_fitted"].items())
    text = (f"These data cannot tell {a['cause']} ({fitted}chi^2 {a['chi2']:.3g}) from {a['rival']} ({rival}, chi^2 "
            f"{a['rival_chi2']:.3g}): either explains them")
    best = a.get("best")
    found = "found so far " if a.get("stopped") else ""
    if best:
        cond = ", ".join(f"{k}={v:g}" if _is_number(v) else f"{k}={v}" for k, v in best["conditions"].items())
        text += (f"; the measurement {found}that would tell them apart: {best['scene']} {best['observable']}"
                 + (f" at {cond}" if cond else "") + f" ({best['how_far']})")
    else:
        closest = (a.get("ranked") or [None])[0]
        text += f"; no measurement searched {found}separates them" + (
            f" (at most {closest['standardised_difference']:.1f} SE apart with {a['planned_repeats']} repeats: "
            f"{closest['scene']} {closest['observable']})" if closest else "")
    if a.get("stopped"):
        text += f" (the search stopped: {a['stopped']})"
    return text + "."


def _verdict_without_candidates(gof, alpha, why, out) -> str:
    text = (f"significant discrepancy ({_gof_text(gof)})" if gof["p"] < alpha
            else f"no significant discrepancy ({_gof_text(gof)})")
    if out["dataset"]["assumed_sd"]:
        text += f" -- with an assumed SD for {', '.join(out['dataset']['assumed_sd'])}"
    return f"{text}; {why}."


def _gof_text(gof) -> str:
    return f"chi^2 = {gof['chi2']:.3g} on {gof['dof']} dof, p = {gof['p']:.2g}"


def _reported(e) -> dict:
    """A relative error the source reports without values (its conclusion: :func:`_reported_conclusion`)."""
    return {"scene": e.scene, "observable": e.observable, "statistic": e.statistic, "conditions": dict(e.conditions),
            "over": e.over, "relative_error_pct": e.relative_error_pct, "compared": e.compared,
            "provenance": e.provenance}


def _reported_conclusion(errors) -> str | None:
    """What relative errors without values allow one to conclude, per scene and observable."""
    if not errors:
        return None
    texts = []
    for scene, observable in dict.fromkeys((e.scene, e.observable) for e in errors):
        group = [e for e in errors if (e.scene, e.observable) == (scene, observable)]
        at = sorted((e for e in group if e.statistic == "at_condition"), key=lambda e: e.relative_error_pct)
        mean = next((e for e in group if e.statistic == "mean_absolute"), None)
        compared = group[0].compared or "the source's model against its test"
        parts = []
        if at:
            where = lambda e: ", ".join(f"{k} = {v}" for k, v in e.conditions.items())  # noqa: E731
            parts.append(f"within {at[0].relative_error_pct:g} % ({where(at[0])}) to {at[-1].relative_error_pct:g} % "
                         f"({where(at[-1])})")
        if mean:
            parts.append(f"{mean.relative_error_pct:g} % on average over {mean.over or 'its conditions'}")
        texts.append(f"{scene} {observable}: {compared} agreed {' and '.join(parts)}. Neither that model's values nor "
                     "the measured ones are given, nor the test's SD or repeats: this model cannot be compared with the "
                     "test, so it is neither confirmed nor contradicted by it, and whether the largest miss is beyond "
                     "the test's own scatter cannot be said. It shows only that a calibration on the other data left "
                     "misses of that size in this test.")
    return " ".join(texts)


def _settings_dict(s: DiagnosisSettings) -> dict:
    out = {}
    for k, v in asdict(s).items():
        out[k] = list(v) if isinstance(v, tuple) else v
    return out


def _finish(out, problem: Problem, session, t0, log) -> dict:
    """Simulation counts (used by this diagnosis, by scene; run now; reused; failed) and wall time."""
    runner = problem.runner
    by_scene: dict[str, int] = defaultdict(int)
    for row in runner.store.get_many(sorted(problem.used_keys)).values():
        by_scene[row.spec["scene"]] += 1
    new = runner.end(session)["new"]
    used = len(problem.used_keys)
    out["simulations"] = {"distinct": used, "new": new, "reused": max(used - new, 0),
                          "failed": len(problem.failures & problem.used_keys), "by_scene": dict(by_scene)}
    out["wall_time_s"] = time.perf_counter() - t0
    log(f"[diagnose] {out['verdict']}")
    return out
