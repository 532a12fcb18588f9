"""The cylinder-lifting angle of repose test (Shi et al. 2022, sections 2.4 and 2.5.2).

A steel disc (``disc_diameter_m``, 450 mm in the paper) carries an open steel cylinder
standing on it at its centre.  ``n_particles`` fruit (2000 in the paper) fill it, by ``fill``: ``pour`` (the
paper's EDEM set-up, a dynamic factory) generates them in the top ``fill_region_height_m`` of the cylinder at
``generation_rate_per_s`` (1000/s in the paper) with random orientations and they fall in; ``place`` (the lab
fills by hand: in-place insertion, :class:`fjfsim.factory.PlacedFill`) lays them at ``place_rate_per_s``, with
random positions and orientations, each onto the pile where it would first touch it (``place_clearance_m`` above),
so a fruit drops a few millimetres and tips over, not the cylinder's height (soft fruit that a pour drives through
each other can be filled). Once they have settled, the cylinder is lifted at
``lift_speed_m_s`` (20 mm/s in the paper) until its lower rim is ``lift_clearance_m`` above
the highest fruit; the fruit flow out and form a heap, and fruit that fall off the disc edge
are removed.  If instead the fruit rise with the cylinder (their top a whole inner diameter above
the settled fill: a plug jammed in it), the run stops there, incomplete, rather than lifting on.
When the mean kinetic energy per fruit has dropped below ``settle_ke_per_fruit_j``, the heap is
measured as the paper measures its photographs (:func:`fjfsim.measure.repose.angle_of_repose`):
two orthographic side views at 0 and 90 degrees, boundary extraction, a straight-line fit of both
flanks without crest and toe; four angles and their mean, ``angle_of_repose_deg``. Its
uncertainty, ``uncertainty_deg``, is the spread over the camera azimuth (``views`` azimuths evenly
over 180 degrees, in pairs 90 degrees apart) and over the crest and toe fractions
(docs/measurement.md).

Not in the paper (ERRATA item 8), so documented config defaults, not measured data: the
cylinder's inner diameter and height and the fruit size distribution (see
``configs/scene/repose.yaml``).

Coordinates: z up, the disc's top face is the plane z = 0 and its centre the origin; the
cylinder's frame origin is the centre of its lower rim, so the cylinder wall's z position is
the height of the rim above the disc.

Series on the recording (``metrics/...``): ``heap_height`` [m] (highest sphere top above the
disc, inside the cylinder too while it is there) and ``cylinder_rim_height`` [m].
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

from fjfsim.checks import check_count, check_flag, check_range
from fjfsim.factory import CylinderRegion, ParticleFactory, PlacedFill
from fjfsim.measure.repose import check_settings, measure_heap
from fjfsim.measure.repose_figures import log_measurement
from fjfsim.model import ModelBuilder, Wall
from fjfsim.scenes import Scene, SceneResult

from ._fruit import fruit_sizes

MAX_MESH_SEGMENTS = 4096
"""Most facets of the cylinder's mesh (0.09 deg each): a finer one costs memory and time and no accuracy."""


def open_tube(inner_radius: float, height: float, segments: int = 48) -> trimesh.Trimesh:
    """The lateral surface of a cylinder, open at both ends (no caps), its axis along +z from z = 0.

    A single surface of zero thickness: the engine's wall contact uses the unsigned distance
    to the closest point of a triangle, so fruit are held from either side whatever the
    triangles' winding.  The polygon's vertices lie on a circle of radius
    ``inner_radius / cos(pi / segments)``, so the flat facets are tangent to the circle of
    ``inner_radius`` (the inside is never narrower than stated; at a facet edge it is wider by
    ``inner_radius (1 / cos(pi / segments) - 1)``, 0.27 mm for 0.125 m and 48 segments).
    Each facet is two full-height triangles: a sphere near the wall then has a few candidate
    triangles, where splitting the height into bands would multiply them.
    """
    n = int(segments)
    if n < 3:
        raise ValueError(f"open_tube needs at least 3 segments, got {segments}")
    r_vertex = inner_radius / math.cos(math.pi / n)
    a = 2.0 * math.pi * np.arange(n) / n
    ring = np.column_stack([r_vertex * np.cos(a), r_vertex * np.sin(a)])
    verts = np.vstack([np.column_stack([ring, np.zeros(n)]), np.column_stack([ring, np.full(n, height)])])
    j = np.arange(n)
    k = (j + 1) % n
    faces = np.vstack([np.column_stack([j, k, k + n]), np.column_stack([j, k + n, j + n])])
    return trimesh.Trimesh(verts, faces, process=False)


