"""Files of a calibration run: calibration.json, calibration.md with PNG plots per phase, and the
calibrated material as a config file (``configs/material/*.yaml`` shape).

Everything here reads the JSON-ready result dict of a strategy (:mod:`fjfsim.calibration.strategies`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from fjfsim.calibration.figures import factor_key, fit_title, main_effects_figure, observable_label
from fjfsim.calibration.paper_tables import markdown_anova as anova_table
from fjfsim.runs.markdown import format_number as fmt
from fjfsim.runs.markdown import markdown_table as table


def write(result: dict, output_dir: str | Path, material_name: str, material_dir: str | Path | None = None,
          title: str = "") -> dict:
    """Write calibration.json, calibration.md, plots and ``<material_name>.yaml`` (also into
    ``material_dir`` when given and the calibration was :func:`verified`); return {"json", "markdown", "material",
    "figures"} paths, and "material_not_shared" (why not) where ``material_dir`` got no file."""
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    result = result | {"figures": []}
    paths = {"json": output_dir / "calibration.json", "markdown": output_dir / "calibration.md"}
    if result.get("material") is not None:
        paths["material"] = [write_material(result, output_dir / f"{material_name}.yaml")]
        if material_dir is not None and verified(result):
            paths["material"].append(write_material(result, Path(material_dir) / f"{material_name}.yaml"))
        elif material_dir is not None:
            result["material_not_shared"] = paths["material_not_shared"] = (
                f"not written into {material_dir}: the calibration was not verified (only a verified material is "
                "offered as material=<name>)")
        result["material_files"] = [str(p) for p in paths["material"]]
    # the result first: hours of simulation are never lost to a plotting error
    paths["json"].write_text(json.dumps(result, indent=2, allow_nan=False) + "\n")
    result["figures"] = paths["figures"] = [p.name for p in _figures(result, output_dir)]
    paths["json"].write_text(json.dumps(result, indent=2, allow_nan=False) + "\n")
    paths["markdown"].write_text(markdown(result, title))
    return paths


def verified(result: dict) -> bool:
    """Whether a calibration's verification at its optimum was met (every measurement's, for ``multi``);
    False for a stopped or unverified one."""
    if "error" in result:
        return False
    if result.get("strategy") == "multi":
        return bool(result.get("verification_met"))
    return bool((result.get("verification") or {}).get("met"))


def new_file(path: Path) -> tuple[Path, object]:
    """``path``, or ``<stem>_2<suffix>``, ``_3``, ... where it exists, created exclusively (``open(..., "x")``:
    no file is ever replaced, not even by a run writing at the same moment); the path and its open text file."""
    candidate, k = path, 1
    while True:
        try:
            return candidate, open(candidate, "x")
        except FileExistsError:
            k += 1
            candidate = path.with_name(f"{path.stem}_{k}{path.suffix}")


def write_material(result: dict, path: Path) -> Path:
    """The calibrated material as a config file that ``material=<name>`` selects from a folder on
    the config search path whose ``material/`` holds it: the user config folder (see
    :mod:`fjfsim.config_search`) or ``--config-dir <dir>``. Its header states the time step it was
    calibrated at (a different step changes the response: run it at the same). An existing file is never
    replaced: the material goes to a new name (:func:`new_file`), which is returned; a file that already holds exactly
    this material and header (a calibration re-summarised from its store) is kept and returned."""
    path.parent.mkdir(parents=True, exist_ok=True)
    verification = result.get("verification") or {}
    if result["strategy"] == "multi":
        met = result.get("verification_met")
        summary = "; ".join(f"{name}: {v['statement']}" for name, v in verification.items())
    else:
        met = verification.get("met")
        summary = verification.get("statement", "no verification")
    calibrated = ", ".join(f"{path} = {value:.6g}" for path, value in result["optimum"]["actual"].items())
    step = _time_step_text(result)
    header = "\n".join([
        f"# Calibrated by fjfsim task=calibrate, strategy '{result['strategy']}'"
        + (" on a SYNTHETIC simulator (a demo, not a physical calibration)" if result.get("synthetic") else "") + ".",
        f"# Set: {calibrated}; other values from the base material.",
        f"# Calibrated at {step}: run it at the same (timestep.rayleigh_fraction={result.get('rayleigh_fraction')}).",
        *_wrap_comment(f"Target: {result['target']['observable']} = {result['target']['value']:g}"
                       + (f" ({result['target']['notes']})" if result.get("target", {}).get("notes") else "")
                       if "target" in result else "Targets: " + ", ".join(m["name"] for m in result["measurements"])),
        *_wrap_comment(f"Verification: {summary}."),
        f"# {'Met' if met else 'NOT met'}; {result['simulations']['used']} simulations. Details: calibration.json of "
        "the run.",
    ])
    text = header + "\n" + yaml.safe_dump(result["material"], sort_keys=False)
    if path.is_file() and path.read_text() == text:
        return path
    path, file = new_file(path)
    try:
        with file:
            file.write(text)
    except BaseException:  # a full disk: no torn material left under a name material=<name> would select
        path.unlink(missing_ok=True)
        raise
    return path


def _time_step_text(result: dict) -> str:
    verification = result.get("verification") or {}
    steps = ([v.get("time_step_s") for v in verification.values()] if result["strategy"] == "multi"
             else [verification.get("time_step_s")])
    steps = sorted({s for s in steps if s is not None})
    dt = f" (dt = {', '.join(f'{s:.3g}' for s in steps)} s in the verification runs)" if steps else ""
    return f"{result.get('rayleigh_fraction')} x the Rayleigh time step{dt}"


def _wrap_comment(text: str, width: int = 116) -> list[str]:
    import textwrap

    return ["# " + line for line in textwrap.wrap(text, width)]


# -- markdown --------------------------------------------------------------------------------------


def markdown(result: dict, title: str = "") -> str:
    lines = [f"# Calibration: {title or result['strategy']}", ""]
    if result.get("synthetic"):
        lines += ["**Simulator: synthetic response surface** (`fjfsim.calibration.synthetic`), not DEM: a demo of "
                  "the workflow; the numbers are not a calibration of real fruit.", ""]
    sims = result["simulations"]
    lines += [f"Strategy `{result['strategy']}`; simulations used: {sims['used']} ({sims['new']} run now, "
              f"{sims['from_store']} from the result store, {sims['failed']} failed).", ""]
    if "target" in result:
        lines += _target_section(result)
    if result.get("rayleigh_fraction") is not None:
        lines += [f"Time step: {_time_step_text(result)}.", ""]
    lines += ["## Factors", "", table(["Label", "Material path", "Low", "Centre", "High"],
                                      [[f["label"], f["path"], f["low"], f["center"], f["high"]]
                                       for f in result["factors"]]), ""]
    render = {"paper": _paper_sections, "bayes": _bayes_sections, "multi": _multi_sections}[result["strategy"]]
    lines += render(result)
    if result.get("optimum"):
        opt = result["optimum"]
        lines += ["## Optimum", "", table(["Factor", "Actual", "Coded"],
                                          [[label, opt["by_label"][label], opt["coded"].get(label)]
                                           for label in opt["by_label"]]), ""]
    lines += _verification_section(result)
    lines += _identifiability_section(result)
    if result.get("failures"):
        lines += ["## Failed simulations (a crash is retried once; an incomplete run is not: it is deterministic for its seed)", "",
                  table(["Seed", "Observable", "Point", "Error"],
                        [[f["seed"], f["observable"], ", ".join(f"{k}={v:.4g}" for k, v in f["point"].items()),
                          f["error"].splitlines()[0]] for f in result["failures"]]), ""]
    if result.get("stopped"):
        lines += [f"**Stopped:** {result['stopped']}", ""]
    if result.get("error"):
        lines += [f"**Calibration stopped:** {result['error']}", ""]
    if result.get("material_files"):
        lines += ["Calibrated material written to: " + ", ".join(f"`{p}`" for p in result["material_files"]), ""]
    if result.get("material_not_shared"):
        lines += [f"Calibrated material {result['material_not_shared']}.", ""]
    if result.get("figures"):
        lines += ["## Figures", ""] + [f"![{name}]({name})" for name in result["figures"]] + [""]
    return "\n".join(lines)


def _design_table(phase: dict, labels: list[str]) -> str:
    actual = np.asarray(phase["actual"])
    columns = phase.get("factor_columns", list(range(len(labels))))
    rows = []
    for i, row in enumerate(actual):
        rows.append([i + 1, *[row[j] for j in columns], " ".join(fmt(v, 4) for v in phase["responses"][i]),
                     phase["mean"][i]])
    return table(["Run", *labels, "Responses (per seed)", "Mean"], rows)


def _paper_sections(result: dict) -> list[str]:
    phases = result.get("phases", {})
    labels = [f["label"] for f in result["factors"]]
    out = []
    if "screening" in phases:
        sc = phases["screening"]
        out += ["## 1. Plackett-Burman screening", "", _design_table(sc, labels), "", anova_table(sc["anova"]), "",
                f"Significant at alpha {result['settings']['alpha']}: {sc['significant'] or 'none'}; carried on: "
                f"{sc['chosen']}.", ""]
    if "steepest_ascent" in phases:
        sa = phases["steepest_ascent"]
        out += ["## 2. Steepest ascent", "",
                f"From the centre ({sa['centre_response']:.4g}) by {sa['direction']} toward the target; coded step "
                f"per run: " + ", ".join(f"{lab} {v:+.3g}" for lab, v in zip(labels, sa["coded_step"]) if v) + ".",
                "", _design_table(sa, labels), ""]
        if sa.get("reached_within_tolerance"):
            out += [f"No two path runs bracket the target; path run {sa['ccd_centre_run'] + 1} is within the "
                    f"target's tolerance of it, and the central composite design is centred on it.", ""]
        elif sa.get("bracket"):
            out += [f"The target lies between path runs {sa['bracket'][0] + 1} and {sa['bracket'][1] + 1}; the "
                    f"central composite design is centred on run {sa['ccd_centre_run'] + 1}.", ""]
    if "ccd" in phases:
        ccd = phases["ccd"]
        chosen = ccd["labels"]
        levels = ccd["levels"]
        out += ["## 3. Central composite design", "", ccd["design"] + ".", "",
                table(["Coded", *chosen], [[c, *(levels[lab][i] for lab in chosen)]
                                           for i, c in enumerate(levels["coded"])]), ""]
        out += [f"- {note}" for note in ccd["notes"]] + ([""] if ccd["notes"] else [])
        phase = ccd | {"factor_columns": [labels.index(lab) for lab in chosen]}
        out += [_design_table(phase, chosen), ""]
        if "model" in ccd:
            out += _surface_section(ccd["full_quadratic"], "Full quadratic")
            if ccd["model"]["reduced"]:
                out += _surface_section(ccd["model"], "Reduced model (used for the optimum)")
    return out


def _surface_section(surface: dict, title: str) -> list[str]:
    summary = surface["summary"]
    stats = ", ".join(f"{k} {fmt(summary.get(k))}" for k in ("r2", "r2_adj", "r2_pred", "cv_pct", "lack_of_fit_p",
                                                               "adeq_precision"))
    coefficients = ", ".join(f"{k} {v:.4g}" for k, v in surface["coefficients_coded"].items())
    return [f"### {title}", "", anova_table(surface["anova"]), "", f"Fit: {stats}.", "",
            f"Coded coefficients: {coefficients}.", ""]


def _target_section(result: dict) -> list[str]:
    t = result["target"]
    spread = "no SD given" if t.get("sd") is None else f"SD of one repeat {t['sd']:g}, n = {t['n']}"
    if t.get("sd_assumed"):
        spread += "; the SD is **ASSUMED**: the source gives none"
    rule = (f"|mean of the seeds - {t['value']:g}| <= {t['tolerance']:g} (the paper's rule)" if t["confidence"] == 0
            else f"the simulated mean within {t['value']:g} +/- {t['tolerance']:g} with {100 * t['confidence']:g} % "
                 "confidence (two one-sided t tests)")
    out = [f"Target: `{t['observable']}` = {t['value']:g} ({spread}) of measurement `{t['name']}`, scene "
           f"`{t['scene']}`" + (f", conditions {t['conditions']}" if t.get("conditions") else "") + ".", ""]
    if t.get("notes"):
        out += [f"**Note on the measurement:** {t['notes']}.", ""]
    if t.get("provenance"):
        out += [f"Provenance: {t['provenance']}", ""]
    return out + [f"Verified when {rule}.", ""] + _preflight_section(result.get("preflight"))


def _preflight_section(checked: dict | None) -> list[str]:
    """What the verification's seeds can show, stated before any simulation (fjfsim.calibration.target.preflight)."""
    if not checked:
        return []
    return ["## Pre-flight: what can be shown with N seeds", "",
            f"Stated before any simulation: {checked['statement']}."
            + (" **Run anyway** (calibration.run_anyway)." if checked.get("run_anyway") and not checked["verifiable"]
               else ""), "",
            table(["Seeds N", "Smallest tolerance verifiable (against the target value)",
                   "Smallest tolerance against the true measured mean"],
                  [[r["seeds"], r["tolerance_verifiable"], r["tolerance_against_measurement"]] for r in checked["rows"]]),
            "", f"Both at a pass probability of {checked['power']:g} for a point exactly on target; the second adds the "
            "measurement's own SE, sd / sqrt(n).", ""]


