"""diagnosis.json, diagnosis.md and the PNG plots of a diagnosis (matplotlib, Agg).

The Markdown report opens with the verdict in plain words, then what the data say of each cause, then
the statistics. Plots: ``conditions.png`` (one panel per condition on its own scale: measured mean +-
2 SE, the base model, the final model), ``residuals.png`` (standardised residuals in noise SDs on a linear
axis, base and final) and
``candidates.png`` (each informative candidate's chi^2 profile against the base model, with the chi^2
an acceptable fit may have and the fitted value's 95 % interval).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from fjfsim.io.jsonable import json_ready
from fjfsim.runs.markdown import format_number, markdown_table


def write(result: dict, out_dir: str | Path) -> dict:
    """Write diagnosis.json, diagnosis.md and plots into ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plots = _plots(result, out)
    files = {"json": out / "diagnosis.json", "markdown": out / "diagnosis.md", "plots": plots}
    files["json"].write_text(json.dumps(json_ready(result), indent=2, allow_nan=False))
    files["markdown"].write_text(markdown(result, [p.name for p in plots]))
    return files


# -- markdown -----------------------------------------------------------------------------------

def markdown(r: dict, plots: list[str] = ()) -> str:
    d = r["dataset"]
    lines = [f"# Diagnosis: {d['name'] or d['source']}", ""]
    if d["synthetic"]:
        lines += ["> **SYNTHETIC DATA** -- simulated \"measurements\", not a physical test.", ""]
    lines += ["## Verdict", "", f"**{_sentence(r['verdict'])}**", ""]
    if not r["complete"]:
        lines += ["The diagnosis is **incomplete**: no simulation of the base model succeeded.", ""]
    if d["assumed_sd"]:
        lines += [f"The SD of {', '.join(d['assumed_sd'])} is an **assumption** (the source gives none): every "
                  "significance below rests on it.", ""]
    if r["causes"]:
        lines += ["## What the data say", "", _causes_table(r), ""]
    if r.get("unexplained"):
        lines += ["## What remains unexplained", "", _unexplained(r), ""]
    if r["ambiguity"]:
        lines += ["## Explanations the data cannot tell apart", ""]
        for a in r["ambiguity"]:
            lines += [_ambiguity(a), ""]
    if r.get("reported_errors"):
        lines += ["## Comparisons the source reports without values", "", r["reported_errors_conclusion"], ""]
        lines += [f"- {e['compared'] or 'the source'}: {e['relative_error_pct']:g} % ({e['statistic'].replace('_', ' ')}"
                  f"{', ' + ', '.join(f'{k} = {v}' for k, v in e['conditions'].items()) if e['conditions'] else ''}"
                  f"{', ' + e['over'] if e['over'] else ''}; {e['provenance']})" for e in r["reported_errors"]]
        lines += [""]
    lines += [f"Data: `{d['source']}`, {d['n_conditions']} measured condition(s).", ""]
    if d.get("description"):
        lines += [d["description"], ""]
    if d.get("provenance"):
        lines += [f"Provenance: {d['provenance']}", ""]
    if not r["complete"]:
        lines += _simulations(r)
        return "\n".join(lines)
    lines += ["## The base model against the data", "", _conditions_table(r), ""]
    g = r["goodness_of_fit"]
    lines += [f"Goodness of fit of the base model: chi^2 = {g['chi2']:.3g} on {g['dof']} degrees of freedom, "
              f"p = {g['p']:.3g} (an acceptable fit at alpha = {r['settings']['alpha']}: chi^2 <= "
              f"{r['acceptable_chi2']:.3g})."]
    if r.get("goodness_of_fit_final") and r["steps"] and r.get("causes"):
        f = r["goodness_of_fit_final"]
        lines += [f"With the causes fitted: chi^2 = {f['chi2']:.3g} on {f['dof']} dof, p = {f['p']:.3g}."]
    lines += [""]
    if r.get("at_data_size"):
        lines += ["### Cheap twins and the check at the data's size", "", _at_size_table(r["at_data_size"]), ""]
    if r["failed_conditions"]:
        lines += [f"Conditions left out because every base-model run failed: {', '.join(r['failed_conditions'])}.", ""]
    lines += ["### Systematic patterns", "", _patterns_table(r), ""]
    if r["candidates"]:
        lines += ["## Each candidate on its own", "", _candidates_table(r), "",
                  "chi^2 of the base model with that one candidate fitted (alone), its likelihood-ratio test "
                  "against the base model (times the number of separate minima of its chi^2 profile: each is a chance "
                  "to fit noise) and its profile-likelihood 95 % interval; uninformative: the whole range moves the "
                  "chi^2 by less than 1.", ""]
    if r["steps"]:
        lines += ["## Selection, step by step", "", _steps_table(r), ""]
    for s in r.get("skipped_candidates") or []:
        lines += [f"- skipped {s['name']}: {s['reason']}"]
    for p in plots:
        lines += ["", f"![{p}]({p})"]
    lines += [""] + _simulations(r) + ["## Method", "", METHOD, ""]
    return "\n".join(lines)


