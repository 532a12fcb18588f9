"""Calibrated factors: a label, the material path it sets and its range, checked before any simulation.

The shipped factor tables are ``configs/calibration/factors/<name>.yaml`` (``table2``: the paper's
Table 2 levels, with Poisson's ratio kept below the incompressible limit); :func:`shipped_factors`
reads one, as the ``calibration.factors`` config section does.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from fjfsim.calibration.design import Factor, FactorSpace
from fjfsim.calibration.runs import CalibrationError
from fjfsim.calibration.simulator import material_at
from fjfsim.checks import ParameterError
from fjfsim.materials import materials_from_config


@dataclass(frozen=True)
class FactorSpec:
    """A calibrated factor: a one-letter ``label`` (the paper's A-H), the material ``path`` it
    sets, and its screening range [low, high] (actual units) with an optional centre."""

    label: str
    path: str
    low: float
    high: float
    center: float | None = None

    def factor(self) -> Factor:
        center = None if self.center is None else float(self.center)
        return Factor(self.label, float(self.low), float(self.high), center)


def factors_from_config(section: Mapping, use: Sequence[str] | None = None) -> list[FactorSpec]:
    """Factors from a ``{label: {path, low, high[, center]}}`` mapping, in its order or in ``use``'s."""
    section = {str(k): dict(v) for k, v in dict(section).items()}
    labels = list(section) if use is None else [str(u) for u in use]
    unknown = [label for label in labels if label not in section]
    if unknown:
        raise CalibrationError(f"factors {unknown} are not in the factor table {list(section)}")
    specs = []
    for label in labels:
        entry = section[label]
        extra = set(entry) - {"path", "low", "high", "center"}
        if extra or not {"path", "low", "high"} <= set(entry):
            raise CalibrationError(f"factor {label}: needs path, low, high (and optionally center), "
                                   f"got {sorted(entry)}")
        specs.append(FactorSpec(label, str(entry["path"]), float(entry["low"]), float(entry["high"]),
                                None if entry.get("center") is None else float(entry["center"])))
    return specs


def shipped_factors(name: str = "table2", use: Sequence[str] | None = None) -> list[FactorSpec]:
    """The shipped factor table ``configs/calibration/factors/<name>.yaml``."""
    from fjfsim.shipped import shipped_config

    return factors_from_config(shipped_config(f"calibration/factors/{name}"), use)


def validate_factors(factors: Sequence[FactorSpec], base_material: Mapping, minimum: int = 1) -> FactorSpace:
    """The factors' space, after checking their ranges against the engine's physical limits."""
    if len(factors) < minimum:
        raise CalibrationError(f"this strategy needs at least {minimum} factors, got {len(factors)}")
    paths = [f.path for f in factors]
    if len(set(paths)) != len(paths) or len({f.label for f in factors}) != len(factors):
        raise CalibrationError(f"factor labels and paths must be unique, got {[(f.label, f.path) for f in factors]}")
    try:
        space = FactorSpace(tuple(f.factor() for f in factors))
    except ValueError as exc:
        raise CalibrationError(f"bad factor range: {exc}") from None
    for spec, factor in zip(factors, space.factors):
        for level, value in (("low", factor.low), ("center", factor.center), ("high", factor.high)):
            check_physical(base_material, {spec.path: value}, f"factor {spec.label} ({spec.path}) {level}")
    return space


def check_physical(base_material: Mapping, values: Mapping[str, float], what: str) -> None:
    """Raise ParameterError (the engine's message, prefixed by ``what``) if the material with
    ``values`` set is outside physical limits; KeyError for an unknown path."""
    try:
        materials_from_config(material_at(base_material, list(values), list(values.values())))
    except ParameterError as exc:
        raise ParameterError(f"{what}: {exc}") from None


def factor_table(factors: Sequence[FactorSpec], space: FactorSpace) -> list[dict]:
    """The factors as JSON-ready rows (label, path, low, center, high)."""
    return [{"label": s.label, "path": s.path, "low": f.low, "center": f.center, "high": f.high}
            for s, f in zip(factors, space.factors)]
