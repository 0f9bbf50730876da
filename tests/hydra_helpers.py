"""Composing the real config as the entry point sees it: Hydra's runtime choices recorded, Hydra's node left out."""

from __future__ import annotations

from hydra import compose
from omegaconf import DictConfig, open_dict

from fcndepth.options import record_choices


def compose_run(overrides: list[str]) -> DictConfig:
    """Return the composed config with ``choices`` filled as ``python -m fcndepth`` fills it (Hydra initialised)."""
    cfg = compose(config_name="config", overrides=list(overrides), return_hydra_config=True)
    with open_dict(cfg):
        record_choices(cfg, cfg.hydra.runtime.choices)
        del cfg["hydra"]
    return cfg
