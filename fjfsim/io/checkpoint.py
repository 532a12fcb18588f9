"""Checkpoints: the whole state of a running simulation, written to a file and put back into a new one.

A checkpoint holds what the next step depends on, so a run continued from it is bitwise the run that went
straight through (on the same device and fjfsim version):

* the body and sphere slots of the :class:`~fjfsim.model.Model` (masses, inertias, materials, sphere
  offsets and radii, which bodies are active, ids) and its bookkeeping (slot of each id, counts);
* the :class:`~fjfsim.model.State` (body poses, velocities, angular momenta, sphere centres, wall poses);
* the walls' prescribed motion (:class:`~fjfsim.model.Control`) and their meshes (for export);
* the :class:`~fjfsim.contacts.Contacts`: the pair lists with every pair's tangential and rolling history,
  the wall-contact slots with theirs, the upkeep bookkeeping (skin, displacement since the last build);
* the clock (time [s], steps), the fjfsim version, the scene, its parameters and its phase (what the
  scene needs to go on where it stopped), the material and the seed.

Format: a compressed ``.npz`` archive (:func:`numpy.savez_compressed`, read with ``allow_pickle=False`` by
:func:`fjfsim.io.state_file.read_archive`), ``format = "fjfsim-checkpoint"``, ``format_version = 4``
(version 1, fjfsim 0.3.1 and before, held the pair list in rows as wide as the fullest; it is read and packed into
the compressed list of version 2; versions 1 and 2 held no tangential force of the last step in a contact's
history, which version 3's dashpot reads: it is read as zero, so the first step after such a restart gives a
sticking contact's dashpot one kick of its spring force, not bit for bit the run that wrote it; versions 1-3 held
one common skin, no body's own share of it, and their displacement statistics in 0.3.1's layout: every body gets
half the skin, and the statistics are converted to a bound that rebuilds the lists no later than 0.3.1 did); arrays named ``model.<field>``, ``state.<field>``, ``contacts.<field>``, ``control.<field>``, ``walls.<field>``
(SI, float32 as the engine holds them, so nothing is rounded), and a JSON ``metadata`` entry with the rest.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from .jsonable import json_ready
from .state_file import read_archive

FORMAT_NAME = "fjfsim-checkpoint"
FORMAT_VERSION = 4

_CONTROL_FIELDS = ("wall_velocity_host", "wall_angular_velocity_host")
_MODEL_HOST = ("slot_of_id", "_active_by_id")
_WALL_FIELDS = ("vertices", "faces", "vertex_start", "face_start")


def _names(version: int = FORMAT_VERSION):
    from ..contacts import Contacts
    from ..model import Model, State

    records = [k for k in Contacts.record_names() if version >= 2 or k != "pair_start"]
    upkeep = [k for k in Contacts.SNAPSHOT_FIELDS if version >= 4 or k != "body_skin"]
    return (*(f"model.{k}" for k in (*Model.SLOT_FIELDS, *_MODEL_HOST)), *(f"state.{k}" for k in State.FIELDS),
            *(f"contacts.{k}" for k in (*upkeep, *records)),
            *(f"control.{k}" for k in _CONTROL_FIELDS), *(f"walls.{k}" for k in _WALL_FIELDS))


def _packed_pair_list(arrays: dict) -> dict:
    """A version-1 checkpoint's pair list (rows (spheres, width) and their counts) as version 2's compressed one:
    the rows' entries one after the other, ``pair_start`` their running sum."""
    index, history, count = (arrays[f"contacts.pair_{k}"] for k in ("index", "history", "count"))
    keep = np.arange(index.shape[1])[None, :] < count[:, None]  # row-major: each sphere's entries in row order
    out = dict(arrays)
    out["contacts.pair_index"] = index[keep]
    out["contacts.pair_history"] = history[keep]
    out["contacts.pair_start"] = (np.cumsum(count) - count).astype(count.dtype)
    return out


