"""Are the pair lists exact in a real run? A repose heap checked against a brute-force search as it runs.

Every ``--every`` steps of the scene, every pair of spheres of two different active bodies that overlap
(|x_i - x_j| < r_i + r_j, found with a k-d tree over the sphere centres) must be in the pair list in use, in the
row of one of them (``Contacts.neighbors``). A pair missing is a contact the force kernel never sees. Prints each
miss as it happens and a JSON summary at the end; exit status 1 if any pair was missed.

    python tools/check_lists.py                       # a 300-fruit heap in a 0.16 m cylinder, every third step
    python tools/check_lists.py --fruit 2000 --diameter 0.3 --every 20     # nearer the default heap (slow)

Sphere-wall contacts are checked the same way: every triangle a sphere overlaps (closest point nearer than r, in the
wall's frame at its pose now) must be among the sphere's wall candidates, and the force kernel's early exit (the gap
at the build, less the sphere's and the walls' displacements since) must not skip it (taken with no margin for the step ahead: it flags
more than the kernel skips). tests/test_neighbors_and_walls.py checks the candidates at every step of a pile thrown
at a floor.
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


def missed_wall_contacts(sim) -> tuple[set, set, int]:
    """(overlapped triangles missing from a sphere's candidates, those present but skipped by the early exit, how many
    sphere-triangle overlaps), each as (sphere, triangle) pairs."""
    from scipy.spatial import cKDTree
    from trimesh.triangles import closest_point

    from fjfsim.kernels_integration import MOVED_WALL_SWEEP
    from fjfsim.rotations import rotate_inverse

    m, c, ns = sim.model, sim.contacts, sim.model.n_sphere_slots
    if not m.walls or ns == 0:
        return set(), set(), 0
    x = sim.state.sphere_position.numpy()[:ns].astype(float)
    r = m.sphere_radius.numpy()[:ns].astype(float)
    active = m.body_active.numpy()[m.sphere_body.numpy()[:ns]] == 1
    tri = np.stack([m.triangle_v0.numpy(), m.triangle_v1.numpy(), m.triangle_v2.numpy()], axis=1).astype(float)
    tri_wall = m.triangle_wall.numpy()
    wall_x, wall_q = sim.state.wall_position.numpy().astype(float), sim.state.wall_orientation.numpy().astype(float)
    cand, count = c.wall_candidate.numpy(), c.wall_candidate_count.numpy()
    gap, at_build = c.wall_gap.numpy().astype(float), c.position_at_build.numpy()[:ns].astype(float)
    swept = float(c.moved.numpy()[MOVED_WALL_SWEEP])
    overlapping, missing, skipped = set(), set(), set()
    for w in range(len(m.walls)):
        faces = np.flatnonzero(tri_wall[: m.n_triangles] == w)
        if not len(faces):
            continue
        xl = rotate_inverse(wall_q[w], x - wall_x[w])
        centre = tri[faces].mean(axis=1)
        bound = np.linalg.norm(tri[faces] - centre[:, None, :], axis=2).max()
        near = cKDTree(centre).query_ball_point(xl, r.max() + bound)
        s_idx = np.repeat(np.arange(ns), [len(n) for n in near])
        t_idx = faces[np.concatenate([np.asarray(n, int) for n in near])] if len(s_idx) else np.zeros(0, int)
        keep = active[s_idx]
        s_idx, t_idx = s_idx[keep], t_idx[keep]
        if not len(s_idx):
            continue
        d = np.linalg.norm(xl[s_idx] - closest_point(tri[t_idx], xl[s_idx]), axis=1)
        touch = d < r[s_idx]
        for s, t in zip(s_idx[touch].tolist(), t_idx[touch].tolist()):
            overlapping.add((s, t))
            if t not in cand[s, : count[s]].tolist():
                missing.add((s, t))
                continue
            free = gap[s] - swept  # the kernel's early exit with its reach's margin taken as 0 (it skips more)
            if free > 0.0 and free * free > float(np.sum((x[s] - at_build[s]) ** 2)):
                skipped.add((s, t))
    return missing, skipped, len(overlapping)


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

    tally = {"steps": 0, "checked": 0, "overlapping_pairs": 0, "missed": 0, "wall_overlaps": 0, "walls_missed": 0,
             "walls_skipped": 0}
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
            missing, skipped, overlaps = missed_wall_contacts(sim)
            tally["wall_overlaps"] += overlaps
            tally["walls_missed"] += len(missing)
            tally["walls_skipped"] += len(skipped)
            for what, found in (("not among its wall candidates", missing), ("skipped by the early exit", skipped)):
                if found:
                    print(f"step {tally['steps']}: {len(found)} overlapped (sphere, triangle) pair(s) {what}, e.g. "
                          f"{sorted(found)[:3]}", flush=True)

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
    return 1 if tally["missed"] or tally["walls_missed"] or tally["walls_skipped"] else 0


if __name__ == "__main__":
    sys.exit(main())
