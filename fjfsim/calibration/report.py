"""Files of a calibration run: calibration.json, calibration.md with PNG plots per phase, and the
calibrated material as a config file (``configs/material/*.yaml`` shape).

Everything here reads the JSON-ready result dict of a strategy (:mod:`fjfsim.calibration.strategies`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from fjfsim.calibration.paper_tables import format_number as fmt
from fjfsim.calibration.paper_tables import markdown_anova as anova_table
from fjfsim.calibration.paper_tables import markdown_table as table


def write(result: dict, output_dir: str | Path, material_name: str, material_dir: str | Path | None = None,
          title: str = "") -> dict:
    """Write calibration.json, calibration.md, plots and ``<material_name>.yaml`` (also into
    ``material_dir`` when given); return {"json", "markdown", "material", "figures"} paths."""
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    figures = [p.name for p in _figures(result, output_dir)]
    result = result | {"figures": figures}
    paths = {"json": output_dir / "calibration.json", "markdown": output_dir / "calibration.md", "figures": figures}
    if result.get("material") is not None:
        paths["material"] = [write_material(result, output_dir / f"{material_name}.yaml")]
        if material_dir is not None:
            paths["material"].append(write_material(result, Path(material_dir) / f"{material_name}.yaml"))
        result["material_files"] = [str(p) for p in paths["material"]]
    paths["json"].write_text(json.dumps(result, indent=2, allow_nan=False) + "\n")
    paths["markdown"].write_text(markdown(result, title))
    return paths


def write_material(result: dict, path: Path) -> Path:
    """The calibrated material as a config file that ``material=<name>`` selects from a folder on
    the config search path whose ``material/`` holds it: the user config folder (see
    :mod:`fjfsim.config_search`) or ``--config-dir <dir>``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    verification = result.get("verification") or {}
    if result["strategy"] == "multi":
        met = result.get("verification_met")
        summary = ", ".join(f"{name}: {v['mean']:.4g} (target {v['target']:.4g})" for name, v in verification.items())
    else:
        met = verification.get("met")
        summary = (f"{result['observable']['key']} {verification['mean']:.4g} +/- {verification['sd']:.3g} over "
                   f"{verification['completed']} seeds, target {result['target']:g} +/- {result['tolerance']:g}"
                   if verification.get("sd") is not None else "no verification")
    calibrated = ", ".join(f"{path} = {value:.6g}" for path, value in result["optimum"]["actual"].items())
    header = "\n".join([
        f"# Calibrated by fjfsim task=calibrate, strategy '{result['strategy']}'"
        + (" on a SYNTHETIC simulator (a demo, not a physical calibration)" if result.get("synthetic") else "") + ".",
        f"# Set: {calibrated}; other values from the base material.",
        f"# Verification: {summary}; {'met' if met else 'NOT met'}.",
        f"# {result['simulations']['used']} simulations. Details: calibration.json of the run.",
    ])
    path.write_text(header + "\n" + yaml.safe_dump(result["material"], sort_keys=False))
    return path


# -- markdown --------------------------------------------------------------------------------------


def markdown(result: dict, title: str = "") -> str:
    lines = [f"# Calibration: {title or result['strategy']}", ""]
    if result.get("synthetic"):
        lines += ["**Simulator: synthetic response surface** (`fjfsim.calibration.synthetic`), not DEM: a demo of "
                  "the workflow; the numbers are not a calibration of real fruit.", ""]
    sims = result["simulations"]
    lines += [f"Strategy `{result['strategy']}`; simulations used: {sims['used']} ({sims['new']} run now, "
              f"{sims['from_store']} from the result store, {sims['failed']} failed twice).", ""]
    if "target" in result:
        lines += [f"Target {result['observable']['key']} = {result['target']:g} +/- {result['tolerance']:g} "
                  f"(scene `{result['observable']['scene']}`).", ""]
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
    if result.get("failures"):
        lines += ["## Failed simulations (each tried twice)", "",
                  table(["Seed", "Observable", "Point", "Error"],
                        [[f["seed"], f["observable"], ", ".join(f"{k}={v:.4g}" for k, v in f["point"].items()),
                          f["error"].splitlines()[0]] for f in result["failures"]]), ""]
    if result.get("stopped"):
        lines += [f"**Stopped:** {result['stopped']}", ""]
    if result.get("error"):
        lines += [f"**Calibration stopped:** {result['error']}", ""]
    if result.get("material_files"):
        lines += ["Calibrated material written to: " + ", ".join(f"`{p}`" for p in result["material_files"]), ""]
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
        if "bracket" in sa:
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


