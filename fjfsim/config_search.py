"""Where fjfsim's Hydra configs come from, besides its own ``fjfsim.configs``.

* the folders that installed packages register under the entry-point group ``fjfsim.configs``: a
  package declares ``[project.entry-points."fjfsim.configs"] name = "pkg.module"``; the module's
  folder then holds config groups (``scene/<name>.yaml``, ``extension/<name>.yaml``, ...);
* the user config folder (:func:`user_config_dir`), when it exists. ``task=calibrate`` writes
  calibrated materials to its ``material/`` folder, so ``material=<name>`` selects them without
  ``--config-dir``. Hydra sees only that ``material/`` folder, and each file in it as data
  (:class:`UserMaterialSource`): a file there cannot set ``hydra.callbacks`` (which runs code),
  another package (``# @package _global_``), a defaults list or anything but a material.

Both come after fjfsim's own configs: a user file cannot shadow a shipped config of the same name.

:class:`FjfsimSearchPathPlugin` adds them. Hydra finds it by scanning the ``hydra_plugins``
namespace (``plugins/hydra_plugins/fjfsim_searchpath``), but that scan does not see the modules of
an editable install (``pip install -e .``: setuptools' import hook is invisible to ``pkgutil``), so
:func:`register_search_path` also registers it by hand; the ``fjfsim`` command and
:func:`fjfsim.config_search.compose` call it, and registering twice is harmless.
"""

from __future__ import annotations

import os
from importlib.metadata import entry_points
from pathlib import Path

from hydra.core.config_search_path import ConfigSearchPath
from hydra.core.object_type import ObjectType
from hydra.errors import ConfigCompositionException
from hydra.plugins.config_source import ConfigLoadError, ConfigResult, ConfigSource
from hydra.plugins.search_path_plugin import SearchPathPlugin
from omegaconf import OmegaConf

USER_CONFIG_ENV = "FJFSIM_CONFIG_DIR"
CONFIG_GROUP = "fjfsim.configs"
PROVIDER_PREFIX = "fjfsim-"
USER_GROUP = "material"
USER_GROUPS = ("material", "sizes")
"""The config groups the user config folder may hold; each file is read as data by its reader (:func:`_reader`)."""
"""The one config group of the user config folder."""


def user_config_dir() -> Path:
    """The user config folder, as an absolute path: ``$FJFSIM_CONFIG_DIR``, else
    ``$XDG_CONFIG_HOME/fjfsim``, else ``~/.config/fjfsim`` (a per-user folder, not the working
    directory: a config file can run code through Hydra, so it must come from a trusted place)."""
    explicit = os.environ.get(USER_CONFIG_ENV)
    if explicit:
        return Path(explicit).expanduser().resolve()
    base = os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config"
    return (Path(base).expanduser() / "fjfsim").resolve()


class FjfsimSearchPathPlugin(SearchPathPlugin):
    """Appends the registered config modules and the user config folder to fjfsim's search path
    (only an app whose search path holds ``fjfsim.configs`` is touched; idempotent)."""

    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        elements = search_path.get_path()
        if not any(CONFIG_GROUP in str(e.path) for e in elements):
            return
        present = {e.provider for e in elements}
        for ep in sorted(entry_points(group=CONFIG_GROUP), key=lambda e: e.name):
            provider = f"{PROVIDER_PREFIX}{ep.name}"
            if provider not in present:
                search_path.append(provider=provider, path=f"pkg://{ep.value}")
        user = user_config_dir()
        if user.is_dir() and f"{PROVIDER_PREFIX}user" not in present:
            search_path.append(provider=f"{PROVIDER_PREFIX}user", path=f"{UserMaterialSource.scheme()}://{user}")


def _reader(group: str):
    """The data reader of a user config group (materials as task=calibrate writes them, size distributions)."""
    if group == "material":
        from .materials import read_material_file

        return read_material_file
    from .factory import read_sizes_file

    return read_sizes_file


class UserMaterialSource(ConfigSource):
    """The user config folder as Hydra reads it: its ``material/<name>.yaml`` and ``sizes/<name>.yaml``
    files only, each read as data (:func:`fjfsim.materials.read_material_file`: only the keys a material may
    have, numbers only; :func:`fjfsim.factory.read_sizes_file`: a complete size distribution), whatever its
    ``# @package`` line says."""

    @staticmethod
    def scheme() -> str:
        return "fjfsim-user"

    def _file(self, config_path: str) -> Path | None:
        parts = [p for p in config_path.split("/") if p]
        if len(parts) != 2 or parts[0] not in USER_GROUPS:
            return None
        path = Path(self.path) / parts[0] / self._normalize_file_name(parts[1])
        return path if path.is_file() else None

    def load_config(self, config_path: str) -> ConfigResult:
        from .checks import ParameterError

        path = self._file(config_path)
        if path is None:
            raise ConfigLoadError(f"Config not found : {config_path} in {self.path}")
        try:
            data = _reader(path.parent.name)(path)
        except ParameterError as exc:  # Hydra prints this kind on one line, without a traceback
            raise ConfigCompositionException(str(exc)) from None
        return ConfigResult(config=OmegaConf.create(data), path=self.full_path(), provider=self.provider,
                            header={"package": None})

    def available(self) -> bool:
        return Path(self.path).is_dir()

    def is_group(self, config_path: str) -> bool:
        group = config_path.strip("/")
        return (group == "" or group in USER_GROUPS) and (Path(self.path) / group).is_dir()

    def is_config(self, config_path: str) -> bool:
        return self._file(config_path) is not None

    def list(self, config_path: str, results_filter: ObjectType | None) -> list[str]:
        group = config_path.strip("/")
        if group == "":
            if results_filter == ObjectType.CONFIG:
                return []
            return [g for g in USER_GROUPS if self.is_group(g)]
        if group not in USER_GROUPS or results_filter == ObjectType.GROUP or not self.is_group(group):
            return []
        return sorted(p.stem for p in (Path(self.path) / group).glob("*.yaml") if p.is_file())


def register_search_path() -> None:
    """Register :class:`FjfsimSearchPathPlugin` and :class:`UserMaterialSource` with Hydra (needed
    for editable installs)."""
    from hydra.core.plugins import Plugins

    Plugins.instance().register(FjfsimSearchPathPlugin)
    Plugins.instance().register(UserMaterialSource)


def compose(overrides=(), config_name: str = "config"):
    """fjfsim's composed config with ``overrides``, as the ``fjfsim`` command would compose it
    (Hydra's compose API; for tests, notebooks and tools)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module

    register_search_path()
    with initialize_config_module(config_module="fjfsim.configs", version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=list(overrides))
