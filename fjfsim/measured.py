"""Measured data, for the diagnosis and calibration targets: one row per measured condition, validated
before any simulation.

File format (YAML, read with ``yaml.safe_load``; see ``fjfsim/data/measured/*.yaml``)::

    dataset: my_lab_2026            # optional name
    synthetic: false                # true labels simulated "measurements" (the report says so)
    provenance: "who, where, how"   # applies to every row without its own
    measurements:
      - name: incline_25            # optional, unique (default <scene>_<row>)
        scene: incline              # a registered scene (fjfsim.scenes.available_scenes())
        conditions:                 # overrides of the scene's config (scene/<name>.yaml); the key may
          incline_deg: 25           #   also be written as a row key "scene.incline_deg: 25"
        observable: acceleration_m_s2   # a results key the scene measures (scene_observables)
        mean: 1.52                  # measured mean [observable units]
        sd: 0.08                    # standard deviation of one repeat [observable units], > 0
        n: 5                        # number of repeats (whole number >= 1)
        provenance: "..."           # optional here if given at file level

A CSV file (``#`` lines are comments) has the columns ``scene, observable, mean, sd, n,
provenance`` (required), ``name`` and any ``scene.<param>`` columns (an empty cell keeps the
scene's default). Any problem -- a missing field, an unknown scene, observable or condition, a
non-positive SD, NaN, n < 1 -- raises :class:`DataError` naming the file and the row.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import yaml

REQUIRED_FIELDS = ("scene", "observable", "mean", "sd", "n")
OPTIONAL_FIELDS = ("name", "conditions", "provenance", "notes")
CONDITION_PREFIX = "scene."

class DataError(ValueError):
    """Invalid measured data (the message names the file and the row)."""


@dataclass(frozen=True)
class MeasuredCondition:
    """One measured observable at one condition: mean, SD of one repeat and number of repeats."""

    name: str
    scene: str
    observable: str
    mean: float
    sd: float
    n: int
    conditions: dict = field(default_factory=dict)
    provenance: str = ""
    notes: str = ""

    @property
    def standard_error(self) -> float:
        """SD of the measured mean, sd / sqrt(n) [observable units]."""
        return self.sd / math.sqrt(self.n)

    def label(self) -> str:
        cond = ", ".join(f"{k}={_short(v)}" for k, v in self.conditions.items())
        return f"{self.scene} {self.observable}" + (f" ({cond})" if cond else "")


@dataclass(frozen=True)
class Dataset:
    """Measured conditions with the file's metadata."""

    rows: tuple[MeasuredCondition, ...]
    name: str = ""
    synthetic: bool = False
    provenance: str = ""
    source: str = ""
    description: str = ""

    def __len__(self) -> int:
        return len(self.rows)


def scene_observables(scene: str) -> dict[str, str]:
    """Observable name -> units of a registered scene (its class attribute ``Scene.observables``)."""
    from fjfsim.scenes import load_scene

    return dict(getattr(load_scene(scene), "observables", None) or {})


def scene_config(scene: str) -> dict:
    """:func:`fjfsim.scenes.scene_config`, with a :class:`DataError` for a scene without a config."""
    from fjfsim.scenes import scene_config as shipped

    try:
        return shipped(scene)
    except KeyError as exc:
        raise DataError(str(exc.args[0])) from None


def shipped_path(name: str) -> Path | None:
    """The shipped measured-data file ``fjfsim/data/measured/<name>.yaml``, if there is one."""
    from importlib.resources import files

    path = files("fjfsim.data") / "measured" / f"{name}.yaml"
    return Path(str(path)) if path.is_file() else None


def load_dataset(path: str | Path) -> Dataset:
    """Read and validate a measured-data file (.yaml/.yml or .csv), or a shipped one by name
    (:func:`shipped_path`, used when no file of that name exists); see the module docstring."""
    path = Path(path)
    if not path.exists() and shipped_path(str(path)) is not None:
        path = shipped_path(str(path))
    try:
        text = path.read_text()
    except OSError as exc:
        raise DataError(f"measured-data file {path} cannot be read: {exc.strerror or exc}") from None
    if path.suffix.lower() == ".csv":
        return _from_csv(text, path)
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise DataError(f"measured-data file {path} is not valid YAML: {exc}") from None
    return dataset_from_mapping(doc, source=str(path))