def _bayes_sections(result: dict) -> list[str]:
    phases = result["phases"]
    labels = [f["label"] for f in result["factors"]]
    out = ["## 1. Initial design", "", phases["initial_design"]["design"] + ".", "",
           _design_table(phases["initial_design"], labels), "", "## 2. Iterations", ""]
    rows = [[i + 1, it["kind"], it["simulations_before"], it["point"], it["runs_at_point"],
             ", ".join(f"{v:+.2f}" for v in it["coded"].values()), it["gp_mean"], it["gp_sd"], it["p_pass"],
             " ".join(fmt(v, 4) for v in it["responses"]),
             "" if "met" not in it else f"{it['verification_mean']:.4g}: {'met' if it['met'] else 'failed'}"]
            for i, it in enumerate(phases["iterations"])]
    out += ["Each point's runs use the seeds base + 0, 1, ...; its first runs up to the verification count are its "
            "verification, judged once (last column) when they are all done.", "",
            table(["Step", "Kind", "Sims before", "Point", "Runs there", "Coded point (" + ",".join(labels) + ")",
                   "GP mean", "GP SD", "P(pass)", "Responses", "Verification"], rows), ""]
    model = result.get("model")
    if model:
        out += ["## 3. Surrogate", "", f"{model['kernel']}; noise SD {model['noise_sd']:.3g}; "
                f"{model['training_simulations']} simulations.", "",
                table(["Factor", "Matern length scale (coded)", "Linear weight"],
                      [[lab, model["length_scales_coded"][lab], model["linear_weights"][lab]] for lab in labels]), ""]
        near = model["near_optimal_set"]
        out += [f"Near-optimal set (GP mean within the tolerance): {100 * near['volume_fraction']:.1f} % of the box "
                "of ranges" + (": " + ", ".join(f"{lab} {near['actual_min'][lab]:.4g}-{near['actual_max'][lab]:.4g}"
                                                for lab in labels) if near["sample_count"] else "") +
                ". One measured angle does not identify one parameter set.", ""]
    return out


def _multi_sections(result: dict) -> list[str]:
    labels = [f["label"] for f in result["factors"]]
    out = ["## Measurements", "", table(["Name", "Scene", "Observable", "Scene overrides", "Value", "Tolerance"], [
        [m["name"], m["scene"], m["observable"], ", ".join(f"{k}={v:g}" for k, v in m["scene_params"].items()),
         m["value"], m["tolerance"]] for m in result["measurements"]]), ""]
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
             v["error"], v["relative_error_pct"], v["met"]] for name, v in items]
    return ["## Verification at the optimum", "",
            table(["Observable", "Seeds", "Responses", "Mean", "SD", "Target", "Error", "Error %", "Met"], rows), ""]


# -- figures ---------------------------------------------------------------------------------------


