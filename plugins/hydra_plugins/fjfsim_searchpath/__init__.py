"""Adds the config folders that installed packages register under the entry-point group ``fjfsim.configs``.

A package declares ``[project.entry-points."fjfsim.configs"] name = "pkg.module"``; the
module's folder then holds config groups (``scene/<name>.yaml``, ...).  Only fjfsim's own
app is affected.
"""

from importlib.metadata import entry_points

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin


class FjfsimSearchPathPlugin(SearchPathPlugin):
    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        if not any("fjfsim.configs" in str(element.path) for element in search_path.get_path()):
            return
        for ep in sorted(entry_points(group="fjfsim.configs"), key=lambda e: e.name):
            search_path.append(provider=f"fjfsim-{ep.name}", path=f"pkg://{ep.value}")