def dataset_from_mapping(doc, source: str = "<data>") -> Dataset:
    """Validate a measured-data document already parsed (the YAML layout, or a bare list of rows)."""
    if isinstance(doc, list):
        doc = {"measurements": doc}
    if not isinstance(doc, Mapping):
        raise DataError(f"measured-data file {source}: expected a mapping with a 'measurements' list, "
                        f"got {type(doc).__name__}")
    allowed = {"dataset", "synthetic", "provenance", "description", "measurements"}
    unknown = sorted(set(doc) - allowed)
    if unknown:
        raise DataError(f"measured-data file {source}: unknown top-level key(s) {unknown}; allowed: {sorted(allowed)}")
    raw_rows = doc.get("measurements")
    if not isinstance(raw_rows, list) or not raw_rows:
        raise DataError(f"measured-data file {source}: 'measurements' must be a non-empty list of rows")
    file_provenance = str(doc.get("provenance") or "").strip()
    synthetic = doc.get("synthetic", False)
    if not isinstance(synthetic, bool):
        raise DataError(f"measured-data file {source}: 'synthetic' must be true or false, got {synthetic!r}")
    rows = [_row(raw, f"measured-data file {source}, measurement {k}", k, file_provenance)
            for k, raw in enumerate(raw_rows, start=1)]
    return _finish(rows, source, name=str(doc.get("dataset") or Path(source).stem), synthetic=synthetic,
                   provenance=file_provenance, description=str(doc.get("description") or "").strip())


def _from_csv(text: str, path: Path) -> Dataset:
    lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise DataError(f"measured-data file {path} is empty: it needs a header row "
                        f"({', '.join(REQUIRED_FIELDS)}, provenance, ...) and at least one measurement")
    reader = csv.DictReader(io.StringIO("\n".join(lines)))
    columns = [c.strip() for c in (reader.fieldnames or [])]
    missing = [c for c in (*REQUIRED_FIELDS, "provenance") if c not in columns]
    if missing:
        raise DataError(f"measured-data file {path}: missing column(s) {missing}; found {columns}")
    rows = []
    for number, raw in enumerate(reader, start=2):
        where = f"measured-data file {path}, row {number}"
        if None in raw:
            raise DataError(f"{where}: more cells than columns")
        cells = {k.strip(): (v or "").strip() for k, v in raw.items()}
        row: dict = {k: v for k, v in cells.items() if not k.startswith(CONDITION_PREFIX) and v != ""}
        for key in ("mean", "sd", "n"):
            if key in row:
                row[key] = _csv_number(row[key])
        row["conditions"] = {k[len(CONDITION_PREFIX):]: _csv_number(v) for k, v in cells.items()
                             if k.startswith(CONDITION_PREFIX) and v != ""}
        rows.append(_row(row, where, len(rows) + 1, ""))
    if not rows:
        raise DataError(f"measured-data file {path} has a header but no measurements")
    return _finish(rows, str(path), name=path.stem, synthetic=False, provenance="", description="")


def _csv_number(text: str):
    try:
        return float(text)
    except ValueError:
        return text


