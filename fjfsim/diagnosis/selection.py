"""Choosing the causes: stepwise selection over the candidates (:func:`select`) on a
:class:`.problem.Problem`.

**Selection** (:func:`select`), stepwise from the base model, each step on what is left -- a step after the
first only while the model with the causes chosen so far does not fit (goodness of fit rejected at alpha):

1. *Forward*: every compatible candidate (base parameters and extensions; two extensions never fill
   one slot) is fitted together with the causes already chosen, first on the surrogates, then the
   best few (``refine_top``) with simulations. The best is accepted when its likelihood-ratio test
   against the current model has p < alpha_1 / K (Bonferroni over the K candidates of the step;
   alpha_1 = (1 - ``pair_alpha_fraction``) alpha; p times the number of separate minima of the candidate's
   chi^2 profile, :meth:`.design.ProfileDesign.local_minima`) and its leave-one-condition-out chi^2 is below the current
   model's. *Parsimony*: an extension whose chi^2 is within the chi^2_1(1 - alpha) critical
   value of a base parameter's cannot be told from a mis-set parameter, and the parameter is taken.
2. *Backward*: a cause that no longer improves the model significantly (p >= alpha) once a later one
   is in is dropped.
3. *Pairs*: when no single candidate is significant and the model does not fit, pairs of candidates
   that may only work together are fitted jointly (screened on the surrogates, the best refined by
   simulation) and tested on chi^2_2 at alpha_2 / (number of pairs), alpha_2 = ``pair_alpha_fraction``
   x alpha.
4. *Against the refitted base model*: each extension chosen must fit better than base parameters refitted
   in its place with no more parameters in all (forward selection over parameters only, from the model
   without it); if they fit within chi^2_1(1 - alpha), they replace it.


Under the base model, the chance that any cause is named is at most alpha (the union bound over the
steps' Bonferroni levels: a later step is only reached after a rejection).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from itertools import combinations

import numpy as np
from scipy import stats

from . import statistics as st
from .candidates import Candidate, compatible
from .fitting import Fit
from .problem import Problem


def select(problem: Problem, candidates: Sequence[Candidate], settings, log=print) -> dict:
    """Stepwise selection of causes (module docstring); returns the steps, the final fit and the
    single-candidate fits (every candidate against the base model)."""
    s = settings
    alpha_single = s.alpha * (1.0 - s.pair_alpha_fraction)
    alpha_pair = s.alpha * s.pair_alpha_fraction
    rival_limit = float(stats.chi2.isf(s.alpha, 1))
    steps: list[dict] = []
    singles: dict[Candidate, Fit] = {}
    pairs_tried = False
    problem.promising_drop = 0.5 * float(stats.chi2.isf(alpha_single / max(len(candidates), 1), 1))
    start = time.perf_counter()
    candidates = list(candidates)
    for i, c in enumerate(candidates):  # a long diagnosis says where it is (a bulk one: an hour or more)
        problem.profile(c)
        c = candidates[i] = problem.beyond_range(c)
        prof = problem.profile(c)
        log(f"[diagnose] profile {i + 1}/{len(candidates)} {c.name}: {len(prof.u)} values; "
            f"{problem.runner.counts()['distinct']} simulations, {time.perf_counter() - start:.0f} s so far")
    problem.freeze_noise()  # the profiles' replicate sets estimate the noise; every chi^2 below uses it
    current = problem.null_fit()
    informative = [c for c in candidates if problem.informative(c)]
    log(f"[diagnose] informative candidates: {[c.name for c in informative]} "
        f"(uninformative: {[c.name for c in candidates if c not in informative]})")
    while len(current.model) < s.max_causes and problem.N - len(current.model) > 1:
        pool = [c for c in informative if compatible(current.model, c)]
        if not pool:
            break
        if current.model and st.goodness_of_fit(current.chi2, problem.N, len(current.model))["p"] >= s.alpha:
            break  # nothing left to explain: the model with its causes fits
        step = _forward(problem, current, pool, alpha_single / len(pool), rival_limit, s, log)
        if not current.model:
            singles = step.pop("_fits")
        else:
            step.pop("_fits")
        if step["accepted"]:
            current = step.pop("_fit")
            steps.append(step)
            if problem.twinned.any():  # the twins' sensitivity, measured at this fit, before the next decision
                current, check = problem.check_at_size(current)
                g = check["goodness_of_fit"]
                step["checked_at_size"] = {"values": check["values"], "chi2": g["chi2"], "dof": g["dof"], "p": g["p"],
                                           "chi2_on_twins": current.chi2}
                log(f"[diagnose]   checked at the data's size: {', '.join(check['model'])} = "
                    f"{', '.join(f'{v:.4g}' for v in current.values)}, chi2 {g['chi2']:.3g} (on the corrected twins "
                    f"{current.chi2:.3g})")
            current, dropped = _backward(problem, current, s.alpha, log)
            for d in dropped:
                steps.append({"kind": "dropped", "name": d.name, "path": d.path, "reason":
                              "no longer significant once a later cause was in (backward step)"})
            continue
        step.pop("_fit", None)
        gof = st.goodness_of_fit(current.chi2, problem.N, len(current.model))
        if pairs_tried or gof["p"] >= s.alpha or len(pool) < 2 or problem.N - len(current.model) < 3:
            steps.append(step)
            break
        pairs_tried = True
        pair = _pairs(problem, current, pool, alpha_pair, s, log)
        if pair["accepted"]:
            current = pair.pop("_fit")
            steps.append(pair)
            continue
        pair.pop("_fit", None)
        steps += [step, pair]
        break
    current, replaced = _against_refitted_base(problem, current, [c for c in informative if c.kind == "parameter"],
                                               steps, alpha_single, rival_limit, s, log)
    return {"final": problem.cross_validate(current), "steps": steps, "singles": singles, "replaced": replaced,
            "informative": informative, "candidates": candidates}


def _forward(problem, current: Fit, pool, threshold, rival_limit, s, log) -> dict:
    approx = {}
    for c in pool:
        approx[c] = problem.fit(current.model + (c,), start=_start(problem, current, c), simulate=False)
    ranked = sorted(pool, key=lambda c: approx[c].chi2)
    refine = [c for j, c in enumerate(ranked[: s.refine_top])  # the best, and the others that may matter
              if j == 0 or current.chi2 - approx[c].chi2 >= problem.promising_drop]
    best_ext = next((c for c in refine if c.kind == "extension"), None)
    if best_ext is not None:  # a parameter that may rival it is refined too (parsimony needs its true chi^2)
        refine += [c for c in ranked if c.kind == "parameter" and c not in refine
                   and approx[c].chi2 - approx[best_ext].chi2 < 2 * rival_limit][:2]
    fits = dict(approx)
    for c in refine:
        fits[c] = problem.fit(current.model + (c,), start=approx[c].u)
    order = sorted(refine, key=lambda c: fits[c].chi2)
    best = order[0]
    parsimony = None
    if best.kind == "extension":
        param = next((c for c in order if c.kind == "parameter" and fits[c].chi2 - fits[best].chi2 < rival_limit), None)
        if param is not None:
            parsimony = best
            best = param
    fit = problem.cross_validate(fits[best])
    test = _test(problem, current, fit, best)
    accepted = bool(test["p_adjusted"] < threshold and fit.cv_chi2 < current.cv_chi2)
    yielded = None
    if parsimony is not None:  # what the extension that yielded did on its own (the verdict says it)
        ext_fit = problem.cross_validate(fits[parsimony])
        yielded = {**_test(problem, current, ext_fit, parsimony), "chi2": ext_fit.chi2, "cv_chi2": ext_fit.cv_chi2,
                   "values": ext_fit.values.tolist()}
        yielded["passed"] = bool(yielded["p_adjusted"] < threshold and ext_fit.cv_chi2 < current.cv_chi2)
    rivals = [c for c in order if c is not best and fits[c].chi2 - fit.chi2 < rival_limit]
    log(f"[diagnose]   step {len(current.model) + 1}: best {best.name} = {fit.values[-1]:.4g}, chi2 "
        f"{current.chi2:.1f} -> {fit.chi2:.1f}, p = {test['p']:.2g} x {test['local_minima']} minima (needs < {threshold:.2g}), "
        f"held-out chi2 "
        f"{current.cv_chi2:.1f} -> {fit.cv_chi2:.1f}{' accepted' if accepted else ''}")
    return {"kind": "single", "accepted": accepted, "name": best.name, "candidate": best, "test": test,
            "threshold": threshold, "n_tested": len(pool), "chi2_before": current.chi2, "chi2": fit.chi2,
            "cv_chi2_before": current.cv_chi2, "cv_chi2": fit.cv_chi2, "values": fit.values.tolist(),
            "paths": list(fit.paths), "rivals": [{"name": c.name, "kind": c.kind, "chi2": fits[c].chi2,
                                                 "fit": fits[c]} for c in rivals],
            "preferred_over": None if parsimony is None else parsimony.name, "preferred_over_test": yielded,
            "rival_limit": rival_limit,
            "ranking": [{"name": c.name, "kind": c.kind, "chi2": fits[c].chi2, "simulated": c in refine}
                        for c in ranked],
            "_fit": fit, "_fits": fits}


def _test(problem, current: Fit, fit: Fit, cand) -> dict:
    """The likelihood-ratio test of ``fit`` (``current`` plus ``cand``) against ``current``, its p multiplied by
    the separate minima of the candidate's profile."""
    test = st.likelihood_ratio_test(current.chi2, fit.chi2, 1)
    test["local_minima"] = problem.local_minima(cand)
    test["p_adjusted"] = min(1.0, test["local_minima"] * test["p"])
    return test


