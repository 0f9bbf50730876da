"""The config groups' options: one yaml per option in the installed ``conf/<group>/`` folder, the only list.

Every registry of the project (tasks, models, flow backends, corruptions, losses, the classes a checkpoint may
name) reads its names and yaml files here, so a new option is a new yaml and nothing else.

- :func:`options` lists a group's option names.
- :func:`load` reads one option's yaml: as written (interpolations left as they are), or, given the run's whole
  config, as it would compose into that config at ``cfg[group]`` (``model=fcn_flow``) with every interpolation
  resolved against the run's values.
"""

from __future__ import annotations

from importlib.resources import files
from typing import Any

from omegaconf import DictConfig, OmegaConf, open_dict
from omegaconf.errors import OmegaConfBaseException

from fcndepth.errors import ConfigError

_SUFFIX = ".yaml"


def _folder(group: str):
    folder = files("fcndepth.conf") / group
    if not folder.is_dir():
        raise ConfigError(f"config group {group!r}: no folder conf/{group}")
    return folder


def options(group: str) -> list[str]:
    """Return the sorted option names of config group ``group`` (its yaml files without ``.yaml``).

    Raises:
        ConfigError: if ``conf/<group>`` does not exist.
    """
    return sorted(p.name[: -len(_SUFFIX)] for p in _folder(group).iterdir() if p.name.endswith(_SUFFIX))


def load(group: str, name: str, cfg: DictConfig | dict[str, Any] | None = None) -> DictConfig:
    """Return ``conf/<group>/<name>.yaml`` as a config.

    Args:
        group: the config group (``model``, ``flow``, ``task``, ``corruption``, ...).
        name: the option's name.
        cfg: None to get the yaml as written; else the run's whole config (or a dict with the keys the yaml
            interpolates), in which the yaml is placed at ``cfg[group]`` and resolved, so ``${data.max_depth_m}``
            takes this run's value. The yaml's ``defaults`` list is dropped in that case (the option is read on
            its own, not composed with its parents).

    Raises:
        ConfigError: if the option does not exist (the message lists the group's options), or, with ``cfg``,
            an interpolation does not resolve in it.
    """
    path = _folder(group) / f"{name}{_SUFFIX}"
    if not path.is_file():
        raise ConfigError(f"{group}: unknown option {name!r} (no conf/{group}/{name}{_SUFFIX}); "
                          f"known: {', '.join(options(group))}")
    node = OmegaConf.create(path.read_text(encoding="utf-8"))
    if cfg is None:
        return node
    node.pop("defaults", None)
    full = cfg.copy() if isinstance(cfg, DictConfig) else OmegaConf.create(cfg)
    with open_dict(full):
        full[group] = node
    try:
        return OmegaConf.create(OmegaConf.to_container(full[group], resolve=True))
    except OmegaConfBaseException as exc:
        raise ConfigError(f"conf/{group}/{name}{_SUFFIX}: does not resolve in this config: {exc}") from exc


def record_choices(cfg: DictConfig, choices: Any) -> None:
    """Copy Hydra's runtime choices (``{group: option}``) into ``cfg.choices``, Hydra's own groups left out.

    The entry point calls this inside the app; a caller composing the config with Hydra's compose API passes
    ``compose(..., return_hydra_config=True).hydra.runtime.choices``. ``cfg`` must be writable (``open_dict``).
    """
    cfg.choices = {str(group): str(option) for group, option in dict(choices).items()
                   if option is not None and not str(group).startswith("hydra")}


def chosen(cfg: DictConfig, group: str) -> str:
    """Return the option chosen for config ``group`` (``model=fcn_flow`` → ``fcn_flow``) from ``cfg.choices``.

    Raises:
        ConfigError: if the config has no record of it (composed without :func:`record_choices`).
    """
    recorded = OmegaConf.select(cfg, f"choices.{group}", default=None)
    if recorded is None:
        raise ConfigError(f"choices.{group}: the config does not record which conf/{group} option was chosen; "
                          "run through python -m fcndepth, or record Hydra's runtime choices with "
                          "fcndepth.options.record_choices")
    return str(recorded)
