"""The KITTI object-benchmark source on the real sample, temporary copies of it, and the label parser."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from torch.utils.data import default_collate

from fcndepth.data.kitti_object import KittiObjectSource
from fcndepth.io.kitti_text import ObjectLabel, read_object_labels
from fcndepth.io.png import read_rgb
from tests.conftest import shared_path

FRAMES = ("000000", "000001", "000002", "000003", "000004", "000005", "000006", "000007")
FOLDERS = ("image_2", "velodyne", "calib", "label_2")
SUFFIX = {"image_2": ".png", "velodyne": ".bin", "calib": ".txt", "label_2": ".txt"}


def _calib_rows(path: Path) -> dict[str, np.ndarray]:
    rows = {}
    for line in path.read_text().splitlines():
        key, sep, rest = line.partition(":")
        if sep and rest.split():
            rows[key.strip()] = np.array(rest.split(), dtype=np.float64)
    return rows


def _reference(frame: str, height: int, width: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Return (camera-2 z, rectified camera-0 z, P2's t_z) maps as ../shared/tools/real_check.py projects.

    P2 · R0_rect · Tr_velo_to_cam with R0 and Tr padded to 4x4; points with z > 0.1; nearest point per pixel.
    real_check stores the rectified camera-0 z; the third homogeneous coordinate of P2 is camera 2's z,
    larger by P2[2, 3] (a few mm) for every point.
    """
    rows = _calib_rows(shared_path("kitti_object", "calib", f"{frame}.txt"))
    P2 = rows["P2"].reshape(3, 4)
    R0 = np.eye(4)
    R0[:3, :3] = rows["R0_rect"].reshape(3, 3)
    Tr = np.eye(4)
    Tr[:3, :4] = rows["Tr_velo_to_cam"].reshape(3, 4)
    pts = np.fromfile(shared_path("kitti_object", "velodyne", f"{frame}.bin"), np.float32).reshape(-1, 4)
    pts = pts[:, :3].astype(np.float64)
    cam = (R0 @ Tr @ np.c_[pts, np.ones(len(pts))].T)[:3].T
    uvw = (P2 @ np.c_[cam, np.ones(len(cam))].T).T
    uvw, cam = uvw[uvw[:, 2] > 0.1], cam[uvw[:, 2] > 0.1]
    u = np.round(uvw[:, 0] / uvw[:, 2]).astype(np.int64)
    v = np.round(uvw[:, 1] / uvw[:, 2]).astype(np.int64)
    inside = (u >= 0) & (u < width) & (v >= 0) & (v < height)
    pixel, w, z = v[inside] * width + u[inside], uvw[inside, 2], cam[inside, 2]
    order = np.lexsort((w, pixel))  # by pixel, nearest first
    pixel, w, z = pixel[order], w[order], z[order]
    first = np.r_[True, pixel[1:] != pixel[:-1]]
    depth_cam2, depth_cam0 = np.zeros(height * width), np.zeros(height * width)
    depth_cam2[pixel[first]] = w[first]
    depth_cam0[pixel[first]] = z[first]
    return depth_cam2.reshape(height, width), depth_cam0.reshape(height, width), float(P2[2, 3])


def _layout(tmp_path: Path, frames: tuple[str, ...] = FRAMES) -> Path:
    """Return a KITTI object folder in tmp_path whose files are links to the sample's (replace one to break it)."""
    root = tmp_path / "kitti_object"
    for folder in FOLDERS:
        (root / folder).mkdir(parents=True)
        for frame in frames:
            name = f"{frame}{SUFFIX[folder]}"
            (root / folder / name).symlink_to(shared_path("kitti_object", folder, name))
    return root


def _replace(link: Path, data: bytes | str) -> None:
    link.unlink()
    if isinstance(data, str):
        link.write_text(data)
    else:
        link.write_bytes(data)


@pytest.fixture(scope="module")
def full_items() -> dict[str, dict]:
    ds = KittiObjectSource(str(shared_path("kitti_object")), gt_resolution="full").dataset("test")
    return {item["name"]: item for item in (ds[i] for i in range(len(ds)))}


