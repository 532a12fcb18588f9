"""Engine throughput benchmark: sphere-steps per second on settled packings.

Cases: settled random packings of 2k, 10k and 40k FJF spheres (radii uniform in
8-12 mm, gravity, a steel box), 2000 jujube clumps (5 spheres each) built on a
jittered lattice, and ``heap``: 2000 jujube clumps from the particle factory (sizes of
the scenes, random order and orientations, poured into the same box at 1000/s) --
the slot order a scene's factory leaves, which the contact search's spatial sort
must undo. Each case is settled for ``--settle`` simulated seconds, then timed over
``--steps`` steps after compilation (process CPU time and wall time). ``fill`` times the pour
of ``heap`` itself (the factory inserting and the fruit falling: the flowing phase), from the
first insertion until ``--steps`` steps after the last. ``repose`` runs the repose scene
shortened to a small real heap (``--fruit`` fruit, default 400, in a 0.16 m cylinder; ``--fruit 0``: the default
heap itself) and times it phase by phase (fill, settle, lift, final settle); it needs ``--profile``.

``--profile`` adds a breakdown of the wall time: the force and integration launches, the list
rebuilds (sort, pair lists, wall candidates), the host side of ``collide`` (the rebuild test),
the host side of the solver's step (finding the recorded launches; re-recording them), and the
rest (the Python loop, checks, the factory, a scene's own work); per phase for ``repose``.

    python tools/bench_engine.py                 # all cases, a table
    python tools/bench_engine.py --json          # one JSON object per case
    python tools/bench_engine.py --cases 10k --parallel 2   # two processes at once
    python tools/bench_engine.py --cases fill repose --profile   # where a flowing phase spends its time
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import resource
import sys
import tempfile
import time
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path

import numpy as np

CASES = ("2k", "10k", "40k", "clumps", "heap", "fill", "repose")


class Profile:
    """Wall and process-CPU time [s] by part of the engine, gathered by wrapping its methods (class-wide, in this
    process only). On a loaded machine compare the CPU shares: the wall time also holds the waits for a core.

    Parts are exclusive: a rebuild's sort is not counted in ``rebuild (other)``. Time between a scene's progress
    reports is credited to the phase that report names."""

    PARTS = ("force kernel", "integration kernel", "rebuild: sort", "rebuild: pair lists", "rebuild: wall candidates",
             "rebuild (other)", "collide host (rebuild test)", "step host (launch lookup)", "re-recording launches",
             "rest (loop, checks, factory, scene)")

    def __init__(self):
        self.pending = defaultdict(float)
        self.pending_cpu = defaultdict(float)
        self.counts = defaultdict(int)
        self.phases: dict = {}
        self.order: list = []
        self._sphere_steps = 0
        self._t_flush = time.perf_counter()
        self._c_flush = time.process_time()
        self.sim = None

    def add(self, name: str, seconds: float, cpu_seconds: float) -> None:
        self.pending[name] += seconds
        self.pending_cpu[name] += cpu_seconds

    def flush(self, phase: str) -> None:
        """Credit the time gathered since the last flush to ``phase``."""
        now, now_cpu = time.perf_counter(), time.process_time()
        ph = self.phases.get(phase)
        if ph is None:
            ph = self.phases[phase] = defaultdict(float)
            self.order.append(phase)
        for k, v in self.pending.items():
            ph[k] += v
        for k, v in self.pending_cpu.items():
            ph["cpu:" + k] += v
        ph["wall"] += now - self._t_flush
        ph["cpu:wall"] += now_cpu - self._c_flush
        steps = self.sim.sphere_steps if self.sim is not None else 0
        ph["sphere_steps"] += steps - self._sphere_steps
        ph["steps"] += self.counts["steps"]
        ph["rebuilds"] += self.counts["rebuilds"]
        self._sphere_steps = steps
        self.pending.clear()
        self.pending_cpu.clear()
        self.counts.clear()
        self._t_flush, self._c_flush = now, now_cpu

    def reset(self) -> None:
        self.pending.clear()
        self.pending_cpu.clear()
        self.counts.clear()
        self.phases.clear()
        self.order.clear()
        self._t_flush, self._c_flush = time.perf_counter(), time.process_time()
        self._sphere_steps = self.sim.sphere_steps if self.sim is not None else 0

    def _wrap(self, cls, method: str, name: str, count: str | None = None):
        orig = getattr(cls, method)
        prof = self

        def timed(*args, **kwargs):
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return orig(*args, **kwargs)
            finally:
                prof.add(name, time.perf_counter() - t0, time.process_time() - c0)
                if count:
                    prof.counts[count] += 1

        setattr(cls, method, timed)

    def install(self) -> None:
        from fjfsim.contacts import Contacts
        from fjfsim.scenes import RunContext
        from fjfsim.simulation import Simulation
        from fjfsim.solver import Solver

        prof = self
        self._wrap(Contacts, "collide", "_collide", count="steps")
        self._wrap(Contacts, "rebuild", "_rebuild", count="rebuilds")
        self._wrap(Contacts, "_sort", "rebuild: sort")
        self._wrap(Contacts, "_build_pairs", "rebuild: pair lists")
        self._wrap(Contacts, "_build_wall_candidates", "rebuild: wall candidates")
        self._wrap(Solver, "step", "_step")
        record = Solver._record

        def recorded(solver, *args, **kwargs):
            t0, c0 = time.perf_counter(), time.process_time()
            out = record(solver, *args, **kwargs)
            launches = out[0] if isinstance(out, tuple) else dict(zip(("forces", "integrate", "walls"), out))
            for name, launch in launches.items():  # (a list of three: an engine before the walls joined the integration)
                part = "force kernel" if name == "forces" else "integration kernel"
                launch.launch = _timed_call(launch.launch, prof, part)
            prof.add("_record", time.perf_counter() - t0, time.process_time() - c0)
            return out

        Solver._record = recorded
        init = Simulation.__init__

        def init_and_remember(sim, *args, **kwargs):
            init(sim, *args, **kwargs)
            prof.sim = sim
            prof._sphere_steps = sim.sphere_steps

        Simulation.__init__ = init_and_remember
        report = RunContext.record

        def record_phase(ctx, sim, *args, phase=None, **kwargs):
            out = report(ctx, sim, *args, phase=phase, **kwargs)
            if phase is not None:
                prof.flush(phase)
            return out

        RunContext.record = record_phase

    def _parts(self, ph, prefix: str) -> dict:
        g = lambda k: ph.get(prefix + k, 0.0)
        parts = {p: g(p) for p in self.PARTS[:5]}
        parts["rebuild (other)"] = g("_rebuild") - sum(g(p) for p in self.PARTS[2:5])
        parts["collide host (rebuild test)"] = g("_collide") - g("_rebuild")
        parts["re-recording launches"] = g("_record")
        parts["step host (launch lookup)"] = g("_step") - g("_record") - parts["force kernel"] - parts["integration kernel"]
        parts["rest (loop, checks, factory, scene)"] = g("wall") - g("_collide") - g("_step")
        return {p: parts[p] for p in self.PARTS}

    def table(self) -> dict:
        """Per phase: wall and CPU [s], sphere-steps per second of each, steps, rebuilds, and each part's time."""
        out = {}
        for phase in self.order:
            ph = self.phases[phase]
            wall, cpu = ph["wall"], ph["cpu:wall"]
            out[phase] = {"wall_s": wall, "cpu_s": cpu, "steps": int(ph["steps"]), "rebuilds": int(ph["rebuilds"]),
                          "sphere_steps_per_s": ph["sphere_steps"] / wall if wall > 0 else 0.0,
                          "sphere_steps_per_cpu_s": ph["sphere_steps"] / cpu if cpu > 0 else 0.0,
                          "cpu_us_per_step": 1e6 * cpu / max(ph["steps"], 1),
                          "parts_s": self._parts(ph, ""), "parts_cpu_s": self._parts(ph, "cpu:")}
        return out


