"""Are the pair lists exact in a real run? A repose heap checked against a brute-force search as it runs.

Every ``--every`` steps of the scene, every pair of spheres of two different active bodies that overlap
(|x_i - x_j| < r_i + r_j, found with a k-d tree over the sphere centres) must be in the pair list in use, in the
row of one of them (``Contacts.neighbors``). A pair missing is a contact the force kernel never sees. Prints each
miss as it happens and a JSON summary at the end; exit status 1 if any pair was missed.

    python tools/check_lists.py                       # a 300-fruit heap in a 0.16 m cylinder, every third step
    python tools/check_lists.py --fruit 2000 --diameter 0.3 --every 20     # nearer the default heap (slow)

Sphere-wall contacts are not checked here (tests/test_neighbors_and_walls.py checks them at every step of a pile
thrown at a floor).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

def missed_pairs(sim) -> tuple[set, int]:
    """The overlapping sphere pairs (i < j, other body, both active) missing from the list, and how many overlap."""
    from scipy.spatial import cKDTree

    m, ns = sim.model, sim.model.n_sphere_slots
    x = sim.state.sphere_position.numpy()[:ns].astype(float)
    r = m.sphere_radius.numpy()[:ns].astype(float)
    body = m.sphere_body.numpy()[:ns]
    idx = np.flatnonzero(m.body_active.numpy()[body] == 1)
    if len(idx) < 2:
        return set(), 0
    near = cKDTree(x[idx]).query_pairs(2.0 * r.max(), output_type="ndarray")
    i, j = idx[near[:, 0]], idx[near[:, 1]]
    keep = (np.linalg.norm(x[i] - x[j], axis=1) < r[i] + r[j]) & (body[i] != body[j])
    overlapping = set(zip(np.minimum(i, j)[keep].tolist(), np.maximum(i, j)[keep].tolist()))
    rows, count = sim.contacts.neighbors()
    listed = set()
    for a in {s for pair in overlapping for s in pair}:
        listed.update((min(a, b), max(a, b)) for b in rows[a, :count[a]].tolist())
    return overlapping - listed, len(overlapping)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fruit", type=int, default=300, help="fruit in the heap (default 300; the scene checks it)")
    ap.add_argument("--diameter", type=float, default=0.16, help="cylinder inner diameter [m] (default 0.16)")
    ap.add_argument("--every", type=int, default=3, help="check every this many steps, >= 1 (default 3)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.every < 1:
        ap.error(f"--every must be a whole number >= 1, got {args.every}")
    from fjfsim.errors import UserError
    from fjfsim.diagnosis.synthetic import shipped_material
    from fjfsim.runner import run_scene
    from fjfsim.simulation import Simulation

    tally = {"steps": 0, "checked": 0, "overlapping_pairs": 0, "missed": 0}
    step = Simulation.step

    def checked_step(sim, n=1):
        for _ in range(int(n)):
            step(sim, 1)
            tally["steps"] += 1
            if tally["steps"] % args.every:
                continue
            miss, overlapping = missed_pairs(sim)
            tally["checked"] += 1
            tally["overlapping_pairs"] += overlapping
            if miss:
                tally["missed"] += len(miss)
                print(f"step {tally['steps']}: {len(miss)} overlapping pair(s) not in the list, e.g. {sorted(miss)[:3]}",
                      flush=True)

    Simulation.step = checked_step
    scene = {"n_particles": args.fruit, "cylinder_inner_diameter_m": args.diameter}
    try:
        with tempfile.TemporaryDirectory() as out:
            results = run_scene("repose", scene, shipped_material("paper_calibrated"), Path(out), rerun=False,
                                seed=args.seed)
    except UserError as exc:  # a scene setting out of its range: one line, exit 2
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"complete": results["complete"], "angle_of_repose_deg": results.get("angle_of_repose_deg"),
                      **tally}))
    return 1 if tally["missed"] else 0


if __name__ == "__main__":
    sys.exit(main())
