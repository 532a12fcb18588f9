"""Diagnose a model against measured data: what it gets wrong, which extension explains it, the gain.

1. **What is wrong.** The base model runs at every measured condition with ``replicates`` seeds
   (a condition whose replicates agree exactly is deterministic: a single-particle scene). Per
   condition: simulated and measured mean +- SD, the residual r = y - mu, z = r / sqrt(v) with
   v = s^2/n + s_sim^2/R and its two-sided p (:mod:`fjfsim.diagnosis.statistics`); the global
   goodness of fit chi^2 (N degrees of freedom); per (scene, observable) the mean residual and the
   weighted trend of the residual against each condition variable that takes >= 3 values while the
   group's other condition variables stay fixed.
2. **The cause.** Each candidate extension (:mod:`fjfsim.diagnosis.candidates`) is simulated on a
   grid of its fitted parameter at all conditions (deterministic conditions with one seed), and fitted
   by weighted least squares, S(theta) = sum (y - f(theta))^2 / v, on the PCHIP interpolation of the
   grid; the full-data optimum is then simulated and added to the grid (``refine_rounds``).
   Cross-validation: leave one condition out (k interleaved folds above ``loo_up_to`` conditions),
   fitting on the rest and predicting the held-out one. A candidate is **significant** when
   (a) the nested F test of its full fit against the base model, F = (S_0 - S_1) / (S_1 / (N - 1)),
   has p < alpha / K (Bonferroni over the K candidates), and (b) its held-out chi^2 is below the base
   model's (the penalty for the fitted parameter: a fit to noise predicts held-out conditions worse).
   The cause is the significant candidate with the lowest held-out chi^2; none significant: no
   cause. Significant rivals whose held-out chi^2 is within the chi^2_1 critical value at alpha of
   the best cannot be told apart: the diagnosis simulates both fitted models at candidate conditions
   (the measured ones, every observable of their scene, and each condition variable beyond and between
   its measured values) and names the one with the largest standardised difference.
3. **The gain.** Held-out error = RMS of the held-out standardised residuals, sqrt(chi^2_cv / N):
   before (the base model: nothing is fitted, so its held-out residuals are its residuals) and after
   (the cause, each condition predicted from a fit without it), absolute and in %.
"""

from __future__ import annotations

import copy
import math
import time
from collections import defaultdict
from dataclasses import asdict, dataclass, fields

import numpy as np
from scipy import stats

from fjfsim.materials import check_count, materials_from_config

from . import statistics as st
from .candidates import Candidate, ResponseTable, candidates_for, fit, is_neutral
from fjfsim.measured import Dataset, check_conditions, scene_config, scene_observables
from .simulations import ConditionRunner


@dataclass(frozen=True)
class DiagnosisSettings:
    """Settings of :func:`diagnose` (``diagnosis.*`` in configs/task/diagnose.yaml)."""

    replicates: int = 3
    """Seeds per condition for the base model (candidates: the same, or 1 at deterministic conditions)."""
    alpha: float = 0.05
    candidates: tuple | None = None
    """Extension names; None: every registered extension."""
    grid_levels: int = 10
    """Grid points per side of neutral: 1, 1/2, ..., 2^-(levels-1) of the way to the range end."""
    refine_rounds: int = 3
    loo_up_to: int = 20
    folds: int = 10
    min_conditions: int = 3
    """Fewer valid conditions than this: residuals and goodness of fit only, no cause analysis."""
    separation_relative_se: float = 0.05
    """Assumed SE of a future measurement of an observable the data do not hold, relative to its value."""
    separation_top: int = 5