def _timed_call(func, prof: Profile, name: str):
    def timed():
        t0, c0 = time.perf_counter(), time.process_time()
        func()
        prof.add(name, time.perf_counter() - t0, time.process_time() - c0)
    return timed


def build(case: str, seed: int, device: str, n_bodies: int | None = None):
    import trimesh
    import warp as wp

    wp.config.quiet = True
    from fjfsim import shapes
    from fjfsim.materials import paper_calibrated_materials
    from fjfsim.model import ModelBuilder, Wall
    from fjfsim.factory import BoxRegion, JujubeSizes, ParticleFactory
    from fjfsim.simulation import DEFAULT_RAYLEIGH_FRACTION, Simulation, time_step

    DEFAULT_RAYLEIGH_FRACTION = float(os.environ.get("FJFSIM_BENCH_RAYLEIGH_FRACTION", DEFAULT_RAYLEIGH_FRACTION))
    options = {}
    if os.environ.get("FJFSIM_BENCH_PARALLEL_CONTACT") == "off":  # (an engine without the option: leave it out)
        options["parallel_contact_damping"] = False
    rng = np.random.default_rng(seed)
    mats = paper_calibrated_materials()
    clumps = case in ("clumps", "heap", "fill")
    n = n_bodies or (2000 if clumps else {"2k": 2000, "10k": 10000, "40k": 40000}[case])
    spacing = 0.036 if clumps else 0.025
    layers = 10 if clumps else 20
    side_n = int(math.ceil(math.sqrt(n / layers)))
    side = side_n * spacing
    b = ModelBuilder(mats)
    box = trimesh.creation.box(extents=(side + 0.01, side + 0.01, 4 * layers * spacing))
    box.apply_translation((0, 0, 2 * layers * spacing))
    b.add_wall(Wall.from_trimesh("box", box, "steel"))
    if case in ("heap", "fill"):
        sizes = JujubeSizes(0.030, 0.002, 0.022, 0.0015)
        region = BoxRegion((-side / 2, -side / 2, 0.05), (side / 2, side / 2, 0.05 + 2 * layers * spacing))
        factory = ParticleFactory(sizes, region, 1000.0, n, "fjf", rng)
        nb, ns = factory.capacity()
        model = b.finalize(device, body_capacity=nb, sphere_capacity=ns)
        sim = Simulation(model, time_step(model, DEFAULT_RAYLEIGH_FRACTION, materials=["fjf"], min_radius=sizes.extreme_radii()[0]),
                         check_interval=500, **options)
        sim.factory = factory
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
    return Simulation(model, time_step(model, DEFAULT_RAYLEIGH_FRACTION), check_interval=500, **options)


