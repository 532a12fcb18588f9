"""Why the paper's own set misses its own angle (issue 20, item 5): a one-at-a-time sensitivity of the repose heap's
angle to the assumptions the paper is silent on (fjfsim/data/paper/ERRATA.md item 8), at the paper's calibrated
parameters (``material/paper_calibrated``), over ``--seeds`` seeds (at least 5) per setting.

The paper's set gives 21.2 deg on fjfsim's default heap against its own 29.85 deg. Each assumption is moved, alone,
to a lower and a higher plausible value (``ASSUMPTIONS``): the cylinder's diameter and height, the fill (the height
the fruit fall from, the rate they are made at, or fruit laid in place as by hand), the size distribution (its spread) and the clump shape (spheres per
fruit, width). Per setting: the mean angle and its seed SD; its effect against the baseline (the default scene) with
a 95 % Welch interval; and the share of the gap to the paper's angle that the move closes. An assumption "could close
the gap" when an effect's interval reaches the gap (then a larger move of it is the candidate to examine).

    nice -n 10 python tools/assumption_sensitivity.py --seeds 5 --json docs/calibration_full/assumptions.json
                                          # full scale: 15 settings x 5 seeds, 2-4 min a heap two at a time; three assumptions run (docs/calibration.md)
    python tools/assumption_sensitivity.py --seeds 5 --scene n_particles=300 cylinder_inner_diameter_m=0.16 \\
        cylinder_height_m=0.6 disc_diameter_m=0.3 --only cylinder_diameter       # a SMALL heap, one assumption
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from scipy import stats

PAPER_ANGLE_DEG = 29.85
"""The paper's measured angle of repose (fjfsim/data/measured/paper.yaml)."""
KEY = "angle_of_repose_deg"
CONFIDENCE = 0.95

ASSUMPTIONS: dict[str, list[tuple[str, dict]]] = {
    "cylinder_diameter": [("0.20 m", {"cylinder_inner_diameter_m": 0.20}),
                          ("0.30 m", {"cylinder_inner_diameter_m": 0.30})],
    "cylinder_height": [("0.75 m", {"cylinder_height_m": 0.75}), ("1.0 m", {"cylinder_height_m": 1.0})],
    "fill_drop_height": [("0.1 m", {"fill_region_height_m": 0.1}), ("0.3 m", {"fill_region_height_m": 0.3})],
    "fill_rate": [("500 /s", {"generation_rate_per_s": 500.0}), ("2000 /s", {"generation_rate_per_s": 2000.0})],
    "fill_method": [("laid in place", {"fill": "place"})],
    "size_spread": [("none", {"sizes": {"length_sd_m": 0.0, "width_sd_m": 0.0}}),
                    ("doubled", {"sizes": {"length_sd_m": 0.004, "width_sd_m": 0.003}})],
    "clump_spheres": [("3", {"sizes": {"n_spheres": 3}}), ("7", {"sizes": {"n_spheres": 7}})],
    "clump_width": [("20 mm", {"sizes": {"width_mean_m": 0.020}}), ("24 mm", {"sizes": {"width_mean_m": 0.024}})],
}
"""Per assumption the settings tried (label, scene overrides; ``sizes`` merges into the scene's size distribution),
about the defaults of configs/scene/repose.yaml and configs/sizes/assumed.yaml."""


def with_overrides(params: Mapping, overrides: Mapping) -> dict:
    """``params`` with ``overrides`` applied, nested mappings (``sizes``) merged key by key."""
    out = copy.deepcopy(dict(params))
    for key, value in overrides.items():
        out[key] = with_overrides(out.get(key) or {}, value) if isinstance(value, Mapping) else value
    return out


OUTPUT_DIR = Path("outputs/assumption_sensitivity")


def angles(scene_params: Mapping, seeds: Sequence[int], run_fn=None, store=None, n_jobs: int = 1,
           output_dir: Path = OUTPUT_DIR, batch=None) -> np.ndarray:
    """The heap angle [deg] at the paper's parameters for each seed (NaN: a failed run); ``batch``: a
    :class:`fjfsim.runs.batch.SimulationBatch` to run in (shared by the settings: its cores never wait for one
    setting's last seed), else one of its own from ``run_fn``, ``store``, ``n_jobs``."""
    from fjfsim.runs.batch import Observable
    from fjfsim.calibration.simulator import Simulator
    from fjfsim.shipped import shipped_config

    material = shipped_config("material/paper_calibrated")
    with Simulator(material, Observable("repose", KEY, dict(scene_params), "heap"), run_fn=run_fn, store=store,
                   n_jobs=n_jobs, base_seed=int(seeds[0]), output_dir=output_dir, batch=batch) as simulator:
        return simulator(["fjf.poisson"], np.array([[material["fjf"]["poisson"]]]), len(seeds))[0]


def finite_or_none(values: np.ndarray) -> list:
    """Per seed the angle, or None where the run failed (strict JSON: no NaN)."""
    return [float(v) if np.isfinite(v) else None for v in values]