class TestProjectionOnTheSample:
    @pytest.mark.parametrize("frame", FRAMES)
    def test_agrees_with_independent_projection_pixel_for_pixel(self, full_items, frame):
        item = full_items[frame]
        h, w = item["full_hw"].tolist()
        cam2, cam0, t_z = _reference(frame, h, w)
        valid = (cam2 > 1e-3) & (cam2 <= 80.0)
        np.testing.assert_array_equal(item["valid_full"][0, :h, :w].numpy(), valid)
        np.testing.assert_allclose(item["depth_full"][0, :h, :w].numpy(), np.where(valid, cam2, 0), rtol=1e-6)
        # real_check's rectified camera-0 z differs by camera 2's offset along z alone.
        np.testing.assert_allclose(item["depth_full"][0, :h, :w].numpy()[valid], cam0[valid] + t_z, rtol=1e-6)
        assert not item["valid_full"][0, h:].any() and not item["valid_full"][0, :, w:].any()
        assert (item["depth_full"][~item["valid_full"]] == 0).all()

    def test_about_4_percent_valid_up_to_80_m(self, full_items):
        for frame, item in full_items.items():
            h, w = item["full_hw"].tolist()
            depth = item["depth_full"][item["valid_full"]]
            assert 0.035 < float(item["valid_full"].sum()) / (h * w) < 0.05, frame
            assert 60.0 < float(depth.max()) <= 80.0, frame
            # The README's 4-80 m; 000003 has a few points at 2.2 m.
            assert float(depth.min()) > (2.0 if frame == "000003" else 4.0), frame

    def test_frame_sizes_and_full_resolution_depth(self, full_items):
        sizes = {f: tuple(item["full_hw"].tolist()) for f, item in full_items.items()}
        assert sizes["000000"] == (370, 1224) and sizes["000006"] == (374, 1238) and sizes["000001"] == (375, 1242)
        item = full_items["000000"]
        assert item["depth"].shape == item["valid"].shape == (1, 370, 1224)
        assert torch.equal(item["depth"][0], item["depth_full"][0, :370, :1224])


