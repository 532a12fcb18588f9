"""``task=paper_tables``: re-analyse the paper's printed tables (no simulation) into Hydra's run dir."""

from __future__ import annotations

from pathlib import Path

from hydra.core.hydra_config import HydraConfig

from ..calibration.paper_tables import run as analyse


def run(cfg):
    out = Path(HydraConfig.get().runtime.output_dir)
    results = analyse(out)
    pb = results["plackett_burman"]
    print(f"paper_tables: Table 4 reproduced within rounding: "
          f"{all(c['within_rounding'] for c in pb['comparison'])}; "
          f"outputs: {out / 'paper_tables.json'}, {out / 'paper_tables.md'}")
    return results