def _bayes_sections(result: dict) -> list[str]:
    phases = result["phases"]
    labels = [f["label"] for f in result["factors"]]
    out = []
    if len(result.get("fidelities", [])) > 1:
        out += ["## Fidelities", "", "Cheapest first; the last is the one calibrated and verified at.", "",
                table(["Fidelity", "Cost", "Scene parameters"],
                      [[f["observable"], f["cost"], ", ".join(f"{k}={v}" for k, v in f["scene_params"].items()
                                                            if k in ("n_particles", "cylinder_inner_diameter_m",
                                                                     "disc_diameter_m", "cylinder_height_m"))]
                       for f in result["fidelities"]]), ""]
    out += ["## 1. Initial design", "", f"{phases['initial_design']['design']}, at fidelity "
            f"`{phases['initial_design'].get('fidelity', '')}`.", "",
            _design_table(phases["initial_design"], labels), "", "## 2. Iterations", ""]
    rows = [[i + 1, it["kind"], it.get("fidelity", ""), it["simulations_before"], it["point"], it["runs_at_point"],
             ", ".join(f"{v:+.2f}" for v in it["coded"].values()), it["gp_mean"], it["gp_sd"], it["p_pass"],
             " ".join(fmt(v, 4) for v in it["new_responses"]),
             "" if "met" not in it else f"{it['verification_mean']:.4g}: {'met' if it['met'] else 'failed'}"]
            for i, it in enumerate(phases["iterations"])]
    out += ["Each point's runs use the seeds base + 0, 1, ... (common random numbers); its first runs at the top "
            "fidelity, up to its verification count, are its verification, judged once (last column) when they are "
            "all done. Runs at top fidelity there: column 'Runs there'.", "",
            table(["Step", "Kind", "Fidelity", "Sims before", "Point", "Runs there",
                   "Coded point (" + ",".join(labels) + ")", "GP mean", "GP SD", "P(pass)", "Responses",
                   "Verification"], rows), ""]
    model = result.get("model")
    if model:
        noise = ", ".join(f"{k} {v:.3g}" for k, v in model["noise_sd"].items())
        out += ["## 3. Surrogate", "", f"{model['kernel']}; fitted noise SD per fidelity: {noise}; "
                f"{model['training_simulations']} simulations.", "",
                table(["Factor", "Matern length scale (coded)", "Linear weight"],
                      [[lab, model["length_scales_coded"][lab], model["linear_weights"][lab]] for lab in labels]), ""]
    if result.get("noise"):
        rows = [[name, n["fitted_sd"], n.get("pooled_sd"), n["dof"],
                 "" if "interval" not in n else f"{n['interval'][0]:.3g}-{n['interval'][1]:.3g}",
                 n.get("consistent", "no replicates")] for name, n in result["noise"].items()]
        out += ["### Noise: the surrogate against the seed scatter", "",
                "Pooled SD of the replicates (points run with several seeds) with its 95 % chi-square interval, beside "
                "the surrogate's fitted noise SD.", "",
                table(["Fidelity", "Fitted SD", "Pooled replicate SD", "dof", "95 % interval", "Consistent"], rows), ""]
    if result.get("offsets"):
        rows = [[name, o["against"], o["fitted"], o["fitted_sd"], o["paired_points"], o.get("paired_mean"),
                 o.get("paired_se")] for name, o in result["offsets"].items()]
        out += ["### Fidelity offsets", "",
                "The surrogate's constant offset of each fidelity against the cheapest, beside the direct estimate from "
                "the points run at both (mean difference of their means).", "",
                table(["Fidelity", "Against", "Offset", "SD", "Paired points", "Paired mean difference", "SE"], rows), ""]
    return out


