"""Test helpers: fjfsim's configs composed as the ``fjfsim`` command composes them, and the shipped default
material read from its config file (tests never copy its values)."""

import copy
import functools
import importlib
import importlib.util
import sys
from pathlib import Path

from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from fjfsim.config_search import register_search_path
from fjfsim.materials import MaterialTable, materials_from_config

ROOT = Path(__file__).resolve().parents[1]


def config_module() -> str:
    """``fjfsim.configs``. With ``python -m pytest`` the checkout comes first on sys.path, and its
    fjfsim/ has no configs/ (pyproject maps configs/ into the package at install): load it from there."""
    try:
        importlib.import_module("fjfsim.configs")
    except ModuleNotFoundError:
        spec = importlib.util.spec_from_file_location("fjfsim.configs", ROOT / "configs" / "__init__.py",
                                                      submodule_search_locations=[str(ROOT / "configs")])
        module = importlib.util.module_from_spec(spec)
        sys.modules["fjfsim.configs"] = module
        spec.loader.exec_module(module)
    return "fjfsim.configs"


def composed(*overrides, hydra: bool = False):
    """The config ``fjfsim <overrides>`` runs with (with its ``hydra`` node if ``hydra``)."""
    register_search_path()
    with initialize_config_module(config_module=config_module(), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides), return_hydra_config=hydra)


@functools.lru_cache(maxsize=None)
def _default_material() -> dict:
    return OmegaConf.to_container(composed().material, resolve=True)


def default_material() -> dict:
    """The material mapping a run uses when no ``material=`` is given (``configs/material/<default>.yaml``)."""
    return copy.deepcopy(_default_material())


def default_materials() -> MaterialTable:
    """:func:`default_material` as a validated :class:`~fjfsim.materials.MaterialTable`."""
    return materials_from_config(default_material())