def settings_from_mapping(section: dict | None) -> DiagnosisSettings:
    section = dict(section or {})
    known = {f.name for f in fields(DiagnosisSettings)}
    unknown = sorted(set(section) - known)
    if unknown:
        raise ValueError(f"diagnosis: unknown setting(s) {unknown}; known: {sorted(known)}")
    if section.get("candidates") is not None:
        section["candidates"] = tuple(str(c) for c in section["candidates"])
    s = DiagnosisSettings(**section)
    for name in ("replicates", "grid_levels", "loo_up_to", "folds", "min_conditions", "separation_top"):
        check_count(f"diagnosis.{name}", getattr(s, name), 1)
    check_count("diagnosis.refine_rounds", s.refine_rounds, 0)
    if not 0 < float(s.alpha) < 1:
        raise ValueError(f"diagnosis.alpha = {s.alpha!r} must be in (0, 1)")
    if not float(s.separation_relative_se) > 0:
        raise ValueError(f"diagnosis.separation_relative_se = {s.separation_relative_se!r} must be positive")
    return s


def check_inputs(dataset: Dataset, base_material: dict, settings: DiagnosisSettings):
    """Everything that can be wrong before a simulation: the material, the conditions' ranges, the candidates."""
    materials = materials_from_config(copy.deepcopy(dict(base_material)))
    check_conditions(dataset, materials)
    return candidates_for(settings.candidates, dict(base_material))


def diagnose(dataset: Dataset, base_material: dict, runner: ConditionRunner,
             settings: DiagnosisSettings = DiagnosisSettings(), log=print) -> dict:
    """The diagnosis of ``base_material`` against ``dataset`` (see the module docstring) as a JSON-ready dict."""
    t0 = time.perf_counter()
    session = runner.session()
    s = settings
    candidates, skipped = check_inputs(dataset, base_material, s)
    rows = list(dataset.rows)
    params = [{**scene_config(r.scene), **r.conditions} for r in rows]
    log(f"[diagnose] base model at {len(rows)} conditions x {s.replicates} seeds")
    base_runs = [runner.responses(None, None, r.scene, p, r.observable, s.replicates) for r, p in zip(rows, params)]
    table = _condition_table(rows, params, base_runs, s)
    valid = [i for i, c in enumerate(table) if c["simulated_mean"] is not None]
    failed = [table[i]["name"] for i in range(len(rows)) if i not in valid]
    y = np.array([rows[i].mean for i in valid])
    v = np.array([table[i]["variance"] for i in valid])
    mu0 = np.array([table[i]["simulated_mean"] for i in valid])
    z_eq = np.array([table[i]["z_equivalent"] for i in valid])
    gof = st.goodness_of_fit(z_eq)
    patterns = _patterns(rows, params, table, valid, s.alpha)
    chi2_base = float(np.sum((y - mu0) ** 2 / v))
    n = len(valid)
    error_before = math.sqrt(chi2_base / n) if n else math.nan
    out = {
        "dataset": {"name": dataset.name, "source": dataset.source, "synthetic": dataset.synthetic,
                    "provenance": dataset.provenance, "description": dataset.description, "n_conditions": len(rows)},
        "settings": {k: (list(v_) if isinstance(v_, tuple) else v_) for k, v_ in asdict(s).items()},
        "conditions": table, "failed_conditions": failed, "goodness_of_fit": gof, "patterns": patterns,
        "cause": None, "candidates": [], "skipped_candidates": skipped, "ambiguity": None,
        "error_before": error_before, "error_after": error_before, "gain_abs": 0.0, "gain_pct": 0.0,
        "error_definition": "held-out RMS of standardised residuals, sqrt(sum z_cv^2 / N) (dimensionless)",
    }
    if n < s.min_conditions or not candidates:
        why = (f"{n} valid condition(s): the cause analysis needs at least {s.min_conditions} (cross-validation)"
               if n < s.min_conditions else "no candidate extension to test")
        out["verdict"] = _verdict_without_candidates(gof, s.alpha, why)
        return _finish(out, runner, session, t0, log)

    folds = st.folds(n, s.loo_up_to, s.folds)
    grid_reps = [1 if table[i]["deterministic"] else s.replicates for i in valid]
    results = []
    for cand in candidates:
        log(f"[diagnose] candidate {cand.name}: grid of {cand.parameter.name}")
        responses = ResponseTable(np.array([cand.parameter.neutral]), mu0[None, :].copy())
        grid = [g for g in cand.grid(s.grid_levels) if not is_neutral(cand, g)]
        _simulate_points(runner, cand, grid, rows, params, valid, grid_reps, responses)
        results.append(_score(cand, responses, y, v, chi2_base, folds, s, runner, rows, params, valid, grid_reps,
                              len(candidates), log))
    results.sort(key=lambda c: c["cv_chi2"])
    out["candidates"] = [{k: c[k] for k in c if not k.startswith("_")} for c in results]
    significant = [c for c in results if c["significant"]]
    cause = significant[0] if significant else None
    if cause is None:
        out["verdict"] = _verdict_no_cause(gof, s.alpha, results)
        return _finish(out, runner, session, t0, log)

    out["cause"] = cause["name"]
    out["fitted"] = cause["fitted"]
    out["error_after"] = cause["held_out_error"]
    out["gain_abs"] = error_before - cause["held_out_error"]
    out["gain_pct"] = 100.0 * (1.0 - cause["held_out_error"] / error_before) if error_before > 0 else 0.0
    after = cause["_full_prediction"]
    held = cause["_held_out_prediction"]
    for j, i in enumerate(valid):
        table[i]["extended_mean"] = float(after[j])
        table[i]["extended_z"] = float((y[j] - after[j]) / math.sqrt(v[j]))
        table[i]["held_out_mean"] = float(held[j])
        table[i]["held_out_z"] = float((y[j] - held[j]) / math.sqrt(v[j]))
    out["goodness_of_fit_extended"] = {"chi2": cause["chi2"], "dof": n - 1,
                                       "p": float(stats.chi2.sf(cause["chi2"], n - 1)) if n > 1 else math.nan}
    limit = float(stats.chi2.isf(s.alpha, 1))
    rivals = [c for c in significant[1:] if c["cv_chi2"] - cause["cv_chi2"] < limit]
    if rivals:
        log(f"[diagnose] {cause['name']} and {[r['name'] for r in rivals]} within noise: searching a separating measurement")
        out["ambiguity"] = {
            "candidates": [cause["name"]] + [r["name"] for r in rivals],
            "criterion": f"held-out chi^2 within {limit:.2f} (chi^2_1 critical value at alpha = {s.alpha}) of the best",
            "separating": [_separation(cause, r, runner, rows, params, valid, table, s) for r in rivals],
        }
    out["verdict"] = _verdict_cause(out, cause, s)
    return _finish(out, runner, session, t0, log)


