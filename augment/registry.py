"""The corruption registry: the yaml files of ``conf/corruption/`` are the list of corruptions.

A corruption yaml holds ``_target_`` (a :class:`~fcndepth.augment.pair.PairCorruption` subclass), optional fixed
arguments, and either ``severities`` (five argument sets, levels 1 to 5, with ``severity_source`` saying where the
values come from) or, for a named preset such as ``paper_blur3``, the arguments themselves.
"""

from __future__ import annotations

import copy
import functools
from typing import Any

from hydra.utils import instantiate
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from fcndepth.augment.pair import PairCorruption
from fcndepth.errors import ConfigError
from fcndepth.options import load, options

N_SEVERITIES = 5
_META_KEYS = ("severities", "severity_source")


def known_corruptions() -> list[str]:
    """Return the corruption names, one per yaml in the installed ``conf/corruption`` folder (presets included)."""
    return options("corruption")


def corruption_spec(name: str) -> dict[str, Any]:
    """Return the yaml of corruption ``name`` as a plain dict.

    Raises:
        ConfigError: if no yaml of that name exists (the message lists the known names).
    """
    known = known_corruptions()
    if name not in known:
        raise ConfigError(f"corruption: unknown name {name!r}; known corruptions: {', '.join(known)}")
    return copy.deepcopy(_load_spec(name))


@functools.cache
def _load_spec(name: str) -> dict[str, Any]:
    # Cached: the training augmentation builds ops from the registry on every batch.
    spec = OmegaConf.to_container(load("corruption", name), resolve=True)
    if not isinstance(spec, dict) or "_target_" not in spec:
        raise ConfigError(f"conf/corruption/{name}.yaml: expected a mapping with _target_")
    return spec


def severity_params(name: str, severity: int) -> dict[str, Any]:
    """Return the arguments that severity level ``severity`` (1-5) of corruption ``name`` sets."""
    spec = corruption_spec(name)
    levels = spec.get("severities")
    if levels is None:
        raise ConfigError(f"corruption {name!r} is a preset without severity levels; build it without severity")
    if isinstance(severity, bool) or not isinstance(severity, int) or not 1 <= severity <= N_SEVERITIES:
        raise ConfigError(f"severity: expected an integer in 1..{N_SEVERITIES}, got {severity!r}")
    if len(levels) != N_SEVERITIES:
        raise ConfigError(f"conf/corruption/{name}.yaml: expected {N_SEVERITIES} severities, got {len(levels)}")
    return dict(levels[severity - 1])


def build_corruption(name: str, severity: int | None = None, **params: Any) -> PairCorruption:
    """Return the :class:`PairCorruption` named ``name`` at ``severity`` (1-5) and/or with explicit ``params``.

    ``params`` override the level's values (``build_corruption("gaussian_blur", radius_px=3.0)`` needs no
    severity); a preset (``paper_blur3``, ``paper_blur10``, ``paper_dark``) needs neither.

    Raises:
        ConfigError: on an unknown name (listing the known ones), a severity outside 1-5, a corruption with
            levels built with neither a severity nor parameters, or arguments its class does not take.

    Example:
        >>> blur = build_corruption("gaussian_blur", radius_px=3.0)
        >>> a, b = blur(torch.rand(1, 3, 16, 16), torch.rand(1, 3, 16, 16))
    """
    spec = corruption_spec(name)
    levels = spec.get("severities")
    args = {k: v for k, v in spec.items() if k not in _META_KEYS}
    if severity is not None:
        args.update(severity_params(name, severity))
    elif levels is not None and not params:
        raise ConfigError(
            f"corruption {name!r}: give severity=1..{N_SEVERITIES} or explicit parameters "
            f"(level 1 is {dict(levels[0])})"
        )
    args.update(params)
    try:
        corruption = instantiate(args, _convert_="all")
    except (TypeError, OmegaConfBaseException) as exc:
        raise ConfigError(f"corruption {name!r}: cannot build {args['_target_']} with {params or args}: {exc}") from exc
    except Exception as exc:
        cause = exc.__cause__
        if isinstance(cause, ConfigError):
            raise ConfigError(f"corruption {name!r}: {cause}") from exc
        if isinstance(cause, TypeError):
            raise ConfigError(f"corruption {name!r}: bad arguments {params or args}: {cause}") from exc
        raise
    if not isinstance(corruption, PairCorruption):
        raise ConfigError(f"conf/corruption/{name}.yaml: _target_ {args['_target_']} is not a PairCorruption")
    return corruption