def _start(problem, current: Fit, c) -> np.ndarray:
    return np.append(current.u, problem._axis_optimum((c,)))


def _backward(problem, current: Fit, alpha, log) -> tuple[Fit, list]:
    dropped = []
    while len(current.model) > 1:
        trials = []
        for j, c in enumerate(current.model[:-1]):
            rest = tuple(x for x in current.model if x is not c)
            fit = problem.fit(rest, start=np.delete(current.u, j))
            trials.append((st.likelihood_ratio_test(fit.chi2, current.chi2, 1)["p"], c, fit))
        p, c, fit = max(trials, key=lambda t: t[0])
        if p < alpha:
            break
        log(f"[diagnose]   backward: {c.name} dropped (p = {p:.2g} once the others are in)")
        dropped.append(c)
        current = problem.cross_validate(fit)
    return current, dropped


def _pairs(problem, current: Fit, pool, alpha_pair, s, log) -> dict:
    pairs = [p for p in combinations(pool, 2) if compatible(current.model + (p[0],), p[1])]
    threshold = alpha_pair / max(len(pairs), 1)
    approx = {p: problem.fit(current.model + p, simulate=False,
                             start=np.concatenate([current.u, problem._axis_optimum(p)])) for p in pairs}
    ranked = sorted(pairs, key=lambda p: approx[p].chi2)[: s.refine_top]
    fits = {p: problem.fit(current.model + p, start=approx[p].u) for p in ranked}
    best = min(ranked, key=lambda p: fits[p].chi2) if ranked else None
    if best is None:
        return {"kind": "pair", "accepted": False, "name": None, "n_tested": 0}
    fit = problem.cross_validate(fits[best])
    test = st.likelihood_ratio_test(current.chi2, fit.chi2, 2)
    accepted = bool(test["p"] < threshold and fit.cv_chi2 < current.cv_chi2)
    log(f"[diagnose]   pair {best[0].name} + {best[1].name}: chi2 {current.chi2:.1f} -> {fit.chi2:.1f}, p = "
        f"{test['p']:.2g} (needs < {threshold:.2g}){' accepted' if accepted else ''}")
    return {"kind": "pair", "accepted": accepted, "name": f"{best[0].name} + {best[1].name}",
            "candidates": list(best), "test": test, "threshold": threshold, "n_tested": len(pairs),
            "chi2_before": current.chi2, "chi2": fit.chi2, "cv_chi2_before": current.cv_chi2, "cv_chi2": fit.cv_chi2,
            "values": fit.values.tolist(), "paths": list(fit.paths), "rivals": [], "_fit": fit}