def _multi_sections(result: dict) -> list[str]:
    labels = [f["label"] for f in result["factors"]]
    out = ["## Measurements", "", table(["Name", "Scene", "Observable", "Conditions", "Mean", "SD", "n", "Tolerance",
                                         "Notes"], [
        [m["name"], m["scene"], m["observable"], ", ".join(f"{k}={v}" for k, v in m["conditions"].items()),
         m["value"], m["sd"], m["n"], m["tolerance"], m["notes"]] for m in result["measurements"]]), ""]
    design = result["phases"].get("design")
    if design:
        out += [f"## 1. Design ({design['design']}, {len(design['coded'])} runs per measurement)", ""]
        for name, run in design["runs"].items():
            low, high = run["reachable_interval"]
            out += [f"### {name}", "", _design_table(run, labels), "",
                    f"Reachable in the cube: [{low:.4g}, {high:.4g}].", ""]
            out += _surface_section(run["model"], f"Response surface of {name}")
    ident = result.get("identifiability")
    if ident:
        rows = []
        for stage in ident["stages"]:
            ranges = (", ".join(f"{lab} {stage['actual_min'][lab]:.4g}-{stage['actual_max'][lab]:.4g}"
                                for lab in labels) if stage["sample_count"] else "empty")
            rows.append([" + ".join(stage["measurements"]), 100 * stage["volume_fraction"], ranges])
        narrowing = ident["narrowing_factor"]
        out += ["## 2. Identifiability", "",
                f"Settings in the {ident['region']} whose predictions are within every listed measurement's tolerance "
                f"({ident['samples']} uniform samples):", "",
                table(["Measurements", "Feasible volume (% of the cube)", "Feasible ranges (actual)"], rows), "",
                (f"The further measurements shrink the feasible set {narrowing:.3g}-fold." if narrowing else
                 "No setting fits all measurements within their tolerances."), ""]
    return out


