"""KITTI object-benchmark folders as a data source: camera-2 frames, per-frame calibration, LiDAR ground truth.

``instantiate(cfg.data)`` with ``conf/data/kitti_object.yaml`` gives a :class:`KittiObjectSource`. The
layout (``root`` is e.g. the benchmark's ``training`` folder)::

    <root>/image_2/NNNNNN.png       left colour frame (1224-1242 x 370-376 px)
    <root>/velodyne/NNNNNN.bin      float32 N x 4 scan (x, y, z, reflectance)
    <root>/calib/NNNNNN.txt         P0..P3 (3x4), R0_rect (3x3), Tr_velo_to_cam, Tr_imu_to_velo (3x4)
    <root>/label_2/NNNNNN.txt       optional: the objects (:func:`fcndepth.io.kitti_text.read_object_labels`)
    <root>/prev_2/NNNNNN_01.png     optional: the frame before (KITTI's multi-frame release; _02, _03 earlier)

Frames are the stems of ``image_2`` in sorted order, or the ``frames`` given. The scan is projected with
``P2 · R0_rect · Tr_velo_to_cam`` (:mod:`fcndepth.data.lidar`, depth = camera-2 z, nearest point wins);
a pixel is valid where ``1e-3 < z <= max_depth_m``. Items carry the keys of
:class:`fcndepth.data.kitti_raw.KittiRawDataset` with the same meaning: ``depth``/``valid`` at the network
resolution (``gt_resolution="network"``) or the frame's own (``"full"``, the standard protocol: the
evaluator resizes predictions to it; frames of one batch must then share a size, ``task.batch_size=1``),
and always ``depth_full``/``valid_full`` (the frame's map in the top-left corner of a fixed canvas) and
``full_hw``. Where ``prev_2/NNNNNN_01.png`` is absent, ``image_prev`` is a copy of ``image_t`` and
``has_prev`` is False. Labels vary in length, so they stay out of the items: :meth:`KittiObjectDataset.labels`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from fcndepth.data.calib import CameraCalibration
from fcndepth.data.fit import FrameFit
from fcndepth.data.kitti_raw import GT_RESOLUTIONS
from fcndepth.data.lidar import project_to_depth, read_velodyne_bin, velo_to_image_matrix
from fcndepth.errors import ConfigError, DataError
from fcndepth.io.kitti_text import ObjectLabel, calib_matrix, read_kitti_calib, read_object_labels
from fcndepth.io.png import read_rgb

REQUIRED_FOLDERS = ("image_2", "velodyne", "calib")
MIN_DEPTH_M = 1e-3
# Missing files listed in one error before "... and N more".
SHOWN_MISSING = 20


def read_object_calib_matrices(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``P2`` (3, 4), ``R0_rect`` (3, 3) and ``Tr_velo_to_cam`` (3, 4) of an object-benchmark calib file.

    Raises:
        DataError: naming the file and the entry if it is missing or has the wrong number of values.
    """
    calib = read_kitti_calib(path)
    return (calib_matrix(calib, "P2", (3, 4), str(path)), calib_matrix(calib, "R0_rect", (3, 3), str(path)),
            calib_matrix(calib, "Tr_velo_to_cam", (3, 4), str(path)))


def read_object_calibration(path: Path, height: int, width: int) -> CameraCalibration:
    """Return camera 2's calibration from an object-benchmark calib file, for a frame of (height, width).

    Raises:
        DataError: naming the file and the entry if it is missing, lacks ``P2``, ``R0_rect`` or
            ``Tr_velo_to_cam``, or an entry has the wrong number of values.
    """
    P2, R0, tr = read_object_calib_matrices(path)
    return CameraCalibration(
        camera=2,
        P_velo_to_img=velo_to_image_matrix(P2, R0, tr[:, :3], tr[:, 3]),
        K=P2[:, :3].copy(),
        height=height,
        width=width,
        cam_to_cam_path=Path(path),
    )


def _stem(frame: str | int) -> str:
    # YAML and Hydra overrides read 000001 as the integer 1.
    return f"{frame:06d}" if isinstance(frame, int) else str(frame)