class TestItems:
    def test_keys_shapes_dtypes_at_network_resolution(self):
        src = KittiObjectSource(str(shared_path("kitti_object")), gt_resolution="network")
        ds = src.dataset("test")
        assert len(ds) == 8 and src.splits == ("test",) and (src.height, src.width) == (128, 416)
        item = ds[0]
        assert set(item) == {"image_t", "image_prev", "depth", "valid", "K", "has_prev", "name", *src.provides}
        assert item["image_t"].shape == item["image_prev"].shape == (3, 128, 416)
        assert item["image_t"].dtype == torch.float32 and 0 <= item["image_t"].min() <= item["image_t"].max() <= 1
        assert item["depth"].shape == item["valid"].shape == (1, 128, 416) and item["valid"].dtype == torch.bool
        assert item["depth_full"].shape == item["valid_full"].shape == (1, 376, 1242)
        assert item["full_hw"].dtype == torch.int64 and item["full_hw"].tolist() == [370, 1224]
        assert item["K"].shape == (3, 3) and item["K"].dtype == torch.float32
        assert item["has_prev"].dtype == torch.bool and item["has_prev"].shape == () and item["name"] == "000000"
        assert (item["depth"][item["valid"]] > 0).all() and (item["depth"][~item["valid"]] == 0).all()
        # Nearest depth wins on the network grid, and most points keep a pixel of their own.
        full = item["depth_full"][item["valid_full"]]
        assert float(item["depth"][item["valid"]].min()) == pytest.approx(float(full.min()))
        assert 0.7 * len(full) < int(item["valid"].sum()) <= len(full)
        assert "full" in KittiObjectSource("x").describe() and "input" in src.describe()

    def test_intrinsics_scaled_to_the_network_size(self):
        item = KittiObjectSource(str(shared_path("kitti_object"))).dataset("test")[0]
        P2 = _calib_rows(shared_path("kitti_object", "calib", "000000.txt"))["P2"].reshape(3, 4)
        sx, sy = 416 / 1224, 128 / 370
        expected = [
            [P2[0, 0] * sx, 0, (P2[0, 2] + 0.5) * sx - 0.5],
            [0, P2[1, 1] * sy, (P2[1, 2] + 0.5) * sy - 0.5],
            [0, 0, 1],
        ]
        np.testing.assert_allclose(item["K"].numpy(), expected, rtol=1e-6)
        assert float(item["K"][0, 0]) == pytest.approx(707.0493 * 416 / 1224, rel=1e-6)

    def test_image_resized_by_area_and_no_previous_frame(self):
        item = KittiObjectSource(str(shared_path("kitti_object"))).dataset("test")[1]
        image = read_rgb(shared_path("kitti_object", "image_2", "000001.png"))
        ref = cv2.resize(image, (416, 128), interpolation=cv2.INTER_AREA)
        np.testing.assert_allclose(item["image_t"].numpy().transpose(1, 2, 0), ref, atol=1e-6)
        assert not bool(item["has_prev"]) and torch.equal(item["image_prev"], item["image_t"])

    def test_default_collate_stacks_frames_of_three_sizes_at_network_resolution(self):
        ds = KittiObjectSource(str(shared_path("kitti_object")), gt_resolution="network").dataset("test")
        batch = default_collate([ds[i] for i in (0, 1, 6)])
        assert batch["depth"].shape == (3, 1, 128, 416) and batch["depth_full"].shape == (3, 1, 376, 1242)
        assert batch["full_hw"].tolist() == [[370, 1224], [375, 1242], [374, 1238]] and len(batch["name"]) == 3

    def test_frames_select_and_order(self):
        src = KittiObjectSource(str(shared_path("kitti_object")), frames=[2, "000000"])
        ds = src.dataset("test")
        assert ds.stems == ["000002", "000000"] and ds[1]["name"] == "000000" and "2 frames" in src.describe()

    def test_previous_frame_from_prev_2(self, tmp_path):
        root = _layout(tmp_path, ("000001", "000002"))
        (root / "prev_2").mkdir()
        # Frame 000002 stands in for the frame before 000001 (same size): only the wiring is under test.
        (root / "prev_2" / "000001_01.png").symlink_to(shared_path("kitti_object", "image_2", "000002.png"))
        ds = KittiObjectSource(str(root)).dataset("test")
        first, second = ds[0], ds[1]
        assert bool(first["has_prev"]) and torch.equal(first["image_prev"], second["image_t"])
        assert not torch.equal(first["image_prev"], first["image_t"])
        assert not bool(second["has_prev"]) and torch.equal(second["image_prev"], second["image_t"])

    def test_yaml_composes_into_this_source(self, compose_cfg):
        cfg = compose_cfg(["data=kitti_object", f"data.root={shared_path('kitti_object')}", "data.frames=[000003]"])
        src = instantiate(cfg.data)
        assert isinstance(src, KittiObjectSource) and src.gt_resolution == "full" and src.max_depth_m == 80.0
        assert src.prepare() == shared_path("kitti_object") and src.dataset("test").stems == ["000003"]

    @pytest.mark.parametrize(("overrides", "crop", "cap"), [
        ([], "garg", 80.0),  # the KITTI protocol comes with the data
        (["metrics=default"], "none", 200.0),  # the command line still picks another
        (["+experiment=paper_kitti_real", "+experiment/paper_nets=image_40m", "hydra.mode=RUN"], "bottom_half", 40.0),
    ])
    def test_yaml_brings_the_kitti_protocol(self, compose_cfg, overrides, crop, cap):
        cfg = compose_cfg(["data=kitti_object", *overrides])
        assert (cfg.metrics.crop, cfg.metrics.max_depth_m, cfg.metrics.median_scaling) == (crop, cap, False)
        assert compose_cfg([]).metrics.crop == "none"  # the virtual city keeps its own


# One hand-written line of each class, with the values the parser must return (bbox, h w l, x y z, rotation_y).
LABEL_LINES = {
    "Car": "Car 0.00 0 -1.58 587.01 173.33 614.12 200.12 1.65 1.67 3.64 -0.65 1.71 46.70 -1.59",
    "Van": "Van 0.12 1 -2.10 0.00 181.00 120.50 300.25 2.20 1.90 5.10 -12.30 1.80 14.20 -2.80",
    "Truck": "Truck 0.00 0 -1.57 599.41 156.40 629.75 189.25 2.85 2.63 12.34 0.47 1.49 69.44 -1.56",
    "Pedestrian": "Pedestrian 0.00 0 -0.20 712.40 143.00 810.73 307.92 1.89 0.48 1.20 1.84 1.47 8.41 0.01",
    "Person_sitting": "Person_sitting 0.30 2 1.10 300.00 190.00 350.00 260.00 1.10 0.60 0.80 -5.00 1.60 12.00 0.70",
    "Cyclist": "Cyclist 0.00 3 -1.65 676.60 163.95 688.98 193.93 1.86 0.60 2.02 4.59 1.32 45.84 -1.55",
    "Tram": "Tram 0.95 1 3.14 1100.00 120.00 1241.00 250.00 3.50 2.60 14.00 15.20 1.70 20.10 -3.14",
    "DontCare": "DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 -1000 -10",
}