def _verification_section(result: dict) -> list[str]:
    verification = result.get("verification")
    if not verification:
        return []
    items = verification.items() if result["strategy"] == "multi" else [(result["observable"]["key"], verification)]
    rows = [[name, v["completed"], " ".join(fmt(x, 4) for x in v["responses"]), v["mean"], v["sd"], v["target"],
             v["error"], f"{v['interval'][0]:.4g}-{v['interval'][1]:.4g}", v["p_within"], v["tolerance_allowed"],
             v["met"]] for name, v in items]
    out = ["## Verification at the optimum", "",
           table(["Observable", "Seeds", "Responses", "Mean", "SD", "Target", "Error",
                  f"{100 * items[0][1]['interval_confidence']:g} % interval of the mean", "P(within tolerance)",
                  "Tolerance allowed", "Met"], rows), ""]
    for name, v in items:
        out += [f"- {name}: {v['statement']}."]
        m = v.get("measurement")
        if m:
            out += [f"  Against the measurement itself (simulated minus measured mean, both noises, Welch): "
                    f"{m['difference']:+.3g} +/- {m['se']:.3g} (SE; {m['dof']:.3g} dof), "
                    f"{100 * m['confidence']:g} % interval {m['interval'][0]:+.3g} to {m['interval'][1]:+.3g}, p = "
                    f"{m['p']:.3g}" + (f" -- the measured SD {m['measured_sd']:g}: {m['notes']}" if m["notes"] else "")
                    + "."]
    return out + [""]