def pour(sim, steps_after: int = 0) -> None:
    """The factory's pour (an insertion check every 20 steps), then ``steps_after`` steps."""
    while not sim.factory.done:
        sim.factory.update(sim)
        sim.step(20)
    sim.step(steps_after)


def run_repose(n_fruit: int, seed: int, device: str, prof, default_scene: bool = False) -> dict:
    """The repose scene at a small real heap's size (docs/benchmarks.md), or with ``default_scene`` the scene's
    every default (2000 fruit, configs/scene/repose.yaml), timed phase by phase."""
    import warp as wp

    wp.config.quiet = True
    from fjfsim.runner import run_scene
    from fjfsim.shipped import shipped_config

    params = {"n_particles": n_fruit, "cylinder_inner_diameter_m": 0.16, "cylinder_height_m": 0.6,
              "disc_diameter_m": 0.3}
    if default_scene:
        params = {}
    t0, c0 = time.perf_counter(), time.process_time()
    with tempfile.TemporaryDirectory() as out:
        results = run_scene("repose", params, shipped_config("material/paper_calibrated"), Path(out) / "run",
                            seed=seed, device=device, rerun=False, final_state=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sim = prof.sim
    return {"case": "repose", "n_spheres": sim.model.n_live_spheres, "n_bodies": sim.model.n_live, "steps": sim.steps,
            "wall_s": wall, "cpu_s": cpu, "sphere_steps_per_s": sim.sphere_steps / wall,
            "sphere_steps_per_cpu_s": sim.sphere_steps / cpu, "rebuilds": sim.contacts.n_builds,
            "angle_deg": results.get("angle_of_repose_deg"),
            "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "dt_s": sim.dt,
            "device": device}


def run_case(case: str, steps: int, settle: float, seed: int, device: str, profile: bool = False,
             n_fruit: int = 400, n_bodies: int | None = None) -> dict:
    prof = None
    if profile:
        prof = Profile()
        prof.install()
    if case == "repose":
        if prof is None:
            raise SystemExit("the repose case needs --profile")
        row = run_repose(n_fruit, seed, device, prof, default_scene=n_fruit == 0)
        prof.flush("end")
        row["profile"] = prof.table()
        return row
    sim = build(case, seed, device, n_bodies)
    if prof is not None:
        prof.sim = sim
    import warp as wp

    if case == "fill":
        sim.step(2)  # compile (no bodies yet: nothing to compile), then the timed pour
        sim.factory.update(sim)
        sim.step(2)
    else:
        if case == "heap":
            pour(sim)
        sim.step(2)  # compile and first build
        sim.run(settle)
    contacts = sim.contacts
    builds0 = contacts.n_builds
    wp.synchronize()
    sphere_steps0, steps0 = sim.sphere_steps, sim.steps
    if prof is not None:
        prof.reset()
    t0, c0 = time.perf_counter(), time.process_time()
    if case == "fill":
        pour(sim, steps)
    else:
        sim.step(steps)
    wp.synchronize()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n_steps = sim.steps - steps0
    row = {
        "case": case,
        "n_spheres": sim.model.n_live_spheres,
        "n_bodies": int(sim.model.active_mask().sum()),
        "steps": n_steps,
        "wall_s": wall,
        "cpu_s": cpu,
        "sphere_steps_per_s": (sim.sphere_steps - sphere_steps0) / wall,
        "sphere_steps_per_cpu_s": (sim.sphere_steps - sphere_steps0) / cpu,
        "rebuilds": contacts.n_builds - builds0,
        "kinetic_energy_J": sim.kinetic_energy(),
        "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "dt_s": sim.dt,
        "device": device,
    }
    if prof is not None:
        prof.flush(case)
        row["profile"] = prof.table()
    return row


def _print_profile(case: str, table: dict) -> None:
    for phase, row in table.items():
        print(f"  [{case} / {phase}] {row['wall_s']:.2f} s wall, {row['cpu_s']:.2f} s CPU, {row['steps']} steps "
              f"({row['cpu_us_per_step']:.0f} CPU us/step), {row['rebuilds']} rebuilds (one per "
              f"{row['steps'] / max(row['rebuilds'], 1):.1f} steps), {row['sphere_steps_per_s'] / 1e6:.2f} M sphere-steps/s "
              f"({row['sphere_steps_per_cpu_s'] / 1e6:.2f} M per CPU second)")
        print(f"      {'part':<38s} {'wall s':>8s} {'share':>7s} {'CPU s':>8s} {'share':>7s}")
        for part, t in row["parts_s"].items():
            c = row["parts_cpu_s"][part]
            share = 100.0 * t / row["wall_s"] if row["wall_s"] > 0 else 0.0
            cshare = 100.0 * c / row["cpu_s"] if row["cpu_s"] > 0 else 0.0
            print(f"      {part:<38s} {t:8.3f} {share:6.1f}% {c:8.3f} {cshare:6.1f}%")


def _worker(args):
    return run_case(*args)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="+", default=["2k", "10k", "40k", "clumps", "heap", "fill"], choices=CASES)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--settle", type=float, default=0.6, help="simulated seconds of settling before timing")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--parallel", type=int, default=1, help="run this many identical processes at once")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--profile", action="store_true", help="print where the wall time goes (per phase for repose)")
    ap.add_argument("--fruit", type=int, default=400, help="fruit in the repose case (0: the scene's every default: 2000 fruit in its own cylinder)")
    ap.add_argument("--bodies", type=int, default=None, help="bodies in the other cases (default: each case's own)")
    ap.add_argument("--rayleigh-fraction", type=float, default=None,
                    help="the time step of the engine cases (not repose) as a fraction of the Rayleigh step "
                         "(default: the engine's DEFAULT_RAYLEIGH_FRACTION; to compare engines at one step)")
    ap.add_argument("--parallel-contact", choices=("on", "off"), default="on",
                    help="off: the engine cases without the parallel-contact share (solver.parallel_contact_damping="
                         "false), to see what it costs")
    a = ap.parse_args(argv)
    os.environ["FJFSIM_BENCH_PARALLEL_CONTACT"] = a.parallel_contact
    if a.rayleigh_fraction is not None:
        os.environ["FJFSIM_BENCH_RAYLEIGH_FRACTION"] = repr(a.rayleigh_fraction)  # read by run_case (and its workers)
    rows = []
    for case in a.cases:
        if a.parallel > 1:
            with mp.get_context("spawn").Pool(a.parallel) as pool:
                res = pool.map(_worker, [(case, a.steps, a.settle, a.seed + i, a.device, a.profile, a.fruit, a.bodies)
                                         for i in range(a.parallel)])
            total = sum(r["sphere_steps_per_s"] for r in res)
            row = dict(res[0], processes=a.parallel, sphere_steps_per_s=total,
                       per_process=[r["sphere_steps_per_s"] for r in res])
        else:
            row = run_case(case, a.steps, a.settle, a.seed, a.device, a.profile, a.fruit, a.bodies)
        rows.append(row)
        if a.json:
            print(json.dumps(row), flush=True)
        else:
            print(f"{row['case']:>6}: {row['n_spheres']:6d} spheres  {row['sphere_steps_per_s'] / 1e6:6.2f} M sphere-steps/s"
                  f" ({row.get('sphere_steps_per_cpu_s', 0) / 1e6:.2f} M per CPU second)"
                  f"  ({row['rebuilds']} list rebuilds in {row['steps']} steps, RSS {row['max_rss_mb']:.0f} MB)", flush=True)
            if "profile" in row:
                _print_profile(row["case"], row["profile"])
    return rows


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
