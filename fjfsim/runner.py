"""Run one scene end to end: validate, simulate, measure, write results.json, final_state.npz and run.rrd.

Used by the CLI's ``simulate`` task and by calibration/diagnosis, which run many scenes.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .io.jsonable import json_ready
from .materials import materials_from_config
from .scenes import RunContext, SceneResult, load_scene
from .simulation import DEFAULT_RAYLEIGH_FRACTION, SimulationBlowUp, validate_rayleigh_fraction


class Progress:
    """Prints the phase, simulated time, steps/s and, where the scene gives the phase's fraction done, the wall
    time left in that phase, to stderr at most every ``interval_s`` wall seconds.

    The time left is extrapolated within the phase only: (wall seconds since the phase began) x
    (1 - f) / (f - f_first), so a cheap phase does not make an expensive one look short. A phase without a
    fraction (settling until still) gets no estimate.
    """

    def __init__(self, interval_s: float = 5.0, stream=sys.stderr):
        self.interval = float(interval_s)
        self.stream = stream
        self.last = time.perf_counter()
        self.last_steps = 0
        self.phase = None
        self.phase_start = (self.last, None)  # wall time and fraction done at the phase's first report

    def __call__(self, sim, fraction_done: float | None = None, phase: str | None = None):
        if self.interval <= 0:
            return
        now = time.perf_counter()
        if phase != self.phase:
            self.phase, self.phase_start = phase, (now, fraction_done)
        if now - self.last < self.interval:
            return
        rate = (sim.steps - self.last_steps) / (now - self.last)
        head, left = [phase] if phase else [], ""
        started, first = self.phase_start
        if fraction_done is not None:
            head.append(f"{100 * min(fraction_done, 1.0):.0f} %")
            if first is not None and fraction_done > first:
                seconds = (now - started) * max(1.0 - fraction_done, 0.0) / (fraction_done - first)
                left = f", ~{seconds:.0f} s left in this phase"
        head = f"{' '.join(head)}: " if head else ""
        print(f"[fjfsim] {head}t = {sim.time:.3f} s simulated, {rate:.0f} steps/s{left}", file=self.stream, flush=True)
        self.last, self.last_steps = now, sim.steps


def _check_writable(output_dir: Path):
    try:
        output_dir.mkdir(parents=True, exist_ok=True)
        probe = output_dir / ".fjfsim-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ValueError(f"output directory {output_dir} is not writable: {exc}") from None


def write_final_state_of(sim, path: Path, metadata: dict):
    from .io.state_file import write_final_state

    active = sim.model.active_mask()
    bodies = np.flatnonzero(active)
    x, r, sphere_body = sim.active_spheres()
    write_final_state(
        path,
        sphere_position=x,
        sphere_radius=r,
        sphere_clump_id=sphere_body,
        clump_id=bodies,
        clump_position=sim.body("position")[active],
        clump_orientation=sim.body("orientation")[active],
        clump_velocity=sim.body("velocity")[active],
        clump_angular_velocity=sim.body("angular_velocity")[active],
        metadata=metadata,
    )


def run_scene(
    scene: str,
    scene_params: dict,
    material: dict,
    output_dir: Path,
    *,
    seed: int = 0,
    device: str = "cpu",
    rayleigh_fraction: float = DEFAULT_RAYLEIGH_FRACTION,
    solver: dict | None = None,
    rerun: bool = True,
    log_interval_s: float = 0.05,
    final_state: bool = True,
    progress_interval_s: float = 0.0,
    resolved_config: dict | None = None,
) -> dict:
    """Run ``scene`` and write its outputs into ``output_dir``; returns the results dict.

    Bad input raises ValueError/KeyError before anything is simulated.  A
    blown-up or interrupted run still writes a valid results.json with
    ``complete: false`` (and re-raises KeyboardInterrupt).
    """
    from .io.recording import make_recorder

    output_dir = Path(output_dir)
    materials = materials_from_config(material)
    validate_rayleigh_fraction(rayleigh_fraction)
    scene_cls = load_scene(scene)
    solver = dict(solver or {})
    _check_writable(output_dir)
    ctx = RunContext(
        materials=materials,
        rayleigh_fraction=rayleigh_fraction,
        seed=int(seed),
        device=device,
        output_dir=output_dir,
        recorder=None,
        progress=Progress(progress_interval_s),
        max_speed_m_s=float(solver.pop("max_speed_m_s", 50.0)),
        log_interval_s=float(log_interval_s),
        solver_options=solver,
    )
    instance = scene_cls(scene_params, ctx)  # validates
    recorder = ctx.recorder = make_recorder(output_dir / "run.rrd", enabled=bool(rerun))
    t0 = time.perf_counter()
    interrupted = False
    try:
        result = instance.run()
    except SimulationBlowUp as exc:
        result = SceneResult({}, getattr(instance, "simulation", None), complete=False, error=str(exc))
    except KeyboardInterrupt:
        interrupted = True
        result = SceneResult({}, getattr(instance, "simulation", None), complete=False, error="interrupted (Ctrl-C)")
    wall = time.perf_counter() - t0
    sim = result.simulation if result.simulation is not None else ctx.simulation
    if sim is not None:
        ctx.record(sim, force=True)
    results = {
        "scene": scene,
        "seed": int(seed),
        "complete": bool(result.complete),
        "error": result.error,
        "n_particles": int(sim.model.n_bodies) if sim is not None else 0,  # simulated (inserted) in all
        "n_particles_at_end": int(sim.model.active_mask().sum()) if sim is not None else 0,
        "sim_time_s": float(sim.time) if sim is not None else 0.0,
        "wall_time_s": wall,
        "steps": int(sim.steps) if sim is not None else 0,
        "time_step_s": float(sim.dt) if sim is not None else None,
        "sphere_steps_per_s": (sim.sphere_steps / wall) if sim is not None and wall > 0 else 0.0,
        "device": device,
        "fjfsim_version": __version__,
        **(result.measurement if result.complete else {}),
    }
    if resolved_config is not None:
        results["config"] = resolved_config
    results = json_ready(results)
    if sim is not None and final_state:
        write_final_state_of(sim, output_dir / "final_state.npz", {"scene": scene, "seed": int(seed), "sim_time_s": sim.time})
    recorder.close()
    tmp = output_dir / "results.json.tmp"
    tmp.write_text(json.dumps(results, indent=2, allow_nan=False))
    os.replace(tmp, output_dir / "results.json")
    if interrupted:
        raise KeyboardInterrupt
    return results