def _sentence(text: str) -> str:
    return text[:1].upper() + text[1:]


def _simulations(r: dict) -> list[str]:
    sims = r["simulations"]
    by_scene = ", ".join(f"{n} {scene}" for scene, n in sorted((sims.get("by_scene") or {}).items()))
    return ["## Simulations", "",
            f"{sims['distinct']} distinct simulations used ({by_scene}): {sims['new']} run now, {sims['reused']} "
            f"reused (the result store, or earlier in this run); {sims['failed']} failed (a crash is retried once, "
            f"an incomplete run is not: it is deterministic). Wall time {r['wall_time_s']:.1f} s.", ""]


METHOD = """\
- Residual r = measured mean - simulated mean; its variance v = sd^2 / n + v_sim (v_sim: the simulated mean's
  variance, 0 in a deterministic scene); t = r / sqrt(v), two-sided p from Student's t with Welch-Satterthwaite
  degrees of freedom (the sample SD is an estimate, not the true SD).
- One chi^2 throughout: each condition adds its Student-t deviance (nu + 1) log(1 + t^2/nu), divided by its
  Bartlett factor (its mean under the right model), t^2 for a known SD. Fits minimise it; the goodness of fit
  refers it to chi^2 on N - p dof; a likelihood-ratio test differences it (chi^2_k for k added parameters);
  a 95 % interval is where its profile stays within 3.84 of the minimum.
- Patterns: per scene and observable, the weighted mean residual (t test, Satterthwaite dof) and the weighted
  slope of the residual against each condition variable with three or more values, the others fixed.
- Candidates: the uncertain base parameters (the calibration factors and ranges) and the model extensions.
  Each is simulated adaptively: its range ends, then bisection where its chi^2 profile is near its minimum and
  a response changes by more than one standard error between simulated values; a condition it cannot move is not
  simulated again; a candidate whose whole range moves the chi^2 by less than 1 is uninformative.
- Stepwise selection: the best candidate is added when its likelihood-ratio p is below alpha / K
  (Bonferroni over the K candidates of the step) and its leave-one-out chi^2 is lower, a step after the first
  only while the model does not fit; an extension indistinguishable from a base parameter (chi^2 within
  chi^2_1(1 - alpha)) yields to it; a cause no longer significant is dropped; pairs are tried when nothing single
  helps and the model does not fit; each extension must beat base parameters refitted in its place. Causes are
  named only if the final model fits (mis-set parameters also when it does not).
- Each cause's gain: held-out error (RMS of leave-one-out standardised residuals) of the final model against
  the same model without that cause."""


def _fmt(x) -> str:
    return "" if x is None else format_number(x) if isinstance(x, (int, float)) else str(x)


def _causes_table(r: dict) -> str:
    rows = []
    for c in r["causes"]:
        p = c["parameter"]
        lo, hi = c["interval"][p]
        flags = []
        if c["multimodal"]:
            flags.append("multimodal: " + ", ".join(f"{_fmt(a)}-{_fmt(b)}" for a, b in c["interval_pieces"]))
        if c["at_range_end"]:
            flags.append(f"at the {c['at_range_end']} end of its range")
        if c["indistinguishable_from"]:
            flags.append("cannot be told from " + ", ".join(c["indistinguishable_from"]))
        was = _fmt(c["base_value"]) if c["kind"] == "parameter" else f"{_fmt(c['neutral'])} (off)"
        rows.append([("recalibrate " if c["kind"] == "parameter" else "add ") + c["name"], p,
                     was, _fmt(c["fitted"][p]), f"{_fmt(lo)} - {_fmt(hi)}", c["units"], f"{c['gain_pct']:.0f} %",
                     "; ".join(flags)])
    return markdown_table(["cause", "parameter", "was", "fitted", "95 % interval", "units", "own gain", "notes"], rows)