class KittiObjectSource:
    """The frames of a KITTI object-benchmark folder as one ``test`` split, with sparse LiDAR ground truth.

    Args:
        root: the folder holding ``image_2/``, ``velodyne/``, ``calib/``; None fails when data is first needed.
        height: network height (multiple of 16).
        width: network width (multiple of 16).
        fit: ``"resize"``, ``"crop_bottom"`` or ``"crop_center"`` (see :mod:`fcndepth.data.fit`).
        max_depth_m: far limit of the ground truth (farther points are invalid), the evaluation cap.
        gt_resolution: ``"network"``: ``depth``/``valid`` at (height, width), brought there like the image;
            ``"full"``: at the frame's own resolution (use ``task.batch_size=1``: frame sizes differ).
        full_height: height of the ``depth_full`` canvas.
        full_width: width of the ``depth_full`` canvas.
        frames: stems (``"000007"``; an integer is taken as the six-digit index) of the frames to use, in
            that order; None takes every ``image_2/*.png`` in sorted order.
        name: the source's name in table captions.

    Raises:
        ConfigError: on an unknown ``fit`` or ``gt_resolution``, a size not a multiple of 16, a non-positive
            ``max_depth_m``, or an empty or repeating ``frames`` list.
    """

    def __init__(
        self,
        root: str | None,
        height: int = 128,
        width: int = 416,
        fit: str = "resize",
        max_depth_m: float = 80.0,
        gt_resolution: str = "full",
        full_height: int = 376,
        full_width: int = 1242,
        frames: list[str | int] | tuple[str | int, ...] | None = None,
        name: str = "kitti_object",
    ) -> None:
        if gt_resolution not in GT_RESOLUTIONS:
            raise ConfigError(f"data.gt_resolution: expected one of {GT_RESOLUTIONS}, got {gt_resolution!r}")
        if not float(max_depth_m) > MIN_DEPTH_M:
            raise ConfigError(f"data.max_depth_m: expected a depth above {MIN_DEPTH_M} m, got {max_depth_m!r}")
        self.frames = None if frames is None else [_stem(f) for f in frames]
        if self.frames is not None and (not self.frames or len(set(self.frames)) != len(self.frames)):
            raise ConfigError(f"data.frames: expected null or distinct frame stems, got {self.frames}")
        self.root = Path(root).expanduser() if root else None
        self.fitter = FrameFit(int(height), int(width), str(fit))
        self.height, self.width = self.fitter.height, self.fitter.width
        self.max_depth_m = float(max_depth_m)
        self.gt_resolution = gt_resolution
        self.full_hw = (int(full_height), int(full_width))
        self.name = name

    @property
    def splits(self) -> tuple[str, ...]:
        """Return ``("test",)``: the folder is one split."""
        return ("test",)

    @property
    def provides(self) -> frozenset[str]:
        """Return the keys every item has beyond the images, K, has_prev and name."""
        return frozenset({"depth", "valid", "depth_full", "valid_full", "full_hw"})

    @property
    def frame_sized_truth(self) -> bool:
        """Return whether ``depth``/``valid`` keep each frame's own size (``gt_resolution="full"``).

        KITTI's frames differ in size (1224-1242 × 370-376 px), so such items cannot be stacked into one
        batch; evaluation loops over them one at a time (:meth:`fcndepth.eval_setup.EvalContext.loader`).
        """
        return self.gt_resolution == "full"

    def describe(self) -> str:
        """Return one line for table captions: layout, frames, ground truth and resolution."""
        frames = "all frames" if self.frames is None else f"{len(self.frames)} frames"
        where = "full" if self.gt_resolution == "full" else "input"
        return (
            f"{self.name} (KITTI object layout, {frames}); GT sparse LiDAR (camera_z, <= {self.max_depth_m:g} m) "
            f"at {where} resolution; input {self.height}x{self.width} by {self.fitter.mode}"
        )

    def prepare(self) -> Path:
        """Return ``root`` after checking that it and its ``image_2/``, ``velodyne/``, ``calib/`` exist.

        Raises:
            ConfigError: if ``root`` is not set.
            DataError: naming the missing folder.
        """
        root = self.require_root()
        if not root.is_dir():
            raise DataError(f"data.root: KITTI object folder {root} does not exist")
        for folder in REQUIRED_FOLDERS:
            if not (root / folder).is_dir():
                raise DataError(
                    f"data.root: {root / folder} does not exist (a KITTI object folder holds "
                    f"{', '.join(f + '/' for f in REQUIRED_FOLDERS)})"
                )
        return root

    def require_root(self) -> Path:
        """Return ``root`` or raise ConfigError saying how to set it."""
        if self.root is None:
            raise ConfigError(
                "data.root is not set: pass data.root=/path/to/kitti_object (the folder holding image_2/, "
                "velodyne/, calib/) or set KITTI_OBJECT_ROOT"
            )
        return self.root

    def stems(self) -> list[str]:
        """Return the stems of the frames used, in order.

        Raises:
            DataError: if ``image_2/`` holds no PNG.
        """
        root = self.prepare()
        if self.frames is not None:
            return list(self.frames)
        stems = sorted(p.stem for p in (root / "image_2").glob("*.png"))
        if not stems:
            raise DataError(f"{root / 'image_2'}: no *.png frames")
        return stems

    def dataset(self, split: str) -> KittiObjectDataset:
        """Return the dataset of split ``split``.

        Raises:
            ConfigError: on a split other than ``test`` or an unset root.
            DataError: listing every required file (image, scan, calibration) that is missing.
        """
        if split not in self.splits:
            raise ConfigError(f"split {split!r}: this source has {self.splits}")
        stems = self.stems()
        missing = [p for s in stems for p in self.frame_paths(s).values() if not p.is_file()]
        if missing:
            shown = "\n  ".join(str(p) for p in missing[:SHOWN_MISSING])
            more = f"\n  ... and {len(missing) - SHOWN_MISSING} more" if len(missing) > SHOWN_MISSING else ""
            raise DataError(f"KITTI object: {len(missing)} expected files missing in {self.root}:\n  {shown}{more}")
        return KittiObjectDataset(self, stems)

    def frame_paths(self, stem: str) -> dict[str, Path]:
        """Return the required files of frame ``stem``: ``image``, ``velodyne``, ``calib`` (need not exist)."""
        root = self.require_root()
        return {
            "image": root / "image_2" / f"{stem}.png",
            "velodyne": root / "velodyne" / f"{stem}.bin",
            "calib": root / "calib" / f"{stem}.txt",
        }

    def ground_truth(self, stem: str, calib: CameraCalibration) -> tuple[np.ndarray, np.ndarray]:
        """Return the frame-resolution ``(depth, valid)`` of ``stem``: its scan projected into camera 2.

        Raises:
            DataError: naming the scan if it is missing, empty, truncated or non-finite.
        """
        points = read_velodyne_bin(self.frame_paths(stem)["velodyne"])
        depth = project_to_depth(points, calib.P_velo_to_img, calib.height, calib.width)
        valid = (depth > MIN_DEPTH_M) & (depth <= self.max_depth_m)
        return np.where(valid, depth, 0.0).astype(np.float32), valid