def disc(radius: float, spacing: float = 0.04, segments: int = 128) -> trimesh.Trimesh:
    """The support disc: a flat circle of zero thickness in the plane z = 0, centred on the origin.

    Triangulated (Delaunay) over a square lattice of ``spacing`` [m] inside the circle plus
    ``segments`` points on its edge, so the triangles are compact: a fan from the centre would
    give every sphere near the centre all of its triangles as wall-contact candidates.
    """
    from scipy.spatial import Delaunay

    a = 2.0 * math.pi * np.arange(int(segments)) / int(segments)
    edge = radius * np.column_stack([np.cos(a), np.sin(a)])
    g = np.arange(-radius, radius + spacing, spacing)
    gx, gy = np.meshgrid(g, g)
    inner = np.column_stack([gx.ravel(), gy.ravel()])
    inner = inner[np.hypot(inner[:, 0], inner[:, 1]) < radius - 0.5 * spacing]
    xy = np.vstack([edge, inner])
    faces = Delaunay(xy).simplices
    return trimesh.Trimesh(np.column_stack([xy, np.zeros(len(xy))]), faces, process=False)


FILLS = {"pour": "generated in the top of the cylinder, they fall in (a dynamic factory)",
         "place": "placed in layers just above the settling bed (in-place insertion)"}
"""The fills of the cylinder (``scene.fill``)."""

