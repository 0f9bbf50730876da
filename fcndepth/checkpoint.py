"""Checkpoints: one ``torch.save`` dict per file, written atomically, loaded with ``weights_only=True``.

A checkpoint holds everything needed to rebuild the model without the run's config folder (``model_config``,
the model's ``_target_`` and arguments; ``meta``, the inputs it was trained for) and everything needed to
continue training exactly (optimiser, scheduler, epoch and step, every RNG state, the training history).
Only plain Python values and tensors are stored, so loading never unpickles arbitrary objects; and the model
(and flow backend) a checkpoint names is built only if it is one of the project's own classes, the
``_target_`` of a yaml in ``conf/model/`` (``conf/flow/``), called with arguments its ``__init__`` takes
(:func:`build_from_checkpoint_config`), so a crafted file cannot name ``os.system`` or ``torch.load``.

Layout (keys of the saved dict):

- ``format`` (``"fcndepth-checkpoint"``), ``version`` (int)
- ``model`` (state dict), ``model_config`` (dict with ``_target_``), ``meta`` (see :data:`META_KEYS`)
- ``optimizer``, ``scheduler`` (state dicts), ``epoch`` (epochs completed), ``step`` (optimiser steps done),
  ``step_in_epoch`` (batches done in the current epoch; 0 at an epoch boundary), ``epoch_totals`` (that
  epoch's running loss sum, step and image counts and seconds: :class:`fcndepth.training.epoch_totals.EpochTotals`)
- ``rng`` (:func:`fcndepth.training.rng.capture_rng` output), ``config`` (the resolved run config),
  ``history`` (training curves), ``best`` (the monitored value and epoch of ``best.pt``)
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import json
import logging
import os
import zipfile
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from types import MappingProxyType
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from fcndepth.errors import CheckpointError
from fcndepth.io.atomic import atomic_path, write_failure_reason
from fcndepth.options import load, options
from fcndepth.virtual_city.neutral import NEUTRAL_GENERATOR, NEUTRAL_WORLD, RESIDENTIAL_KEYS

log = logging.getLogger(__name__)

FORMAT = "fcndepth-checkpoint"
VERSION = 1
REQUIRED_KEYS = ("model", "model_config", "meta")
META_KEYS = (
    "inputs",
    "flow_input",
    "flow",
    "height",
    "width",
    "min_depth_m",
    "max_depth_m",
    "config_hash",
    "model_name",
)
# Config sections that change what a checkpoint's weights mean; anything else (paths, device, task options,
# the number of loader workers, the resume and overwrite switches) may differ between a run and its resumption.
HASHED_SECTIONS = ("model", "data", "flow", "flow_input", "loss", "augment", "trainer", "seed")
UNHASHED_TRAINER_KEYS = ("resume", "overwrite", "num_workers", "progress", "checkpoint_every_steps")
UNHASHED_DATA_KEYS = ("root", "cache_dir", "data_dir", "workers", "num_workers", "device", "auto_prepare")
# Options added after runs were trained without them, with the value that changes nothing: a key holding it is
# left out of the hash, so a run started before the option existed still resumes with the newer yaml.
# A dotted key names an option inside a nested section (``data.world.closed_street_fraction``).
NEUTRAL_KEYS = {
    "model": {"road_anchor": False, "norm": "none", "style_aug": "none", "style_aug_p": 0.5,
              "vertical_world": False, "vertical_residual": True, "vertical_tilt": False,
              "vertical_contact": "centre", "vertical_sky": False},
    "trainer": {"zoom_prob": 0.0, "max_zoom": 1.3, "image_drop_prob": 0.0, "ema_decay": None,
                "ground_weight": 1.0, "tilt_weight": 0.0},
    "data": {**{f"world.{k}": v for k, v in NEUTRAL_WORLD.items()}, **NEUTRAL_GENERATOR},
}


def _drop_neutral(section: dict, neutral: dict[str, Any]) -> dict:
    """Return ``section`` without the (possibly dotted) keys of ``neutral`` that hold their neutral value."""
    out = dict(section)
    for dotted, value in neutral.items():
        *parents, key = dotted.split(".")
        node = out
        for parent in parents:
            if not isinstance(node.get(parent), dict):
                break
            node[parent] = dict(node[parent])
            node = node[parent]
        else:
            if key in node and node[key] == value:
                del node[key]
    return out


def config_hash(cfg: DictConfig | Mapping[str, Any], exclude: tuple[str, ...] = ()) -> str:
    """Return a 16-hex-digit SHA-256 of the config sections that define a trained model (:data:`HASHED_SECTIONS`).

    Args:
        cfg: the run config (a DictConfig, or the plain dict a checkpoint stores).
        exclude: further ``section.key`` entries to leave out (``trainer.epochs`` when checking a resume).
    """
    container = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    picked = {k: container.get(k) for k in HASHED_SECTIONS}
    if isinstance(picked.get("trainer"), dict):
        picked["trainer"] = {k: v for k, v in picked["trainer"].items() if k not in UNHASHED_TRAINER_KEYS}
    if isinstance(picked.get("data"), dict):
        # Where the data lies and how it is loaded or rendered does not change what the model learnt.
        picked["data"] = {k: v for k, v in picked["data"].items() if k not in UNHASHED_DATA_KEYS}
        # The residential districts' options change nothing while their share is 0: both out, as NEUTRAL_KEYS.
        if not picked["data"].get("residential_fraction"):
            picked["data"] = {k: v for k, v in picked["data"].items() if k not in RESIDENTIAL_KEYS}
    for section, neutral in NEUTRAL_KEYS.items():
        if isinstance(picked.get(section), dict):
            picked[section] = _drop_neutral(picked[section], neutral)
    for entry in exclude:
        section, key = entry.split(".", 1)
        if isinstance(picked.get(section), dict):
            picked[section] = {k: v for k, v in picked[section].items() if k != key}
    text = json.dumps(picked, sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def save_checkpoint(path: str | os.PathLike, state: Mapping[str, Any]) -> Path:
    """Write ``state`` to ``path`` atomically and durably; return the path.

    The file is written beside ``path``, fsync'ed, renamed over it and the folder fsync'ed
    (:func:`fcndepth.io.atomic.atomic_path`), so a crash, a full disk or a power loss mid-write leaves the
    previous file intact. ``format`` and ``version`` are added. Values must be tensors or plain Python data
    (dict, list, tuple, str, int, float, bool, None) so that :func:`load_checkpoint` can read them with
    ``weights_only=True``.

    Raises:
        CheckpointError: if ``state`` lacks ``model``, ``model_config`` or ``meta``, or the file cannot be
            written (naming the path, and a full disk as such).
    """
    path = Path(path)
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing:
        raise CheckpointError(f"checkpoint {path}: state to save lacks {missing}")
    payload = {"format": FORMAT, "version": VERSION, **state}
    try:
        with atomic_path(path) as tmp:
            try:
                # Through a Python file the OSError(ENOSPC) of a full disk stays in the chain of torch's
                # "RuntimeError: ... unexpected pos N vs M"; given a path, torch writes the file itself and keeps
                # no errno.
                with open(tmp, "wb") as handle:
                    torch.save(payload, handle)
            except (OSError, RuntimeError) as exc:
                # Described here, while the partial file still takes its space, before atomic_path deletes it.
                raise _write_error(path, exc) from exc
    except OSError as exc:  # from atomic_path's own fsync or rename
        raise _write_error(path, exc) from exc
    return path


def _write_error(path: Path, exc: BaseException) -> CheckpointError:
    kept = f"; the previous {path.name} is unchanged" if path.is_file() else ""
    return CheckpointError(f"cannot write checkpoint {path}: {write_failure_reason(exc, path.parent)}{kept}")


def _check_archive(path: Path) -> None:
    """Raise CheckpointError naming ``path`` unless it is a zip archive whose every member matches its CRC-32.

    ``torch.load`` checks no CRC: a flipped bit in a tensor loads as a wrong weight without a word (issue 16's
    fuzz suite found it). Reading every member once costs about what loading does (a few ms for the paper's net).
    """
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
    except Exception as exc:  # a damaged archive raises many kinds: BadZipFile, NotImplementedError (a flipped
        # compression method), RuntimeError (a flipped encryption flag), zlib errors, UnicodeDecodeError (names)
        raise CheckpointError(f"corrupt or unreadable checkpoint {path}: not a whole zip archive, as torch.save "
                              f"writes ({type(exc).__name__}: {exc})") from exc
    if bad is not None:
        raise CheckpointError(f"corrupt checkpoint {path}: its part {bad!r} fails its CRC-32 check (a damaged file)")


def _check_layout(state: Any, path: Path) -> None:
    """Raise CheckpointError naming ``path`` unless ``state`` has the layout :func:`save_checkpoint` writes."""
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not an fcndepth checkpoint (no format={FORMAT!r} entry)")
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks {missing}")
    for key in ("model_config", "meta"):
        if not isinstance(state[key], Mapping):
            raise CheckpointError(f"checkpoint {path}: {key!r} must be a dict, got {type(state[key]).__name__}")
    model = state["model"]
    if not isinstance(model, Mapping) or not all(isinstance(v, torch.Tensor) for v in model.values()):
        raise CheckpointError(f"checkpoint {path}: 'model' must be a state dict of tensors")
    missing_meta = [k for k in META_KEYS if k not in state["meta"]]
    if missing_meta:
        raise CheckpointError(f"checkpoint {path}: meta lacks {missing_meta}")
    if not isinstance(state.get("epoch", 0), int):
        raise CheckpointError(f"checkpoint {path}: 'epoch' must be an integer, got {state['epoch']!r}")


def load_checkpoint(path: str | os.PathLike, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Return the dict stored in checkpoint ``path`` (tensors on ``map_location``).

    The archive is checked whole first (every member's CRC-32), so a truncated or bit-flipped file is refused
    rather than loaded with wrong weights; then it is unpickled with ``weights_only=True``.

    Raises:
        CheckpointError: naming the path if the file is missing, truncated or corrupt, is not an fcndepth
            checkpoint, lacks ``model``, ``model_config`` or ``meta`` (or a meta key), or one of them has the
            wrong type.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    _check_archive(path)
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # the weights-only unpickler raises many kinds (IndexError, KeyError, ...) on a
        # crafted or damaged pickle; none of them may escape as anything but a bad checkpoint
        raise CheckpointError(f"corrupt or unreadable checkpoint {path}: {type(exc).__name__}: {exc}") from exc
    _check_layout(state, path)
    return state


def _yaml_targets(node: Any, found: dict[str, set[str]]) -> None:
    """Add each ``_target_`` of a yaml's plain content to ``found``, with its arguments that hold a ``_target_``."""
    if isinstance(node, Mapping):
        if isinstance(node.get("_target_"), str):
            nested = {k for k, v in node.items() if isinstance(v, Mapping) and "_target_" in v}
            found.setdefault(node["_target_"], set()).update(nested)
        for value in node.values():
            _yaml_targets(value, found)
    elif isinstance(node, list):
        for value in node:
            _yaml_targets(value, found)


@cache
def allowed_targets(group: str) -> Mapping[str, frozenset[str]]:
    """Return ``{_target_: its arguments that may hold a nested object}`` over the yaml files of ``conf/<group>/``.

    This is the only list of classes a checkpoint may name for ``group`` (``model`` or ``flow``): the folder
    itself, so a new yaml is allowed the day it is added. A nested ``_target_`` is allowed only under an
    argument where a project yaml has one (``backend`` of ``conf/flow/tvl1_cached.yaml``).
    """
    found: dict[str, set[str]] = {}
    for name in options(group):
        _yaml_targets(OmegaConf.to_container(load(group, name), resolve=False), found)
    return MappingProxyType({target: frozenset(nested) for target, nested in found.items()})


def _holds_target(value: Any) -> bool:
    """Return whether ``value`` is, or holds at any depth, a dict with a ``_target_`` key."""
    if isinstance(value, Mapping):
        return "_target_" in value or any(_holds_target(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return any(_holds_target(v) for v in value)
    return False


def _import_class(target: str) -> type:
    module, _, name = target.rpartition(".")
    return getattr(importlib.import_module(module), name)


def build_from_checkpoint_config(config: Any, group: str, source: str | os.PathLike = "model_config",
                                 nested_ok: bool = True) -> Any:
    """Return the object a checkpoint's ``_target_`` + arguments dict describes, built only if it is safe.

    The ``_target_`` must be one of :func:`allowed_targets` for ``group``, every other key a keyword parameter
    of that class's ``__init__``, and no argument may hold a ``_target_`` (except where a project yaml of
    ``conf/<group>/`` nests one: that object is checked the same way and may nest nothing). The class is then
    imported and called with the checked arguments; nothing else from the file is imported or run.

    Args:
        config: the stored dict (``model_config``, or ``meta["flow"]``).
        group: ``model`` or ``flow`` (the ``conf/`` folder whose classes are allowed).
        source: the checkpoint path, for messages.
        nested_ok: whether the arguments where a project yaml nests an object may hold one (False inside one).

    Raises:
        CheckpointError: naming the target and ``source`` for a target outside the list, an argument the class
            does not take, a nested ``_target_``, or an error raised by the constructor.
    """
    what = {"model": "its model", "flow": "its flow backend"}.get(group, f"its {group}")
    allowed = allowed_targets(group)
    target = config.get("_target_") if isinstance(config, Mapping) else None
    if not isinstance(target, str) or target not in allowed:
        shown = target if isinstance(config, Mapping) else config
        raise CheckpointError(
            f"checkpoint {source}: cannot build {what}: _target_ {shown!r} is not one of the project's {group} "
            f"classes (the _target_s of conf/{group}/*.yaml: {', '.join(sorted(allowed))}); refused"
        )
    try:
        cls = _import_class(target)
    except (ImportError, AttributeError) as exc:
        raise CheckpointError(f"checkpoint {source}: cannot build {what}: cannot import {target}: {exc}") from exc
    params = inspect.signature(cls).parameters.values()
    accepted = {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    kwargs = {k: v for k, v in config.items() if k != "_target_"}
    unknown = sorted(str(k) for k in kwargs if k not in accepted)
    if unknown:
        raise CheckpointError(f"checkpoint {source}: cannot build {what}: {target} takes no argument(s) {unknown} "
                              f"(it takes {sorted(accepted)}); refused")
    for key, value in kwargs.items():
        if nested_ok and key in allowed[target] and isinstance(value, Mapping) and "_target_" in value:
            kwargs[key] = build_from_checkpoint_config(value, group, source, nested_ok=False)
        elif _holds_target(value):
            raise CheckpointError(f"checkpoint {source}: cannot build {what}: argument {key!r} of {target} holds a "
                                  "nested _target_, which a checkpoint may not name; refused")
    try:
        return cls(**kwargs)
    except Exception as exc:  # any constructor error (bad value, missing argument): report it against the file
        raise CheckpointError(f"checkpoint {source}: cannot build {what} {target} from {dict(config)}: {exc}") \
            from exc


def build_model_from_config(model_config: Mapping[str, Any], source: str | os.PathLike = "model_config"
                            ) -> torch.nn.Module:
    """Return the model that a ``_target_`` + arguments dict describes, if it names a ``conf/model`` class.

    Raises:
        CheckpointError: naming the target and ``source`` (see :func:`build_from_checkpoint_config`).
    """
    return build_from_checkpoint_config(model_config, "model", source)


def build_flow_from_meta(flow_config: Mapping[str, Any], source: str | os.PathLike = "meta.flow") -> Any:
    """Return the flow backend of a checkpoint's ``meta["flow"]``, if it names a ``conf/flow`` class.

    Raises:
        CheckpointError: naming the target and ``source`` (see :func:`build_from_checkpoint_config`).
    """
    return build_from_checkpoint_config(flow_config, "flow", source)


def load_model(path: str | os.PathLike, device: str | torch.device = "cpu") -> tuple[torch.nn.Module, dict[str, Any]]:
    """Return ``(model, meta)``: the checkpoint's model with its weights, in eval mode on ``device``.

    ``meta`` holds ``inputs``, ``flow_input`` (dict for :meth:`FlowNormalization.from_dict`), ``flow`` (the flow
    config used in training), ``height``, ``width``, ``min_depth_m``, ``max_depth_m``, ``config_hash``,
    ``model_name``, plus ``path`` (this file) and ``epoch``.

    Raises:
        CheckpointError: if the file is missing or corrupt, its stored config names anything but a project model
            class (:func:`build_from_checkpoint_config`) or cannot build it, the weights do not fit that model,
            or the model's inputs differ from ``meta["inputs"]``.
    """
    path = Path(path)
    state = load_checkpoint(path)
    model = build_model_from_config(state["model_config"], path)
    try:
        model.load_state_dict(state["model"])
    except RuntimeError as exc:
        raise CheckpointError(f"checkpoint {path}: weights do not fit the model it names: {exc}") from exc
    meta = dict(state["meta"])
    if getattr(model, "inputs", None) != meta["inputs"]:
        raise CheckpointError(
            f"checkpoint {path}: model takes inputs {getattr(model, 'inputs', None)!r} but meta says {meta['inputs']!r}"
        )
    meta["path"] = str(path)
    meta["epoch"] = int(state.get("epoch", 0))
    model.to(device).eval()
    return model, meta
