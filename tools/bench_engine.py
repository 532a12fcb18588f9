"""Engine throughput benchmark: sphere-steps per second on settled packings.

Cases: settled random packings of 2k, 10k and 40k FJF spheres (radii uniform in
8-12 mm, gravity, a steel box), 2000 jujube clumps (5 spheres each) built on a
jittered lattice, and ``heap``: 2000 jujube clumps from the particle factory (sizes of
the scenes, random order and orientations, poured into the same box at 1000/s) --
the slot order a scene's factory leaves, which the contact search's spatial sort
must undo. Each case is settled for ``--settle`` simulated seconds, then timed over
``--steps`` steps after compilation (process CPU time and wall time).

    python tools/bench_engine.py                 # all cases, a table
    python tools/bench_engine.py --json          # one JSON object per case
    python tools/bench_engine.py --cases 10k --parallel 2   # two processes at once
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import resource
import sys
import time

import numpy as np


def build(case: str, seed: int, device: str):
    import trimesh
    import warp as wp

    wp.config.quiet = True
    from fjfsim import shapes
    from fjfsim.materials import paper_calibrated_materials
    from fjfsim.model import ModelBuilder, Wall
    from fjfsim.factory import BoxRegion, JujubeSizes, ParticleFactory
    from fjfsim.simulation import DEFAULT_RAYLEIGH_FRACTION, Simulation, time_step

    rng = np.random.default_rng(seed)
    mats = paper_calibrated_materials()
    clumps = case in ("clumps", "heap")
    n = 2000 if clumps else {"2k": 2000, "10k": 10000, "40k": 40000}[case]
    spacing = 0.036 if clumps else 0.025
    layers = 10 if clumps else 20
    side_n = int(math.ceil(math.sqrt(n / layers)))
    side = side_n * spacing
    b = ModelBuilder(mats)
    box = trimesh.creation.box(extents=(side + 0.01, side + 0.01, 4 * layers * spacing))
    box.apply_translation((0, 0, 2 * layers * spacing))
    b.add_wall(Wall.from_trimesh("box", box, "steel"))
    if case == "heap":
        sizes = JujubeSizes(0.030, 0.002, 0.022, 0.0015)
        region = BoxRegion((-side / 2, -side / 2, 0.05), (side / 2, side / 2, 0.05 + 2 * layers * spacing))
        factory = ParticleFactory(sizes, region, 1000.0, n, "fjf", rng)
        nb, ns = factory.capacity()
        model = b.finalize(device, body_capacity=nb, sphere_capacity=ns)
        sim = Simulation(model, time_step(model, DEFAULT_RAYLEIGH_FRACTION, materials=["fjf"], min_radius=sizes.extreme_radii()[0]),
                         check_interval=500)
        while not factory.done:
            factory.update(sim)
            sim.step(20)
        return sim
    k = 0
    for iz in range(layers * 4):
        for iy in range(side_n):
            for ix in range(side_n):
                if k == n:
                    break
                c = np.array([(ix + 0.5) * spacing - side / 2, (iy + 0.5) * spacing - side / 2, (iz + 0.5) * spacing])
                c[:2] += rng.uniform(-1e-3, 1e-3, 2)
                if clumps:
                    L, W = rng.normal(0.030, 0.002), rng.normal(0.022, 0.0015)
                    shape = shapes.jujube(max(L, W), min(L, W))
                    q = rng.normal(size=4)
                    b.add_clump(shape, "fjf", c, orientation=q / np.linalg.norm(q))
                else:
                    b.add_clump(shapes.sphere(rng.uniform(0.008, 0.012)), "fjf", c)
                k += 1
    model = b.finalize(device)
    return Simulation(model, time_step(model, DEFAULT_RAYLEIGH_FRACTION), check_interval=500)


def run_case(case: str, steps: int, settle: float, seed: int, device: str) -> dict:
    sim = build(case, seed, device)
    sim.step(2)  # compile and first build
    sim.run(settle)
    contacts = sim.contacts
    builds0 = contacts.n_builds
    import warp as wp

    wp.synchronize()
    t0, c0 = time.perf_counter(), time.process_time()
    sim.step(steps)
    wp.synchronize()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n_spheres = sim.model.n_live_spheres
    return {
        "case": case,
        "n_spheres": n_spheres,
        "n_bodies": int(sim.model.active_mask().sum()),
        "steps": steps,
        "wall_s": wall,
        "cpu_s": cpu,
        "sphere_steps_per_s": n_spheres * steps / wall,
        "sphere_steps_per_cpu_s": n_spheres * steps / cpu,
        "rebuilds": contacts.n_builds - builds0,
        "kinetic_energy_J": sim.kinetic_energy(),
        "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "dt_s": sim.dt,
        "device": device,
    }


def _worker(args):
    return run_case(*args)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=["2k", "10k", "40k", "clumps", "heap"], choices=["2k", "10k", "40k", "clumps", "heap"])
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--settle", type=float, default=0.6, help="simulated seconds of settling before timing")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--parallel", type=int, default=1, help="run this many identical processes at once")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    rows = []
    for case in a.cases:
        if a.parallel > 1:
            with mp.get_context("spawn").Pool(a.parallel) as pool:
                res = pool.map(_worker, [(case, a.steps, a.settle, a.seed + i, a.device) for i in range(a.parallel)])
            total = sum(r["sphere_steps_per_s"] for r in res)
            row = dict(res[0], processes=a.parallel, sphere_steps_per_s=total,
                       per_process=[r["sphere_steps_per_s"] for r in res])
        else:
            row = run_case(case, a.steps, a.settle, a.seed, a.device)
        rows.append(row)
        if a.json:
            print(json.dumps(row), flush=True)
        else:
            print(f"{row['case']:>6}: {row['n_spheres']:6d} spheres  {row['sphere_steps_per_s'] / 1e6:6.2f} M sphere-steps/s"
                  f" ({row.get('sphere_steps_per_cpu_s', 0) / 1e6:.2f} M per CPU second)"
                  f"  ({row['rebuilds']} list rebuilds in {row['steps']} steps, RSS {row['max_rss_mb']:.0f} MB)", flush=True)
    return rows


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
