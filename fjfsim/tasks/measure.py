"""``task=measure``: the angle of repose of a heap stored in a file (fjfsim final state or a sphere CSV)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..measure.repose import angle_of_repose_from_file


def run(cfg):
    from hydra.core.hydra_config import HydraConfig

    t = cfg.task
    try:
        result = angle_of_repose_from_file(str(t.file), length_unit_m=float(t.length_unit_m), floor_z=float(t.floor_z_m),
                                           crest_fraction=float(t.crest_fraction), toe_fraction=float(t.toe_fraction))
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    out = Path(HydraConfig.get().runtime.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    measurement = {"file": str(t.file), "angle_of_repose_deg": result.angle_of_repose_deg,
                   "angles_deg": [float(a) for a in result.angles_deg], "labels": list(result.labels)}
    (out / "measurement.json").write_text(json.dumps(measurement, indent=2))
    print(f"angle_of_repose_deg: {result.angle_of_repose_deg:.2f}")
    print("angles_deg: " + ", ".join(f"{label} {a:.2f}" for label, a in zip(result.labels, result.angles_deg)))
    return measurement
