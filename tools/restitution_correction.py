"""Make the step-correction table of the restitution damping (fjfsim.contact.RESTITUTION_CORRECTION_B1/B2).

The engine's normal contact over one step (fjfsim.contact.normal_impulse) restores e with a smooth bias of
second order in dt / t_c, independent of where in a step the bodies meet. For each damping ratio zeta on a grid
(0, 0.02, ..., 0.88) this finds, with the engine's own 1D scheme (impact_restitution_reference, uncorrected), the
damping ratio that returns e(zeta) at N = 8 and N = 16 steps per contact (mean over contact phases), and solves
zeta_N = zeta + B1 / N^2 + B2 / N^4 for B1, B2. Then it checks the corrected scheme at N = 6 ... 40.

    python tools/restitution_correction.py            # prints the two tuples to paste into fjfsim/contact.py
    python tools/restitution_correction.py --check    # worst error of the shipped table over e, N and phases
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
from scipy.optimize import brentq

from fjfsim.contact import (RESTITUTION_CORRECTION_STEP, damping_ratio, impact_restitution_reference)

PHASES = np.linspace(0.0, 1.0, 6, endpoint=False)


def restitution(zeta: float) -> float:
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


def table(n_points: int = 45):
    b1s, b2s = [0.0], [0.0]
    for k in range(1, n_points):
        zeta = RESTITUTION_CORRECTION_STEP * k
        e = restitution(zeta)
        needed = {}
        for n in (8, 16):
            mean_e = lambda z: np.mean([impact_restitution_reference(z, n, p, corrected=False) for p in PHASES]) - e
            needed[n] = brentq(mean_e, 0.7 * zeta, min(1.3 * zeta, 0.999), xtol=1e-10)
        b1, b2 = np.linalg.solve([[1 / 64, 1 / 64**2], [1 / 256, 1 / 256**2]], [needed[8] - zeta, needed[16] - zeta])
        b1s.append(b1)
        b2s.append(b2)
        print(f"zeta {zeta:.2f} (e = {e:.4f}): B1 {b1:.5f}, B2 {b2:.4f}", file=sys.stderr, flush=True)
    return b1s, b2s


def check() -> float:
    worst = 0.0
    for e in (0.01, 0.05, 0.1, 0.2, 0.35, 0.5, 0.7, 0.9, 0.95, 0.99):
        errs = []
        for n in (6, 8, 10, 12, 20, 40):
            vals = [impact_restitution_reference(damping_ratio(e), n, p) for p in PHASES + 0.03]
            errs.append(100 * (max(vals, key=lambda v: abs(v - e)) / e - 1))
        print(f"e {e}: worst error % at N = 6, 8, 10, 12, 20, 40 steps per contact: "
              + " ".join(f"{x:+.2f}" for x in errs))
        worst = max(worst, max(abs(x) for x in errs[1:]))
    return worst


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true")
    a = ap.parse_args(argv)
    if a.check:
        print(f"worst at >= 8 steps per contact: {check():.2f} %")
        return 0
    b1, b2 = table()
    print("RESTITUTION_CORRECTION_B1 = (" + ", ".join(f"{x:.5f}" for x in b1) + ")")
    print("RESTITUTION_CORRECTION_B2 = (" + ", ".join(f"{x:.4f}" for x in b2) + ")")
    return 0


if __name__ == "__main__":
    sys.exit(main())
