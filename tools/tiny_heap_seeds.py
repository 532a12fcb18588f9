"""Seed-to-seed spread of the tiny repose heap of ``tests/test_scenes_repose_groove.py`` (100 fruit).

The test runs one seed; its bounds are this spread (mean +- about 4 SD over seeds), so a correct change
to the code (another sum order, another random stream) stays inside them and a wrong one does not.

    python tools/tiny_heap_seeds.py --seeds 20                       # the shipped material
    python tools/tiny_heap_seeds.py --seeds 12 --rolling-friction 0.2   # rolling resisted more
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1] / "tests"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="seeds 0 .. N-1")
    parser.add_argument("--rolling-friction", type=float, default=None,
                        help="rolling friction of both fruit contacts (default: the shipped material's)")
    args = parser.parse_args()
    sys.path.insert(0, str(TESTS))
    from test_scenes_repose_groove import TINY_REPOSE, run, with_rolling_friction

    means, flanks, heights = [], [], []
    for seed in range(args.seeds):
        materials = None if args.rolling_friction is None else with_rolling_friction(args.rolling_friction)
        m = run("repose", TINY_REPOSE, seed=seed, materials=materials).measurement
        means.append(m["angle_of_repose_deg"])
        flanks += m["angles_deg"]
        heights.append(m["heap_height_m"])
        print(f"seed {seed}: {m['angle_of_repose_deg']:.2f} deg (flanks {', '.join(f'{a:.2f}' for a in m['angles_deg'])}), "
              f"heap height {m['heap_height_m']:.4f} m", flush=True)
    for label, values in (("mean angle [deg]", means), ("flank angle [deg]", flanks), ("heap height [m]", heights)):
        print(f"{label}: mean {statistics.mean(values):.4g}, SD {statistics.stdev(values):.3g}, "
              f"range {min(values):.4g}-{max(values):.4g} ({len(values)} values)")


if __name__ == "__main__":
    main()
