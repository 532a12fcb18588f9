"""The fruit of the repose and groove scenes: a :class:`JujubeSizes` from their ``sizes`` section."""

from __future__ import annotations

from fjfsim.factory import JujubeSizes, sizes_from_config


def fruit_sizes(section: dict) -> JujubeSizes:
    """:class:`JujubeSizes` from a scene's complete ``sizes`` section (the ``sizes`` config group merged with
    the scene's overrides by :class:`fjfsim.scenes.Scene`)."""
    return sizes_from_config(section, "scene.sizes")
