"""Fruit size distribution and parameter helpers shared by the repose and groove scenes."""

from __future__ import annotations

from fjfsim.factory import JujubeSizes
from fjfsim.materials import ParameterError

# The paper's measured size distribution (its Figure 1) is not in the text (ERRATA item 8).
# These values are an ASSUMPTION for a grey jujube (length 30 mm, width 22 mm), not measured data;
# every one is overridable as scene.sizes.<key>.
DEFAULT_SIZES = {
    "length_mean_m": 0.030,
    "length_sd_m": 0.002,
    "width_mean_m": 0.022,
    "width_sd_m": 0.0015,
    "truncate_sd": 2.0,
    "n_spheres": 5,
}


def fruit_sizes(section) -> JujubeSizes:
    """:class:`JujubeSizes` from a ``sizes`` config section (missing keys: :data:`DEFAULT_SIZES`)."""
    values = dict(DEFAULT_SIZES)
    section = dict(section or {})
    unknown = set(section) - set(values)
    if unknown:
        raise ParameterError(f"scene.sizes has unknown keys {sorted(unknown)}; known: {sorted(values)}")
    values.update({k: v for k, v in section.items() if v is not None})
    n = int_param("scene.sizes.n_spheres", values.pop("n_spheres"), 1)
    return JujubeSizes(**{k: float(v) for k, v in values.items()}, n_spheres=n)


def int_param(name: str, value, low: int) -> int:
    """``int(value)`` if it is a whole number >= ``low``; else :class:`ParameterError` naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} is not a number") from None
    if not x.is_integer():
        raise ParameterError(f"{name} = {value!r} must be a whole number")
    if x < low:
        raise ParameterError(f"{name} = {value!r} must be at least {low}")
    return int(x)


def check_keys(scene: str, params, known) -> None:
    """Raise :class:`ParameterError` for a scene parameter that is not one of ``known`` (a misspelling)."""
    unknown = sorted(set(params) - set(known) - {"name"})
    if unknown:
        raise ParameterError(f"scene {scene!r} has no parameter(s) {unknown}; known: {sorted(known)}")
