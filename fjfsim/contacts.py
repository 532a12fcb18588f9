"""Contacts: neighbour lists with per-contact history, the spheres' wall contacts, and their upkeep.

:class:`Contacts` is owned outside the solver (as Newton's ``Contacts``): the half Verlet list of
sphere pairs (each pair of bodies in the rows of one of them, other body) with each pair's history (:attr:`fjfsim.contact.ContactLaw.history_type`),
the wall-triangle candidates of each sphere, and each sphere's wall-contact slots with their history.
A snapshot of a run holds a :class:`State` and a copy of the contacts, so a restore is exact.

:meth:`Contacts.collide` keeps the lists valid: it rebuilds them when some sphere has moved, or some
wall has swept, half the skin since the last build (or bodies were added or removed); a body that moves fast
at a build (a pour's falling fruit) gets a wider share of the skin for itself, so its lists last ~STEPS_AHEAD steps
(:func:`fjfsim.kernels_neighbors.body_skins`). A rebuild first
sorts the body slots along a Z-order curve of their cells (spheres that touch sit close in memory;
removed bodies go behind the active ones, so kernels skip them), then builds the lists with Warp's hash
grid, carrying each pair's history over from the previous list. Lists grow when a sphere has more
neighbours than they hold. With ``adaptive_skin`` the skin widens (up to one largest radius) while lists
last fewer than ~10 steps (pouring) and narrows (down to 0.1 radius) once they last over ~80 (settled).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from . import kernels_neighbors as N
from .kernels_integration import (CONTACT_MARGIN_FACTOR, MOVED_HIGH, MOVED_LOW, MOVED_PAIR_SLACK, MOVED_SPEED,
                                  MOVED_WALL_SLACK, MOVED_WALL_SWEEP, N_MOVED, WALL_REACH_PER_SHARE)
from .checks import check_count, check_range
from .model import Control, Model, State

SKIN_FRACTION = 0.25
"""Default Verlet skin as a fraction of the largest sphere radius."""

SKIN_LIMITS = (0.1, 0.3)
"""The adaptive skin stays within these fractions of the largest sphere radius (LIGGGHTS' pours use ~0.25: a
wider skin makes fewer rebuilds but longer lists, which cost more in every step of a flowing phase)."""

SORT_EVERY = 4
"""The body slots are re-sorted at the first and then every SORT_EVERY-th rebuild (bodies added in between take
the next free slots, removed ones stay inactive in theirs: both are right unsorted, only less local)."""

LIST_GROWTH = 1.25
"""A full list grows to this factor times the entries needed (plus two)."""

STEPS_AHEAD = 12.0
"""A body moving fast at a build gets a share of the skin it covers in this many steps at its speed then (at least
half the skin, at most FAST_SKIN_LIMIT): its lists outlast a common skin's, at a few more entries where bodies are sparse."""

FAST_SKIN_LIMIT = 1.0
"""The largest share of the skin one body gets, as a fraction of the largest sphere radius."""

ENTRIES_PER_SPHERE = 8
"""Entries per sphere slot a compressed pair list starts with (it grows to LIST_GROWTH x the entries a build needs)."""