class TestObjectLabels:
    def test_every_field_of_each_class(self, tmp_path):
        path = tmp_path / "000042.txt"
        path.write_text("\n".join(LABEL_LINES.values()) + "\n\n")
        labels = read_object_labels(path)
        assert [lab.type for lab in labels] == list(LABEL_LINES)
        for label, line in zip(labels, LABEL_LINES.values()):
            v = [float(x) for x in line.split()[1:]]
            assert label == ObjectLabel(
                type=line.split()[0],
                truncated=v[0],
                occluded=int(v[1]),
                alpha=v[2],
                bbox=(v[3], v[4], v[5], v[6]),
                dimensions=(v[7], v[8], v[9]),
                location=(v[10], v[11], v[12]),
                rotation_y=v[13],
                score=None,
            )
            assert isinstance(label.occluded, int) and isinstance(label.bbox, tuple)
        van, dont_care = labels[1], labels[-1]
        assert van.truncated == 0.12 and van.occluded == 1 and van.alpha == -2.10
        assert van.bbox == (0.0, 181.0, 120.5, 300.25) and van.dimensions == (2.2, 1.9, 5.1)
        assert van.location == (-12.3, 1.8, 14.2) and van.rotation_y == -2.8
        assert dont_care.occluded == -1 and dont_care.location == (-1000.0, -1000.0, -1000.0)
        assert math.isclose(labels[6].rotation_y, -3.14)

    def test_score_column_and_empty_file(self, tmp_path):
        path = tmp_path / "r.txt"
        path.write_text(LABEL_LINES["Car"] + " 0.875\n")
        assert read_object_labels(path)[0].score == 0.875
        path.write_text("")
        assert read_object_labels(path) == []

    def test_dataset_labels_of_the_sample(self, tmp_path):
        ds = KittiObjectSource(str(shared_path("kitti_object"))).dataset("test")
        lines = shared_path("kitti_object", "label_2", "000001.txt").read_text().splitlines()
        labels = ds.labels(1)
        assert len(labels) == len(lines) == 7 and labels[0].type == "Truck" and labels[0].location[2] == 69.44
        assert [lab.type for lab in labels].count("DontCare") == 4
        root = _layout(tmp_path, ("000001",))
        for link in (root / "label_2").iterdir():
            link.unlink()
        (root / "label_2").rmdir()
        assert KittiObjectSource(str(root)).dataset("test").labels(0) == []

    @pytest.mark.parametrize(
        ("text", "match"),
        [
            ("Car 0.00 0 -1.58 587.01 173.33 614.12 200.12 1.65 1.67 3.64 -0.65 1.71 46.70", r":1: expected 15 fields"),
            (LABEL_LINES["Car"].replace("1.67", "wide"), r":1: field 'width' is not a number: 'wide'"),
            ("\n" + LABEL_LINES["Van"].replace(" 1 ", " 1.5 ", 1), r":2: field 'occluded' must be an integer"),
        ],
    )
    def test_bad_lines_name_file_line_and_field(self, tmp_path, text, match):
        path = tmp_path / "000009.txt"
        path.write_text(text)
        with pytest.raises(ValueError, match=r"000009\.txt" + match):
            read_object_labels(path)

    def test_missing_label_file_of_a_frame(self, tmp_path):
        root = _layout(tmp_path, ("000002",))
        (root / "label_2" / "000002.txt").unlink()
        with pytest.raises(ValueError, match=r"missing label file .*label_2/000002\.txt"):
            KittiObjectSource(str(root)).dataset("test").labels(0)


