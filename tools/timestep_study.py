"""Evidence for the default time step: accuracy and stability against the Rayleigh fraction.

Two studies:

``restitution``: measured coefficient of restitution of normal impacts at 1 m/s (R = 10 mm): FJF on
steel and FJF on FJF, a sphere and a flat three-sphere clump landing on three contacts at once, at
four contact phases (initial gaps), against the input e, per Rayleigh fraction: the worst error.

``column``: a settled column of jujube clumps (5 spheres each) in a steel box,
the case where LIGGGHTS blew up at 22 % (clumps spinning up about their long
axis).  Reports the final kinetic energy per fruit, the largest spin about any
axis and whether the run stayed finite, per fraction, with the parallel-contact
damping correction on and off.

``heaps``: a reduced heap (by default docs/physics.md's: 150 fruit, a 0.10 m cylinder 0.4 m high, a 0.25 m disc,
lifted at 0.1 m/s, poured at 3000/s from its top 0.1 m, for a shared machine; ``--fruit 400 --cylinder 0.16 --height 0.6 --disc 0.3 --lift 0.02`` is
docs/benchmarks.md's "small real heap") over
``--seeds`` seeds per Rayleigh fraction, seeds outermost (an interrupted study has whole seeds), one JSON line
per heap (angle, its uncertainty, heap height, the final kinetic energy per fruit, wall time); ``--fill``
picks the scene's fill.

    python tools/timestep_study.py restitution
    python tools/timestep_study.py column --n 2000 --fractions 0.11 0.22 0.3 0.4 --correction on --json
    python tools/timestep_study.py column --n 2000 --fractions 0.11 0.22 0.3 --correction on --damping-rate-limit 1 1e30 --settle 1 --watch 0.5 --json
    nice -n 10 python tools/timestep_study.py heaps --seeds 5 --fractions 0.05 0.22 0.11 0.3
    nice -n 10 python tools/timestep_study.py heaps --seeds 1 --fractions 0.11 --fill place --shear-modulus 3e4
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time

import numpy as np


def restitution_row(fraction: float, e: float) -> dict:
    import warp as wp

    wp.config.quiet = True
    from fjfsim.materials import ContactPair, paper_calibrated_materials
    from fjfsim.scenes import RunContext, load_scene

    mats = paper_calibrated_materials()
    for a, b in (("fjf", "steel"), ("fjf", "fjf")):
        old = mats.pair(a, b)
        mats.set_pair(a, b, ContactPair(old.name, e, old.static_friction, old.rolling_friction))
    errors, steps = [], []
    for target in ("wall", "sphere"):
        for particle in ("sphere", "triplet"):
            for gap in (0.013, 0.039, 0.064, 0.09):
                r = load_scene("impact")({"target": target, "particle": particle, "impact_speed_m_s": 1.0,
                                          "radius_m": 0.01, "gap_fraction": gap},
                                         RunContext(mats, rayleigh_fraction=fraction)).run()
                m = r.measurement
                errors.append(100 * (m["restitution_measured"] / e - 1))
                steps.append(m["steps_in_contact"])
    worst = max(errors, key=abs)
    return {"rayleigh_fraction": fraction, "restitution_input": e, "worst_error_pct": worst,
            "mean_error_pct": float(np.mean(errors)), "steps_in_contact": f"{min(steps)}-{max(steps)}",
            "cases": len(errors)}


def column_row(args) -> dict:
    fraction, correction, n, settle, watch, seed, limit = args
    import warp as wp

    wp.config.quiet = True
    from fjfsim.materials import paper_calibrated_materials
    from fjfsim.model import ModelBuilder
    from fjfsim.simulation import Simulation, SimulationBlowUp, time_step
    from fjfsim.solver import Solver

    from fjfsim.factory import JujubeSizes, jujube_column

    rng = np.random.default_rng(seed)
    mats = paper_calibrated_materials()
    sizes = JujubeSizes(0.030, 0.002, 0.022, 0.0015, truncate_sd=2.0)  # the scenes' documented assumption
    b = ModelBuilder(mats)
    height = jujube_column(b, n, rng, sizes)
    model = b.finalize("cpu")
    dt = time_step(model, fraction, min_radius=sizes.extreme_radii()[0])
    sim = Simulation(model, dt, solver=Solver(model, parallel_contact_damping=correction, damping_rate_limit=limit),
                     check_interval=100)
    t0 = time.perf_counter()
    row = {"rayleigh_fraction": fraction, "parallel_contact_damping": correction, "damping_rate_limit": limit,
           "n_fruit": n, "dt_s": sim.dt}
    try:
        sim.run(settle)
        spins = []
        for _ in range(10):
            sim.run(watch / 10)
            spins.append(float(np.abs(sim.body("angular_velocity")).max()))
        row.update(stable=True, kinetic_energy_per_fruit_J=sim.kinetic_energy() / n, max_spin_rad_s=max(spins),
                   dashpot_rate_dt_max=sim.max_damping_rate_dt,
                   max_speed_m_s=float(np.linalg.norm(sim.body("velocity"), axis=1).max()),
                   column_top_m=float(sim.body("position")[:, 2].max()), start_top_m=float(height))
    except SimulationBlowUp as exc:
        row.update(stable=False, blew_up_at_s=exc.time, message=str(exc))
    row["wall_s"] = time.perf_counter() - t0
    return row


def heap_row(fraction: float, seed: int, fill: str | None, out, heap: dict, shear_modulus=None,
             damping_rate_limit=None) -> dict:
    """One heap of scene settings ``heap`` at ``fraction`` x the Rayleigh step (``fill`` None: the scene's
    default fill; ``shear_modulus`` [Pa] None: the shipped fruit's; ``damping_rate_limit`` None: the solver's)."""
    import warp as wp

    wp.config.quiet = True
    from fjfsim.runner import run_scene
    from fjfsim.shipped import shipped_config

    params = dict(heap, **({} if fill is None else {"fill": fill}))
    t0 = time.perf_counter()
    material = shipped_config("material/paper_calibrated")
    if shear_modulus is not None:
        material["fjf"]["shear_modulus"] = shear_modulus
    solver = {} if damping_rate_limit is None else {"damping_rate_limit": damping_rate_limit}
    res = run_scene("repose", params, material,
                    out / f"f{fraction}_s{seed}_{fill}_G{shear_modulus}_L{damping_rate_limit}", seed=seed,
                    rayleigh_fraction=fraction, solver=solver, rerun=False, final_state=False,
                    allow_unstable_step=True)  # a study of the step runs past the criterion's limit (recorded)
    keys = ("angle_of_repose_deg", "uncertainty_deg", "heap_height_m", "final_ke_per_fruit_j", "n_on_disc",
            "settled", "fill_settled", "fill_height_m", "lift_start_s", "sim_time_s", "steps")
    return {"rayleigh_fraction": fraction, "seed": seed, "fill": fill, "shear_modulus_pa": material["fjf"]["shear_modulus"],
            "n_particles": heap["n_particles"], "damping_rate_limit": damping_rate_limit,
            "dashpot_rate_dt_max": res.get("dashpot_rate_dt_max"), "complete": res.get("complete"),
            "error": res.get("error"), "time_step_s": res.get("time_step_s"),
            **{k: res.get(k) for k in keys}, "wall_s": time.perf_counter() - t0}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("study", choices=["restitution", "column", "heaps"])
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.05, 0.11, 0.22, 0.3, 0.4])
    ap.add_argument("--n", type=int, default=2000, help="column: fruit")
    ap.add_argument("--fruit", type=int, default=150, help="heaps: fruit")
    ap.add_argument("--settle", type=float, default=2.0)
    ap.add_argument("--watch", type=float, default=1.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--correction", choices=["both", "on", "off"], default="both",
                    help="column: with the parallel-contact share, without it, or both")
    ap.add_argument("--damping-rate-limit", type=float, nargs="+", default=None,
                    help="solver damping_rate_limit value(s) (1e30: none; default: the solver's)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seeds", type=int, default=5, help="heaps: seeds 0 .. N-1 per fraction")
    ap.add_argument("--first-seed", type=int, default=0, help="heaps: the first seed")
    ap.add_argument("--fill", default=None, help="heaps: scene.fill (default: the scene's)")
    ap.add_argument("--out", default="outputs/timestep_study", help="heaps: run folders go here")
    ap.add_argument("--cylinder", type=float, default=0.1, help="heaps: cylinder inner diameter [m]")
    ap.add_argument("--height", type=float, default=0.4, help="heaps: cylinder height [m]")
    ap.add_argument("--disc", type=float, default=0.25, help="heaps: disc diameter [m]")
    ap.add_argument("--lift", type=float, default=0.1, help="heaps: lift speed [m/s]")
    ap.add_argument("--scene-fill", action="store_true",
                    help="heaps: the scene's own pour (its fill region and rate) instead of 3000/s from the top 0.1 m")
    ap.add_argument("--shear-modulus", type=float, default=None, help="heaps: the fruit's shear modulus [Pa]")
    a = ap.parse_args(argv)
    if a.study == "heaps" and a.damping_rate_limit is None:
        a.damping_rate_limit = [None]
    if a.study == "heaps":  # streamed: a long study shows its rows as they come
        from pathlib import Path

        heap = {"n_particles": a.fruit, "cylinder_inner_diameter_m": a.cylinder,
                "cylinder_height_m": a.height, "disc_diameter_m": a.disc, "lift_speed_m_s": a.lift}
        if not a.scene_fill:
            heap.update(fill_region_height_m=0.1, generation_rate_per_s=3000.0)
        for seed in range(a.first_seed, a.first_seed + a.seeds):
            for f in a.fractions:
                for lim in a.damping_rate_limit:
                    print(json.dumps(heap_row(f, seed, a.fill, Path(a.out), heap, a.shear_modulus, lim)), flush=True)
        return 0
    if a.study == "restitution":
        rows = [restitution_row(f, e) for f in a.fractions for e in (0.05, 0.1, 0.25, 0.5, 0.75, 0.95)]
    else:
        corrections = (True, False) if a.correction == "both" else (a.correction == "on",)
        from fjfsim.solver import DAMPING_RATE_LIMIT

        jobs = [(f, c, a.n, a.settle, a.watch, a.seed, lim) for f in a.fractions for c in corrections
                for lim in (a.damping_rate_limit or [DAMPING_RATE_LIMIT])]
        with mp.get_context("spawn").Pool(a.jobs) as pool:
            rows = pool.map(column_row, jobs)
    for row in rows:
        if a.json:
            print(json.dumps(row))
        else:
            print("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items() if k != "message"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
