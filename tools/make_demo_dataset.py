"""Write the shipped synthetic demonstration datasets for ``fjfsim task=diagnose data=demo_synthetic|demo_bulk``.

    python tools/make_demo_dataset.py                       # -> fjfsim/data/measured/demo_synthetic.yaml
    python tools/make_demo_dataset.py --bulk                # -> fjfsim/data/measured/demo_bulk.yaml
    python tools/make_demo_dataset.py --bulk --lab-size     # -> fjfsim/data/measured/demo_bulk_lab.yaml
    python tools/make_demo_dataset.py --hidden kinetic_friction=0.8 --noise-seed 3 --out my.yaml

The "measurements" are simulations of the paper-calibrated material (configs/material/
paper_calibrated.yaml) with hidden changes -- an extension switched on at a value of its fitted
parameter, or a base parameter (by material path) set off -- with seeded Gaussian measurement noise
(sample mean and SD of n draws written). ``demo_synthetic``: cohesion 2000 J/m^3 at the single-particle
conditions :data:`fjfsim.diagnosis.synthetic.DEMO_CONDITIONS`. ``demo_bulk``: kinetic friction (ratio 0.8)
at :data:`~fjfsim.diagnosis.synthetic.BULK_CONDITIONS` (a small repose heap and a small guide groove at
15, 25, 35 deg; ``demo_bulk_lab``, ``--lab-size``: :data:`~fjfsim.diagnosis.synthetic.LAB_BULK_CONDITIONS`, a
400-fruit heap and the default 300-fruit groove at 15-35 deg), the truth of each stochastic condition the mean over ``--replicates`` seeds from
``--truth-seed`` (not the diagnosis's seeds 0, 1, 2); with ``--lab-size`` each of the n repeats is one of those
seeds' simulations plus its noise, as a lab tests n heaps (the sample SD holds the seed scatter). The file says it is synthetic and how it was made,
and holds the answer under ``hidden_effect`` (which the reader drops: no diagnosis can see it).
"""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path

import yaml

from fjfsim.runs.store import ResultStore
from fjfsim.diagnosis.simulations import ConditionRunner
from fjfsim.diagnosis.synthetic import BULK_CONDITIONS, DEMO_CONDITIONS, LAB_BULK_CONDITIONS, hidden_model, shipped_material, synthetic_dataset
from fjfsim.runs.measured import dataset_to_mapping

ROOT = Path(__file__).resolve().parents[1]
MEASURED = ROOT / "fjfsim" / "data" / "measured"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bulk", action="store_true", help="the bulk dataset (demo_bulk) instead of the single-particle one")
    ap.add_argument("--lab-size", action="store_true",
                    help="with --bulk: the lab-size conditions (demo_bulk_lab: a 400-fruit heap, the default groove)")
    ap.add_argument("--hidden", nargs="*", default=None,
                    help="name=value of each hidden change (default: cohesion=2000, or kinetic_friction=0.8 with --bulk)")
    ap.add_argument("--noise-seed", type=int, default=2026)
    ap.add_argument("--replicates", type=int, default=3, help="seeds averaged for a stochastic condition's truth")
    ap.add_argument("--truth-seed", type=int, default=1000, help="first seed of the truth's simulations")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--store", type=Path, default=ROOT / "outputs" / "fjfsim_results.sqlite")
    ap.add_argument("--n-jobs", type=int, default=2)
    args = ap.parse_args(argv)
    if args.lab_size and not args.bulk:
        ap.error("--lab-size needs --bulk")
    name = ("demo_bulk_lab" if args.lab_size else "demo_bulk") if args.bulk else "demo_synthetic"
    templates = (LAB_BULK_CONDITIONS if args.lab_size else BULK_CONDITIONS) if args.bulk else DEMO_CONDITIONS
    pairs = args.hidden if args.hidden is not None else (["kinetic_friction=0.8"] if args.bulk else ["cohesion=2000"])
    hidden = {k: float(v) for k, v in (p.split("=") for p in pairs)}
    base = shipped_material("paper_calibrated")
    model, _ = hidden_model(hidden, base)
    effect = "; ".join(f"{c.name} with {c.parameter} = {hidden[c.name]:g}{'' if c.units == '-' else ' ' + c.units}" +
                       (f" (neutral {c.null:g})" if c.kind == "extension" else f" (base {c.null:g})") for c in model) \
        or "none (the base model itself: a null dataset)"
    command = f"tools/make_demo_dataset.py{' --bulk' if args.bulk else ''}{' --lab-size' if args.lab_size else ''} --hidden {' '.join(pairs)} " \
              f"--noise-seed {args.noise_seed}" + (f" --replicates {args.replicates} --truth-seed {args.truth_seed}"
                                                   if args.bulk else "")
    drawn = ("each of a condition's n repeats one simulation (its own seed) plus noise drawn from N(0, sd^2) "
             "(seeded), as a lab tests n heaps" if args.lab_size else
             "each condition's value drawn n times from N(simulated, sd^2) (seeded)")
    provenance = (f"SYNTHETIC, made by {command}: simulated with material paper_calibrated and the hidden change(s) "
                  f"{effect}; {drawn}, sample mean and SD written")
    scenes = ("a 400-fruit repose heap and the default 300-fruit guide groove at 15-35 deg "
              "(fjfsim.diagnosis.synthetic.LAB_BULK_CONDITIONS)") if args.lab_size else \
        "a small repose heap and a small guide groove (fjfsim.diagnosis.synthetic.BULK_CONDITIONS)" if args.bulk \
        else "single-particle impacts, a sliding clump on an incline and a rolling sphere " \
             "(fjfsim.diagnosis.synthetic.DEMO_CONDITIONS)"
    description = (f"Demonstration dataset for `fjfsim task=diagnose data={name}`. NOT MEASURED DATA. Hidden "
                   f"effect: {effect}. Conditions: {scenes}.")
    config = yaml.safe_load((ROOT / "configs" / "config.yaml").read_text())  # the CLI's numerics: runs are shared
    with ConditionRunner(base, ResultStore(args.store), n_jobs=args.n_jobs, base_seed=args.truth_seed if args.bulk else 0,
                         rayleigh_fraction=config["timestep"]["rayleigh_fraction"], solver=config["solver"],
                         output_dir=ROOT / "outputs" / "demo_dataset") as runner:
        dataset = synthetic_dataset(runner, templates, hidden, noise_seed=args.noise_seed,
                                    replicates=args.replicates if args.bulk else 1, name=name, provenance=provenance,
                                    description=description, seed_per_repeat=args.lab_size)
    doc = dataset_to_mapping(dataset)
    for row in doc["measurements"]:
        row["mean"], row["sd"] = float(f"{row['mean']:.6g}"), float(f"{row['sd']:.4g}")
    doc["hidden_effect"] = {c.name: hidden[c.name] for c in model} or "none"
    header = textwrap.fill(f"SYNTHETIC demonstration dataset -- not measurements. Made by {command}; rerun it to "
                           f"reproduce this file. Hidden effect: {effect} (also under hidden_effect, which the "
                           "diagnosis never reads: the reader drops it).", 110, initial_indent="# ",
                           subsequent_indent="# ") + "\n"
    out = args.out or MEASURED / f"{name}.yaml"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(header + yaml.safe_dump(doc, sort_keys=False, width=110))
    print(f"wrote {out} ({len(dataset)} conditions; hidden effect: {effect})")


if __name__ == "__main__":
    main()
