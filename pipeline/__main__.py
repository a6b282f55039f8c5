"""python -m pipeline [sweep=robust|sensitivity|smoke] [solver=...] [cluster=...] [key=value ...]"""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from .config import register

register()


@hydra.main(version_base="1.3", config_path="pkg://pipeline.conf", config_name="config")
def main(cfg: DictConfig) -> None:
    from .cli import main as run

    # The composed configuration becomes typed objects here, once: nothing of Hydra or
    # OmegaConf goes further (pipeline.config.load).
    code = run(cfg)
    if code:
        sys.exit(code)


if __name__ == "__main__":
    main()
