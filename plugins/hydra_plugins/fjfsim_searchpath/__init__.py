"""Adds fjfsim's extra config folders to its Hydra search path (only fjfsim's own app is affected):

* the folders that installed packages register under the entry-point group ``fjfsim.configs``: a
  package declares ``[project.entry-points."fjfsim.configs"] name = "pkg.module"``; the module's
  folder then holds config groups (``scene/<name>.yaml``, ...);
* the user config folder (:func:`user_config_dir`): ``$FJFSIM_CONFIG_DIR``, else ``fjfsim_configs``
  in the working directory, when it exists. ``task=calibrate`` writes calibrated materials to its
  ``material/`` folder, so ``material=<name>`` selects them without ``--config-dir``.

Both come after fjfsim's own configs: a user file cannot shadow a shipped config of the same name.
"""

import os
from importlib.metadata import entry_points
from pathlib import Path

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin

USER_CONFIG_ENV = "FJFSIM_CONFIG_DIR"
USER_CONFIG_DEFAULT = "fjfsim_configs"


def user_config_dir() -> Path:
    """The user config folder: ``$FJFSIM_CONFIG_DIR`` or ``./fjfsim_configs``, as an absolute path."""
    return Path(os.environ.get(USER_CONFIG_ENV) or USER_CONFIG_DEFAULT).expanduser().resolve()


class FjfsimSearchPathPlugin(SearchPathPlugin):
    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        if not any("fjfsim.configs" in str(element.path) for element in search_path.get_path()):
            return
        for ep in sorted(entry_points(group="fjfsim.configs"), key=lambda e: e.name):
            search_path.append(provider=f"fjfsim-{ep.name}", path=f"pkg://{ep.value}")
        user = user_config_dir()
        if user.is_dir():
            search_path.append(provider="fjfsim-user", path=f"file://{user}")
