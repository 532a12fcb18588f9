"""Wall time and simulation count to a verdict for the diagnosis test datasets (tests/test_diagnosis_hidden_effects.py).

    python tools/bench_diagnosis.py                  # fresh result store: every simulation counted
    python tools/bench_diagnosis.py --json           # also print the figures as JSON

Each dataset hides one extension in the single-particle demo conditions (or none), as the tests do;
the diagnoses run one after another on one result store and one process pool (2 workers), so the
first pays for the base model and the candidates' grids and the later ones reuse them. Reports per
dataset: verdict, wall seconds, simulations used (distinct), run (new) and reused (run earlier or stored).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import yaml

from fjfsim.calibration.store import ResultStore
from fjfsim.diagnosis import ConditionRunner, DiagnosisSettings, diagnose
from fjfsim.diagnosis.synthetic import DEMO_CONDITIONS, shipped_material, synthetic_dataset

ROOT = Path(__file__).resolve().parents[1]
CASES = {"cohesion": ("cohesion", 2.0e3), "kinetic_friction": ("kinetic_friction", 0.8),
         "speed_restitution": ("speed_restitution", 0.25), "epsd_rolling": ("epsd_rolling", 10.0), "null": None}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", type=Path, default=None, help="result store (default: a fresh temporary one)")
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--noise-seed", type=int, default=11)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    config = yaml.safe_load((ROOT / "configs" / "config.yaml").read_text())
    base = shipped_material("paper_calibrated")
    tmp = tempfile.TemporaryDirectory()
    store = ResultStore(args.store or Path(tmp.name) / "results.sqlite")
    rows = []
    t_all = time.perf_counter()
    with ConditionRunner(base, store, n_jobs=args.n_jobs, rayleigh_fraction=config["timestep"]["rayleigh_fraction"],
                         solver=config["solver"], output_dir=Path(tmp.name) / "runs") as runner:
        for case, hidden in CASES.items():
            t0 = time.perf_counter()
            session = runner.session()
            data = synthetic_dataset(runner, DEMO_CONDITIONS, hidden, noise_seed=args.noise_seed)
            made = runner.end(session)
            result = diagnose(data, base, runner, DiagnosisSettings(), log=lambda *a: None)
            rows.append({"case": case, "cause": result["cause"], "gain_pct": result["gain_pct"],
                         "wall_s": time.perf_counter() - t0, "data_simulations": made["new"], **result["simulations"]})
            r = rows[-1]
            print(f"{case:18s} cause {str(r['cause']):18s} gain {r['gain_pct']:5.1f} %  {r['wall_s']:6.1f} s  "
                  f"{r['distinct']:4d} simulations used, {r['new']:4d} run, {r['reused']:4d} reused "
                  f"(+{r['data_simulations']} to make the data)", flush=True)
    total = {"wall_s": time.perf_counter() - t_all, "simulations_run": sum(r["new"] + r["data_simulations"] for r in rows),
             "n_jobs": args.n_jobs}
    print(f"all {len(rows)} datasets: {total['wall_s']:.1f} s wall, {total['simulations_run']} simulations run")
    if args.json:
        print(json.dumps({"cases": rows, "total": total}, indent=2))
    tmp.cleanup()


if __name__ == "__main__":
    main()
