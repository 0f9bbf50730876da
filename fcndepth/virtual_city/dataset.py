"""The PyTorch Dataset over a generated virtual-city folder (the batch of DESIGN.md / docs/interfaces.md).

Items are the frames that have a previous frame (every frame but each sequence's lead-in frame 0), so
``has_prev`` is always True and the flow ground truth always exists. Where the requested resolution
differs from the rendered one, the frame is first centre-cropped to the requested aspect ratio
(``fit="crop"``) or not (``fit="resize"``), then resized; K and the flow follow.

Depth is camera z in metres; ``valid`` is False on sky and beyond ``max_depth_m``, where ``depth`` holds
``max_depth_m`` (sky is "as far as the ground truth goes", never 0, so a log of it is finite).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import Dataset

from fcndepth.errors import ConfigError, DataError
from fcndepth.io.flow_files import read_kitti_flow_png
from fcndepth.io.kitti_text import calib_matrix, read_kitti_calib, read_poses
from fcndepth.io.png import read_depth_png, read_rgb, read_uint8_png
from fcndepth.models.vertical import road_tilt_from_pose
from fcndepth.virtual_city.instances import read_instance_png
from fcndepth.virtual_city.writer import frame_file

FITS = ("resize", "crop")
#: The optional parts of an item (:meth:`VirtualCityDataset.load`).
OPTIONAL_FIELDS = ("frames", "flow", "class", "instance")
ALL_FIELDS = frozenset(OPTIONAL_FIELDS)
#: The trajectory kinds :mod:`fcndepth.virtual_city.trajectory` makes (``meta.json``'s ``trajectory.kind``).
TRAJECTORY_KINDS = ("car", "drone")


def crop_box(src_h: int, src_w: int, dst_h: int, dst_w: int, fit: str) -> tuple[int, int, int, int]:
    """Return (top, left, height, width) of the source region that maps onto a dst_h × dst_w item."""
    if fit not in FITS:
        raise ConfigError(f"fit: expected one of {FITS}, got {fit!r}")
    if fit == "resize":
        return 0, 0, src_h, src_w
    if src_w * dst_h > dst_w * src_h:  # source is wider: crop columns
        w = max(1, round(src_h * dst_w / dst_h))
        return 0, (src_w - w) // 2, src_h, w
    h = max(1, round(src_w * dst_h / dst_w))
    return (src_h - h) // 2, 0, h, src_w


def adjust_intrinsics(K: np.ndarray, box: tuple[int, int, int, int], dst_h: int, dst_w: int) -> np.ndarray:
    """Return K for the item after cropping ``box`` = (top, left, h, w) and resizing to dst_h × dst_w.

    Pixel centres sit at integer coordinates, so a resize by s maps u to (u + 0.5) s - 0.5.
    """
    top, left, h, w = box
    sx, sy = dst_w / w, dst_h / h
    K2 = K.astype(np.float64).copy()
    K2[0, 0] *= sx
    K2[1, 1] *= sy
    K2[0, 2] = (K[0, 2] - left + 0.5) * sx - 0.5
    K2[1, 2] = (K[1, 2] - top + 0.5) * sy - 0.5
    return K2


class VirtualCityDataset(Dataset):
    """Frames of one split of a generated folder.

    Args:
        folder: the dataset folder (``VirtualCitySource.prepare()`` returns it).
        split: a split name present in the folder.
        sequences: how many sequences the split holds.
        frames_per_sequence: items per sequence (frames 1..frames_per_sequence).
        height, width: item resolution.
        max_depth_m: far limit of valid depth.
        fit: ``resize`` or ``crop`` (see the module docstring).
    """

    def __init__(self, folder: str | Path, split: str, sequences: int, frames_per_sequence: int, height: int,
                 width: int, max_depth_m: float, fit: str = "resize") -> None:
        self.folder = Path(folder)
        self.split = split
        self.height, self.width = int(height), int(width)
        self.max_depth_m = float(max_depth_m)
        if fit not in FITS:
            raise ConfigError(f"fit: expected one of {FITS}, got {fit!r}")
        self.fit = fit
        self.seq_dirs = [self.folder / split / f"{i:04d}" for i in range(sequences)]
        self.frames_per_sequence = int(frames_per_sequence)
        self._calib: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._kinds: dict[int, str] = {}

    def __len__(self) -> int:
        return len(self.seq_dirs) * self.frames_per_sequence

    def _seq(self, s: int) -> tuple[np.ndarray, np.ndarray]:
        if s not in self._calib:
            d = self.seq_dirs[s]
            K = calib_matrix(read_kitti_calib(d / "calib.txt"), "K", (3, 3), str(d / "calib.txt"))
            poses = read_poses(d / "poses.txt")
            if len(poses) != self.frames_per_sequence + 1:
                raise DataError(f"{d / 'poses.txt'}: {len(poses)} poses, expected {self.frames_per_sequence + 1}")
            self._calib[s] = (K, poses)
        return self._calib[s]

    def __getitem__(self, index: int) -> dict:
        return self.load(index)

    def kind_of(self, name: str) -> str | None:
        """Return the trajectory kind (``car`` or ``drone``) of the item called ``name`` (``split/ssss/ffffff``).

        It is read from the sequence's ``meta.json``; None for a name of another split or form.

        Raises:
            DataError: naming ``meta.json`` if it is unreadable, or names a kind outside :data:`TRAJECTORY_KINDS`.
        """
        parts = str(name).split("/")
        if len(parts) != 3 or parts[0] != self.split or not parts[1].isdigit():
            return None
        s = int(parts[1])
        if not 0 <= s < len(self.seq_dirs):
            return None
        if s not in self._kinds:
            path = self.seq_dirs[s] / "meta.json"
            try:
                kind = json.loads(path.read_text(encoding="utf-8"))["trajectory"]["kind"]
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise DataError(f"{path}: cannot read the trajectory kind ({exc})") from exc
            # A flipped bit leaves valid JSON naming another kind ("cas"): a group of its own in every table.
            if kind not in TRAJECTORY_KINDS:
                raise DataError(f"{path}: trajectory kind {kind!r} is not one of {', '.join(TRAJECTORY_KINDS)} "
                                "(a corrupt file?)")
            self._kinds[s] = kind
        return self._kinds[s]

    def load(self, index: int, fields: frozenset[str] = ALL_FIELDS) -> dict:
        """Return item ``index`` with the optional parts in ``fields`` (default: all of :data:`OPTIONAL_FIELDS`).

        ``frames`` (``image_t``, ``image_prev``), ``flow`` (``flow_gt``, ``flow_valid``), ``class`` (``class_id``)
        and ``instance`` (``instance_id``, :mod:`fcndepth.virtual_city.instances`) are read only when asked for;
        depth, validity, intrinsics, pose, ``has_prev`` and ``name`` always are. An evaluation of frames read
        elsewhere (KITTI-C folders) needs none of them, an obstacle evaluation the class and instance maps, a
        sweep with computed flow only the frames: each costs PNG decoding (frames 4.5 ms, flow 2.8 ms, class
        0.6 ms of 9.2 at 128x416).

        Raises:
            IndexError: for an index outside the split.
            ConfigError: for an unknown field.
            DataError: when the files of the item disagree in size.
        """
        if not 0 <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} items of split {self.split!r}")
        unknown = set(fields) - set(OPTIONAL_FIELDS)
        if unknown:
            raise ConfigError(f"fields: unknown {sorted(unknown)}; expected a subset of {list(OPTIONAL_FIELDS)}")
        s, i = divmod(index, self.frames_per_sequence)
        i += 1
        d = self.seq_dirs[s]
        K, poses = self._seq(s)
        depth, valid = read_depth_png(frame_file(d, "depth", i))
        src_h, src_w = depth.shape[:2]
        arrays: dict[str, np.ndarray] = {}
        if "frames" in fields:
            arrays["image"] = read_rgb(frame_file(d, "image", i))
            arrays["image_prev"] = read_rgb(frame_file(d, "image", i - 1))
        if "flow" in fields:
            arrays["flow"], arrays["flow_valid"] = read_kitti_flow_png(frame_file(d, "flow", i))
        if "class" in fields:
            arrays["class"] = read_uint8_png(frame_file(d, "class", i))
        if "instance" in fields:
            arrays["instance"] = read_instance_png(frame_file(d, "instance", i))
        for name, arr in arrays.items():
            if arr.shape[:2] != (src_h, src_w):
                kind = {"image_prev": "image", "flow_valid": "flow"}.get(name, name)
                frame = i - 1 if name == "image_prev" else i
                raise DataError(f"{frame_file(d, kind, frame)}: size {arr.shape[:2]} differs from the depth map's "
                                f"{(src_h, src_w)}")
        valid &= depth <= self.max_depth_m
        T_prev_from_t = np.linalg.inv(poses[i - 1]) @ poses[i]
        box = crop_box(src_h, src_w, self.height, self.width, self.fit)
        K2 = adjust_intrinsics(K, box, self.height, self.width)
        top, left, h, w = box
        sl = (slice(top, top + h), slice(left, left + w))
        t = lambda a: torch.from_numpy(np.ascontiguousarray(a))  # noqa: E731
        resize = (h, w) != (self.height, self.width)
        size = (self.height, self.width)
        depth_t = t(depth[sl])[None]
        valid_t = t(valid[sl])[None]
        if resize:
            depth_t = F.interpolate(depth_t[None], size, mode="nearest")[0]
            valid_t = F.interpolate(valid_t[None].float(), size, mode="nearest")[0] > 0.5
        depth_t = torch.where(valid_t, depth_t, torch.full_like(depth_t, self.max_depth_m))
        item: dict = {}
        if "frames" in fields:
            for key, name in (("image_t", "image"), ("image_prev", "image_prev")):
                image = t(arrays[name][sl]).permute(2, 0, 1)
                if resize:
                    image = F.interpolate(image[None], size, mode="bilinear", align_corners=False, antialias=True)[0]
                item[key] = image.clamp(0, 1).float()
        item.update({
            "depth": depth_t.float(),
            "valid": valid_t,
            "K": torch.from_numpy(K2.astype(np.float32)),
            "T_prev_from_t": torch.from_numpy(T_prev_from_t.astype(np.float32)),
            # The camera's roll and pitch over the road, for a vertical world's tilt head (trainer.tilt_weight).
            "road_tilt": road_tilt_from_pose(torch.from_numpy(poses[i])).float(),
        })
        if "flow" in fields:
            flow_t = t(arrays["flow"][sl]).permute(2, 0, 1)
            fvalid_t = t(arrays["flow_valid"][sl])[None]
            if resize:
                scale = torch.tensor([self.width / w, self.height / h]).view(2, 1, 1)
                flow_t = F.interpolate(flow_t[None], size, mode="nearest")[0] * scale
                fvalid_t = F.interpolate(fvalid_t[None].float(), size, mode="nearest")[0] > 0.5
            item["flow_gt"] = flow_t.float()
            item["flow_valid"] = fvalid_t
        if "class" in fields:
            cls_t = t(arrays["class"][sl].astype(np.int64))[None]
            if resize:
                cls_t = F.interpolate(cls_t[None].float(), size, mode="nearest")[0].long()
            item["class_id"] = cls_t
        if "instance" in fields:
            ids_t = t(arrays["instance"][sl])[None]
            if resize:
                ids_t = F.interpolate(ids_t[None].float(), size, mode="nearest")[0].long()
            item["instance_id"] = ids_t
        item["has_prev"] = torch.tensor(True)
        item["name"] = f"{self.split}/{s:04d}/{i:06d}"
        return item