# -- per condition ------------------------------------------------------------------------------

def _condition_table(rows, params, base_runs, s: DiagnosisSettings) -> list[dict]:
    table = []
    for r, p, run in zip(rows, params, base_runs):
        reps = run["responses"][0]
        ok = reps[np.isfinite(reps)]
        entry = {"name": r.name, "scene": r.scene, "observable": r.observable, "conditions": dict(r.conditions),
                 "label": r.label(), "measured_mean": r.mean, "measured_sd": r.sd, "measured_n": r.n,
                 "provenance": r.provenance, "simulated_mean": None, "simulated_sd": None,
                 "simulated_replicates": int(ok.size), "failed_replicates": int(reps.size - ok.size),
                 "deterministic": False, "seeds": [int(x) for x in run["seeds"][0]],
                 "failures": [f.error.splitlines()[0] for f in run["failures"]]}
        if ok.size:
            deterministic = bool(ok.size >= 2 and np.ptp(ok) <= 1e-12 * max(abs(float(ok.mean())), 1e-300))
            sd_sim = 0.0 if deterministic or ok.size < 2 else float(np.std(ok, ddof=1))
            variance = float(st.combined_variance(r.sd, r.n, sd_sim, max(ok.size, 1)))
            dof = float(st.welch_dof(r.sd, r.n, sd_sim, max(ok.size, 1)))
            residual = r.mean - float(ok.mean())
            sig = st.residual_significance(residual, variance, dof)
            entry.update(simulated_mean=float(ok.mean()), simulated_sd=sd_sim,
                         deterministic=deterministic,
                         residual=residual, standard_error=math.sqrt(variance), variance=variance, dof=dof,
                         z=float(sig["z"]), p=float(sig["p"]), z_equivalent=float(sig["z_equivalent"]),
                         significant=bool(sig["p"] < s.alpha))
        table.append(entry)
    return table


