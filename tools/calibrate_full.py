"""Full-scale calibration demonstration: the paper's workflow and the Bayesian strategy side by side on the
repose heap, target the paper's 29.85 deg (``fjfsim/data/measured/paper.yaml``).

Each strategy is one ``fjfsim task=calibrate`` run (both cores: ``calibration.n_jobs=2``), sharing one result
store:

  paper  the paper's workflow, every run a full 2000-fruit heap (Plackett-Burman 13, steepest ascent 4 new,
         central composite 19 new, verification 5 seeds: 41 simulations);
  bayes  two fidelities (``calibration/fidelities=repose_small_full``): 300-fruit heaps (cost 0.15) to screen
         the 8 factors and shape the response, full heaps near the optimum, a constant offset between them
         estimated from the runs at both, the verification at full scale with as many seeds as the noise
         needs (``verification_seeds=auto``, at most 20).

Writes into ``--out`` (default docs/calibration_full): ``summary.json`` (per strategy: simulations, wall_s (this
invocation's), simulation_wall_s (the simulations' own recorded wall times summed, those read from the store
included: what a calibration resumed across sessions took; ``elapsed_s`` divides it by the cores), verified_mean_deg, verified_sd_deg, target_deg, tolerance_deg, met, and more), ``summary.md``, ``summary.png``,
and per strategy ``<strategy>/`` with the run's calibration.json, calibration.md, plots and its material file
(``material.yaml``, or ``material_2.yaml`` ... where an earlier run left one: summary.json's ``material_file``).

    nice -n 10 python tools/calibrate_full.py --bayes calibration.tolerance=1.5 --paper calibration.tolerance=3.4
                              # the full-scale run (hours; see docs/calibration.md): the tolerances the pre-flight shows
                              # 20 (bayes) and 5 (paper) seeds can verify at the heap's 2.2 deg (+/- 0.5 is refused)
    python tools/calibrate_full.py --simulator synthetic --out /tmp/full_demo -- calibration.tolerance=1.3
                                                                    # the plumbing, in a minute
    nice -n 10 python tools/calibrate_full.py --out /tmp/tiny --store /tmp/tiny.sqlite \\
        --bayes calibration.fidelities.small.scene.n_particles=60 calibration.settings.max_simulations=8 -- \\
        scene.n_particles=150 scene.cylinder_inner_diameter_m=0.1 scene.disc_diameter_m=0.2 \\
        calibration.data=<a measured-data file with an angle such a heap reaches> calibration.confidence=0
                                                          # a tiny DEM heap end to end (not a calibration)

``--check`` runs no calibration: it runs each calibrated material in ``--out`` at ``CHECK_SEEDS`` seeds that no
strategy's calibration used (the next after the largest any used) on the observable it was calibrated on, and
records per strategy ``independent_check`` {seeds, mean_deg, sd_deg, within_tolerance, ...}: whether the new
seeds' mean lands within the tolerance the calibration claims (its tolerance if its verification was met, else the
tolerance it showed, ``tolerance_allowed``), beside their interval at the target's confidence.

    nice -n 10 python tools/calibrate_full.py --check               # after the full run (5 full heaps per strategy)
    python tools/calibrate_full.py --check --strategies paper     # one strategy's material only

Strategies already in ``--out``'s summary.json are kept (run one strategy at a time: ``--strategies bayes``).
Arguments after ``--`` are Hydra overrides for both strategies; ``--paper`` / ``--bayes`` take overrides for
one of them (e.g. ``--bayes calibration.settings.n_init=12``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

CHECK_SEEDS = 5
"""Seeds of the independent re-verification of each calibrated material (issue 20: 5 nobody used)."""

STRATEGY_OVERRIDES = {
    "paper": ["calibration=paper"],
    "bayes": ["calibration=bayes", "calibration/fidelities=repose_small_full"],
}


def command(strategy: str, args, extra: list[str]) -> list[str]:
    """The ``fjfsim task=calibrate`` command line of one strategy."""
    return [sys.executable, "-m", "fjfsim.cli", "task=calibrate", *STRATEGY_OVERRIDES[strategy], "+scene=repose",
            f"calibration.simulator={args.simulator}", f"calibration.store={args.store}",
            f"calibration.n_jobs={args.n_jobs}", "calibration.material_dir=null", "calibration.material_name=material",
            f"hydra.run.dir={args.out / strategy}", *args.overrides, *extra]


def run_strategy(strategy: str, args, extra: list[str]) -> dict:
    cmd = command(strategy, args, extra)
    print("+ " + " ".join(cmd[2:]), file=sys.stderr, flush=True)
    path = args.out / strategy / "calibration.json"
    path.unlink(missing_ok=True)  # an earlier run's report is never summarised as this one's
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - start
    sys.stderr.write(done.stdout + done.stderr)
    log = args.out / strategy / "cli.log"
    if log.exists() and not log.stat().st_size:
        log.unlink()  # Hydra's job log: empty, the run's output is above
    if not path.exists():
        raise SystemExit(f"{strategy}: fjfsim task=calibrate wrote no calibration.json (exit {done.returncode})")
    return summarise(json.loads(path.read_text()), wall, done.returncode, "fjfsim " + " ".join(cmd[3:]), args.n_jobs)


def design_deviations(result: dict, cmd: str) -> list[str]:
    """What this run changed from the paper's design: factor levels other than its printed Table 2
    (``fjfsim/data/paper/table2_pb_factors.csv``) and the scene settings set on the command line."""
    from fjfsim.shipped import paper_table

    paper = {row["factor"]: row for row in paper_table("table2_pb_factors")}
    out = []
    for f in result.get("factors") or []:
        ref = paper.get(f["label"])
        if ref is None:
            out.append(f"factor {f['label']} ({f['path']}) is not in the paper's Table 2")
            continue
        for end in ("low", "high"):
            if not np.isclose(float(f[end]), float(ref[end]), rtol=1e-9):
                out.append(f"{f['label']} ({f['path']}) {end} level {f[end]:g} instead of the paper's {float(ref[end]):g}")
    out += [f"scene setting {a}" for a in cmd.split() if a.startswith("scene.")]
    return out


def summarise(result: dict, wall_s: float, returncode: int, cmd: str, n_jobs: int = 1) -> dict:
    """One strategy's line of summary.json (``design_deviations``: :func:`design_deviations`). ``wall_s`` is this
    invocation's; ``elapsed_s`` the least the calibration took on its ``n_jobs`` cores, counting the simulations read
    from the store by their own recorded wall time (:func:`elapsed_s`)."""
    v = result.get("verification") or {}
    sims = result["simulations"]
    by = sims.get("by_observable") or {result["observable"]["name"]: sims["used"]}
    target = result["target"]
    return {
        "simulations": sims["used"], "simulations_failed": len(result.get("failures") or []),
        "simulations_by_fidelity": by, "cost_full_heaps": result.get("cost", sims["used"]),
        "simulations_new": sims["new"], "simulations_from_store": sims["from_store"],  # wall_s covers the new ones
        "wall_s": wall_s, "simulation_wall_s": sims.get("simulation_wall_s"), "n_jobs": int(n_jobs), "verified_mean_deg": v.get("mean"), "verified_sd_deg": v.get("sd"),
        "verification_seeds": v.get("completed"), "target_deg": target["value"], "tolerance_deg": target["tolerance"],
        "confidence": target["confidence"], "met": bool(v.get("met")),
        "met_paper_rule": None if not v else bool(abs(v["error"]) <= target["tolerance"]),
        "p_within": v.get("p_within"), "tolerance_allowed_deg": v.get("tolerance_allowed"),
        "interval_confidence": v.get("interval_confidence"), "statement": v.get("statement"),
        "optimum": (result.get("optimum") or {}).get("actual"), "time_step_s": v.get("time_step_s"),
        "rayleigh_fraction": result.get("rayleigh_fraction"), "synthetic": bool(result.get("synthetic")),
        "stopped": result.get("stopped") or result.get("error"), "returncode": returncode, "command": cmd,
        "observable": result["observable"]["key"], "independent_check": None,
        "design_deviations": design_deviations(result, cmd), "fjfsim_version": fjfsim_version(),
        "material_file": material_file(result),
        "measurement": f"{target['name']}: {target['value']:g} (SD {target['sd']:g}, n = {target['n']}"
                       + (f"; {target['notes']}" if target.get("notes") else "") + ")",
    }


def material_file(result: dict) -> str | None:
    """The name of the material file this run wrote beside its report (``calibration.json``'s first
    ``material_files``): ``material.yaml``, or ``material_2.yaml`` where an earlier run's file was there (a report
    never replaces one); None where it wrote none."""
    files = result.get("material_files") or []
    return Path(files[0]).name if files else None


def elapsed_s(row: dict) -> float:
    """Wall time [s] a strategy took at least: this invocation's, or, where its simulations' own recorded wall
    times summed over the cores (``simulation_wall_s / n_jobs``) are more (a run resumed from its store), that."""
    summed = row.get("simulation_wall_s")
    if summed is None:
        return float(row["wall_s"])
    return max(float(row["wall_s"]), float(summed) / max(int(row.get("n_jobs") or 1), 1))


def fjfsim_version() -> str:
    """The version of the fjfsim the calibration subprocesses run (this interpreter's)."""
    from fjfsim import __version__

    return __version__


def not_comparable(a: dict, b: dict) -> str | None:
    """Why two strategies' rows cannot be set against each other (None: they can): another engine (fjfsim version:
    its physics may differ), another time step, another tolerance or confidence of the verification (the seeds it
    needs scale with 1 / tolerance^2), or another design or scene (``design_deviations``)."""
    va, vb = a.get("fjfsim_version"), b.get("fjfsim_version")
    if va is None or vb is None or va != vb:
        return (f"the strategies ran on different or unrecorded engines (paper: fjfsim {va or 'unknown'}, "
                f"bayes: fjfsim {vb or 'unknown'}); rerun the older one")
    if a.get("rayleigh_fraction") != b.get("rayleigh_fraction"):
        return (f"the strategies ran at different time steps ({a.get('rayleigh_fraction')} and "
                f"{b.get('rayleigh_fraction')} x Rayleigh)")
    if (a.get("tolerance_deg"), a.get("confidence")) != (b.get("tolerance_deg"), b.get("confidence")):
        return (f"the strategies were verified to different tolerances (paper: +/- {a.get('tolerance_deg')} at "
                f"{a.get('confidence')}, bayes: +/- {b.get('tolerance_deg')} at {b.get('confidence')}): a looser "
                "tolerance needs fewer verification seeds; run both with one calibration.tolerance")
    da, db = sorted(a.get("design_deviations") or []), sorted(b.get("design_deviations") or [])
    if da != db:
        return ("the strategies ran different designs or scenes (paper: " + ("; ".join(da) or "none")
                + "; bayes: " + ("; ".join(db) or "none") + ")")
    return None


def seeds_used(result) -> set[int]:
    """Every seed a calibration's result records (its phases' and verifications' ``seeds``)."""
    if isinstance(result, dict):
        found = set()
        for key, value in result.items():
            if key == "seeds":
                found |= {int(v) for v in np.ravel(np.asarray(value, dtype=float)) if np.isfinite(v)}
            else:
                found |= seeds_used(value)
        return found
    if isinstance(result, list):
        return set().union(*(seeds_used(v) for v in result)) if result else set()
    return set()


def independent_check(result: dict, seeds: Sequence[int], run_fn=None, store=None, n_jobs: int = 1) -> dict:
    """The calibrated material of ``result`` run at ``seeds`` (consecutive, none of them the calibration's) on the
    observable it was calibrated on: mean and SD, and whether the mean lands within the claimed tolerance."""
    from fjfsim.runs.batch import Observable
    from fjfsim.calibration.simulator import Simulator
    from fjfsim.calibration.target import Target, verify

    clash = sorted(set(seeds) & seeds_used(result))
    if clash:
        raise ValueError(f"seeds {clash} were used in the calibration: an independent check needs new ones")
    o = result["observable"]
    observable = Observable(o["scene"], o["key"], o["scene_params"], o["name"])
    path, value = next(iter(result["optimum"]["actual"].items()))  # the material holds it; a simulator needs a factor
    with Simulator(result["material"], observable, run_fn=run_fn, store=store, n_jobs=n_jobs, base_seed=int(seeds[0]),
                   rayleigh_fraction=result["rayleigh_fraction"]) as simulator:
        run = simulator.evaluate([path], np.array([[value]]), len(seeds))
    assert [int(v) for v in run["seeds"][0]] == list(seeds)
    t, v = result["target"], result["verification"]
    claimed = t["tolerance"] if v["met"] else v["tolerance_allowed"]
    target = Target(t["observable"], t["value"], claimed, t["sd"], t["n"], t["confidence"])
    check = verify(run["responses"][0], target)
    return {"seeds": list(seeds), "responses": [float(x) for x in run["responses"][0]], "mean_deg": check["mean"],
            "sd_deg": check["sd"], "completed": check["completed"], "claimed_tolerance_deg": claimed,
            "within_tolerance": bool(check["completed"] == len(seeds) and abs(check["error"]) <= claimed),
            "interval_deg": check["interval"], "interval_confidence": check["interval_confidence"]}


def check_all(rows: dict, args, run_fn=None, only=None) -> dict:
    """``independent_check`` of every strategy in ``rows`` (or of those in ``only``) with a calibrated material in
    ``args.out``, at seeds none of them used."""
    from fjfsim.runs.store import ResultStore

    results = {name: json.loads((args.out / name / "calibration.json").read_text()) for name in rows
               if rows[name]["verified_mean_deg"] is not None}
    first = max(set().union(*map(seeds_used, results.values())), default=-1) + 1
    seeds = list(range(first, first + CHECK_SEEDS))
    store = None if args.store is None or run_fn is not None else ResultStore(args.store)
    for name, result in results.items():
        if only is not None and name not in only:
            continue
        print(f"+ independent check of {name}: seeds {seeds[0]}-{seeds[-1]}", file=sys.stderr, flush=True)
        rows[name]["independent_check"] = independent_check(result, seeds, run_fn, store, args.n_jobs)
        rows[name]["observable"] = result["observable"]["key"]  # a row summarised before it was recorded
    return rows


def write_summary(rows: dict, args) -> dict:
    target = next(iter(rows.values()))
    tolerances = {name: r["tolerance_deg"] for name, r in rows.items()}
    same = len(set(tolerances.values())) == 1  # else each strategy's own (each its pre-flight's smallest, say)
    summary = {"target_deg": target["target_deg"], "tolerance_deg": target["tolerance_deg"] if same else tolerances,
               "confidence": target["confidence"], "measurement": target["measurement"], "strategies": rows}
    finished = {name for name, r in rows.items() if r["verified_mean_deg"] is not None}
    if {"paper", "bayes"} <= set(rows) and "paper" not in finished:  # a stopped workflow is no yardstick
        summary["bayes_over_paper"] = None
        summary["goals"] = {"bayes_verified": rows["bayes"]["met"],
                            "verified_with_at_most_a_third_of_the_papers_simulations": None,
                            "verified_within_4_h": rows["bayes"]["met"] and elapsed_s(rows["bayes"]) <= 4 * 3600,
                            "why_not_judged": f"the paper's workflow stopped: {rows['paper']['stopped']}"}
    elif {"paper", "bayes"} <= set(rows) and not_comparable(rows["paper"], rows["bayes"]):
        summary["bayes_over_paper"] = None
        summary["goals"] = {"bayes_verified": rows["bayes"]["met"],
                            "verified_with_at_most_a_third_of_the_papers_simulations": None,
                            "verified_within_4_h": rows["bayes"]["met"] and elapsed_s(rows["bayes"]) <= 4 * 3600,
                            "why_not_judged": not_comparable(rows["paper"], rows["bayes"])}
    elif {"paper", "bayes"} <= set(rows):
        summary["bayes_over_paper"] = {
            "simulations": rows["bayes"]["simulations"] / rows["paper"]["simulations"],
            "cost_full_heaps": rows["bayes"]["cost_full_heaps"] / rows["paper"]["cost_full_heaps"],
            "wall": elapsed_s(rows["bayes"]) / elapsed_s(rows["paper"]) if elapsed_s(rows["paper"]) else None,
        }
        verified = rows["bayes"]["met"]
        summary["goals"] = {  # the issue's: bayes verified at full scale, with <= 1/3 of the paper's, in <= 4 h
            "bayes_verified": verified,
            "verified_with_at_most_a_third_of_the_papers_simulations":
                verified and rows["bayes"]["cost_full_heaps"] <= rows["paper"]["cost_full_heaps"] / 3,
            "verified_within_4_h": verified and elapsed_s(rows["bayes"]) <= 4 * 3600}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (args.out / "summary.md").write_text(markdown(summary))
    plot(summary, args.out / "summary.png")
    return summary


def markdown(summary: dict) -> str:
    rows = summary["strategies"]
    synthetic = any(r["synthetic"] for r in rows.values())
    lines = ["# Full-scale calibration: the paper's workflow and the Bayesian strategy", ""]
    if synthetic:
        lines += ["**SYNTHETIC simulator**: a test of the tooling, not a calibration of fruit.", ""]
    tol = summary["tolerance_deg"]
    tol = f"{tol:g}" if not isinstance(tol, dict) else " / ".join(f"{v:g} ({k})" for k, v in tol.items())
    lines += [f"Target {summary['target_deg']:g} deg +/- {tol} at confidence "
              f"{summary['confidence']:g} ({summary['measurement']}).", "",
              "| strategy | simulations (by fidelity) | cost (full heaps) | wall | verified mean +/- SD (seeds) | "
              "P(within tolerance) | tolerance allowed | met |", "|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        mean = "-" if r["verified_mean_deg"] is None else (
            f"{r['verified_mean_deg']:.2f} +/- {r['verified_sd_deg']:.2f} ({r['verification_seeds']})")
        p = "-" if r["p_within"] is None else f"{r['p_within']:.2f}"
        allowed = "-" if r["tolerance_allowed_deg"] is None else (
            f"{r['tolerance_allowed_deg']:.2f} ({100 * r['interval_confidence']:g} %)")
        lines.append(f"| {name} | {r['simulations']} ({', '.join(f'{k} {v}' for k, v in r['simulations_by_fidelity'].items())})"
                     f" | {r['cost_full_heaps']:.1f} | {elapsed_s(r) / 60:.1f} min"
                     + (f" (the simulations' own {r['simulation_wall_s'] / 3600:.2f} h on {r.get('n_jobs') or 1} "
                        f"core(s); {r['simulations_from_store']} of {r['simulations']} read from the store)"
                        if r.get("simulations_from_store") and r.get("simulation_wall_s") is not None else
                        f" ({r['simulations_from_store']} of {r['simulations']} read from the store: their time "
                        "not counted)" if r.get("simulations_from_store") else "") + f" | {mean} | {p} | {allowed} | "
                     f"{'yes' if r['met'] else 'no'} |")
    lines += [""]
    if summary.get("bayes_over_paper") is None and "goals" in summary:
        lines += [f"No ratio of simulations: {summary['goals']['why_not_judged']}.", ""]
    elif "bayes_over_paper" in summary:
        ratio = summary["bayes_over_paper"]
        lines += [f"bayes / paper: {ratio['simulations']:.2f} of the simulations, {ratio['cost_full_heaps']:.2f} of the "
                  f"full-heap cost" + (f", {ratio['wall']:.2f} of the wall time" if ratio["wall"] else "") + ". Goals: "
                  + ", ".join(f"{k.replace('_', ' ')}: {'yes' if v else 'no'}" for k, v in summary["goals"].items())
                  + ".", ""]
    for name, r in rows.items():
        file = r.get("material_file", "material.yaml" if r["verified_mean_deg"] is not None else None)
        material = ("no material (the strategy stopped before a calibrated point)" if file is None else
                    f"material: [{name}/{file}]({name}/{file})" if r["met"] else
                    f"closest point (NOT verified, not a calibrated material): [{name}/{file}]({name}/{file})")
        check = r.get("independent_check")
        checked = ("not run (`tools/calibrate_full.py --check`)" if check is None else
                   f"seeds {check['seeds'][0]}-{check['seeds'][-1]}: {check['mean_deg']:.2f} +/- {check['sd_deg']:.2f} "
                   f"({check['completed']} of {len(check['seeds'])} completed), "
                   f"{'within' if check['within_tolerance'] else 'NOT within'} the claimed +/- "
                   f"{check['claimed_tolerance_deg']:.2f}")
        lines += [f"## {name}", "", f"`{r['command']}`", "", f"- {r['statement'] or r['stopped']}",
                  f"- observable: `{r.get('observable', '-')}`",
                  f"- engine: fjfsim {r.get('fjfsim_version') or 'unknown (not recorded)'}, time step "
                  f"{r.get('rayleigh_fraction') or '-'} x Rayleigh",
                  "- deviations from the paper's design: " + ("; ".join(r.get("design_deviations") or []) or "none"),
                  f"- independent check at new seeds: {checked}",
                  f"- report: [{name}/calibration.md]({name}/calibration.md), {material}", ""]
    return "\n".join(lines)


def plot(summary: dict, path: Path) -> None:
    from matplotlib.figure import Figure

    from fjfsim.calibration.figures import fit_title

    rows = summary["strategies"]
    fig = Figure(figsize=(9, 3.8), layout="constrained")
    ax = fig.add_subplot(1, 2, 1)
    names = list(rows)
    fidelities = sorted({f for r in rows.values() for f in r["simulations_by_fidelity"]}, key=lambda f: f != "small")
    bottom = [0] * len(names)
    for fid in fidelities:
        counts = [rows[n]["simulations_by_fidelity"].get(fid, 0) for n in names]
        ax.bar(names, counts, bottom=bottom, label=fid)
        bottom = [b + c for b, c in zip(bottom, counts)]
    ax.set_ylabel("Simulations")
    ax.legend(fontsize=8)
    fit_title(ax, "Simulations by heap size")
    ax = fig.add_subplot(1, 2, 2)
    target = summary["target_deg"]
    ax.axhline(target, color="red", linewidth=0.8)
    for i, n in enumerate(names):
        r = rows[n]
        ax.fill_between([i - 0.4, i + 0.4], target - r["tolerance_deg"], target + r["tolerance_deg"], color="red",
                        alpha=0.15, linewidth=0)
        if r["verified_mean_deg"] is not None:
            half = r["tolerance_allowed_deg"] - abs(r["verified_mean_deg"] - target)
            ax.errorbar([i], [r["verified_mean_deg"]], yerr=[[half], [half]], fmt="o", capsize=6)
    ax.set_xticks(range(len(names)), names)
    ax.set_ylabel("Verified angle of repose (deg)")
    fit_title(ax, "Verified mean with its interval (band: target +/- tolerance)")
    fig.savefig(path, dpi=110)


CHECKED_RESULT = ("optimum", "verified_mean_deg", "verified_sd_deg", "verification_seeds", "tolerance_deg", "met")
"""What a re-run must reproduce for a row to keep its independent check (a calibration re-summarised from its store)."""


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("docs/calibration_full"))
    parser.add_argument("--store", type=Path, default=Path("outputs/calibration_full.sqlite"))
    parser.add_argument("--strategies", default="paper,bayes")
    parser.add_argument("--simulator", choices=("scene", "synthetic"), default="scene")
    parser.add_argument("--n-jobs", type=int, default=2)
    parser.add_argument("--check", action="store_true", help="run no calibration: re-verify each calibrated material "
                        f"in --out at {CHECK_SEEDS} seeds no calibration used")
    parser.add_argument("--paper", nargs="*", default=[], metavar="OVERRIDE", help="overrides for the paper run")
    parser.add_argument("--bayes", nargs="*", default=[], metavar="OVERRIDE", help="overrides for the bayes run")
    argv = sys.argv[1:] if argv is None else list(argv)
    split = argv.index("--") if "--" in argv else len(argv)
    args = parser.parse_args(argv[:split])
    args.strategies_given = any(a == "--strategies" or a.startswith("--strategies=") for a in argv[:split])
    args.overrides = argv[split + 1:]
    args.out.mkdir(parents=True, exist_ok=True)
    previous = args.out / "summary.json"  # strategies run earlier into the same --out stay in the summary
    rows = json.loads(previous.read_text())["strategies"] if previous.exists() else {}
    if args.check:
        if not rows:
            raise SystemExit(f"--check: {previous} holds no calibration to check")
        from fjfsim.calibration.synthetic import SyntheticSimulator

        only = args.strategies.split(",") if args.strategies_given else None
        write_summary(check_all(rows, args, SyntheticSimulator() if args.simulator == "synthetic" else None, only), args)
    for strategy in [] if args.check else args.strategies.split(","):
        row = run_strategy(strategy, args, getattr(args, strategy))
        before = rows.get(strategy) or {}
        if before.get("independent_check") and all(before.get(k) == row.get(k) for k in CHECKED_RESULT):
            row["independent_check"] = before["independent_check"]  # the same calibrated material: still checked
        rows[strategy] = row
        write_summary(rows, args)  # after each strategy: a later one that is cut short loses nothing
    summary = json.loads((args.out / "summary.json").read_text())
    print(json.dumps({k: v for k, v in summary.items() if k != "strategies"}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
