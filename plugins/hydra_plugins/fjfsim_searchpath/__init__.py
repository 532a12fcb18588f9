"""Hydra's entry to fjfsim's search-path plugin (Hydra scans the ``hydra_plugins`` namespace);
the plugin itself lives in :mod:`fjfsim.config_search`."""

from fjfsim.config_search import USER_CONFIG_ENV, FjfsimSearchPathPlugin, UserMaterialSource, user_config_dir

__all__ = ["FjfsimSearchPathPlugin", "USER_CONFIG_ENV", "UserMaterialSource", "user_config_dir"]