def _patterns(rows, params, table, valid, alpha) -> list[dict]:
    groups = defaultdict(list)
    for i in valid:
        groups[(rows[i].scene, rows[i].observable)].append(i)
    out = []
    for (scene, observable), idx in groups.items():
        r = np.array([table[i]["residual"] for i in idx])
        se = np.array([table[i]["standard_error"] for i in idx])
        entry = {"scene": scene, "observable": observable, "n": len(idx), **st.bias(r, se), "trends": []}
        entry["systematic_offset"] = bool(entry["p"] < alpha)
        variables = sorted({k for i in idx for k, val in params[i].items() if _is_number(val)})
        for var in variables:
            # hold the other condition variables fixed: the largest subset of the group that shares them
            subsets = defaultdict(list)
            for i in idx:
                subsets[repr(sorted((k, val) for k, val in params[i].items() if k != var))].append(i)
            sub = max(subsets.values(), key=len)
            x = np.array([float(params[i][var]) for i in sub])
            if len(np.unique(x)) < 3:
                continue
            pos = [idx.index(i) for i in sub]
            t = st.trend(x, r[pos], se[pos])
            t.update(variable=var, conditions=[rows[i].name for i in sub],
                     significant=bool(np.isfinite(t["p"]) and t["p"] < alpha))
            entry["trends"].append(t)
        out.append(entry)
    return out


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# -- candidates ---------------------------------------------------------------------------------

def _simulate_points(runner, cand, values, rows, params, valid, grid_reps, responses: ResponseTable):
    if not values:
        return
    means = np.full((len(values), len(valid)), np.nan)
    for j, i in enumerate(valid):
        run = runner.responses(cand, values, rows[i].scene, params[i], rows[i].observable, grid_reps[j])
        means[:, j] = _row_means(run["responses"])
    for value, row in zip(values, means):
        responses.add(value, row)


def _profile(responses: ResponseTable, y, v, points: int = 81) -> dict:
    """chi^2 of the interpolated model over the grid's span (for the report's plot)."""
    lo, hi = responses.values[0], responses.values[-1]
    theta = np.unique(np.concatenate([np.linspace(lo, hi, points), responses.values]))
    chi2 = np.nansum((y[None, :] - responses.predict(theta)) ** 2 / v[None, :], axis=1)
    return {"theta": theta.tolist(), "chi2": chi2.tolist()}