def _identifiability_section(result: dict) -> list[str]:
    ident = result.get("identifiability")
    if not ident or "intervals" not in ident:
        return []
    conf = 100 * ident["confidence"]
    rows = []
    for label, iv in ident["intervals"].items():
        value = result["optimum"]["by_label"].get(label)
        if iv["low"] is None:
            span = "none (the calibrated point is not consistent)"
        else:
            span = (f"{iv['low']:.4g}{' (range end)' if iv['open_low'] else ''} to "
                    f"{iv['high']:.4g}{' (range end)' if iv['open_high'] else ''}")
        rel = ident["relevance"][label]
        rows.append([label, iv["path"], value, span, rel["from"], rel["to"], f"{rel['effect']:+.3g} +/- {rel['sd']:.2g}",
                     "yes" if rel["distinguishable"] else "no", "yes" if rel["exceeds_tolerance"] else "no"])
    cs = ident["consistent_set"]
    out = ["## What the data determine", "",
           f"A setting is consistent with the target when its predicted mean is within {ident['band']} of it "
           f"(z for {conf:g} %). Interval: the values a factor can take with the others at the calibrated point; "
           "effect: the predicted change from its low to its high level (columns From, To) through the calibrated "
           "point, with its SD (seen to matter when |effect| > z SD).", "",
           table(["Factor", "Path", "Calibrated", f"{conf:g} % interval (others fixed)", "From", "To", "Effect",
                  "Matters", "Effect > tolerance"], rows), "",
           f"Every factor free: {100 * cs['volume_fraction']:.1f} % of {cs['region']} is consistent with the target"
           + (": " + ", ".join(f"{lab} {cs['actual_min'][lab]:.4g}-{cs['actual_max'][lab]:.4g}"
                               for lab in cs.get("actual_min", {})) if cs.get("actual_min") else "") + ".", ""]
    trade = [t for t in ident["trade_offs"] if t["indistinguishable"] or t["friction_pair"]]
    if trade:
        out += ["Combinations the data cannot tell apart (correlated within the consistent set; iso-slope: the change "
                "of the second factor that keeps the response when the first rises by one unit):", "",
                table(["Factors", "Paths", "Correlation", "Iso-slope", "Static/rolling friction of one contact",
                       "Trade-off"],
                      [[" / ".join(t["factors"]), " / ".join(t["paths"]), t["correlation"], t["iso_slope"],
                        "yes" if t["friction_pair"] else "no", "yes" if t["indistinguishable"] else "no"]
                       for t in trade]), ""]
    if ident.get("factors_held"):
        out += ["Factors held at their centres: " + ", ".join(f"{k} = {v:.4g}" for k, v in ident["factors_held"].items())
                + ".", ""]
    return out


