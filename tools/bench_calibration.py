"""Calibration benchmark: simulations each strategy needs to reach |mean angle - target| <= tolerance,
verified over 5 seeds, with the same target and factor ranges (the paper's Table 2, all 8 factors).

Simulators:
  synthetic     (default) a noisy response surface that behaves like the paper's data
                (fjfsim.calibration.synthetic.paper_like_angle, noise SD 0.8 deg); microseconds a run,
                so many repetitions (independent seed streams) give a distribution.
  repose-quick  the DEM repose scene's documented quick variant (300 fruit, fast lift): a flat heap (~10 deg)
                that cannot reach 29.85 deg; give a --target it can reach.
  repose-small  the README's small real heap at the paper's lift speed (400 fruit, 160 mm cylinder, 300 mm
                disc; --scene n_particles=300 for a cheaper one). 1-2 min a run on one core, so one
                repetition (~40 paper runs) takes about an hour; results are kept in --store, so a rerun or
                the second strategy repeats nothing.

    python tools/bench_calibration.py                     # synthetic, 50 repetitions, a table
    python tools/bench_calibration.py --reps 100 --json   # one JSON object
    python tools/bench_calibration.py --simulator repose-small --scene n_particles=300 --reps 1 --n-jobs 1 \
        --strategies paper --store outputs/calibration_dem.sqlite --report-dir docs/calibration_dem --json

Counted: distinct simulations (point x seed) a strategy asked for, including failed verifications,
with a fresh simulator per repetition. "met" is the strategy's own verification passing; the paper
workflow runs once (screening, path, CCD, verification) and reports its verification as it comes.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
QUICK_REPOSE = {"n_particles": 300, "cylinder_inner_diameter_m": 0.12, "cylinder_height_m": 0.6,
                "lift_speed_m_s": 0.1}
SMALL_REPOSE = {"n_particles": 400, "cylinder_inner_diameter_m": 0.16, "cylinder_height_m": 0.6,
                "disc_diameter_m": 0.3}
"""The README's small real heap at the paper's lift speed (20 mm/s)."""
SCENE_VARIANTS = {"repose-quick": QUICK_REPOSE, "repose-small": SMALL_REPOSE}


def factor_table():
    from omegaconf import OmegaConf

    from fjfsim.calibration.strategies import factors_from_config

    return factors_from_config(OmegaConf.to_container(OmegaConf.load(ROOT / "configs/calibration/factors/table2.yaml")))


def base_material() -> dict:
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.load(ROOT / "configs/material/paper_calibrated.yaml"))


def run(strategy: str, rep: int, args) -> dict:
    from fjfsim.calibration import report
    from fjfsim.batch import Observable
    from fjfsim.calibration.simulator import Simulator
    from fjfsim.calibration.store import ResultStore
    from fjfsim.calibration.strategies import BayesSettings, TargetUnreachable, bayes, paper
    from fjfsim.calibration.synthetic import SyntheticSimulator

    if args.simulator == "synthetic":
        observable, run_fn, store = Observable("repose", "angle_of_repose_deg"), SyntheticSimulator(), None
    else:
        params = scene_defaults("repose") | SCENE_VARIANTS[args.simulator] | args.scene
        observable = Observable("repose", "angle_of_repose_deg", params)
        run_fn, store = None, ResultStore(args.store)
    t0 = time.perf_counter()
    with Simulator(base_material(), observable, store=store, run_fn=run_fn, n_jobs=args.n_jobs,
                   base_seed=1000 * rep, rayleigh_fraction=args.rayleigh_fraction,
                   output_dir=args.output / "simulations") as sim:
        try:
            if strategy == "paper":
                result = paper(sim, factor_table(), args.target, tolerance=args.tolerance)
            else:
                result = bayes(sim, factor_table(), args.target, tolerance=args.tolerance,
                               settings=BayesSettings(seed=rep, **args.bayes))
        except TargetUnreachable as exc:
            if args.report_dir is not None:
                report.write(exc.partial | {"error": str(exc), "reachable_interval": list(exc.reachable)},
                             args.report_dir / f"{strategy}_rep{rep}", f"bench_{strategy}", title=f"{strategy} (stopped)")
            return {"strategy": strategy, "rep": rep, "used": exc.partial["simulations"]["used"], "met": False,
                    "error": str(exc), "wall_s": time.perf_counter() - t0}
    if args.report_dir is not None:
        report.write(result | {"synthetic": args.simulator == "synthetic"}, args.report_dir / f"{strategy}_rep{rep}",
                     f"bench_{strategy}", title=f"{strategy}, {args.simulator} benchmark, repetition {rep}")
    verification = result.get("verification") or {}
    out = {"strategy": strategy, "rep": rep, "used": result["simulations"]["used"],
           "met": bool(verification.get("met")),
           "verified_mean": verification.get("mean"), "wall_s": time.perf_counter() - t0}
    if args.simulator == "synthetic":
        out["true_mean"] = run_fn.mean("repose", {}, result["material"])
    return out


def scene_defaults(name: str) -> dict:
    from fjfsim.scenes import available_scenes, scene_config

    if name not in available_scenes():
        sys.exit(f"the {name} scene is not registered; use --simulator synthetic")
    return scene_config(name)


def summarise(rows: list[dict]) -> dict:
    summary = {}
    for strategy in sorted({r["strategy"] for r in rows}):
        mine = [r for r in rows if r["strategy"] == strategy]
        used = [r["used"] for r in mine]
        met = [r["met"] for r in mine]
        summary[strategy] = {
            "repetitions": len(mine), "median": statistics.median(used), "mean": statistics.fmean(used),
            "min": min(used), "max": max(used), "met_fraction": sum(met) / len(met),
            "simulations_per_verified_calibration": sum(used) / sum(met) if any(met) else None,
        }
        calibrated = [r for r in mine if "true_mean" in r]  # not the runs stopped as unreachable
        if calibrated:
            errors = np.array([r["true_mean"] - r["target"] for r in calibrated])
            summary[strategy]["true_error_rms"] = float(np.sqrt(np.mean(errors**2)))
            # fraction of all repetitions whose calibrated setting has its noise-free response within the
            # tolerance (no seed luck); a stopped repetition counts as a miss
            summary[strategy]["true_within_tolerance"] = float(np.sum(np.abs(errors) <= mine[0]["tolerance"])
                                                               / len(mine))
        quartiles = statistics.quantiles(used, n=4) if len(used) > 1 else [used[0]] * 3
        summary[strategy] |= {"q1": quartiles[0], "q3": quartiles[2]}
    return summary


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--simulator", choices=("synthetic", *SCENE_VARIANTS), default="synthetic")
    parser.add_argument("--strategies", default="paper,bayes")
    parser.add_argument("--reps", type=int, default=50)
    parser.add_argument("--first-rep", type=int, default=0, help="repetition number of the first repetition "
                        "(its seeds: base seed 1000 x rep, strategy seed rep)")
    parser.add_argument("--target", type=float, default=29.85)
    parser.add_argument("--tolerance", type=float, default=0.5)
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--store", type=Path, default=Path("outputs/bench_calibration.sqlite"))
    parser.add_argument("--output", type=Path, default=Path("outputs/bench_calibration"))
    parser.add_argument("--bayes", nargs="*", default=[], metavar="KEY=VALUE",
                        help="BayesSettings overrides, e.g. verify_ratio=0.5 n_init=5")
    parser.add_argument("--scene", nargs="*", default=[], metavar="KEY=VALUE",
                        help="repose scene overrides on top of the variant, e.g. n_particles=300")
    parser.add_argument("--rayleigh-fraction", type=float, default=0.11,
                        help="time step as a fraction of the Rayleigh step (0.11: the project default, configs/config.yaml; "
                             "0.22, the paper's EDEM value, blows up in some small-heap fills)")
    parser.add_argument("--report-dir", type=Path, default=None,
                        help="write each run's calibration.json/.md and plots to <dir>/<strategy>_rep<n>")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    args = parser.parse_args(argv)
    args.bayes = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.bayes)}
    args.scene = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.scene)}
    rows = []
    for rep in range(args.first_rep, args.first_rep + args.reps):
        for strategy in args.strategies.split(","):
            row = run(strategy, rep, args) | {"target": args.target, "tolerance": args.tolerance}
            rows.append(row)
            if not args.json:
                print(f"  rep {rep:3d} {strategy:6s} {row['used']:3d} simulations, met {row['met']}", file=sys.stderr)
    summary = summarise(rows)
    ratio = None
    if "paper" in summary and "bayes" in summary:
        ratio = {"median": summary["bayes"]["median"] / summary["paper"]["median"],
                 "mean": summary["bayes"]["mean"] / summary["paper"]["mean"]}
        per = {name: summary[name]["simulations_per_verified_calibration"] for name in ("paper", "bayes")}
        if per["paper"] and per["bayes"]:
            ratio["per_verified_calibration"] = per["bayes"] / per["paper"]
    report = {"simulator": args.simulator, "target": args.target, "tolerance": args.tolerance, "verification_seeds": 5,
              "summary": summary, "bayes_over_paper": ratio, "runs": rows}
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"\nsimulator {args.simulator}, target {args.target} +/- {args.tolerance}, {args.reps} repetitions")
    print(f"{'strategy':10s}{'median':>8s}{'q1-q3':>12s}{'mean':>8s}{'min':>6s}{'max':>6s}{'met %':>8s}"
          f"{'sims/verified':>15s}{'rms true err':>14s}{'true ok %':>11s}")
    for name, s in summary.items():
        per = s["simulations_per_verified_calibration"]
        spread = f"{s['q1']:g}-{s['q3']:g}"
        print(f"{name:10s}{s['median']:8.1f}{spread:>12s}{s['mean']:8.1f}{s['min']:6d}{s['max']:6d}"
              f"{100 * s['met_fraction']:8.0f}{per if per is None else round(per, 1)!s:>15s}"
              f"{s.get('true_error_rms', float('nan')):14.2f}{100 * s.get('true_within_tolerance', float('nan')):11.0f}")
    if ratio:
        print("bayes / paper: " + ", ".join(f"{k} {v:.2f}" for k, v in ratio.items()) + " (goal <= 0.33)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