def _row_means(responses: np.ndarray) -> np.ndarray:
    """Mean over the replicates of each row, ignoring failed (NaN) runs; NaN where all failed."""
    ok = np.isfinite(responses)
    counts = ok.sum(axis=1)
    sums = np.where(ok, responses, 0.0).sum(axis=1)
    return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def _score(cand: Candidate, responses: ResponseTable, y, v, chi2_base, folds, s, runner, rows, params, valid,
           grid_reps, n_candidates, log) -> dict:
    n = len(y)
    everything = np.arange(n)
    theta, chi2 = fit(responses, y, v, everything)
    refined = []
    for _ in range(s.refine_rounds):
        if chi2_base - chi2 < 1.0 or responses.has(theta) or is_neutral(cand, theta):
            break
        _simulate_points(runner, cand, [theta], rows, params, valid, grid_reps, responses)
        refined.append(theta)
        new_theta, chi2 = fit(responses, y, v, everything)
        moved = abs(new_theta - theta)
        theta = new_theta
        if moved <= 0.02 * abs(theta - cand.parameter.neutral):
            break
    held = np.full(n, np.nan)
    fold_thetas = []
    for h in folds:
        train = np.setdiff1d(everything, h)
        t_h, _ = fit(responses, y, v, train)
        fold_thetas.append(t_h)
        held[h] = responses.predict(t_h)[h]
    cv_chi2 = float(np.nansum((y - held) ** 2 / v))
    full = responses.predict(theta)
    f_test = st.nested_f_test(chi2_base, chi2, 1, n)
    threshold = s.alpha / n_candidates
    significant = bool(np.isfinite(f_test["p"]) and f_test["p"] < threshold and cv_chi2 < chi2_base)
    p = cand.parameter
    entry = {
        "name": cand.name, "parameter": p.name, "units": p.units, "neutral": p.neutral, "range": [p.low, p.high],
        "fitted": {p.name: theta}, "fixed": {k: val for k, val in cand.extension.defaults.items() if k != p.name},
        "fold_fits": {"min": float(np.min(fold_thetas)), "max": float(np.max(fold_thetas))},
        "chi2": float(chi2), "chi2_base": chi2_base, "bic": float(chi2 + math.log(n)),
        "bic_base": chi2_base, "f_test": f_test, "p_threshold": threshold,
        "cv_chi2": cv_chi2, "cv_chi2_base": chi2_base,
        "held_out_error": math.sqrt(cv_chi2 / n), "score": math.sqrt(cv_chi2 / n),
        "gain_pct": 100.0 * (1.0 - math.sqrt(cv_chi2 / chi2_base)) if chi2_base > 0 else 0.0,
        "significant": significant, "grid": [float(x) for x in responses.values], "refined_at": refined,
        "profile": _profile(responses, y, v),
        "_full_prediction": full, "_held_out_prediction": held, "_responses": responses,
    }
    log(f"[diagnose]   {cand.name}: {p.name} = {theta:.4g}, chi2 {chi2_base:.1f} -> {chi2:.1f}, "
        f"held-out chi2 {cv_chi2:.1f}, F p = {f_test['p']:.2g}{' (significant)' if significant else ''}")
    return entry


# -- ambiguity ----------------------------------------------------------------------------------

def _separation(best: dict, rival: dict, runner, rows, params, valid, table, s: DiagnosisSettings) -> dict:
    from fjfsim.extensions import load_extension

    models = []
    for c in (best, rival):
        ext = load_extension(c["name"])
        cand = Candidate(ext, ext.parameter(c["parameter"]))
        models.append((cand, c["fitted"][c["parameter"]]))
    deterministic = defaultdict(lambda: True)
    measured_se = defaultdict(list)
    for i in valid:
        deterministic[rows[i].scene] &= table[i]["deterministic"]
        measured_se[(rows[i].scene, rows[i].observable)].append(table[i]["standard_error"])
    options = []
    for scene, conditions, origin in _candidate_conditions(rows, params, valid):
        for observable in scene_observables(scene):
            options.append((scene, conditions, observable, origin))
    scored = []
    for scene, conditions, observable, origin in options:
        reps = 1 if deterministic[scene] else s.replicates
        means = []
        for cand, theta in models:
            run = runner.responses(cand, [theta], scene, conditions, observable, reps)["responses"][0]
            means.append(float(np.nanmean(run)) if np.isfinite(run).any() else math.nan)
        if not all(map(math.isfinite, means)):
            continue
        if measured_se[(scene, observable)]:
            se, se_from = float(np.median(measured_se[(scene, observable)])), "the data's SE of this observable"
        else:
            se = s.separation_relative_se * max(abs(means[0]), abs(means[1]), 1e-12)
            se_from = f"assumed {100 * s.separation_relative_se:g} % of the value"
        scored.append({"scene": scene, "conditions": _overrides(scene, conditions), "observable": observable,
                       "origin": origin, best["name"]: means[0], rival["name"]: means[1],
                       "difference": means[0] - means[1], "standard_error": se, "se_from": se_from,
                       "standardised_difference": abs(means[0] - means[1]) / se})
    scored.sort(key=lambda d: -d["standardised_difference"])
    top = scored[: s.separation_top]
    return {"between": [best["name"], rival["name"]], "best": top[0] if top else None, "ranked": top,
            "options_simulated": len(scored)}


