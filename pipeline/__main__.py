"""python -m pipeline [sweep=robust|sensitivity|smoke] [solver=...] [cluster=...] [key=value ...]"""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig, OmegaConf

from .config import register

register()


@hydra.main(version_base="1.3", config_path="pkg://pipeline.conf", config_name="config")
def main(cfg: DictConfig) -> None:
    from .cli import run

    # Plain data from here on: nothing of Hydra or OmegaConf reaches the workers.
    code = run(OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True))
    if code:
        sys.exit(code)


if __name__ == "__main__":
    main()