class TestBadInput:
    def test_missing_calibration_key(self, tmp_path):
        root = _layout(tmp_path, ("000002",))
        link = root / "calib" / "000002.txt"
        text = link.read_text()
        _replace(link, "\n".join(ln for ln in text.splitlines() if not ln.startswith("R0_rect")) + "\n")
        ds = KittiObjectSource(str(root)).dataset("test")
        with pytest.raises(ValueError, match=r"calib/000002\.txt: calibration entry 'R0_rect' missing"):
            ds[0]

    def test_truncated_scan(self, tmp_path):
        root = _layout(tmp_path, ("000002",))
        link = root / "velodyne" / "000002.bin"
        _replace(link, link.read_bytes()[:-3])
        ds = KittiObjectSource(str(root)).dataset("test")
        with pytest.raises(ValueError, match=r"velodyne/000002\.bin: truncated Velodyne scan"):
            ds[0]

    def test_missing_files_listed(self, tmp_path):
        root = _layout(tmp_path, ("000001", "000002"))
        (root / "velodyne" / "000001.bin").unlink()
        (root / "calib" / "000002.txt").unlink()
        with pytest.raises(ValueError, match=r"2 expected files missing(.|\n)*velodyne/000001\.bin(.|\n)*calib/000002"):
            KittiObjectSource(str(root)).dataset("test")
        with pytest.raises(ValueError, match=r"image_2/000042\.png"):
            KittiObjectSource(str(shared_path("kitti_object")), frames=["000042"]).dataset("test")

    def test_missing_folders_and_root(self, tmp_path):
        with pytest.raises(ValueError, match=r"KITTI object folder .*nowhere does not exist"):
            KittiObjectSource(str(tmp_path / "nowhere")).prepare()
        root = _layout(tmp_path, ("000001",))
        for link in (root / "velodyne").iterdir():
            link.unlink()
        (root / "velodyne").rmdir()
        with pytest.raises(ValueError, match=r"kitti_object/velodyne does not exist"):
            KittiObjectSource(str(root)).dataset("test")
        with pytest.raises(ValueError, match="data.root is not set"):
            KittiObjectSource(None).prepare()

    def test_previous_frame_of_another_size(self, tmp_path):
        root = _layout(tmp_path, ("000001",))
        (root / "prev_2").mkdir()
        (root / "prev_2" / "000001_01.png").symlink_to(shared_path("kitti_object", "image_2", "000000.png"))
        with pytest.raises(ValueError, match=r"000001_01\.png: previous frame is 1224x370, .*000001\.png is 1242x375"):
            KittiObjectSource(str(root)).dataset("test")[0]

    def test_bad_options(self):
        with pytest.raises(ValueError, match="data.gt_resolution"):
            KittiObjectSource("x", gt_resolution="half")
        with pytest.raises(ValueError, match="multiple of 16"):
            KittiObjectSource("x", height=100)
        with pytest.raises(ValueError, match="data.frames"):
            KittiObjectSource("x", frames=["000001", 1])
        with pytest.raises(ValueError, match="split 'train'"):
            KittiObjectSource(str(shared_path("kitti_object"))).dataset("train")


def test_frames_of_different_sizes_are_evaluated_one_at_a_time():
    # The shared frames are 1224×370 and 1242×375: at gt_resolution=full their depth maps cannot be stacked,
    # so the evaluation loader takes one frame at a time (a sweep with task.batch_size=8 failed in collate).
    from fcndepth.eval_setup import EvalContext
    from fcndepth.flow.normalize import FlowNormalization

    root = shared_path("kitti_object")
    sizes = set()
    for gt_resolution, batch in (("full", 1), ("network", 8)):
        src = KittiObjectSource(root=str(root), gt_resolution=gt_resolution)
        ctx = EvalContext(ckpt=Path("unused.pt"), model=torch.nn.Identity(), meta={}, name="n",
                          device=torch.device("cpu"), precision="fp32", flow_norm=FlowNormalization(), source=src,
                          folder=None, split="test", dataset=src.dataset("test"), flow_backend=None)
        assert src.frame_sized_truth == (gt_resolution == "full")
        loader = ctx.loader(8)
        assert loader.batch_size == batch
        if gt_resolution == "full":
            sizes = {tuple(b["depth"].shape[-2:]) for b in loader}
    assert len(sizes) > 1  # the shared sample does mix frame sizes