def _candidate_conditions(rows, params, valid):
    """The measured conditions, then each numeric condition variable beyond and between its measured values."""
    from fjfsim.scenes import RunContext, load_scene

    seen, out = set(), []
    by_scene = defaultdict(list)
    for i in valid:
        by_scene[rows[i].scene].append(params[i])
    for scene, plist in by_scene.items():
        for p in plist:
            key = repr(sorted(p.items(), key=lambda kv: kv[0]))
            if key not in seen:
                seen.add(key)
                out.append((scene, p, "measured condition"))
        overridden = {k for i in valid if rows[i].scene == scene for k, val in rows[i].conditions.items()
                      if _is_number(val)}
        for var in sorted(overridden):
            measured = sorted({float(p[var]) for p in plist})
            lo, hi = measured[0], measured[-1]
            span = (hi - lo) or abs(hi) or 1.0
            new = {lo - span / 2, hi + span / 2} | {0.5 * (a + b) for a, b in zip(measured[:-1], measured[1:])}
            if lo >= 0:
                new = {x for x in new if x >= 0}
            for x in sorted(new - set(measured)):
                template = min(plist, key=lambda p: abs(float(p[var]) - x))
                cand = {**template, var: x}
                key = repr(sorted(cand.items(), key=lambda kv: kv[0]))
                if key in seen:
                    continue
                seen.add(key)
                try:
                    load_scene(scene)(cand, RunContext(materials=None))
                except Exception:  # noqa: BLE001 - outside the scene's allowed range: not a candidate
                    continue
                out.append((scene, cand, f"new value of {var}"))
    return out


def _overrides(scene: str, conditions: dict) -> dict:
    defaults = scene_config(scene)
    return {k: val for k, val in conditions.items() if defaults.get(k) != val}


# -- verdicts -----------------------------------------------------------------------------------

def _verdict_without_candidates(gof, alpha, why) -> str:
    fit_text = _gof_text(gof)
    if gof["p"] < alpha:
        return f"significant discrepancy ({fit_text}); {why}"
    return f"no significant discrepancy ({fit_text}); {why}"


def _verdict_no_cause(gof, alpha, results) -> str:
    best = results[0]
    why = (f"the best candidate, {best['name']}, has F-test p = {best['f_test']['p']:.3g} (needs < "
           f"{best['p_threshold']:.3g}) and held-out chi^2 {best['cv_chi2']:.3g} vs the base model's {best['cv_chi2_base']:.3g}")
    if gof["p"] < alpha:
        return f"significant discrepancy ({_gof_text(gof)}) that no candidate extension explains beyond noise; {why}"
    return (f"no significant discrepancy: the base model agrees with the data ({_gof_text(gof)}) and no candidate "
            f"extension improves it beyond noise; {why}")


def _verdict_cause(out, cause, s) -> str:
    p = cause["parameter"]
    text = (f"cause: {cause['name']} ({p} = {cause['fitted'][p]:.4g} {cause['units']}); held-out error "
            f"{out['error_before']:.3g} -> {out['error_after']:.3g} ({out['gain_pct']:.0f} % lower); "
            f"F test p = {cause['f_test']['p']:.2g} < {cause['p_threshold']:.3g}")
    if out["ambiguity"]:
        others = out["ambiguity"]["candidates"][1:]
        sep = [a["best"] for a in out["ambiguity"]["separating"] if a["best"]]
        text += f"; cannot be told apart from {', '.join(others)} with these data"
        if sep:
            b = sep[0]
            cond = ", ".join(f"{k}={v}" for k, v in b["conditions"].items())
            text += (f"; the measurement that would: {b['scene']} {b['observable']}" + (f" at {cond}" if cond else "")
                     + f" ({b['standardised_difference']:.1f} SE apart)")
    return text


def _gof_text(gof) -> str:
    return f"chi^2 = {gof['chi2']:.3g} on {gof['dof']} dof, p = {gof['p']:.3g}"


def _finish(out, runner, session, t0, log) -> dict:
    out["simulations"] = runner.end(session)
    out["wall_time_s"] = time.perf_counter() - t0
    log(f"[diagnose] {out['verdict']}")
    return out