class KittiObjectDataset(Dataset):
    """The frames of a :class:`KittiObjectSource`; items as in docs/interfaces.md, plus the full-resolution GT."""

    def __init__(self, source: KittiObjectSource, stems: list[str]) -> None:
        self.source = source
        self.stems = stems

    def __len__(self) -> int:
        return len(self.stems)

    def labels(self, i: int) -> list[ObjectLabel]:
        """Return the objects of frame ``i`` from ``label_2/``; empty where the folder has no ``label_2/``.

        Raises:
            DataError: naming the file if ``label_2/`` exists but lacks the frame's file, or a line is malformed.
        """
        folder = self.source.require_root() / "label_2"
        if not folder.is_dir():
            return []
        return read_object_labels(folder / f"{self.stems[i]}.txt")

    def __getitem__(self, i: int) -> dict:
        src, stem = self.source, self.stems[i]
        paths = src.frame_paths(stem)
        image = read_rgb(paths["image"])
        h, w = image.shape[:2]
        fh, fw = src.full_hw
        if h > fh or w > fw:
            raise DataError(f"{paths['image']}: a {h}x{w} frame exceeds data.full_height x data.full_width = {fh}x{fw}")
        calib = read_object_calibration(paths["calib"], h, w)
        prev_path = src.require_root() / "prev_2" / f"{stem}_01.png"
        has_prev = prev_path.is_file()
        prev = read_rgb(prev_path) if has_prev else None
        if prev is not None and prev.shape != image.shape:
            got = f"{prev.shape[1]}x{prev.shape[0]}"
            raise DataError(f"{prev_path}: previous frame is {got}, {paths['image']} is {w}x{h}")
        depth, valid = src.ground_truth(stem, calib)
        fit = src.fitter
        if src.gt_resolution == "full":
            net_depth, net_valid = depth, valid
        else:
            net_depth, net_valid = fit.depth(depth, valid, sparse=True)
        depth_full = np.zeros((1, fh, fw), np.float32)
        valid_full = np.zeros((1, fh, fw), bool)
        depth_full[0, :h, :w] = depth
        valid_full[0, :h, :w] = valid
        image_t = torch.from_numpy(fit.image(image, str(paths["image"])).transpose(2, 0, 1).copy())
        # Without a previous frame the current one stands in for it (fitted once, copied).
        image_prev = (torch.from_numpy(fit.image(prev, str(prev_path)).transpose(2, 0, 1).copy())
                      if prev is not None else image_t.clone())
        return {
            "image_t": image_t,
            "image_prev": image_prev,
            "depth": torch.from_numpy(np.where(net_valid, net_depth, 0.0).astype(np.float32)[None]),
            "valid": torch.from_numpy(net_valid[None].copy()),
            "K": torch.from_numpy(fit.intrinsics(calib.K, h, w).astype(np.float32)),
            "has_prev": torch.tensor(bool(has_prev)),
            "name": stem,
            "depth_full": torch.from_numpy(depth_full),
            "valid_full": torch.from_numpy(valid_full),
            "full_hw": torch.tensor([h, w], dtype=torch.int64),
        }