# -- figures ---------------------------------------------------------------------------------------


def _figures(result: dict, output_dir: Path) -> list[Path]:
    from matplotlib.figure import Figure

    out = []
    phases = result.get("phases", {})
    if "screening" in phases:
        out.append(main_effects_figure(phases["screening"]["main_effects"],
                                       {f["label"]: f["path"] for f in result["factors"]},
                                       f"Main effect on {observable_label(result['observable']['key'])[0].lower()}"
                                       f"{observable_label(result['observable']['key'])[1:]}",
                                       output_dir / "screening_effects.png"))
    if "steepest_ascent" in phases:
        sa = phases["steepest_ascent"]
        fig = Figure(figsize=(5, 3.5), layout="constrained")
        ax = fig.add_subplot()
        runs = np.arange(1, len(sa["mean"]) + 1)
        ax.plot(runs, sa["mean"], "o-", label="path runs")
        ax.axhline(result["target"]["value"], color="red", linewidth=0.8, label="target")
        ax.set_xlabel("Path run")
        ax.set_ylabel(observable_label(result["observable"]["key"]))
        ax.legend()
        fit_title(ax, f"Steepest {sa.get('direction', 'ascent')} along the path")
        out.append(_save(fig, output_dir / "steepest_ascent.png"))
    if "ccd" in phases and "model" in phases["ccd"]:
        out.append(_ccd_contour(result, output_dir))
    if result["strategy"] == "bayes" and "initial_design" in phases:
        out.append(_bayes_progress(result, output_dir))
    ident = result.get("identifiability") or {}
    if "stages" in ident:
        out.append(_identifiability(result, output_dir))
    if "relevance" in ident:
        out.append(_what_the_data_determine(result, output_dir))
    return out


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    return path


