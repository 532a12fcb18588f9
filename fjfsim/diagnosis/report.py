"""diagnosis.json, diagnosis.md and the PNG plots of a diagnosis (matplotlib, Agg)."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

from fjfsim.calibration.paper_tables import format_number, markdown_table
from fjfsim.io.jsonable import json_ready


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
    lines += [f"Data: `{d['source']}`, {d['n_conditions']} measured condition(s).", ""]
    if d.get("description"):
        lines += [d["description"], ""]
    if d.get("provenance"):
        lines += [f"Provenance: {d['provenance']}", ""]
    lines += ["## Verdict", "", f"**{r['verdict']}**", ""]
    if r["cause"]:
        lines += [f"Held-out error (RMS standardised residual): **{r['error_before']:.3g} -> {r['error_after']:.3g}** "
                  f"({r['gain_abs']:.3g} lower, {r['gain_pct']:.0f} %)."]
        lines += [""]
    lines += ["## What the base model gets wrong", "", _conditions_table(r), ""]
    g = r["goodness_of_fit"]
    lines += [f"Goodness of fit of the base model: chi^2 = {g['chi2']:.3g} on {g['dof']} degrees of freedom, "
              f"p = {g['p']:.3g} (chi^2/dof = {g['reduced_chi2']:.3g}).", ""]
    if r.get("goodness_of_fit_extended"):
        e = r["goodness_of_fit_extended"]
        lines += [f"With the cause fitted ({r['cause']}): chi^2 = {e['chi2']:.3g} on {e['dof']} dof, p = {e['p']:.3g}.", ""]
    if r["failed_conditions"]:
        lines += [f"Conditions left out because every base-model run failed: {', '.join(r['failed_conditions'])}.", ""]
    lines += ["### Systematic patterns", "", _patterns_table(r), ""]
    if r["candidates"]:
        lines += ["## Candidate causes", "", _candidates_table(r), ""]
        lines += ["Score = held-out error (leave-one-condition-out RMS standardised residual; the base model's is "
                  f"{r['error_before']:.3g}). Significant: nested F test p below alpha/K and a held-out chi^2 below the "
                  "base model's.", ""]
    for s in r.get("skipped_candidates") or []:
        lines += [f"- skipped {s['name']}: {s['reason']}"]
    if r.get("ambiguity"):
        a = r["ambiguity"]
        lines += ["", "## Causes the data cannot tell apart", "",
                  f"{', '.join(a['candidates'])}: {a['criterion']}.", ""]
        for sep in a["separating"]:
            lines += [f"Measurements that would separate {sep['between'][0]} and {sep['between'][1]} "
                      f"({sep['options_simulated']} options simulated with both fitted models):", ""]
            rows = [[x["scene"], ", ".join(f"{k}={v}" for k, v in x["conditions"].items()) or "(defaults)",
                     x["observable"], x[sep["between"][0]], x[sep["between"][1]], x["standard_error"],
                     x["standardised_difference"], x["se_from"]] for x in sep["ranked"]]
            lines += [markdown_table(["scene", "conditions", "observable", sep["between"][0], sep["between"][1], "SE",
                                      "difference / SE", "SE from"], rows), ""]
    for p in plots:
        lines += [f"![{p}]({p})", ""]
    sims = r["simulations"]
    lines += ["## Simulations", "",
              f"{sims['distinct']} distinct simulations used: {sims['new']} run now, {sims['reused']} reused (the result "
              f"store, or earlier in this run); "
              f"{sims['failed']} failed twice (left out of the interpolation). Wall time {r['wall_time_s']:.1f} s.", "",
              "## Method", "", METHOD, ""]
    return "\n".join(lines)


METHOD = """\
- Residual r = measured mean - simulated mean; its variance v = sd_meas^2 / n + sd_sim^2 / R (measured
  repeats n, simulation replicates R with distinct seeds; a deterministic condition has sd_sim = 0);
  z = r / sqrt(v), two-sided p from Student's t with Welch-Satterthwaite degrees of freedom.
- Goodness of fit: chi^2 = sum of z_eq^2 (z mapped to the normal deviate of the same tail probability)
  on N degrees of freedom (the base model is not fitted to these data).
- Patterns: per scene and observable, the weighted mean residual (z test) and the weighted least-squares
  slope of the residual against each condition variable with three or more values, the other condition
  variables held fixed (t test, n - 2 dof).
- Candidates: each extension's fitted parameter on a grid (neutral and 2^-k of the way to each range end),
  simulated once at every condition; fits minimise sum (y - f(theta))^2 / v on the PCHIP interpolation;
  the full-data optimum is simulated and added to the grid. Leave-one-condition-out cross-validation
  (10 folds above 20 conditions) refits without each condition and predicts it.