def _with_tangential_force(arrays: dict) -> dict:
    """A version-1 or -2 checkpoint's contact histories with the last step's tangential force (three zeros at
    :data:`fjfsim.contact.HISTORY_TANGENTIAL_FORCE`, before any sub-model's state) that version 3 holds."""
    from ..contact import HISTORY_TANGENTIAL_FORCE

    out = dict(arrays)
    for key in ("contacts.pair_history", "contacts.wall_slot_history"):
        h = arrays[key]
        out[key] = np.insert(h, [int(HISTORY_TANGENTIAL_FORCE)] * 3, 0.0, axis=-1).astype(h.dtype)
    return out


def _file_version(path: Path):
    try:
        with np.load(path, allow_pickle=False) as archive:
            return int(archive["format_version"]) if "format_version" in archive.files else None
    except Exception:  # not an archive: read_archive says what it is
        return None


@dataclass(frozen=True)
class Checkpoint:
    """A checkpoint read back: ``arrays`` by archive name and ``metadata`` (see the module docstring)."""

    path: Path
    arrays: dict
    metadata: dict

    @property
    def scene(self) -> str:
        return self.metadata["scene"]

    @property
    def phase(self) -> str:
        return self.metadata["phase"]

    @property
    def phase_state(self) -> dict:
        return self.metadata["phase_state"]

    @property
    def time(self) -> float:
        """Simulated time at the checkpoint [s]."""
        return float(self.metadata["simulation"]["time"])

    def walls(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(name, vertices in the world frame [m] (n, 3), triangles (k, 3)) of every wall at the checkpoint."""
        from ..rotations import rotate

        a, names = self.arrays, self.metadata["walls"]
        out = []
        for k, name in enumerate(names):
            v0, v1 = a["walls.vertex_start"][k], a["walls.vertex_start"][k + 1]
            f0, f1 = a["walls.face_start"][k], a["walls.face_start"][k + 1]
            q = a["state.wall_orientation"][k].astype(float)
            x = rotate(np.tile(q, (v1 - v0, 1)), a["walls.vertices"][v0:v1]) + a["state.wall_position"][k].astype(float)
            out.append((name, x, a["walls.faces"][f0:f1]))
        return out


def write_checkpoint(sim, path, *, scene: str, phase: str, phase_state: dict, scene_params: dict, material: dict,
                     seed: int) -> Path:
    """Write ``sim``'s whole state to ``path`` (``.npz``), atomically (a partial file, then a rename)."""
    path = Path(path)
    m, c = sim.model, sim.contacts
    arrays = {f"model.{k}": getattr(m, k).numpy() for k in type(m).SLOT_FIELDS}
    arrays.update({f"model.{k}": np.asarray(getattr(m, k)) for k in _MODEL_HOST})
    arrays.update({f"state.{k}": getattr(sim.state_0, k).numpy() for k in type(sim.state_0).FIELDS})
    arrays.update({f"contacts.{k}": getattr(c, k).numpy() for k in c.SNAPSHOT_FIELDS})
    arrays.update({f"contacts.{k}": v.numpy() for k, v in _contact_records(c).items()})
    arrays.update({f"control.{k}": np.asarray(getattr(sim.control, k)) for k in _CONTROL_FIELDS})
    vertices = [np.asarray(w.vertices, float) for w in m.walls]
    faces = [np.asarray(w.faces, np.int64) for w in m.walls]
    arrays["walls.vertices"] = np.concatenate(vertices) if vertices else np.zeros((0, 3))
    arrays["walls.faces"] = np.concatenate(faces) if faces else np.zeros((0, 3), np.int64)
    arrays["walls.vertex_start"] = np.concatenate([[0], np.cumsum([len(v) for v in vertices], dtype=np.int64)])
    arrays["walls.face_start"] = np.concatenate([[0], np.cumsum([len(f) for f in faces], dtype=np.int64)])
    metadata = {
        "fjfsim_version": __version__, "scene": scene, "phase": phase, "phase_state": phase_state,
        "scene_params": scene_params, "material": material, "seed": seed,
        "walls": [w.name for w in m.walls],
        "model": {"body_capacity": m.body_capacity, "sphere_capacity": m.sphere_capacity, "n_bodies": m.n_bodies,
                  "n_slots": m.n_slots, "n_sphere_slots": m.n_sphere_slots, "n_live": m.n_live,
                  "n_live_spheres": m.n_live_spheres, "version": m.version, "max_radius": m.max_radius,
                  "min_radius": m.min_radius if np.isfinite(m.min_radius) else None, "multisphere": m.multisphere,
                  "body_material_names": list(m.body_material_names)},
        "contacts": {k: getattr(c, k) for k in c.SNAPSHOT_SCALARS},
        "simulation": {"time": sim.time, "steps": sim.steps, "sphere_steps": sim.sphere_steps, "removed": sim.removed,
                       "time_step_s": sim.dt},
    }
    partial = path.with_name(path.stem + ".partial.npz")
    try:
        with partial.open("wb") as stream:
            np.savez_compressed(stream, format=np.array(FORMAT_NAME),
                                format_version=np.array(FORMAT_VERSION, dtype=np.int64),
                                metadata=np.array(json.dumps(metadata)), **arrays)
        os.replace(partial, path)
    except OSError:  # a full disk: no torn file left behind
        partial.unlink(missing_ok=True)
        raise
    return path


def read_checkpoint(path) -> Checkpoint:
    """Read a checkpoint; ValueError saying what is wrong with a file that is not a whole one."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path} does not exist or is not a file")
    version = _file_version(path) if _file_version(path) in (1, 2, 3) else FORMAT_VERSION
    arrays, metadata = read_archive(path, FORMAT_NAME, version, _names(version), kind="checkpoint",
                                    what="a checkpoint of a run")
    if version == 1:
        arrays = _packed_pair_list(arrays)
    if version < 3:
        arrays = _with_tangential_force(arrays)
    if version < 4:  # one common skin: Contacts.restore gives every body half of it
        arrays = {**arrays, "contacts.body_skin": np.zeros(0, dtype=np.float32)}
    start, count, entries = (arrays[f"contacts.pair_{k}"] for k in ("start", "count", "index"))
    if (start.shape != count.shape or (count < 0).any() or (start < 0).any()
            or (count.size and (start + count).max() > len(entries))):
        raise ValueError(f"{path}: a damaged checkpoint (its pair list's rows run outside its {len(entries)} entries)")
    for key in ("fjfsim_version", "scene", "phase", "phase_state", "scene_params", "material", "seed", "walls",
                "model", "contacts", "simulation"):
        if key not in metadata:
            raise ValueError(f"{path}: a damaged checkpoint (its metadata has no {key!r})")
    return Checkpoint(path, arrays, metadata)


def restore_checkpoint(sim, checkpoint: Checkpoint) -> None:
    """Put ``checkpoint`` into ``sim``, a simulation of the same scene built afresh (same walls, same
    capacities); ValueError naming what differs. The contact lists are put back as they were, so the next
    step is the one the checkpointed run took."""
    import warp as wp

    from ..shapes import ClumpShape

    a, meta, m, c = checkpoint.arrays, checkpoint.metadata, sim.model, sim.contacts
    mm = meta["model"]
    if [w.name for w in m.walls] != meta["walls"]:
        raise ValueError(f"{checkpoint.path}: its walls {meta['walls']} are not this run's {[w.name for w in m.walls]}")
    if (m.body_capacity, m.sphere_capacity) != (mm["body_capacity"], mm["sphere_capacity"]):
        raise ValueError(f"{checkpoint.path}: it holds {mm['body_capacity']} bodies / {mm['sphere_capacity']} spheres, "
                         f"this run's model {m.body_capacity} / {m.sphere_capacity}")
    for k in type(m).SLOT_FIELDS:
        getattr(m, k).assign(a[f"model.{k}"])
    for k in ("n_bodies", "n_slots", "n_sphere_slots", "n_live", "n_live_spheres", "version", "max_radius",
              "multisphere"):
        setattr(m, k, mm[k])
    m.min_radius = np.inf if mm["min_radius"] is None else mm["min_radius"]
    m.max_reach = float(a["model.body_reach"][: m.n_slots].max()) if m.n_slots else 0.0
    m.max_body_spheres = int(a["model.body_sphere_count"][: m.n_slots].max()) if m.n_slots else 0
    m.slot_of_id = a["model.slot_of_id"].astype(np.int64)
    m._active_by_id = a["model._active_by_id"].astype(bool)
    m.body_material_names[:] = mm["body_material_names"]
    m.shapes[:] = _shapes_of(m, ClumpShape)
    for state in (sim.state_0, sim.state_1):
        state.restore({k: a[f"state.{k}"] for k in type(state).FIELDS})
    sim.state_1.body_damping_rate.zero_()  # the next step's force launch accumulates into it
    for k in _CONTROL_FIELDS:
        getattr(sim.control, k)[:] = a[f"control.{k}"]
    sim.control.wall_velocity.assign(sim.control.wall_velocity_host.astype(np.float32))
    sim.control.wall_angular_velocity.assign(sim.control.wall_angular_velocity_host.astype(np.float32))
    sim.control.version += 1
    saved = {k: wp.array(a[f"contacts.{k}"], dtype=getattr(c, k).dtype, device=m.device) for k in c.SNAPSHOT_FIELDS}
    saved.update({k: wp.array(a[f"contacts.{k}"], dtype=v.dtype, device=m.device)
                  for k, v in _contact_records(c).items()})
    saved["_scalars"] = dict(meta["contacts"])
    saved["_scalars"].setdefault("dt", sim.dt)  # (formats 1-3: the step the run goes on with)
    c.restore(saved)
    s = meta["simulation"]
    sim.time, sim.steps, sim.removed = float(s["time"]), int(s["steps"]), int(s["removed"])
    sim.sphere_steps = 0  # throughput accounting: this run's own
    sim.solver.read_diagnostics(reset=True)
    sim.keep_as_valid()


def _contact_records(contacts) -> dict:
    """The contacts' per-contact records (the pair list and the wall slots, every field), named as
    :meth:`fjfsim.contacts.Contacts.clone` names them: what a checkpoint holds besides ``SNAPSHOT_FIELDS``."""
    saved = contacts.clone()
    return {k: v for k, v in saved.items() if k != "_scalars" and k not in contacts.SNAPSHOT_FIELDS}


def _shapes_of(model, shape_type) -> list:
    """A ClumpShape for every body id, from its slots (mass and inertia over its density)."""
    mass, inertia = model.body_mass.numpy(), model.body_inertia.numpy()
    start, count = model.body_sphere_start.numpy(), model.body_sphere_count.numpy()
    offsets, radii = model.sphere_offset.numpy(), model.sphere_radius.numpy()
    density = {mat.name: mat.density for mat in model.materials.materials}
    shapes = []
    for body, slot in enumerate(model.slot_of_id):
        rho = density[model.body_material_names[body]]
        s = slice(start[slot], start[slot] + count[slot])
        shapes.append(shape_type(f"checkpoint body {body}", offsets[s].astype(float), radii[s].astype(float),
                                 float(mass[slot]) / rho, inertia[slot].astype(float) / rho))
    return shapes


class CheckpointWriter:
    """Writes checkpoints of a scene's run into ``folder``: every ``interval_s`` simulated seconds at the
    scene's updates where it can go on from (:meth:`update`), and at its phase ends (:meth:`write`)."""

    def __init__(self, folder, interval_s: float, *, scene: str, scene_params: dict, material: dict, seed: int,
                 start_time_s: float = 0.0):
        self.folder = Path(folder)
        self.interval_s = float(interval_s)
        self.next_time = float(start_time_s) + self.interval_s
        self._meta = {"scene": scene, "scene_params": scene_params, "material": material, "seed": seed}
        self.written: list[Path] = []
        self.error: str | None = None  # why a checkpoint could not be written (a full disk): no more are tried

    def update(self, sim, phase: str, phase_state: dict) -> None:
        """Write ``checkpoint_<steps>.npz`` if ``interval_s`` has passed since the last one."""
        if sim.time >= self.next_time - 1e-12:
            self.write(sim, phase, phase_state, f"checkpoint_{sim.steps:010d}.npz")
            self.next_time = sim.time + self.interval_s

    def write(self, sim, phase: str, phase_state: dict, name: str) -> Path | None:
        """Write checkpoint ``name``; None, with the reason in :attr:`error`, if it cannot be written (OSError:
        a full disk; the partial file is gone): the run goes on to its measurement, which the disk needs more."""
        if self.error is not None:
            return None
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            path = write_checkpoint(sim, self.folder / name, phase=phase, phase_state=phase_state, **self._meta)
        except OSError as exc:
            self.error = f"cannot write checkpoint {self.folder / name}: {exc}"
            return None
        self.written.append(path)
        return path


def check_restart(checkpoint: Checkpoint, *, scene: str, scene_type, scene_params: dict, material: dict,
                  particle_material: str = "fjf") -> dict:
    """ValueError unless a run of ``scene`` (class ``scene_type``, its full ``scene_params``, ``material``)
    can go on from ``checkpoint``: the same fjfsim version and scene, a phase the scene goes on from, the same
    :attr:`~fjfsim.scenes.Scene.restart_fixed_params` and particle density. Returns what results.json records:
    the file, its phase and time, and every material value that differs (``[checkpoint's, this run's]``)."""
    meta = checkpoint.metadata
    here = f"this run is fjfsim {__version__}, scene {scene!r}"
    if meta["fjfsim_version"] != __version__ or meta["scene"] != scene:
        raise ValueError(f"init.checkpoint = {checkpoint.path} was written by fjfsim {meta['fjfsim_version']}, scene "
                         f"{meta['scene']!r}; {here}: continue it with that version and scene")
    if not scene_type.resume_phases:
        raise ValueError(f"init.checkpoint: scene {scene!r} cannot go on from a checkpoint (it names no phase to "
                         f"resume; docs/output.md)")
    if checkpoint.phase not in scene_type.resume_phases:
        allowed = ", ".join(repr(p) for p in scene_type.resume_phases)
        raise ValueError(f"init.checkpoint = {checkpoint.path} was taken in the phase {checkpoint.phase!r}; scene "
                         f"{scene!r} goes on from the phases {allowed}")
    scene_params = json.loads(json.dumps(json_ready(scene_params)))  # as the checkpoint holds them
    for key in scene_type.restart_fixed_params:
        old, new = meta["scene_params"].get(key), scene_params.get(key)
        if old != new:
            raise ValueError(f"scene.{key} = {new!r} differs from the checkpoint's {old!r} ({checkpoint.path}); a run "
                             f"going on from it keeps its geometry and fill")
    old_material, new_material = _flat(meta["material"]), _flat(json.loads(json.dumps(json_ready(material))))
    key = f"{particle_material}.density"
    if old_material.get(key) != new_material.get(key):
        raise ValueError(f"material.{key} = {new_material.get(key)!r} differs from the checkpoint's "
                         f"{old_material.get(key)!r}: its bodies' masses were made with that density")
    changed = {k: [old_material.get(k), new_material.get(k)] for k in sorted(set(old_material) | set(new_material))
               if old_material.get(k) != new_material.get(k)}
    return {"checkpoint": str(checkpoint.path), "phase": checkpoint.phase, "sim_time_s": checkpoint.time,
            "material_changed": changed}


def _flat(mapping, prefix: str = "") -> dict:
    """A nested mapping as {"a.b": value}."""
    out = {}
    for k, v in dict(mapping).items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out