def _ccd_contour(result: dict, output_dir: Path) -> Path:
    from matplotlib.figure import Figure

    from fjfsim.calibration.analysis import model_matrix

    ccd = result["phases"]["ccd"]
    model, chosen = ccd["model"], ccd["labels"]
    terms = _terms(model["terms"], chosen)
    coefficients = np.array(list(model["coefficients_coded"].values()))
    optimum = np.array([result["optimum"]["coded"][lab] for lab in chosen]) if result.get("optimum") else np.zeros(
        len(chosen))
    pairs = [(i, j) for i in range(len(chosen)) for j in range(i + 1, len(chosen))]
    fig = Figure(figsize=(max(4.2 * len(pairs), 5.0), 3.8), layout="constrained")
    alpha = float(np.max(np.abs(ccd["coded"])))
    edge = 1.1 * alpha  # the axial points inside the frame
    grid = np.linspace(-edge, edge, 41)
    for n, (i, j) in enumerate(pairs):
        ax = fig.add_subplot(1, len(pairs), n + 1)
        u, v = np.meshgrid(grid, grid)
        points = np.tile(optimum, (u.size, 1))
        points[:, i], points[:, j] = u.ravel(), v.ravel()
        z = (model_matrix(points, terms) @ coefficients).reshape(u.shape)
        contours = ax.contourf(u, v, z, levels=15, cmap="viridis")
        if "target" in result and z.min() < result["target"]["value"] < z.max():
            ax.contour(u, v, z, levels=[result["target"]["value"]], colors="red")
        ax.plot(*optimum[[i, j]], "w*", markersize=12)
        design = np.asarray(ccd["coded"])
        ax.plot(design[:, i], design[:, j], "k.", markersize=4)
        ax.set_xlim(-edge, edge), ax.set_ylim(-edge, edge)
        fig.colorbar(contours, ax=ax, label=observable_label(result["observable"]["key"]))
        ax.set_xlabel(f"{chosen[i]} (coded)")
        ax.set_ylabel(f"{chosen[j]} (coded)")
    fit_title(fig, "Response surface through the optimum (red line: target; star: optimum; dots: design runs)")
    factor_key(fig, {f["label"]: f["path"] for f in result["factors"] if f["label"] in chosen})
    return _save(fig, output_dir / "ccd_response_surface.png")


def _terms(names: list[str], labels: list[str]) -> list[tuple[int, ...]]:
    from fjfsim.calibration.analysis import quadratic_terms, term_name

    by_name = {term_name(t, labels): t for t in quadratic_terms(len(labels))}
    return [by_name[name] for name in names]


def _bayes_progress(result: dict, output_dir: Path) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.5, 3.8), layout="constrained")
    ax = fig.add_subplot()
    target, tolerance = result["target"]["value"], result["target"]["tolerance"]
    names = [f["observable"] for f in result.get("fidelities", [])] or [result["observable"]["name"]]
    first = result["phases"]["initial_design"].get("fidelity", names[0])
    count, rows = 0, []
    for value in np.asarray(result["phases"]["initial_design"]["responses"]).ravel():
        count += 1
        rows.append((count, value, "initial", first))
    for it in result["phases"]["iterations"]:
        fidelities = [it.get("fidelity", names[-1])] * len(it["responses"]) + [
            a["fidelity"] for a in it.get("also", []) for _ in a["responses"]]
        for value, fid in zip(it["new_responses"], fidelities):
            count += 1
            rows.append((count, value, it["kind"], fid))
    colours = {"initial": "tab:grey", "explore": "tab:blue", "verify": "tab:green"}
    markers = dict(zip(names, "o^sDv"))
    for kind, colour in colours.items():
        for name in names:
            sel = [r for r in rows if r[2] == kind and r[3] == name]
            if sel:  # a failed run (None, NaN) is not drawn; the title counts them
                ax.plot([r[0] for r in sel], [np.nan if r[1] is None else float(r[1]) for r in sel], markers[name],
                        color=colour, label=f"{kind}" + (f", {name}" if len(names) > 1 else ""))
    ax.axhspan(target - tolerance, target + tolerance, color="red", alpha=0.15)
    ax.axhline(target, color="red", linewidth=0.8)
    ax.set_xlabel("Simulation (in the order of the iterations)")
    ax.set_ylabel(observable_label(result["observable"]["key"]))
    ax.legend(fontsize=8)
    failed = sum(1 for r in rows if r[1] is None or not np.isfinite(float(r[1])))
    fit_title(ax, "Bayesian calibration: responses (band: target +/- tolerance)"
              + (f"; {failed} failed run{'s' * (failed > 1)} not drawn" if failed else ""))
    return _save(fig, output_dir / "bayes_progress.png")