- A cause is named when the nested F test of the fitted extension against the base model has
  p < alpha / K (Bonferroni, K candidates) and its held-out chi^2 is below the base model's; the best such
  candidate (lowest held-out chi^2) is the cause. Rivals within the chi^2_1 critical value are reported as
  indistinguishable, with the simulated measurement that would separate them."""


def _conditions_table(r: dict) -> str:
    cause = r["cause"]
    headers = ["condition", "measured mean +- SD (n)", "simulated mean +- SD (R)", "residual", "z", "p"]
    if cause:
        headers += [f"{cause} (fit)", f"{cause} held-out z"]
    rows = []
    for c in r["conditions"]:
        meas = f"{format_number(c['measured_mean'])} +- {format_number(c['measured_sd'])} ({c['measured_n']})"
        if c["simulated_mean"] is None:
            rows.append([c["name"] + ": " + c["label"], meas, "failed", "", "", ""] + (["", ""] if cause else []))
            continue
        sim = (f"{format_number(c['simulated_mean'])} +- {format_number(c['simulated_sd'])} "
               f"({c['simulated_replicates']}{', deterministic' if c['deterministic'] else ''})")
        row = [c["name"] + ": " + c["label"], meas, sim, c["residual"], c["z"],
               f"{c['p']:.2g}{' *' if c['significant'] else ''}"]
        if cause:
            row += [c.get("extended_mean"), c.get("held_out_z")]
        rows.append(row)
    return markdown_table(headers, rows) + "\n\\* p < alpha (not corrected for the number of conditions)."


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
        value = c["fitted"][c["parameter"]]
        rows.append([c["name"], f"{c['parameter']} = {format_number(value)} {c['units']}",
                     f"{format_number(c['fold_fits']['min'])} .. {format_number(c['fold_fits']['max'])}",
                     c["chi2"], c["f_test"]["F"], f"{c['f_test']['p']:.2g}", c["cv_chi2"], c["score"],
                     f"{c['gain_pct']:.0f} %", "yes" if c["significant"] else "no"])
    return markdown_table(["candidate", "fitted", "fold fits", "chi^2", "F", "p (F)", "held-out chi^2", "score",
                           "held-out gain", "significant"], rows)


# -- plots --------------------------------------------------------------------------------------

def _plots(r: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    valid = [c for c in r["conditions"] if c["simulated_mean"] is not None]
    if not valid:
        return paths
    groups = defaultdict(list)
    for c in valid:
        groups[(c["scene"], c["observable"])].append(c)
    fig, axes = plt.subplots(1, len(groups), figsize=(4.2 * len(groups), 3.6), squeeze=False)
    for ax, ((scene, observable), conds) in zip(axes[0], groups.items()):
        var = _varying(conds)
        x = [float(c["conditions"][var]) for c in conds] if var else list(range(len(conds)))
        ax.errorbar(x, [c["measured_mean"] for c in conds],
                    yerr=[c["measured_sd"] / math.sqrt(c["measured_n"]) for c in conds], fmt="ko", capsize=3,
                    label="measured (+- SE)")
        ax.errorbar(x, [c["simulated_mean"] for c in conds],
                    yerr=[(c["simulated_sd"] or 0) / math.sqrt(max(c["simulated_replicates"], 1)) for c in conds],
                    fmt="s", color="tab:blue", mfc="none", capsize=3, label="base model")
        if r["cause"]:
            ax.plot(x, [c.get("extended_mean") for c in conds], "^", color="tab:red", label=f"+ {r['cause']} (fit)")
        ax.set_xlabel(var or "condition")
        if not var:
            ax.set_xticks(x, [c["name"] for c in conds], rotation=30, fontsize=7)
        ax.set_ylabel(observable)
        ax.set_title(scene)
        ax.legend(fontsize=7)
    fig.tight_layout()
    paths.append(out / "conditions.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(max(5, 0.5 * len(valid) + 2), 3.6))
    xs = range(len(valid))
    ax.bar([i - 0.2 for i in xs], [c["z"] for c in valid], 0.4, label="base model")
    if r["cause"]:
        ax.bar([i + 0.2 for i in xs], [c.get("held_out_z") or 0 for c in valid], 0.4, color="tab:red",
               label=f"+ {r['cause']} (held out)")
    for level in (-2, 2):
        ax.axhline(level, color="grey", ls="--", lw=0.8)
    ax.set_xticks(list(xs), [c["name"] for c in valid], rotation=45, ha="right", fontsize=7)
    ax.set_ylabel("standardised residual z")
    ax.legend(fontsize=7)
    fig.tight_layout()
    paths.append(out / "residuals.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    if r["candidates"]:
        cands = r["candidates"]
        fig, axes = plt.subplots(1, len(cands) + 1, figsize=(3.4 * (len(cands) + 1), 3.3))
        names = [c["name"] for c in cands]
        axes[0].bar(["base"] + names, [r["error_before"]] + [c["score"] for c in cands],
                    color=["grey"] + ["tab:red" if c["significant"] else "tab:blue" for c in cands])
        axes[0].set_ylabel("held-out error")
        axes[0].tick_params(axis="x", rotation=40, labelsize=7)
        for ax, c in zip(axes[1:], cands):
            ax.plot(c["profile"]["theta"], c["profile"]["chi2"], "-", color="tab:blue")
            ax.plot(c["grid"], [_at(c, g) for g in c["grid"]], ".", color="k", ms=3)
            ax.axvline(c["fitted"][c["parameter"]], color="tab:red", lw=0.8)
            grid = c["grid"]
            if len(grid) > 2 and grid[0] == c["neutral"] and grid[1] > 0 and grid[-1] / grid[1] > 100:
                ax.set_xscale("symlog", linthresh=grid[1])
                ax.set_xlim(grid[0], grid[-1])
            if min(c["profile"]["chi2"]) > 0:
                ax.set_yscale("log")
            ax.set_xlabel(f"{c['parameter']} [{c['units']}]", fontsize=8)
            ax.set_ylabel("chi^2")
            ax.set_title(c["name"], fontsize=9)
        fig.tight_layout()
        paths.append(out / "candidates.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def _at(candidate: dict, theta: float) -> float:
    pairs = zip(candidate["profile"]["theta"], candidate["profile"]["chi2"])
    return min(pairs, key=lambda tc: abs(tc[0] - theta))[1]


def _varying(conds: list[dict]):
    best, count = None, 1
    for key in {k for c in conds for k in c["conditions"]}:
        values = [c["conditions"].get(key) for c in conds]
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values) and len(set(values)) > count:
            best, count = key, len(set(values))
    return best