def effect(values: np.ndarray, baseline: np.ndarray, gap: float, confidence: float = CONFIDENCE) -> dict:
    """Mean and seed SD of ``values``; their mean minus the baseline's with its Welch interval; the share of ``gap``
    it closes, and whether the interval reaches the gap."""
    a, b = values[np.isfinite(values)], baseline[np.isfinite(baseline)]
    if len(a) < 2 or len(b) < 2:
        return {"completed": int(len(a)), "mean_deg": float(a.mean()) if len(a) else None, "effect_deg": None}
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    dof = (va + vb) ** 2 / (va**2 / (len(a) - 1) + vb**2 / (len(b) - 1)) if va + vb > 0 else math.inf
    half = float(stats.t.ppf(0.5 + confidence / 2, dof)) * math.sqrt(va + vb) if va + vb > 0 else 0.0
    d = float(a.mean() - b.mean())
    reach = d + half if gap > 0 else d - half
    return {"completed": int(len(a)), "mean_deg": float(a.mean()), "sd_deg": float(a.std(ddof=1)),
            "effect_deg": d, "effect_interval_deg": [d - half, d + half], "share_of_gap": d / gap if gap else None,
            "could_close_gap": bool(reach >= gap if gap > 0 else reach <= gap)}


def study(base_params: Mapping, seeds: Sequence[int], only: Sequence[str] | None = None, run_fn=None, store=None,
          n_jobs: int = 1, target_deg: float = PAPER_ANGLE_DEG) -> dict:
    """The baseline and every setting of ``ASSUMPTIONS`` (or those named in ``only``), one at a time."""
    if len(seeds) < 5:
        raise ValueError(f"--seeds = {len(seeds)}: the sensitivity needs at least 5 seeds per setting")
    unknown = sorted(set(only or ()) - set(ASSUMPTIONS))
    if unknown:
        raise ValueError(f"unknown assumption(s) {unknown}; known: {sorted(ASSUMPTIONS)}")
    from concurrent.futures import ThreadPoolExecutor

    from fjfsim.runs.batch import SimulationBatch
    from fjfsim.simulation import DEFAULT_RAYLEIGH_FRACTION

    settings = [(name, label, overrides) for name in only or ASSUMPTIONS for label, overrides in ASSUMPTIONS[name]]
    # every setting's seeds queued at once on one batch (in this order: the baseline first), so both cores stay busy
    with SimulationBatch(store=store, run_fn=run_fn, n_jobs=n_jobs, output_dir=OUTPUT_DIR,
                         rayleigh_fraction=DEFAULT_RAYLEIGH_FRACTION) as batch, \
            ThreadPoolExecutor(len(settings) + 1) as pool:
        queued = [pool.submit(angles, base_params, seeds, batch=batch)]
        queued += [pool.submit(angles, with_overrides(base_params, overrides), seeds, batch=batch)
                   for _, _, overrides in settings]
        baseline = queued[0].result()
        ok = baseline[np.isfinite(baseline)]
        gap = target_deg - float(ok.mean())
        rows = []
        for (name, label, overrides), future in zip(settings, queued[1:]):
            values = future.result()
            rows.append({"assumption": name, "setting": label, "overrides": overrides, "responses": finite_or_none(values),
                         **effect(values, baseline, gap)})
            print(f"{name} {label}: {rows[-1]['mean_deg']}", file=sys.stderr, flush=True)
    return {"seeds": list(seeds), "target_deg": target_deg, "baseline_mean_deg": float(ok.mean()),
            "baseline_sd_deg": float(ok.std(ddof=1)), "baseline_responses": finite_or_none(baseline), "gap_deg": gap,
            "confidence": CONFIDENCE, "rows": rows}


def markdown(result: Mapping, label: str) -> str:
    lines = [f"{label}: baseline {result['baseline_mean_deg']:.2f} +/- {result['baseline_sd_deg']:.2f} deg over "
             f"{len(result['seeds'])} seeds; gap to the paper's {result['target_deg']:g} deg: {result['gap_deg']:+.2f}.",
             "", f"| assumption | setting | mean +/- SD (deg) | effect ({100 * result['confidence']:g} % interval) | "
             "share of the gap | could close it |", "|---|---|---|---|---|---|"]
    for r in result["rows"]:
        if r["effect_deg"] is None:
            lines.append(f"| {r['assumption']} | {r['setting']} | {r['completed']} runs completed | - | - | - |")
            continue
        lo, hi = r["effect_interval_deg"]
        lines.append(f"| {r['assumption']} | {r['setting']} | {r['mean_deg']:.2f} +/- {r['sd_deg']:.2f} | "
                     f"{r['effect_deg']:+.2f} ({lo:+.2f} to {hi:+.2f}) | {100 * r['share_of_gap']:.0f} % | "
                     f"{'yes' if r['could_close_gap'] else 'no'} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--only", nargs="*", default=None, metavar="ASSUMPTION", help=f"of {sorted(ASSUMPTIONS)}")
    parser.add_argument("--scene", nargs="*", default=[], metavar="KEY=VALUE", help="repose scene overrides (all runs)")
    parser.add_argument("--store", type=Path, default=Path("outputs/assumption_sensitivity.sqlite"))
    parser.add_argument("--n-jobs", type=int, default=1)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    from fjfsim.runs.store import ResultStore
    from fjfsim.scenes import scene_config

    overrides = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.scene)}
    params = {k: v for k, v in scene_config("repose").items() if k != "name"} | overrides
    try:
        result = study(params, list(range(args.seeds)), args.only, store=ResultStore(args.store), n_jobs=args.n_jobs)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    label = "the default 2000-fruit heap" if not overrides else f"a SMALL heap ({overrides})"
    print(markdown(result, f"Paper's parameters on {label}"))
    if args.json is not None:
        args.json.write_text(json.dumps(result | {"scene": params}, indent=2, allow_nan=False) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
