"""The files ``task=predict`` owns in its run folder: their names, a reused folder, and checking every frame first.

A prediction writes nothing until every frame has been read and every output name is known to be free
(:func:`check_frames`, :func:`output_stems`), so a damaged frame late in a sequence, or two frames whose names
map to one file, leave the run folder as it was. A folder that already holds a prediction's outputs is refused
(:func:`stale_outputs`), naming the folder and the ways on; ``task.overwrite=true`` removes exactly those outputs
(:func:`clear_outputs`), once the frames have passed, and nothing else (Hydra's ``.hydra/``, one's own notes).
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

from fcndepth.errors import ConfigError, DataError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
# Every path the task writes, relative to the run folder: the folders of per-frame PNGs and the single files.
OWNED_FOLDERS = ("depth", "depth_color", "view", "ground")
VIDEO_NAME = "predict.mp4"
OWNED_FILES = ("predictions.csv", "objects.csv", "preview.png", "predict.json", VIDEO_NAME)
# Checked batches up to this size are kept for the prediction instead of being read a second time.
KEEP_CHECKED_BYTES = 256 * 2**20


def frame_stem(name: str) -> str:
    """Return the file stem for an item name (image suffix dropped, unsafe characters replaced by ``_``)."""
    if name.lower().endswith(IMAGE_SUFFIXES):
        name = name.rsplit(".", 1)[0]
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("_") or "frame"


def output_stems(names: Iterable[str]) -> list[str]:
    """Return the output stem of each frame name, in order.

    Raises:
        DataError: naming both items when two of them map to one stem (their files would overwrite each other).
    """
    first: dict[str, str] = {}
    stems = []
    for name in names:
        stem = frame_stem(name)
        if stem in first:
            raise DataError(f"frames {first[stem]!r} and {name!r} of the split map to one output name {stem!r} "
                            "(depth/<name>.png): rename one of them")
        first[stem] = name
        stems.append(stem)
    return stems


def _temporary_leftovers(out: Path) -> list[Path]:
    # What fcndepth.io.atomic.atomic_path leaves of a single file when the process is killed mid-write.
    found = []
    for name in OWNED_FILES:
        stem, suffix = name.rsplit(".", 1)
        found += sorted(out.glob(f".{stem}.*.tmp.{suffix}"))
    return found


def stale_outputs(out: Path) -> list[Path]:
    """Return the outputs of an earlier prediction that ``out`` holds (folders and files the task owns)."""
    paths = [out / name for name in (*OWNED_FOLDERS, *OWNED_FILES)]
    return [p for p in paths if p.exists() or p.is_symlink()] + _temporary_leftovers(out)


def refuse_stale(out: Path, stale: list[Path], overwrite: bool) -> None:
    """Raise ConfigError when ``out`` holds an earlier prediction's outputs and ``overwrite`` is off.

    Raises:
        ConfigError: naming the folder, what it holds and the two ways on.
    """
    if stale and not overwrite:
        held = ", ".join(p.name + ("/" if p.is_dir() else "") for p in stale)
        raise ConfigError(f"{out} already holds the outputs of an earlier prediction ({held}), which this run "
                          "would mix with its own: predict into a new folder with hydra.run.dir=... (or "
                          "paths.output_dir=...), or replace them with task.overwrite=true")


def clear_outputs(stale: list[Path]) -> None:
    """Remove the earlier outputs ``stale`` lists (:func:`stale_outputs`): folders with their files, and files.

    Raises:
        DataError: naming the path that cannot be removed.
    """
    for path in stale:
        try:
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink(missing_ok=True)
        except OSError as exc:
            raise DataError(f"task.overwrite: cannot remove the earlier output {path}: {exc}") from exc


def _batch_bytes(batch: Mapping[str, Any]) -> int:
    return sum(v.numel() * v.element_size() for v in batch.values() if isinstance(v, torch.Tensor))


def check_frames(batches: Iterable[Mapping[str, Any]], on_batch: Callable[[Mapping[str, Any]], Any] | None = None,
                 progress: bool = True,
                 keep_bytes: int = KEEP_CHECKED_BYTES) -> tuple[list[str], list[Mapping[str, Any]] | None]:
    """Return ``(frame names, the batches)`` after reading every batch (and calling ``on_batch`` on each).

    The batches come from the same loader the prediction reads, so each frame goes through the project's
    readers (PNGs checked whole, :func:`fcndepth.io.png.read_rgb`) and is fitted and batched exactly as it will
    be predicted: any frame that cannot be, fails here, before anything is written. Where all of them hold
    less than ``keep_bytes`` of tensors they are returned for the prediction to use, so that a short sequence
    is read once; otherwise the second element is None and the prediction reads them again.

    Raises:
        DataError: from the readers, naming the file.
    """
    names: list[str] = []
    kept: list[Mapping[str, Any]] | None = []
    held = 0
    for batch in tqdm(batches, desc="checking frames", disable=not progress, dynamic_ncols=True, leave=False):
        names += [str(n) for n in batch["name"]]
        if on_batch is not None:
            on_batch(batch)
        if kept is not None:
            held += _batch_bytes(batch)
            if held <= keep_bytes:
                kept.append(batch)
            else:
                kept = None
    return names, kept
