"""Where every file of a KITTI raw frame lives, what is missing, and the frame's ground truth.

The KITTI raw layout (``root`` = the folder holding the date folders)::

    <root>/<date>/calib_cam_to_cam.txt
    <root>/<date>/calib_velo_to_cam.txt
    <root>/<date>/<date>_drive_<nnnn>_sync/image_02/data/<index:010d>.png     (image_03 for 'r' frames)
    <root>/<date>/<date>_drive_<nnnn>_sync/velodyne_points/data/<index:010d>.bin

The depth benchmark's annotated maps (``annotated_root`` = the ``data_depth_annotated`` folder)::

    <annotated_root>/{train,val}/<date>_drive_<nnnn>_sync/proj_depth/groundtruth/image_02/<index:010d>.png

Exported ground truth (``task=prepare``) mirrors that form under the cache folder::

    <cache>/<date>_drive_<nnnn>_sync/proj_depth/<kind tag>/image_02/<index:010d>.png
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from fcndepth.data.calib import CAM_TO_CAM, VELO_TO_CAM, CameraCalibration
from fcndepth.data.splits import SplitEntry
from fcndepth.errors import DataError
from fcndepth.io.png import image_size

ANNOTATED_SUBSETS = ("train", "val", "")


@dataclass(frozen=True)
class FrameFiles:
    """The files of one split entry (paths need not exist)."""

    image: Path
    image_prev: Path
    velodyne: Path
    cam_to_cam: Path
    velo_to_cam: Path


def frame_files(root: str | os.PathLike, entry: SplitEntry) -> FrameFiles:
    """Return the paths of the frame ``entry`` names under the KITTI raw folder ``root``."""
    drive = Path(root) / entry.drive
    cam = f"image_0{entry.camera}"
    date = Path(root) / entry.date
    return FrameFiles(
        image=drive / cam / "data" / f"{entry.index:010d}.png",
        image_prev=drive / cam / "data" / f"{entry.index - 1:010d}.png",
        velodyne=drive / "velodyne_points" / "data" / f"{entry.index:010d}.bin",
        cam_to_cam=date / CAM_TO_CAM,
        velo_to_cam=date / VELO_TO_CAM,
    )


def annotated_path(annotated_root: str | os.PathLike, entry: SplitEntry) -> Path:
    """Return the existing annotated depth PNG of ``entry`` (train, val or flat layout), else the train path."""
    drive = entry.drive.split("/", 1)[1]
    rel = Path(drive) / "proj_depth" / "groundtruth" / f"image_0{entry.camera}" / f"{entry.index:010d}.png"
    candidates = [Path(annotated_root) / sub / rel for sub in ANNOTATED_SUBSETS]
    return next((p for p in candidates if p.is_file()), candidates[0])


def exported_path(cache: str | os.PathLike, entry: SplitEntry, tag: str) -> Path:
    """Return where ``task=prepare`` stores the ground truth of kind ``tag`` for ``entry``."""
    drive = entry.drive.split("/", 1)[1]
    return Path(cache) / drive / "proj_depth" / tag / f"image_0{entry.camera}" / f"{entry.index:010d}.png"


def required_files(
    root: str | os.PathLike, entry: SplitEntry, need_velodyne: bool, annotated_root: str | os.PathLike | None
) -> list[Path]:
    """Return the files a frame cannot do without (the previous frame is optional)."""
    files = frame_files(root, entry)
    need = [files.cam_to_cam, files.velo_to_cam, files.image]
    if need_velodyne:
        need.append(files.velodyne)
    if annotated_root is not None:
        need.append(annotated_path(annotated_root, entry))
    return need


def find_missing(
    root: str | os.PathLike,
    entries: list[SplitEntry],
    need_velodyne: bool,
    annotated_root: str | os.PathLike | None = None,
) -> list[tuple[SplitEntry, Path]]:
    """Return ``(entry, path)`` for every required file that does not exist, in split order, without repeats."""
    seen: set[Path] = set()
    missing = []
    for entry in entries:
        for path in required_files(root, entry, need_velodyne, annotated_root):
            if path not in seen:
                seen.add(path)
                if not path.is_file():
                    missing.append((entry, path))
    return missing


def missing_report(missing: list[tuple[SplitEntry, Path]], source: str) -> str:
    """Return a text report of missing files: a header, then one ``path  (frame name)`` a line."""
    frames = {e.name for e, _ in missing}
    lines = [f"# {len(missing)} expected files missing, affecting {len(frames)} frames of {source}"]
    lines += [f"{p}  ({e.name})" for e, p in missing]
    return "\n".join(lines) + "\n"


def raise_if_missing(missing: list[tuple[SplitEntry, Path]], source: str, report: Path | None = None) -> None:
    """Raise DataError listing the first missing files (and where the full list was written), if any."""
    if not missing:
        return
    shown = "\n  ".join(str(p) for _, p in missing[:20])
    more = f"\n  ... and {len(missing) - 20} more" if len(missing) > 20 else ""
    where = f"\nfull list in {report}" if report is not None else ""
    frames = len({e.name for e, _ in missing})
    raise DataError(
        f"KITTI raw: {len(missing)} expected files missing ({frames} frames of {source}):\n  {shown}{more}{where}"
    )


def check_image_size(path: Path, calib: CameraCalibration) -> None:
    """Raise DataError if the image at ``path`` is not of the size its calibration's ``S_rect`` gives.

    Reads only the PNG header.
    """
    height, width = image_size(path)
    if (height, width) != (calib.height, calib.width):
        raise DataError(
            f"{path}: image is {width}x{height}, but S_rect_0{calib.camera} in {calib.cam_to_cam_path} "
            f"says {calib.width}x{calib.height}"
        )