class Contacts:
    """Neighbour lists and wall contacts of a :class:`Model` (see the module docstring).

    Per sphere slot: ``pair_list`` and ``wall_slots``, the per-contact records
    (:func:`fjfsim.kernels_neighbors.contact_records` lists their fields); ``wall_candidate`` (triangle indices,
    shape (sphere_capacity, capacity)), ``wall_candidate_count`` and ``wall_gap`` (the sphere's gap to its candidates at
    the build [m]: the force kernel skips them while it stays beyond reach). ``position_at_build`` [m] and ``moved``:
    the spheres' displacement statistics since the build and the walls' sweep
    (:data:`fjfsim.kernels_integration.MOVED_LOW` ..., written by the integrator).
    """

    def __init__(self, model: Model, skin: float | None = None, neighbor_capacity: int = 16,
                 wall_candidate_capacity: int = 16, max_wall_contacts: int = 4, adaptive_skin: bool = True,
                 sort: bool = True):
        self.model = model
        self.device = model.device
        if skin is not None:
            check_range("solver.skin", skin, 0.0, low_open=True)
        self._skin = skin
        self.neighbor_capacity = check_count("solver.neighbor_capacity", neighbor_capacity, 1)
        self.wall_candidate_capacity = check_count("solver.wall_candidate_capacity", wall_candidate_capacity, 1)
        self.max_wall_contacts = check_count("solver.max_wall_contacts", max_wall_contacts, 1)
        self.adaptive_skin = bool(adaptive_skin)
        self.sort = bool(sort)
        self.history_type = model.contact_law.history_type
        self._skin_scale = 1.0
        self.steps_since_build = 0
        self.n_builds = 0
        self.wall_sweep = 0.0
        self._built_version = -1
        self.needs_build = True
        self._grid = None
        self._grid_dim = None
        d, ns, mw = self.device, model.sphere_array_length, self.max_wall_contacts
        self._moved_at_build = np.zeros(N_MOVED, dtype=np.float32)  # no displacement: an empty range per axis
        self._moved_at_build[MOVED_LOW:MOVED_LOW + 3] = np.inf
        self._moved_at_build[MOVED_HIGH:MOVED_HIGH + 3] = -np.inf
        self._moved_at_build[[MOVED_PAIR_SLACK, MOVED_WALL_SLACK]] = -np.inf
        self.moved = wp.array(self._moved_at_build, dtype=float, device=d)
        self._moved_view = None  # on the CPU, a numpy view of ``moved`` (read at every step without a copy)
        self._identity = wp.array(np.arange(ns, dtype=np.int32), dtype=int, device=d)
        self.builds_since_sort = 0
        self._has_walls = bool(model.walls)
        self._margin_factor = float(CONTACT_MARGIN_FACTOR)
        self._required = wp.zeros(1, dtype=int, device=d)
        self.position_at_build = wp.zeros(ns, dtype=wp.vec3, device=d)
        self.body_skin = wp.zeros(model.body_array_length, dtype=float, device=d)  # [m] (N.body_skins, at each build)
        self.dt = 0.0  # [s] the step of the last collide (the body skins' speed scale)
        self.PairList, self.WallSlots = N.contact_records(self.history_type)
        self.entry_capacity = ns * ENTRIES_PER_SPHERE  # entries of each compressed pair list (grows when needed)
        self._lists = [self._pair_list(self.entry_capacity), self._pair_list(self.entry_capacity)]
        self._current = 0
        self.layout_version = 0  # bumped when a pair list is replaced by a larger one (launches record the arrays)
        self._rows = None  # the build's scratch: each sphere's neighbours, neighbor_capacity wide (N.find_pairs)
        self.wall_candidate = wp.zeros((ns, self.wall_candidate_capacity), dtype=int, device=d)
        self.wall_candidate_count = wp.zeros(ns, dtype=int, device=d)
        self.wall_gap = wp.full(ns, 1.0e30, dtype=float, device=d)  # [m] (N.build_wall_candidates)
        self.wall_slots = N.new_record(self.WallSlots, ns, mw, d)
        self._sort_map = wp.array(np.arange(ns, dtype=np.int32), dtype=int, device=d)  # written by each sort
        self.previous_of = self._identity  # the slot each sphere had at the previous build
        self._sort_scratch = None

    # -- arrays --------------------------------------------------------------
    def _pair_list(self, entries: int, arrays: dict | None = None):
        return N.new_record(self.PairList, self.model.sphere_array_length, entries, self.device, arrays)

    @property
    def pair_list(self):
        """The pair list in use (:func:`fjfsim.kernels_neighbors.contact_records`)."""
        return self._lists[self._current]

    @property
    def pair_index(self):
        return self.pair_list.index

    @property
    def pair_count(self):
        return self.pair_list.count

    @property
    def pair_history(self):
        return self.pair_list.history

    @property
    def wall_slot_wall(self):
        return self.wall_slots.wall

    @property
    def wall_slot_history(self):
        return self.wall_slots.history

    def neighbors(self) -> tuple[np.ndarray, np.ndarray]:
        """The pair list in use as (neighbour sphere slot j of each entry, one row per sphere slot, -1 past its
        entries; entries per sphere slot): the entries of contacts under way, stored as -1 - j
        (:func:`fjfsim.kernels_neighbors.neighbor_slot`), decoded."""
        index, start, count = (a.numpy() for a in (self.pair_index, self.pair_list.start, self.pair_count))
        # decoded before the padding: a contact under way with sphere slot 0 is stored as -1, the padding's value
        index = np.where(index < 0, -1 - index.astype(np.int64), index)
        rows = np.full((len(count), max(int(count.max(initial=0)), 1)), -1, dtype=np.int64)
        for i in np.flatnonzero(count):
            rows[i, :count[i]] = index[start[i]:start[i] + count[i]]
        return rows, count

    SNAPSHOT_FIELDS = ("wall_candidate", "wall_candidate_count", "wall_gap", "position_at_build", "body_skin", "moved")
    SNAPSHOT_SCALARS = ("neighbor_capacity", "entry_capacity", "wall_candidate_capacity", "_skin_scale", "steps_since_build", "dt",
                        "n_builds", "wall_sweep", "_built_version", "needs_build", "builds_since_sort")

    @staticmethod
    def record_names() -> tuple[str, ...]:
        """The names :meth:`clone` gives the per-contact records' fields (``pair_<field>``, ``wall_slot_<field>``),
        the same for every history type."""
        pair_list, wall_slots = N.contact_records(wp.vec3)
        return (*(f"pair_{k}" for k in N.record_fields(pair_list)),
                *(f"wall_slot_{k}" for k in N.record_fields(wall_slots)))

    def clone(self) -> dict:
        """A copy of the lists, histories and upkeep bookkeeping (for snapshots)."""
        out = {name: wp.clone(getattr(self, name)) for name in self.SNAPSHOT_FIELDS}
        out.update({f"pair_{k}": wp.clone(getattr(self.pair_list, k)) for k in N.record_fields(self.PairList)})
        out.update({f"wall_slot_{k}": wp.clone(getattr(self.wall_slots, k)) for k in N.record_fields(self.WallSlots)})
        out["_scalars"] = {k: getattr(self, k) for k in self.SNAPSHOT_SCALARS}
        return out

    def restore(self, saved: dict) -> None:
        """Put back a :meth:`clone`: the lists are used as they were, so the run replays exactly."""
        for k, v in saved["_scalars"].items():
            setattr(self, k, v)
        current = {k: wp.clone(saved[f"pair_{k}"]) for k in N.record_fields(self.PairList)}
        self._lists = [self._pair_list(len(current["index"]), current), self._pair_list(len(current["index"]))]
        self._current = 0
        self.layout_version += 1
        self.wall_slots = N.new_record(self.WallSlots, 0, 0, self.device, {
            k: wp.clone(saved[f"wall_slot_{k}"]) for k in N.record_fields(self.WallSlots)})
        common = len(saved["body_skin"]) == 0  # written before the bodies had skins of their own
        for name in self.SNAPSHOT_FIELDS:
            if not (common and name in ("body_skin", "moved")):
                setattr(self, name, wp.clone(saved[name]))
        if common:
            self._adopt_common_skin(saved["moved"].numpy())
        self._moved_view = None

    def _adopt_common_skin(self, moved_v3: np.ndarray) -> None:
        """Upkeep written by fjfsim 0.3.1 (checkpoint formats 1-3: one common skin, ``moved`` as
        [max |d|^2, low x3, high x3, speed, wall sweep]) in today's terms: every body's share is half the skin, and
        its slacks are bounded by the largest displacement and speed (the next build is never later than it was)."""
        if moved_v3.shape != (9,):
            raise ValueError(f"a checkpoint's upkeep has {moved_v3.shape} displacement statistics, not format 3's 9")
        self.body_skin = wp.full(self.model.body_array_length, 0.5 * self.skin, dtype=float, device=self.device)
        moved = np.array(self._moved_at_build)
        moved[MOVED_LOW:MOVED_LOW + 3], moved[MOVED_HIGH:MOVED_HIGH + 3] = moved_v3[1:4], moved_v3[4:7]
        moved[MOVED_SPEED], moved[MOVED_WALL_SWEEP] = moved_v3[7], moved_v3[8]
        used = math.sqrt(max(float(moved_v3[0]), 0.0)) + self._margin_factor * self.dt * float(moved_v3[7])
        moved[MOVED_PAIR_SLACK] = used - 0.5 * self.skin
        moved[MOVED_WALL_SLACK] = used - float(WALL_REACH_PER_SHARE) * 0.5 * self.skin
        self.moved = wp.array(moved, dtype=float, device=self.device)

    # -- skin ----------------------------------------------------------------
    @property
    def skin(self) -> float:
        """Current Verlet skin [m]."""
        return self._base_skin * self._skin_scale

    @property
    def _base_skin(self) -> float:
        return self._skin if self._skin is not None else SKIN_FRACTION * self.model.max_radius

    def _adapt_skin(self) -> None:
        if not self.adaptive_skin or self.n_builds == 0 or self.model.max_radius <= 0:
            return
        base = self._base_skin
        lo, hi = (f * self.model.max_radius / base for f in SKIN_LIMITS)
        if self.steps_since_build < 10:
            self._skin_scale = min(self._skin_scale * 1.5, hi)
        elif self.steps_since_build > 80:
            self._skin_scale = max(self._skin_scale / 1.25, lo)

    # -- upkeep ----------------------------------------------------------------
    def mark_dirty(self) -> None:
        """Rebuild before the next step (after moving bodies by hand)."""
        self.needs_build = True

    def _moved_now(self) -> np.ndarray:
        if self.device.is_cpu:
            if self._moved_view is None:
                self._moved_view = self.moved.numpy()
            return self._moved_view
        return self.moved.numpy()

    def may_miss_contact(self, dt: float, wall_sweep: float) -> bool:
        """Whether the next step may need a contact the lists lack, from the displacements since the build.

        A pair of bodies b, c left out was farther than r_i + r_j + s_b + s_c apart (``body_skin``; s_b + s_c >= the
        skin). It is safe while either bound holds: every sphere's displacement |d_i| plus the step ahead's reach
        1.1 dt (|v| + |omega| reach) of its body is within its body's s_b (:data:`MOVED_PAIR_SLACK` <= 0), or the pair
        has closed in by at most |d_i - d_j| <= sqrt(sum over the axes of (max - min of the displacement
        component)^2) (spheres falling together do not close in), plus 1.1 dt v_max, within the skin. A sphere and
        a wall: |d_i| plus that reach plus the wall's sweep, against the wider reach of its wall candidates,
        :data:`~fjfsim.kernels_integration.WALL_REACH_PER_SHARE` x s_b (:data:`MOVED_WALL_SLACK`). Rebuild when either may exceed its skin."""
        moved = self._moved_now().tolist()  # (a few numbers: plain floats are the cheapest to test on the host)
        if self._has_walls and moved[MOVED_WALL_SLACK] + wall_sweep > 0.0:
            return True
        if moved[MOVED_PAIR_SLACK] <= 0.0:
            return False
        spread_sq = sum(max(moved[MOVED_HIGH + a] - moved[MOVED_LOW + a], 0.0) ** 2 for a in range(3))
        return math.sqrt(spread_sq) + self._margin_factor * dt * moved[MOVED_SPEED] > self.skin

    def collide(self, model: Model, state: State, control: Control, dt: float) -> bool:
        """Rebuild the lists if they may miss a contact in the next step; returns whether it rebuilt."""
        sweep = control.wall_sweep(dt)
        self.wall_sweep += sweep
        self.dt = float(dt)
        rebuild = (self.needs_build or model.version != self._built_version
                   or self.may_miss_contact(dt, self.wall_sweep))
        if rebuild:
            self.rebuild(model, state)
            self.wall_sweep = sweep
        self.steps_since_build += 1
        return rebuild

    def rebuild(self, model: Model, state: State) -> None:
        """Sort the slots (if ``sort``), then rebuild the pair list and the wall candidates at ``state``."""
        changed = self.needs_build or model.version != self._built_version
        if not changed:
            self._adapt_skin()
        self.steps_since_build = 0
        if self.sort and model.n_slots > 1 and (self.n_builds == 0 or self.builds_since_sort + 1 >= SORT_EVERY):
            self._sort(model, state)
            self.builds_since_sort = 0
        else:
            self.previous_of = self._identity
            self.builds_since_sort += 1
        n = model.n_sphere_slots
        skin = self.skin
        if n > 0:
            wp.launch(N.body_skins, dim=model.n_slots, device=self.device, inputs=[
                self.dt, 0.5 * skin, FAST_SKIN_LIMIT * model.max_radius, STEPS_AHEAD, model.kernel_arrays(),
                state.kernel_arrays(), self.body_skin])
            self._build_pairs(model, state)
            if model.walls:
                self._build_wall_candidates(model, state, n)
        self.moved.assign(self._moved_at_build)
        self.wall_sweep = 0.0
        self.needs_build = False
        self._built_version = model.version
        self.n_builds += 1

    def _grid_for(self, n: int):
        dim = int(np.clip(round((4.0 * max(n, 1)) ** (1.0 / 3.0)), 8, 128))
        if self._grid is None or self._grid_dim != dim:
            self._grid = wp.HashGrid(dim, dim, dim, device=self.device)
            self._grid_dim = dim
        return self._grid

    def _build_pairs(self, model: Model, state: State) -> None:
        """The half list at ``state``: each sphere's neighbours found body by body (:func:`N.find_pairs`, its rows
        grown until the fullest fits), their running sum as the rows' starts, then packed into the other list with
        each pair's history carried over (:func:`N.pair_list_kernel`), which becomes the list in use."""
        m, d = model, self.device
        previous = self._lists[self._current]
        built = self._lists[1 - self._current]
        nb, ns = m.n_slots, m.n_sphere_slots
        grid = self._grid_for(nb)
        grid.build(state.body_position[:nb], 2.0 * m.max_reach + self.skin)  # the body centres (N.find_pairs)
        while True:
            if self._rows is None or self._rows.shape[1] != self.neighbor_capacity:
                self._rows = wp.zeros((m.sphere_array_length, self.neighbor_capacity), dtype=int, device=d)
            self._required.zero_()
            wp.launch(N.find_pairs, dim=nb, device=d, inputs=[
                grid.id, m.max_reach, m.kernel_arrays(), state.kernel_arrays(), self.body_skin, self._rows, built.count,
                self.position_at_build, self._required])
            need = int(self._required.numpy()[0])
            if need == 0:
                break
            self.neighbor_capacity = int(need * LIST_GROWTH) + 2
        wp.utils.array_scan(built.count[:ns], built.start[:ns], inclusive=False)
        ends = (built.start[ns - 1:ns].numpy() + built.count[ns - 1:ns].numpy())
        entries = int(ends[0])
        if entries > len(built.index):
            self.entry_capacity = int(entries * LIST_GROWTH) + 2
            built = self._lists[1 - self._current] = self._pair_list(self.entry_capacity, {
                "index": wp.zeros(self.entry_capacity, dtype=int, device=d),
                "history": wp.zeros(self.entry_capacity, dtype=self.history_type, device=d),
                "start": built.start, "count": built.count})
            self.layout_version += 1
        wp.launch(N.pair_list_kernel(m.contact_law), dim=nb, device=d, inputs=[
            m.kernel_arrays(), self._rows, self.previous_of, previous, built])
        self._current = 1 - self._current

    def _build_wall_candidates(self, model: Model, state: State, n: int) -> None:
        m = model
        while True:
            self._required.zero_()
            wp.launch(N.build_wall_candidates, dim=n, device=self.device, inputs=[
                self.body_skin, len(m.walls), m.body_active, m.sphere_body, m.sphere_radius, m.wall_mesh, m.wall_first_triangle,
                m.triangle_v0, m.triangle_v1, m.triangle_v2,
                state.sphere_position, state.wall_position, state.wall_orientation,
                self.wall_candidate, self.wall_candidate_count, self.wall_gap, self.wall_candidate_capacity,
                self._required])
            need = int(self._required.numpy()[0])
            if need == 0:
                break
            self.wall_candidate_capacity = int(need * LIST_GROWTH) + 2
            self.wall_candidate = wp.zeros((m.sphere_array_length, self.wall_candidate_capacity), dtype=int, device=self.device)
            self.layout_version += 1

    # -- spatial sort ----------------------------------------------------------
    def _sort(self, model: Model, state: State) -> None:
        """Re-sort the body slots along a Z-order curve (removed bodies last); carries model, state and the wall
        slots along and records where each sphere came from (``previous_of``) for the history carry-over."""
        m, d, nb = model, self.device, model.n_slots
        sc = self._sort_scratch
        if sc is None or sc["keys"].shape[0] < 2 * m.body_array_length:
            sc = self._sort_scratch = self._allocate_sort_scratch(m, state)
        cell = 2.0 * max(m.max_radius, 1e-6)  # a 1024^3 grid of cells, centred on the origin
        wp.launch(N.body_sort_keys, dim=nb, device=d, inputs=[cell, wp.vec3(-512.0 * cell), m.body_active,
                                                               state.body_position, sc["keys"], sc["values"]])
        wp.utils.radix_sort_pairs(sc["keys"], sc["values"], nb)
        order = sc["values"]
        wp.launch(N.sorted_sphere_counts, dim=nb, device=d, inputs=[order, m.body_sphere_count, sc["counts"]])
        wp.utils.array_scan(sc["counts"][:nb], sc["starts"][:nb], inclusive=False)
        wp.launch(N.permute_kernel(self.history_type), dim=nb, device=d, inputs=[
            order, sc["starts"], m.body_sphere_start, m.body_sphere_count, self.wall_slots, self.max_wall_contacts,
            sc["body_sphere_start"], sc["body_sphere_count"], sc["sphere_body"], sc["wall_slots"], self._sort_map])
        self.previous_of = self._sort_map
        for fields, source_slot, n in ((N.BODY_SLOT_FIELDS, order, nb),
                                       (N.SPHERE_SLOT_FIELDS, self._sort_map, m.n_sphere_slots)):
            for k in fields:
                wp.launch(N.gather_slots, dim=n, device=d,
                          inputs=[getattr(state if k in State.FIELDS else m, k), source_slot, sc[k]])
        for k in _SORTED_FIELDS:
            wp.copy(getattr(state if k in State.FIELDS else m, k), sc[k])
        for k in N.record_fields(self.WallSlots):
            wp.copy(getattr(self.wall_slots, k), getattr(sc["wall_slots"], k))
        ids = m.body_id.numpy()[:nb]
        slot_of_id = np.empty(m.n_bodies, dtype=np.int64)
        slot_of_id[ids] = np.arange(nb)
        active = m.active_mask()
        n_live = int(active.sum())
        n_live_spheres = int(sum(m.shapes[i].n_spheres for i in np.flatnonzero(active)))
        m.slots_resorted(slot_of_id, n_live, n_live_spheres)

    def _allocate_sort_scratch(self, m: Model, state: State) -> dict:
        d, nb, ns, mw = self.device, m.body_array_length, m.sphere_array_length, self.max_wall_contacts
        sc = {"keys": wp.zeros(2 * nb, dtype=int, device=d), "values": wp.zeros(2 * nb, dtype=int, device=d),
              "counts": wp.zeros(nb, dtype=int, device=d), "starts": wp.zeros(nb, dtype=int, device=d)}
        sc["wall_slots"] = N.new_record(self.WallSlots, ns, mw, d)
        for k in _SORTED_FIELDS:
            a = getattr(state if k in State.FIELDS else m, k)
            sc[k] = wp.zeros(a.shape, dtype=a.dtype, device=d)
        return sc


_SORTED_FIELDS = (*N.BODY_SLOT_FIELDS, *N.SPHERE_SLOT_FIELDS, "body_sphere_start", "body_sphere_count", "sphere_body")
"""Every slot field the spatial sort rewrites (scratch copies, copied back)."""


def collide(model: Model, state: State, contacts: Contacts, control: Control, dt: float) -> bool:
    """Keep ``contacts`` valid for stepping ``state`` (Newton's ``collide``); see :meth:`Contacts.collide`."""
    return contacts.collide(model, state, control, dt)
