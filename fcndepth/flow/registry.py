"""The flow backends by name: one yaml each in the installed ``conf/flow`` folder (no second registry)."""

from __future__ import annotations

from typing import Any

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from fcndepth.errors import ConfigError
from fcndepth.options import load, options


def known_backends() -> list[str]:
    """Return the backend names, one per yaml in ``conf/flow`` (e.g. ``dis``, ``gt``, ``tvl1``, ``zero``)."""
    return options("flow")


def backend_config(name: str, root: DictConfig | dict[str, Any] | None = None) -> DictConfig:
    """Return ``conf/flow/<name>.yaml`` as a config, resolved against ``root`` (for ``${paths.cache_dir}``).

    Args:
        name: the yaml's name.
        root: the run's whole config (or a dict with the keys the yaml interpolates); None for none.

    Raises:
        ConfigError: for an unknown name (the message lists the known ones).
    """
    if name not in known_backends():
        raise ConfigError(f"flow: unknown backend {name!r}; known: {', '.join(known_backends())}")
    node = load("flow", name)
    merged = OmegaConf.merge(OmegaConf.create(root or {}), {"flow": None})
    merged.flow = node
    return merged.flow


def build_backend(name: str, root: DictConfig | dict[str, Any] | None = None) -> Any:
    """Return the backend ``instantiate(conf/flow/<name>.yaml)``, interpolations resolved against ``root``."""
    return instantiate(backend_config(name, root))
