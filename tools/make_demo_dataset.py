"""Write the shipped synthetic demonstration dataset for ``fjfsim task=diagnose data=demo_synthetic``.

    python tools/make_demo_dataset.py                       # -> fjfsim/data/measured/demo_synthetic.yaml
    python tools/make_demo_dataset.py --hidden kinetic_friction=0.8 --noise-seed 3 --out my.yaml

The "measurements" are simulations of the paper-calibrated material (configs/material/
paper_calibrated.yaml) with one extension switched on (default: moisture cohesion, 2000 J/m^3),
at the single-particle conditions :data:`fjfsim.diagnosis.synthetic.DEMO_CONDITIONS`, with seeded
Gaussian measurement noise (n = 5 repeats per condition, sample mean and SD written). The file says
so, and which effect is hidden: it is a demonstration, not data.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml

from fjfsim.calibration.store import ResultStore
from fjfsim.measured import dataset_to_mapping
from fjfsim.diagnosis.simulations import ConditionRunner
from fjfsim.diagnosis.synthetic import DEMO_CONDITIONS, hidden_candidate, shipped_material, synthetic_dataset

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hidden", default="cohesion=2000", help="extension=value of its fitted parameter, or 'none'")
    ap.add_argument("--noise-seed", type=int, default=2026)
    ap.add_argument("--out", type=Path, default=ROOT / "fjfsim" / "data" / "measured" / "demo_synthetic.yaml")
    ap.add_argument("--store", type=Path, default=ROOT / "outputs" / "fjfsim_results.sqlite")
    ap.add_argument("--n-jobs", type=int, default=2)
    args = ap.parse_args(argv)
    hidden = None
    if args.hidden != "none":
        name, value = args.hidden.split("=")
        hidden = (name, float(value))
    base = shipped_material("paper_calibrated")
    if hidden:
        p = hidden_candidate(hidden[0]).parameter
        effect = f"{hidden[0]} with {p.name} = {hidden[1]:g} {p.units} (neutral {p.neutral:g})"
    else:
        effect = "none (the base model itself: a null dataset)"
    provenance = (f"SYNTHETIC, made by tools/make_demo_dataset.py --hidden {args.hidden} --noise-seed {args.noise_seed}: "
                  f"simulated with material paper_calibrated and the hidden extension {effect}; each condition's "
                  "value drawn n times from N(simulated, sd^2) (seeded), sample mean and SD written")
    description = ("Demonstration dataset for `fjfsim task=diagnose data=demo_synthetic`. NOT MEASURED DATA. Hidden "
                   f"effect: {effect}. Conditions: single-particle impacts, a sliding clump on an incline and a "
                   "rolling sphere (fjfsim.diagnosis.synthetic.DEMO_CONDITIONS).")
    config = yaml.safe_load((ROOT / "configs" / "config.yaml").read_text())  # the CLI's numerics: runs are shared
    with ConditionRunner(base, ResultStore(args.store), n_jobs=args.n_jobs,
                         rayleigh_fraction=config["timestep"]["rayleigh_fraction"], solver=config["solver"],
                         output_dir=ROOT / "outputs" / "demo_dataset") as runner:
        dataset = synthetic_dataset(runner, DEMO_CONDITIONS, hidden, noise_seed=args.noise_seed,
                                    name="demo_synthetic", provenance=provenance, description=description)
    doc = dataset_to_mapping(dataset)
    for row in doc["measurements"]:
        row["mean"], row["sd"] = float(f"{row['mean']:.6g}"), float(f"{row['sd']:.4g}")
    header = ("# SYNTHETIC demonstration dataset -- not measurements. Made by tools/make_demo_dataset.py\n"
              f"# (--hidden {args.hidden} --noise-seed {args.noise_seed}); rerun it to reproduce this file.\n"
              f"# Hidden effect: {effect}.\n")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(header + yaml.safe_dump(doc, sort_keys=False, width=110))
    print(f"wrote {args.out} ({len(dataset)} conditions; hidden effect: {effect})")


if __name__ == "__main__":
    main()
