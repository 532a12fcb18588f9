"""The ``fjfsim`` command: a thin Hydra main that dispatches on the ``task`` config group."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from .config_search import register_search_path
from .tasks import run_task


@hydra.main(version_base="1.3", config_path="pkg://fjfsim.configs", config_name="config")
def _hydra_main(cfg: DictConfig):
    return run_task(cfg)


def main():
    register_search_path()
    _hydra_main()


if __name__ == "__main__":
    main()
