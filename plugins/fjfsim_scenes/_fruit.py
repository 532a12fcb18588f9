"""Fruit size distribution and parameter helpers shared by the repose and groove scenes."""

from __future__ import annotations

from fjfsim.factory import JujubeSizes
from fjfsim.materials import ParameterError
from fjfsim.scenes import scene_config


def scene_defaults(scene: str) -> dict:
    """The defaults of a built-in scene: its shipped ``configs/scene/<scene>.yaml`` (the one place they are set)."""
    return scene_config(scene)


# The paper's measured size distribution (its Figure 1) is not in the text (ERRATA item 8): the shipped
# values (length 30 +- 2 mm, width 22 +- 1.5 mm) are an ASSUMPTION, not measured data; scene.sizes.<key> overrides.
DEFAULT_SIZES = scene_defaults("repose")["sizes"]


def fruit_sizes(section) -> JujubeSizes:
    """:class:`JujubeSizes` from a ``sizes`` config section (missing keys: :data:`DEFAULT_SIZES`)."""
    values = dict(DEFAULT_SIZES)
    section = dict(section or {})
    unknown = set(section) - set(values)
    if unknown:
        raise ParameterError(f"scene.sizes has unknown keys {sorted(unknown)}; known: {sorted(values)}")
    values.update({k: v for k, v in section.items() if v is not None})
    n = int_param("scene.sizes.n_spheres", values.pop("n_spheres"), 1)
    mesh_file = values.pop("mesh_file", None)
    return JujubeSizes(**{k: float(v) for k, v in values.items()}, n_spheres=n, mesh_file=mesh_file)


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
