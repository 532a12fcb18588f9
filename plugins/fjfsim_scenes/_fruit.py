"""The fruit of the repose and groove scenes: a :class:`JujubeSizes` from their ``sizes`` section."""

from __future__ import annotations

from fjfsim.checks import check_count, check_range
from fjfsim.factory import JujubeSizes


def fruit_sizes(section: dict) -> JujubeSizes:
    """:class:`JujubeSizes` from a scene's complete ``sizes`` section (the ``sizes`` config group merged with
    the scene's overrides by :class:`fjfsim.scenes.Scene`)."""
    values = dict(section)
    n_spheres = check_count("scene.sizes.n_spheres", values.pop("n_spheres"), 1)
    mesh_file = values.pop("mesh_file")
    numbers = {k: check_range(f"scene.sizes.{k}", v) for k, v in values.items()}  # each range: JujubeSizes
    return JujubeSizes(**numbers, n_spheres=n_spheres, mesh_file=mesh_file)