def _figures(result: dict, output_dir: Path) -> list[Path]:
    from matplotlib.figure import Figure

    out = []
    phases = result.get("phases", {})
    if "screening" in phases:
        effects = phases["screening"]["main_effects"]
        fig = Figure(figsize=(6, 3.5), layout="constrained")
        ax = fig.add_subplot()
        ax.bar(list(effects), list(effects.values()),
               color=["tab:grey" if n.startswith("dummy") else "tab:blue" for n in effects])
        ax.axhline(0, color="black", linewidth=0.8)
        ax.tick_params(axis="x", labelrotation=45)
        ax.set_ylabel("Main effect")
        ax.set_title("Plackett-Burman main effects (grey: dummy columns)")
        out.append(_save(fig, output_dir / "screening_effects.png"))
    if "steepest_ascent" in phases:
        sa = phases["steepest_ascent"]
        fig = Figure(figsize=(5, 3.5), layout="constrained")
        ax = fig.add_subplot()
        runs = np.arange(1, len(sa["mean"]) + 1)
        ax.plot(runs, sa["mean"], "o-", label="path runs")
        ax.axhline(result["target"], color="red", linewidth=0.8, label="target")
        ax.set_xlabel("Path run")
        ax.set_ylabel(result["observable"]["key"])
        ax.legend()
        out.append(_save(fig, output_dir / "steepest_ascent.png"))
    if "ccd" in phases and "model" in phases["ccd"]:
        out.append(_ccd_contour(result, output_dir))
    if result["strategy"] == "bayes":
        out.append(_bayes_progress(result, output_dir))
    if result.get("identifiability"):
        out.append(_identifiability(result, output_dir))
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
    fig = Figure(figsize=(4.2 * len(pairs), 3.6), layout="constrained")
    alpha = float(np.max(np.abs(ccd["coded"])))
    grid = np.linspace(-alpha, alpha, 41)
    for n, (i, j) in enumerate(pairs):
        ax = fig.add_subplot(1, len(pairs), n + 1)
        u, v = np.meshgrid(grid, grid)
        points = np.tile(optimum, (u.size, 1))
        points[:, i], points[:, j] = u.ravel(), v.ravel()
        z = (model_matrix(points, terms) @ coefficients).reshape(u.shape)
        contours = ax.contourf(u, v, z, levels=15, cmap="viridis")
        if "target" in result and z.min() < result["target"] < z.max():
            ax.contour(u, v, z, levels=[result["target"]], colors="red")
        ax.plot(*optimum[[i, j]], "w*", markersize=12)
        design = np.asarray(ccd["coded"])
        ax.plot(design[:, i], design[:, j], "k.", markersize=4)
        fig.colorbar(contours, ax=ax)
        ax.set_xlabel(f"{chosen[i]} (coded)")
        ax.set_ylabel(f"{chosen[j]} (coded)")
    fig.suptitle("Response surface through the optimum (red: target; star: optimum)")
    return _save(fig, output_dir / "ccd_response_surface.png")


def _terms(names: list[str], labels: list[str]) -> list[tuple[int, ...]]:
    from fjfsim.calibration.analysis import quadratic_terms, term_name

    by_name = {term_name(t, labels): t for t in quadratic_terms(len(labels))}
    return [by_name[name] for name in names]


def _bayes_progress(result: dict, output_dir: Path) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 3.5), layout="constrained")
    ax = fig.add_subplot()
    target = result["target"]
    count, xs, ys, kinds = 0, [], [], []
    for value in np.asarray(result["phases"]["initial_design"]["responses"]).ravel():
        count += 1
        xs.append(count), ys.append(value), kinds.append("initial")
    for it in result["phases"]["iterations"]:
        for value in it["new_responses"]:
            count += 1
            xs.append(count), ys.append(value), kinds.append(it["kind"])
    colours = {"initial": "tab:grey", "explore": "tab:blue", "verify": "tab:green"}
    for kind, colour in colours.items():
        sel = [k == kind for k in kinds]
        ax.plot(np.array(xs)[sel], np.array(ys, dtype=float)[sel], "o", color=colour, label=kind)
    ax.axhspan(target - result["tolerance"], target + result["tolerance"], color="red", alpha=0.15)
    ax.axhline(target, color="red", linewidth=0.8)
    ax.set_xlabel("Simulation (in the order of the iterations)")
    ax.set_ylabel(result["observable"]["key"])
    ax.legend()
    ax.set_title("Bayesian optimisation: responses (band: target +/- tolerance)")
    return _save(fig, output_dir / "bayes_progress.png")


def _identifiability(result: dict, output_dir: Path) -> Path:
    from matplotlib.figure import Figure

    ident = result["identifiability"]
    labels = [f["label"] for f in result["factors"]]
    points = ident["feasible_points_coded"]
    first, joint = np.asarray(points["first"]), np.asarray(points["all"])
    pairs = [(i, j) for i in range(len(labels)) for j in range(i + 1, len(labels))]
    fig = Figure(figsize=(4 * len(pairs), 3.6), layout="constrained")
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
    fig.suptitle("Feasible settings: first measurement alone (grey) and all together (red)")
    return _save(fig, output_dir / "identifiability.png")


__all__ = ["write", "write_material", "markdown"]