def _row(raw, where: str, index: int, file_provenance: str) -> MeasuredCondition:
    from fjfsim.scenes import available_scenes

    if not isinstance(raw, Mapping):
        raise DataError(f"{where}: expected a mapping of fields, got {type(raw).__name__} {raw!r}")
    raw = dict(raw)
    conditions = raw.pop("conditions", None)
    if conditions is None:
        conditions = {}
    if not isinstance(conditions, Mapping):
        raise DataError(f"{where}: 'conditions' must be a mapping of scene parameters, got {conditions!r}")
    conditions = {_condition_key(str(k)): v for k, v in conditions.items()}
    for key in [k for k in raw if str(k).startswith(CONDITION_PREFIX)]:
        conditions[_condition_key(str(key))] = raw.pop(key)
    unknown = sorted(set(raw) - set(REQUIRED_FIELDS) - set(OPTIONAL_FIELDS))
    if unknown:
        raise DataError(f"{where}: unknown field(s) {unknown}; fields: {list(REQUIRED_FIELDS + OPTIONAL_FIELDS)} "
                        f"and scene.<param>")
    missing = [k for k in REQUIRED_FIELDS if raw.get(k) is None or raw.get(k) == ""]
    if missing:
        raise DataError(f"{where}: missing field(s) {missing}")
    scene = str(raw["scene"])
    scenes = available_scenes()
    if scene not in scenes:
        raise DataError(f"{where}: unknown scene {scene!r}; registered scenes: {sorted(scenes)}")
    known = scene_observables(scene)
    observable = str(raw["observable"])
    if observable not in known:
        raise DataError(f"{where}: unknown observable {observable!r} of scene {scene!r}; it measures "
                        f"{sorted(known) if known else 'nothing declared (give its Scene class observables = {...})'}")
    defaults = scene_config(scene)
    bad = sorted(set(conditions) - set(defaults))
    if bad:
        raise DataError(f"{where}: scene {scene!r} has no parameter(s) {bad}; known: {sorted(defaults)}")
    for key, value in conditions.items():
        if value is None or isinstance(value, (list, dict)) or isinstance(value, float) and not math.isfinite(value):
            raise DataError(f"{where}: condition scene.{key} = {value!r} must be a finite number or a word")
    mean = _finite(raw["mean"], "mean", where)
    sd = _finite(raw["sd"], "sd", where)
    if sd <= 0:
        raise DataError(f"{where}: sd = {sd!r} must be positive (the SD of one repeat; a known instrument "
                        f"precision if n = 1)")
    n = _finite(raw["n"], "n", where)
    if not float(n).is_integer() or n < 1:
        raise DataError(f"{where}: n = {raw['n']!r} must be a whole number of repeats >= 1")
    provenance = str(raw.get("provenance") or file_provenance).strip()
    if not provenance:
        raise DataError(f"{where}: missing field(s) ['provenance'] (on the row or at file level)")
    name = str(raw.get("name") or f"{scene}_{index}")
    return MeasuredCondition(name, scene, observable, mean, sd, int(n), dict(conditions), provenance,
                             str(raw.get("notes") or "").strip())


def _condition_key(key: str) -> str:
    return key[len(CONDITION_PREFIX):] if key.startswith(CONDITION_PREFIX) else key


def _finite(value, name: str, where: str) -> float:
    if isinstance(value, bool):
        raise DataError(f"{where}: {name} = {value!r} is not a number")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise DataError(f"{where}: {name} = {value!r} is not a number") from None
    if not math.isfinite(number):
        raise DataError(f"{where}: {name} = {value!r} is not finite")
    return number


def _finish(rows, source, **meta) -> Dataset:
    names = [r.name for r in rows]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise DataError(f"measured-data file {source}: measurement names must be unique; repeated: {dupes}")
    seen: dict = {}
    for r in rows:
        key = (r.scene, r.observable, tuple(sorted((k, str(v)) for k, v in r.conditions.items())))
        if key in seen:
            raise DataError(f"measured-data file {source}: measurements {seen[key]!r} and {r.name!r} are the same "
                            f"observable at the same condition; pool them into one row (mean, SD, n)")
        seen[key] = r.name
    return Dataset(tuple(rows), source=source, **meta)


def check_conditions(dataset: Dataset, materials) -> None:
    """Raise DataError naming the row whose scene parameters the scene refuses (range checks), before any run."""
    from fjfsim.scenes import RunContext, load_scene

    context = RunContext(materials=materials)
    for r in dataset.rows:
        try:
            load_scene(r.scene)({**scene_config(r.scene), **r.conditions}, context)
        except (ValueError, KeyError, TypeError) as exc:
            raise DataError(f"measured-data file {dataset.source}, measurement {r.name!r}: {exc}") from None


def dataset_to_mapping(dataset: Dataset) -> dict:
    """The YAML layout of a dataset (what :func:`dataset_from_mapping` reads back)."""
    doc: dict = {"dataset": dataset.name, "synthetic": dataset.synthetic}
    if dataset.description:
        doc["description"] = dataset.description
    if dataset.provenance:
        doc["provenance"] = dataset.provenance
    doc["measurements"] = []
    for r in dataset.rows:
        row = {"name": r.name, "scene": r.scene, "conditions": dict(r.conditions), "observable": r.observable,
               "mean": float(r.mean), "sd": float(r.sd), "n": int(r.n)}
        if r.provenance and r.provenance != dataset.provenance:
            row["provenance"] = r.provenance
        if r.notes:
            row["notes"] = r.notes
        doc["measurements"].append(row)
    return doc


def _short(value) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)
