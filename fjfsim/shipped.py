"""Files fjfsim ships, read one way by the library, the tools and the tests.

* :func:`shipped_config` -- a config file of ``fjfsim.configs`` (``configs/`` of a checkout), read
  with OmegaConf as Hydra reads it (``4.65e+5`` is a number: ``yaml.safe_load`` would read ``4.65e5``
  as a string and a result-store key would differ), e.g. ``shipped_config("material/paper_calibrated")``;
* :func:`paper_table` -- one of the reference paper's tables, ``fjfsim/data/paper/<name>.csv``
  (``#`` lines are comments), as a list of rows of strings;
* :func:`measured_data` -- the path of a shipped measured-data file, ``fjfsim/data/measured/<name>.yaml``.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from .io.commented_csv import read_commented_csv


def _configs_folder():
    try:
        return files("fjfsim.configs")
    except ModuleNotFoundError:  # a checkout on sys.path without an install: configs/ is mapped in at install
        return Path(__file__).resolve().parents[1] / "configs"


def shipped_config(name: str) -> dict:
    """The shipped config ``<name>.yaml`` (a path inside configs/, e.g. "calibration/factors/table2")."""
    from omegaconf import OmegaConf

    path = _configs_folder() / f"{name}.yaml"
    if not path.is_file():
        raise KeyError(f"fjfsim ships no config {name}.yaml")
    return OmegaConf.to_container(OmegaConf.create(path.read_text()), resolve=True) or {}


def paper_table(name: str) -> list[dict[str, str]]:
    """Rows of the paper's table ``fjfsim/data/paper/<name>.csv`` (e.g. "table2_pb_factors"), by column name."""
    path = files("fjfsim.data") / "paper" / f"{name}.csv"
    if not path.is_file():
        raise KeyError(f"fjfsim ships no paper table {name}.csv")
    return list(read_commented_csv(path.read_text()))


def paper_reported() -> dict[str, float | str]:
    """The paper's headline numbers (``reported_results.csv``) by quantity: numbers as floats."""
    out: dict[str, float | str] = {}
    for row in paper_table("reported_results"):
        try:
            out[row["quantity"]] = float(row["value"])
        except ValueError:
            out[row["quantity"]] = row["value"]
    return out


def measured_data(name: str) -> Path | None:
    """The shipped measured-data file ``fjfsim/data/measured/<name>.yaml``, if there is one."""
    path = files("fjfsim.data") / "measured" / f"{name}.yaml"
    return Path(str(path)) if path.is_file() else None
