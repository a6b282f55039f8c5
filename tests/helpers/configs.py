"""The configuration a command line composes, as the tests build it."""

from __future__ import annotations

from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from pipeline.config import Config, load, register

register()  # the schemas Hydra checks the composed configuration against


def compose_raw(*overrides: str) -> dict:
    """The composed configuration as plain data, before it is typed."""
    with initialize_config_module(config_module="pipeline.conf", version_base="1.3"):
        cfg = compose(config_name="config", overrides=list(overrides))
    return OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)


def make(*overrides: str) -> Config:
    """The configuration ``python -m pipeline OVERRIDES`` runs with, typed and validated."""
    return load(compose_raw(*overrides))