def _unexplained(r: dict) -> str:
    u = r["unexplained"]
    text = []
    if u["best_model"]:
        text.append(f"The best model found adds {', '.join(u['best_model'])} but still does not fit: chi^2 = "
                    f"{u['goodness_of_fit']['chi2']:.3g} on {u['goodness_of_fit']['dof']} dof "
                    f"(p = {u['goodness_of_fit']['p']:.2g}). It is not named as the cause.")
    if u["conditions"]:
        text.append("Conditions still off: " + ", ".join(f"{c['label']} ({c['z']:+.1f} SE)" for c in u["conditions"]) + ".")
    return " ".join(text)


def _ambiguity(a: dict) -> str:
    lines = [f"**{a['cause']}** and **{a['rival']}** fit these data equally well (chi^2 {a['chi2']:.3g} vs "
             f"{a['rival_chi2']:.3g}; the rival fitted at {', '.join(f'{k} = {_fmt(v)}' for k, v in a['rival_fitted'].items())})."]
    if a["ranked"] or a["unknown_se"]:
        rows = [[x["scene"], ", ".join(f"{k}={_fmt(v)}" for k, v in x["conditions"].items()) or "(defaults)",
                 x["observable"], x["final"], x["rival"], x["how_far"], x["se_from"] or "unknown (deterministic scene)"]
                for x in a["ranked"] + a["unknown_se"]]
        heading = "Measurements that would tell them apart" if a.get("best") else \
            "No measurement searched tells them apart; the closest"
        lines += ["", f"{heading} ({a['options_simulated']} simulated with both fitted "
                  f"models, {a['simulations']} simulations; planned repeats {a['planned_repeats']}):", "",
                  markdown_table(["scene", "conditions", "observable", a["cause"], a["rival"], "separation", "SE from"],
                                 rows)]
    if a["scenes_not_reached"]:
        why = a.get("stopped") or "simulation budget"
        lines += ["", f"Not searched ({why}): {', '.join(a['scenes_not_reached'])}."]
    return "\n".join(lines)


def _conditions_table(r: dict) -> str:
    final = bool(r.get("causes"))
    headers = ["condition", "measured mean +- SD (n)", "simulated mean +- SD (R)", "residual", "t", "p"]
    if final:
        headers += ["fitted model", "its t"]
    rows = []
    for c in r["conditions"]:
        meas = (f"{format_number(c['measured_mean'])} +- {format_number(c['measured_sd'])}"
                f"{' (assumed)' if c['sd_assumed'] else ''} ({c['measured_n']})")
        if c["simulated_mean"] is None:
            rows.append([c["name"] + ": " + c["label"], meas, "failed: " + "; ".join(c["failures"][:1]), "", "", ""]
                        + (["", ""] if final else []))
            continue
        sim = (f"{format_number(c['simulated_mean'])} +- {format_number(c['simulated_sd'])} "
               f"({c['simulated_replicates']}{', deterministic' if c['deterministic'] else ''})")
        row = [c["name"] + ": " + c["label"], meas, sim, c["residual"], c["z"],
               f"{c['p']:.2g}{' *' if c['significant'] else ''}"]
        if final:
            row += [c.get("final_mean"), c.get("final_z")]
        rows.append(row)
    return markdown_table(headers, rows) + "\n\\* p < alpha (not corrected for the number of conditions)."


def _at_size_table(check: dict) -> str:
    """The twinned conditions (fjfsim/diagnosis/fidelity.py): twin, sensitivity, the fitted model at the data's size."""
    g = check["goodness_of_fit"]
    rows = [[c["name"], ", ".join(f"{k} = {v}" for k, v in c["twin"].items()),
             f"{c['slope']:.3g}" + ("" if c["slope_measured"] else " (not resolved: 1)"),
             c["twin_change"], c["size_change"], c["measured"], c["predicted_at_size"], c["simulated_at_size"], c["z"]]
            for c in check["conditions"]]
    values = ", ".join(f"{n} = {v:.4g}" for n, v in zip(check["model"], check["values"]))
    return (markdown_table(["condition", "twin", "sensitivity b", "twin's change at the fit", "change at size",
                            "measured", "predicted at size", "run at size", "t"], rows)
            + f"\n\nEvery candidate ran on the twins; the data were mapped onto them through the base model's runs at "
              f"both sizes and b, measured where the twin's change at the fit exceeds 2 SE. The fitted model ({values}) "
              f"run at the data's size: chi^2 = {g['chi2']:.3g} on {g['dof']} dof, p = {g['p']:.3g} "
              f"({check['simulations_at_size']} simulations at the data's size in all).")