def _identifiability(result: dict, output_dir: Path) -> Path:
    from matplotlib.figure import Figure

    ident = result["identifiability"]
    labels = [f["label"] for f in result["factors"]]
    points = ident["feasible_points_coded"]
    first, joint = np.asarray(points["first"]), np.asarray(points["all"])
    pairs = [(i, j) for i in range(len(labels)) for j in range(i + 1, len(labels))]
    fig = Figure(figsize=(max(4 * len(pairs), 5.0), 3.8), layout="constrained")
    names = ident["stages"][0]["measurements"][0], "all measurements"
    for n, (i, j) in enumerate(pairs):
        ax = fig.add_subplot(1, len(pairs), n + 1)
        if len(first):
            ax.plot(first[:, i], first[:, j], ".", color="tab:grey", markersize=2, label=f"{names[0]} alone")
        if len(joint):
            ax.plot(joint[:, i], joint[:, j], ".", color="tab:red", markersize=3, label=names[1])
        ax.set_xlim(-1, 1), ax.set_ylim(-1, 1)
        ax.set_xlabel(f"{labels[i]} (coded)")
        ax.set_ylabel(f"{labels[j]} (coded)")
    fig.axes[0].legend(fontsize=8, markerscale=4)
    fit_title(fig, "Feasible settings: first measurement alone (grey) and all together (red)")
    return _save(fig, output_dir / "identifiability.png")


def _what_the_data_determine(result: dict, output_dir: Path) -> Path:
    """Left: each factor's effect over its range with its interval. Right: the consistent settings of the
    strongest trade-off pairs (coded units)."""
    from matplotlib.figure import Figure

    ident = result["identifiability"]
    labels = list(ident["relevance"])
    pairs = [t for t in ident["trade_offs"] if t["correlation"] is not None][:3]
    fig = Figure(figsize=(4.0 + 3.2 * max(len(pairs), 1), 3.8), layout="constrained")
    ax = fig.add_subplot(1, 1 + max(len(pairs), 1), 1)
    effects = [ident["relevance"][lab]["effect"] for lab in labels]
    errors = [[ident["relevance"][lab]["effect"] - ident["relevance"][lab]["interval"][0] for lab in labels],
              [ident["relevance"][lab]["interval"][1] - ident["relevance"][lab]["effect"] for lab in labels]]
    ax.barh(labels, effects, xerr=errors, color=["tab:blue" if ident["relevance"][lab]["distinguishable"]
                                                 else "tab:grey" for lab in labels])
    tolerance = result["target"]["tolerance"] if "target" in result else None
    if tolerance:
        for sign in (-1, 1):
            ax.axvline(sign * tolerance, color="red", linewidth=0.8, linestyle="--")
    ax.axvline(0, color="black", linewidth=0.8)
    ax.invert_yaxis()
    ax.set_xlabel(f"Effect over the range ({100 * ident['confidence']:g} % interval)")
    fit_title(ax, "Effects (grey: not seen to matter; red: tolerance)")
    points = np.asarray(ident.get("consistent_points_coded", []))
    for n, t in enumerate(pairs):
        ax = fig.add_subplot(1, 1 + len(pairs), n + 2)
        i, j = labels.index(t["factors"][0]), labels.index(t["factors"][1])
        if len(points):
            ax.plot(points[:, i], points[:, j], ".", color="tab:red", markersize=2)
        opt = result["optimum"]["coded"]
        if t["factors"][0] in opt and t["factors"][1] in opt:
            ax.plot(opt[t["factors"][0]], opt[t["factors"][1]], "k*", markersize=10)
        radius = ident["consistent_set"]["radius"]
        ax.set_xlim(-radius, radius), ax.set_ylim(-radius, radius)
        ax.set_xlabel(f"{t['factors'][0]} (coded)")
        ax.set_ylabel(f"{t['factors'][1]} (coded)")
        fit_title(ax, f"r = {t['correlation']:+.2f}")
    fit_title(fig, "What the data determine: effects, and the settings consistent with the target")
    return _save(fig, output_dir / "identifiability.png")


__all__ = ["write", "write_material", "markdown", "fit_title"]