def _against_refitted_base(problem, current: Fit, parameters, steps, alpha_single, rival_limit, s, log):
    """Each chosen extension must fit better than base parameters refitted in its place, with no more
    parameters in all: forward selection over parameters only from the model without it, up to the
    model's size; if that fits within chi^2_1(1 - alpha) of the model, the parameters explain the data as
    well and replace the extension (module docstring)."""
    replaced = []
    for ext in [c for c in current.model if c.kind == "extension"]:
        if ext not in current.model:
            continue
        keep = [j for j, c in enumerate(current.model) if c is not ext]
        rest = tuple(current.model[j] for j in keep)
        base = problem.cross_validate(problem.fit(rest, start=current.u[keep]) if rest else problem.null_fit())
        while len(base.model) < len(current.model):
            pool = [c for c in parameters if compatible(base.model, c)]
            if not pool:
                break
            step = _forward(problem, base, pool, alpha_single / len(pool), rival_limit, s, lambda *a: None)
            if not step["accepted"]:
                break
            base = step["_fit"]
        added = [c for c in base.model if c not in rest]
        if not added or base.chi2 - current.chi2 >= rival_limit:
            continue
        log(f"[diagnose]   {ext.name} replaced: base parameters {[c.name for c in added]} fit as well "
            f"(chi2 {base.chi2:.1f} vs {current.chi2:.1f})")
        replaced.append({"extension": ext.name, "by": [c.name for c in added], "chi2": base.chi2,
                         "chi2_with_extension": current.chi2})
        current = base
    return current, replaced