def _patterns_table(r: dict) -> str:
    rows = []
    for g in r["patterns"]:
        rows.append([f"{g['scene']} {g['observable']}", "mean residual", g["n"], g["mean_residual"], g["mean_residual_se"],
                     f"{g['p']:.2g}", "yes" if g["systematic_offset"] else "no"])
        for t in g["trends"]:
            rows.append([f"{g['scene']} {g['observable']}", f"slope vs {t['variable']}", t["n"], t["slope"], t["slope_se"],
                         f"{t['p']:.2g}", "yes" if t["significant"] else "no"])
    if not rows:
        return "(no group of conditions to test)"
    return markdown_table(["group", "pattern", "conditions", "estimate", "SE", "p", "significant"], rows)


def _candidates_table(r: dict) -> str:
    rows = []
    for c in r["candidates"]:
        if not c["informative"]:
            rows.append([c["name"], c["kind"], "uninformative", "", "", "", c["simulated_values"]])
            continue
        p = c["parameter"]
        lo, hi = c["interval"][p]
        note = " (multimodal)" if c["multimodal"] else ""
        note += f" (at {c['at_range_end']} end)" if c.get("at_range_end") else ""
        units = "" if c["units"] in ("", "-") else " " + c["units"]
        t = c["test"]
        rows.append([c["name"], c["kind"], f"{p} = {_fmt(c['fitted'][p])}{units}{note}", f"{_fmt(lo)} - {_fmt(hi)}",
                     c["chi2"], f"{t['p']:.2g}" + (f" x {t['local_minima']}" if t["local_minima"] > 1 else ""),
                     c["simulated_values"]])
    return markdown_table(["candidate", "kind", "fitted alone", "95 % interval", "chi^2", "p vs base (x minima)",
                           "values simulated"], rows)


def _steps_table(r: dict) -> str:
    rows = []
    for s in r["steps"]:
        if s["kind"] == "dropped":
            rows.append([s["name"], "dropped", "", "", "", s["reason"]])
            continue
        if not s.get("name"):
            continue
        rows.append([s["name"], "accepted" if s["accepted"] else "not significant",
                     f"{s['chi2_before']:.3g} -> {s['chi2']:.3g}", f"{s['test']['p']:.2g} (< {s['threshold']:.2g}?)",
                     f"{s['cv_chi2_before']:.3g} -> {s['cv_chi2']:.3g}",
                     (f"preferred over {s['preferred_over']} (indistinguishable)" if s.get("preferred_over") else "")
                     + ("; rivals: " + ", ".join(x["name"] for x in s["rivals"]) if s.get("rivals") else "")])
    return markdown_table(["step", "outcome", "chi^2", "p (LR test)", "held-out chi^2", "notes"], rows)


# -- plots --------------------------------------------------------------------------------------