GRAVITY = 9.81  # [m/s^2], the scene's gravity (the run's default)
class ReposeScene(Scene):
    name = "repose"
    observables = {"angle_of_repose_deg": "deg", "heap_height_m": "m"}
    main_observable = "angle_of_repose_deg"
    summary_keys = ("angles_deg",)
    conditions = {"lift_speed_m_s": (0.01, 0.1)}
    resume_phases = ("fill", "settle before the lift", "filled", "lift", "settle the heap")
    restart_fixed_params = ("n_particles", "sizes", "generation_rate_per_s", "disc_diameter_m",
                            "cylinder_inner_diameter_m", "cylinder_height_m", "cylinder_segments",
                            "fill_region_height_m", "packing_fraction", "fill", "place_rate_per_s", "place_clearance_m")

    def validate(self):
        p = self.params
        self.n = check_count("scene.n_particles", p["n_particles"], 1)
        self.wall_material()
        self.sizes = fruit_sizes(p["sizes"])
        check_range("scene.generation_rate_per_s", p["generation_rate_per_s"], 0.0, 1e6, low_open=True)
        disc_d = check_range("scene.disc_diameter_m", p["disc_diameter_m"], 0.0, 10.0, low_open=True)
        cyl_d = check_range("scene.cylinder_inner_diameter_m", p["cylinder_inner_diameter_m"], 0.0, 10.0, low_open=True)
        cyl_h = check_range("scene.cylinder_height_m", p["cylinder_height_m"], 0.0, 10.0, low_open=True)
        check_count("scene.cylinder_segments", p["cylinder_segments"], 8, maximum=MAX_MESH_SEGMENTS)
        region_h = check_range("scene.fill_region_height_m", p["fill_region_height_m"], 0.0, cyl_h, low_open=True)
        if p["fill"] not in FILLS:
            raise ValueError(f"scene.fill = {p['fill']!r}: choose one of {list(FILLS)} ({'; '.join(FILLS.values())})")
        check_range("scene.place_rate_per_s", p["place_rate_per_s"], 0.0, 1e6, low_open=True)
        check_range("scene.place_clearance_m", p["place_clearance_m"], 0.0, 0.1)
        if p["fill"] == "place":
            region_h = 0.0  # the fruit are laid on the pile: it may reach the cylinder's top
        phi = check_range("scene.packing_fraction", p["packing_fraction"], 0.0, 0.74, low_open=True)
        check_range("scene.lift_speed_m_s", p["lift_speed_m_s"], 0.0, 5.0, low_open=True)
        check_range("scene.lift_clearance_m", p["lift_clearance_m"], 0.0, 1.0)
        check_range("scene.settle_ke_per_fruit_j", p["settle_ke_per_fruit_j"], 0.0, low_open=True)
        check_range("scene.min_settle_s", p["min_settle_s"], 0.0, 100.0)
        check_range("scene.max_fill_settle_s", p["max_fill_settle_s"], 0.0, 1000.0)
        check_range("scene.max_final_settle_s", p["max_final_settle_s"], 0.0, 1000.0)
        check_range("scene.removal_depth_m", p["removal_depth_m"], 0.0, 10.0, low_open=True)
        check_range("scene.update_interval_s", p["update_interval_s"], 0.0, 1.0, low_open=True)
        check_flag("scene.allow_unmeasurable", p["allow_unmeasurable"])
        # the measurement's settings, before anything is simulated: the heap stays on the disc
        # (fruit beyond its edge are removed) and below the cylinder's height
        r_min, r_max = self.sizes.extreme_radii()
        check_settings(
            p["crest_fraction"], p["toe_fraction"], p["views"], p["pixel_size_m"],
            smallest_radius_m=r_min, extent_m=(disc_d + 2.0 * r_max, cyl_h), prefix="scene.",
        )

        longest = self.sizes.length_mean_m + self.sizes.truncate_sd * self.sizes.length_sd_m
        if cyl_d <= longest:
            raise ValueError(
                f"scene.cylinder_inner_diameter_m = {cyl_d:g} m is narrower than a fruit: the longest fruit the "
                f"size distribution can give is {longest:g} m long, and fruit are generated in random "
                f"orientations; choose a cylinder wider than that (the default is {self.defaults()['cylinder_inner_diameter_m']} m)"
            )
        if cyl_d >= disc_d:
            raise ValueError(
                f"scene.cylinder_inner_diameter_m = {cyl_d:g} m must be smaller than scene.disc_diameter_m = {disc_d:g} m"
            )
        # the column of fruit must stay below the generation region (a packing fraction as stated)
        volume = self.n * 4.0 / 3.0 * math.pi * (self.sizes.length_mean_m / 2) * (self.sizes.width_mean_m / 2) ** 2
        fill = self.fill_height_estimate = volume / phi / (math.pi * cyl_d**2 / 4.0)
        if fill > cyl_h - region_h:
            raise ValueError(
                f"{self.n} fruit fill about {fill:.3f} m of a {cyl_d:g} m cylinder (packing fraction {phi:g}), more "
                f"than the {cyl_h - region_h:.3f} m below its generation region: raise scene.cylinder_height_m or "
                f"scene.cylinder_inner_diameter_m, or lower scene.n_particles"
            )

    def max_approach_speed(self):
        """The fill's landing speed sqrt(2 g h) over its largest drop h (pour: the cylinder's height; place:
        :meth:`fjfsim.factory.LayeredFill.largest_drop`), or a fruit tumbling one fruit length in the lift, if
        faster [m/s]."""
        p = self.params
        longest = self.sizes.length_mean_m + self.sizes.truncate_sd * self.sizes.length_sd_m
        if p["fill"] == "pour":
            drop, setting = float(p["cylinder_height_m"]), "scene.fill=pour from scene.cylinder_height_m"
        else:
            drop = float(p["place_clearance_m"]) + longest
            setting = "scene.fill=place, a drop of scene.place_clearance_m + tipping over a fruit length"
        drop = max(drop, longest)  # the lift: a fruit tumbling over another
        return math.sqrt(2.0 * GRAVITY * drop), f"{setting}: {drop:.3g} m"

    def particle_shapes(self):
        return self.sizes.template_shapes()

    # -- helpers -------------------------------------------------------------
    def _spheres(self, sim):
        """Positions [m], radii [m] and body index of the spheres of active fruit."""
        x, r, body = sim.active_spheres()
        return x.astype(float), r.astype(float), body

    def _remove_fallen(self, sim, depth):
        """Remove fruit below the disc top by more than ``depth`` (they fell off its edge); returns how many."""
        m = sim.model
        if m.n_bodies == 0:
            return 0
        x = sim.body("position")
        fallen = np.flatnonzero(m.active_mask() & (x[:, 2] < -depth))
        if fallen.size:
            sim.remove_bodies(fallen)
        return int(fallen.size)

    def _ke_per_fruit(self, sim):
        n = int(sim.model.active_mask().sum())
        return sim.kinetic_energy() / n if n else 0.0

    # -- run -----------------------------------------------------------------
    def max_sim_time_s(self) -> float:
        """Filling (insertion and fall), its settling limit, a lift of twice the cylinder's height, the heap's settling
        limit [s]."""
        p = self.params
        cyl_h, fill_s = float(p["cylinder_height_m"]), self.n / float(p["generation_rate_per_s"])
        return (fill_s + math.sqrt(2 * cyl_h / 9.81) + float(p["max_fill_settle_s"]) + 2 * cyl_h / float(p["lift_speed_m_s"])
                + float(p["max_final_settle_s"]))

    def sim_time_estimate(self) -> float:
        """About how long the run simulates [s], for the progress line's time left in the run: the fill, the
        settling minimum twice, and a lift to the expected fill height (the fruit's spheroid volume at a loose
        packing fraction of 0.55 in the cylinder, at most its height); revised at the lift's start from the
        settled fill's height (:meth:`lift_estimate`). Settling may take longer: an estimate, not a bound."""
        p = self.params
        cyl_r, cyl_h = 0.5 * float(p["cylinder_inner_diameter_m"]), float(p["cylinder_height_m"])
        s = self.sizes
        volume = math.pi / 6.0 * s.length_mean_m * s.width_mean_m ** 2  # [m^3] per fruit
        fill_height = min(cyl_h, self.n * volume / (0.55 * math.pi * cyl_r ** 2))
        if p["fill"] == "place":
            fill_s = self.n / float(p["place_rate_per_s"])
        else:
            fill_s = self.n / float(p["generation_rate_per_s"]) + math.sqrt(2 * cyl_h / 9.81)
        return self.lift_estimate(fill_s + float(p["min_settle_s"]), 0.0, fill_height)

    def lift_estimate(self, now_s: float, rim_m: float, top_m: float) -> float:
        """The run's simulated seconds when, at ``now_s`` [s], the cylinder's rim is at ``rim_m`` and the fruit's
        top at ``top_m`` [m]: the rim rises to the top plus ``lift_clearance_m`` at ``lift_speed_m_s``, then the
        heap settles for ``min_settle_s``. The top only sinks during a lift: an upper estimate, revised as it sinks."""
        p = self.params
        return (now_s + max(top_m + float(p["lift_clearance_m"]) - rim_m, 0.0) / float(p["lift_speed_m_s"])
                + float(p["min_settle_s"]))

    def run(self) -> SceneResult:
        p, ctx = self.params, self.context
        rec = ctx.recorder
        disc_r = 0.5 * float(p["disc_diameter_m"])
        cyl_r = 0.5 * float(p["cylinder_inner_diameter_m"])
        cyl_h = float(p["cylinder_height_m"])
        lift_speed = float(p["lift_speed_m_s"])
        ke_limit = float(p["settle_ke_per_fruit_j"])
        depth = float(p["removal_depth_m"])

        builder = ModelBuilder(ctx.materials)
        builder.add_wall(Wall.from_trimesh("disc", disc(disc_r), self.wall_material()))
        builder.add_wall(Wall.from_trimesh("cylinder", open_tube(cyl_r, cyl_h, int(p["cylinder_segments"])), self.wall_material()))
        r_min, _ = self.sizes.extreme_radii()
        if p["fill"] == "pour":
            region = CylinderRegion((0.0, 0.0), cyl_r, cyl_h - float(p["fill_region_height_m"]), cyl_h)
            factory = ParticleFactory(self.sizes, region, float(p["generation_rate_per_s"]), self.n, "fjf", rng=ctx.rng)
        else:
            factory = PlacedFill(self.sizes, (0.0, 0.0), cyl_r, 0.0, float(p["place_rate_per_s"]), self.n, "fjf",
                                 ctx.rng, float(p["place_clearance_m"]), max_z=cyl_h)
        n_bodies, n_spheres = factory.capacity()
        sim = ctx.make_simulation(builder, min_radius=r_min, body_capacity=n_bodies, sphere_capacity=n_spheres)
        self.simulation = sim
        every = max(1, int(round(float(p["update_interval_s"]) / sim.dt)))
        cyl = sim.model.wall_index("cylinder")

        # going on from a checkpoint (init.checkpoint): the phase it was taken in and what the phases before left
        resume = ctx.checkpoint.phase_state if ctx.checkpoint is not None else {"stage": "fill"}
        stage = self.resume_phases.index(resume["stage"])  # 0: the fill (a new run, or one stopped during it)
        removed = int(resume.get("n_removed", 0))
        done = dict(resume)  # what the phases done so far leave for the next (a checkpoint's phase state)
        last_series = -math.inf

        def rim_height():
            return float(sim.wall_pose("cylinder")[0][2])

        def heap_height():
            x, r, _ = self._spheres(sim)
            return float((x[:, 2] + r).max()) if len(r) else 0.0

        def advance(phase, fraction=None, fill_state=None):
            nonlocal removed, last_series
            sim.step(every)
            removed += self._remove_fallen(sim, depth)
            if sim.time - last_series >= ctx.log_interval_s - 1e-12:
                last_series = sim.time
                h, z = heap_height(), rim_height()
                if rec is not None:
                    rec.log_scalar("heap_height", sim.time, h)
                    rec.log_scalar("cylinder_rim_height", sim.time, z)
            phase_state = {**done, "stage": phase, "n_removed": removed}
            ctx.record(sim, fraction_done=fraction, phase=phase,
                       resume=phase_state if fill_state is None else {**phase_state, "factory": fill_state})

        def settle(phase, max_s):
            """Step until the mean kinetic energy per fruit is below the limit (no ETA: its length is unknown)."""
            t0 = done.setdefault("settle_start_s", sim.time)
            while True:
                advance(phase)
                elapsed = sim.time - t0
                settled = elapsed >= float(p["min_settle_s"]) and self._ke_per_fruit(sim) < ke_limit
                if settled or elapsed >= max_s:
                    del done["settle_start_s"]
                    return settled, elapsed

        # 1. fill the cylinder. The work per simulated second grows with the fruit inserted (at a steady
        # rate), so the work done is about (inserted / n)^2 of the phase's. A checkpoint taken during it holds the
        # factory's state (what it inserted and drew, its random generator): a run goes on from it as it would have.
        fill_s = self.n / float(p["generation_rate_per_s"]) + math.sqrt(2 * cyl_h / 9.81) + 0.5  # insert, fall, margin
        if p["fill"] == "place":
            fill_s = self.n / float(p["place_rate_per_s"]) + 0.5
        if "factory" in done:
            factory.restore(done.pop("factory"))
        while stage < 1 and not factory.done:
            factory.update(sim)
            advance("fill", (factory.inserted / self.n) ** 2,
                    fill_state=factory.state() if ctx.checkpoints is not None else None)  # only where checkpointed
            if getattr(factory, "full", False):
                return SceneResult({}, sim, complete=False,
                                   error=f"the cylinder is full after {factory.inserted} of {self.n} fruit: raise "
                                         f"scene.cylinder_height_m or lower scene.n_particles")
            if sim.time > 10.0 * fill_s + 10.0:
                return SceneResult({}, sim, complete=False,
                                   error=f"only {factory.inserted} of {self.n} fruit could be generated in the cylinder")
        done.setdefault("n_generated", int(factory.inserted))
        if stage < 2:
            fill_settled, fill_settle_s = settle("settle before the lift", float(p["max_fill_settle_s"]))
            done.update(fill_settled=bool(fill_settled), fill_settle_s=fill_settle_s, fill_height_m=heap_height(),
                        lift_start_s=sim.time)
            ctx.save_phase(sim, "filled", {**done, "stage": "filled", "n_removed": removed})  # fill once, lift many
        fill_height, t_lift = done["fill_height_m"], done["lift_start_s"]

        # 2. lift until the rim clears the heap. The rim rises steadily towards the heap's current top, which
        # only sinks as the fruit flow out: the fraction's ETA is an upper bound.
        sim.set_wall_motion("cylinder", velocity=(0.0, 0.0, lift_speed if stage < 4 else 0.0))
        clearance = float(p["lift_clearance_m"])
        # A heap's top only sinks during the lift unless fruit are carried up with the cylinder: once it has
        # risen a whole inner diameter above the settled fill, a plug is jammed in the cylinder (held by the
        # wall's friction or cohesion) and the rim will never clear it; stop then, not at the lift's end.
        max_lift_s = (cyl_h + fill_height) / lift_speed + 1.0
        top = heap_height()  # once per update: it gathers every sphere
        ctx.revise_estimate(sim, self.lift_estimate(sim.time, rim_height(), top), restart_pace=True)  # every fruit in
        while stage < 4 and rim_height() < top + clearance:
            advance("lift", rim_height() / (top + clearance))
            top = heap_height()
            ctx.revise_estimate(sim, self.lift_estimate(sim.time, rim_height(), top))
            carried = top - fill_height
            if carried > 2.0 * cyl_r:
                return SceneResult({}, sim, complete=False,
                                   error=f"the cylinder did not clear the heap: the fruit are carried up with it "
                                         f"(their top rose {1e3 * carried:.0f} mm above the settled fill, more than "
                                         f"the cylinder's inner diameter of {2e3 * cyl_r:.0f} mm): a plug is "
                                         f"jammed in the cylinder")
            if sim.time - t_lift > max_lift_s:
                return SceneResult({}, sim, complete=False, error="the cylinder did not clear the heap")
        sim.set_wall_motion("cylinder", velocity=(0.0, 0.0, 0.0))
        lift_s_done = done.setdefault("lift_duration_s", sim.time - t_lift)

        # 3. settle the heap
        settled, final_settle_s = settle("settle the heap", float(p["max_final_settle_s"]))

        # fruit beyond the disc edge are falling off it: they are not part of the heap
        x = sim.body("position")
        off = np.flatnonzero(sim.model.active_mask() & (np.hypot(x[:, 0], x[:, 1]) > disc_r))
        if off.size:
            sim.remove_bodies(off)
            removed += int(off.size)

        # 4. measure, about the disc's centre (recorded in final_state.npz for task=measure)
        pos, rad, body = self._spheres(sim)
        n_heap = int(sim.model.active_mask().sum())
        if n_heap == 0:
            return SceneResult({"n_removed": removed}, sim, complete=False, error="every fruit fell off the disc: no heap")
        heap = measure_heap(
            pos, rad, body, center_xy=(0.0, 0.0), axis_source="the disc's centre", floor_z=0.0,
            pixel_size_m=p["pixel_size_m"], crest_fraction=p["crest_fraction"], toe_fraction=p["toe_fraction"],
            views=p["views"],
        )
        if heap.angle is None or not (heap.measurable or p["allow_unmeasurable"]):
            kept = {**heap.sanity.summary(), "heap_height_m": heap.heap_height_m, "n_on_disc": n_heap,
                    "n_removed": removed}
            return SceneResult(kept, sim, complete=False, report=kept, state_metadata=heap.state_metadata(),
                               error=f"the heap of {n_heap} fruit cannot be measured: "
                                     f"{'; '.join(heap.sanity.reasons)}"
                                     + ("" if heap.angle is None else " (scene.allow_unmeasurable=true reports its "
                                                                      "angle anyway)"))
        measure = heap.angle
        measurement = {
            **heap.summary(),
            "n_generated": done["n_generated"],
            "n_on_disc": n_heap,
            "n_removed": removed,
            "fill_height_m": fill_height,
            "fill_settled": done["fill_settled"],
            "lift_duration_s": lift_s_done,
            "lift_start_s": t_lift,
            "settled": bool(settled),
            "final_settle_s": final_settle_s,
            "fill_settle_s": done["fill_settle_s"],
            "final_ke_per_fruit_j": self._ke_per_fruit(sim),
            "time_step_s": sim.dt,
            "cylinder_inner_diameter_m": 2 * cyl_r,
            "cylinder_height_m": cyl_h,
        }
        if not settled:
            measurement["warnings"] = [*measurement["warnings"], f"the heap had not settled when measured (kinetic "
                                       f"energy per fruit above {ke_limit:g} J after scene.max_final_settle_s)"]
        if rec is not None:
            log_measurement(rec, measure)
        return SceneResult(measurement, sim, state_metadata=heap.state_metadata())