def _plots(r: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    valid = [c for c in r["conditions"] if c["simulated_mean"] is not None]
    if not valid:
        return paths
    final = bool(r.get("causes"))
    cols = min(4, len(valid))
    rows = math.ceil(len(valid) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.9 * cols, 2.5 * rows), squeeze=False)
    for ax, c in zip(axes.ravel(), valid):
        se = c["measured_sd"] / math.sqrt(c["measured_n"])
        ax.errorbar([0], [c["measured_mean"]], yerr=[2 * se], fmt="ko", capsize=4, label="measured mean +- 2 SE")
        ax.plot([1], [c["simulated_mean"]], "s", color="tab:blue", mfc="none", ms=8, label="base model")
        shown = [c["measured_mean"] - 2 * se, c["measured_mean"] + 2 * se, c["simulated_mean"]]
        if final and c.get("final_mean") is not None:
            ax.plot([2], [c["final_mean"]], "^", color="tab:red", ms=8, label="fitted model")
            shown.append(c["final_mean"])
        lo, hi = min(shown), max(shown)
        pad = 0.15 * (hi - lo) if hi > lo else 0.05 * max(abs(hi), 1e-12)
        ax.set_ylim(lo - pad, hi + pad)  # every marker and error bar inside the frame
        ax.set_xlim(-0.6, 2.6)
        ax.set_xticks([0, 1, 2], ["data", "base", "fitted" if final else ""], fontsize=7)
        ax.set_title(f"{c['name']}\nbase t = {c['z']:+.1f}", fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
        ax.set_ylabel(axis_label(c["scene"], c["observable"]), fontsize=7)
    for ax in axes.ravel()[len(valid):]:
        ax.axis("off")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper right", fontsize=7, ncol=3)
    fig.suptitle("each condition on its own scale: measured mean +- 2 SE, the models' means", fontsize=9, x=0.3)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    paths.append(out / "conditions.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(max(5, 0.5 * len(valid) + 2), 3.6))
    xs = range(len(valid))
    ax.bar([i - 0.2 for i in xs], [c["z"] for c in valid], 0.4, label="base model")
    if final:
        ax.bar([i + 0.2 for i in xs], [c.get("final_z") or 0 for c in valid], 0.4, color="tab:red", label="fitted model")
    ax.axhline(0.0, color="k", lw=0.6)
    for level in (-2, 2):
        ax.axhline(level, color="grey", ls="--", lw=0.8)
        ax.annotate(f"{level:+d} SD", (1.0, level), xycoords=("axes fraction", "data"), xytext=(3, 0),
                    textcoords="offset points", va="center", fontsize=7, color="grey")
    ax.set_xticks(list(xs), [c["name"] for c in valid], rotation=45, ha="right", fontsize=7)
    ax.set_ylabel("residual / its noise SD\n(measured - model) / sqrt(v)", fontsize=8)
    ax.set_title("standardised residuals (dashed: 2 noise SDs, about 95 % of a condition's scatter)", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    paths.append(out / "residuals.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    cands = [c for c in r["candidates"] if c["informative"]]
    if cands:
        n = len(cands)
        cols = min(4, n)
        rows = math.ceil(n / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols, 2.8 * rows), squeeze=False)
        acceptable = r["acceptable_chi2_one"] if r.get("acceptable_chi2_one") else None
        for ax, c in zip(axes.ravel(), cands):
            theta, chi2 = c["profile"]["theta"], c["profile"]["chi2"]
            ax.plot(theta, chi2, "-", color="tab:blue")
            ax.plot(c["grid"], [_at(theta, chi2, g) for g in c["grid"]], ".", color="k", ms=4, label="simulated")
            if acceptable:
                ax.axhline(acceptable, color="tab:green", ls="--", lw=1, label="acceptable fit")
            ax.axhline(r["goodness_of_fit"]["chi2"], color="grey", ls=":", lw=1, label="base model")
            p = c["parameter"]
            lo, hi = c["interval"][p]
            ax.axvspan(lo, hi, color="tab:red", alpha=0.15)
            ax.axvline(c["fitted"][p], color="tab:red", lw=0.8)
            if c["scale"] == "log":
                ax.set_xscale("log")
            if min(chi2) > 0:
                ax.set_yscale("log")
            ax.set_xlabel(f"{p} [{c['units']}]", fontsize=8)
            ax.set_ylabel("chi^2", fontsize=8)
            ax.set_title(c["name"], fontsize=9)
            ax.tick_params(labelsize=7)
        for ax in axes.ravel()[n:]:
            ax.axis("off")
        axes.ravel()[0].legend(fontsize=6)
        fig.tight_layout()
        paths.append(out / "candidates.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


_UNIT_SUFFIXES = ("_kg_s", "_m_s2", "_m_s", "_deg", "_m", "_s")


def axis_label(scene: str, observable: str) -> str:
    """An observable in words with its units: ``mass_flow_rate_kg_s`` -> "mass flow rate [kg/s]"."""
    from fjfsim.runs.measured import scene_observables

    units = scene_observables(scene).get(observable, "")
    words = observable
    for suffix in _UNIT_SUFFIXES:
        if words.endswith(suffix) and len(words) > len(suffix):
            words = words[: -len(suffix)]
            break
    return f"{words.replace('_', ' ')} [{units or '-'}]"


def _at(theta, chi2, x) -> float:
    return min(zip(theta, chi2), key=lambda tc: abs(tc[0] - x))[1]
