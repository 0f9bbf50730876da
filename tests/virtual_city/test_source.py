"""The on-disk set and the Dataset: contract, determinism, resume, damage, bad input."""

from __future__ import annotations

import filecmp
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra.errors import InstantiationException
from hydra.utils import instantiate

from fcndepth.augment.warp import backward_warp, photometric_error
from fcndepth.errors import ConfigError, DataError
from fcndepth.io.kitti_text import read_poses
from fcndepth.io.png import read_depth_png
from fcndepth.virtual_city import classes as C
from fcndepth.virtual_city import source as source_module
from fcndepth.virtual_city.effects import EffectsConfig
from fcndepth.virtual_city.sequence import make_renderer, plan_sequence, render_frames
from fcndepth.virtual_city.source import VirtualCitySource
from fcndepth.virtual_city.writer import COMPLETE, MANIFEST

CONTRACT = {
    "image_t": ((3, 32, 96), torch.float32), "image_prev": ((3, 32, 96), torch.float32),
    "depth": ((1, 32, 96), torch.float32), "valid": ((1, 32, 96), torch.bool), "K": ((3, 3), torch.float32),
    "T_prev_from_t": ((4, 4), torch.float32), "flow_gt": ((2, 32, 96), torch.float32),
    "flow_valid": ((1, 32, 96), torch.bool), "class_id": ((1, 32, 96), torch.int64), "has_prev": ((), torch.bool),
    "instance_id": ((1, 32, 96), torch.int64),
    "road_tilt": ((2,), torch.float32),
}


def small(root: Path, **kw) -> VirtualCitySource:
    args = {"height": 32, "width": 96, "sequences": {"train": 1, "val": 1}, "frames_per_sequence": 2,
            "shadow_texel_m": 1.0}
    args.update(kw)
    return VirtualCitySource(root=str(root), **args)


@pytest.fixture(scope="module")
def prepared(tmp_path_factory) -> VirtualCitySource:
    src = small(tmp_path_factory.mktemp("vc"))
    src.prepare()
    return src


def files_of(folder: Path) -> list[Path]:
    return sorted(p.relative_to(folder) for p in folder.rglob("*") if p.is_file())


class TestContract:
    def test_item_keys_shapes_dtypes(self, prepared):
        ds = prepared.dataset("train")
        assert len(ds) == 2
        item = ds[0]
        assert set(item) == set(CONTRACT) | {"name"}
        for key, (shape, dtype) in CONTRACT.items():
            assert tuple(item[key].shape) == shape, key
            assert item[key].dtype == dtype, key
        assert item["name"] == "train/0000/000001"
        assert float(item["image_t"].min()) >= 0 and float(item["image_t"].max()) <= 1
        sky = item["class_id"] == C.SKY
        assert not item["valid"][sky].any()
        # Objects (primitives) carry an instance id, the ground and the sky none.
        on_object = torch.isin(item["class_id"], torch.tensor(sorted(C.OBSTACLE_CLASSES)))
        assert torch.equal(item["instance_id"] > 0, on_object) and on_object.any()
        assert (item["depth"][~item["valid"]] == prepared.max_depth_m).all()
        assert (item["depth"][item["valid"]] > 0).all()
        assert (item["depth"][item["valid"]] <= prepared.max_depth_m).all()
        batch = torch.utils.data.default_collate([ds[0], ds[1]])
        assert batch["image_t"].shape == (2, 3, 32, 96) and batch["has_prev"].all()

    @pytest.mark.parametrize("kw", [{}, {"height": 16, "width": 48, "render_height": 32, "render_width": 96},
                                    {"width": 64, "render_width": 96, "fit": "crop"}])
    def test_load_reads_only_the_fields_asked_for(self, prepared, kw):
        ds = small(prepared.root, **kw).dataset("train") if kw else prepared.dataset("train")
        full = ds[1]
        assert set(ds.load(1)) == set(full)
        gt = ds.load(1, frozenset())
        assert set(gt) == set(full) - {"image_t", "image_prev", "flow_gt", "flow_valid", "class_id", "instance_id"}
        frames = ds.load(1, frozenset({"frames"}))
        assert set(frames) == set(gt) | {"image_t", "image_prev"}
        for part in (gt, frames, ds.load(1, frozenset({"flow", "class"})), ds.load(1, frozenset({"instance"}))):
            for key, value in part.items():
                assert (value == full[key]) if key == "name" else torch.equal(value, full[key]), key

    def test_load_rejects_an_unknown_field(self, prepared):
        with pytest.raises(ConfigError, match=r"fields: unknown \['depth'\]; expected a subset of \['frames', 'flow', "
                                              r"'class', 'instance'\]"):
            prepared.dataset("train").load(0, frozenset({"frames", "depth"}))

    def test_source_attributes(self, prepared):
        assert prepared.splits == ("train", "val")
        assert prepared.provides == frozenset({"flow_gt", "flow_valid", "T_prev_from_t", "class_id", "instance_id",
                                               "road_tilt"})
        assert (prepared.height, prepared.width, prepared.max_depth_m) == (32, 96, 200.0)
        assert prepared.generator.key() in prepared.describe()
        assert prepared.folder.parent == prepared.root and (prepared.folder / COMPLETE).is_file()
        assert (prepared.folder / "contact_sheet.png").is_file()

    def test_kind_of_reads_the_trajectory(self, prepared):
        train = prepared.dataset("train")
        name = train[1]["name"]
        kind = plan_sequence(prepared.generator, "train", 0).trajectory.kind
        assert train.kind_of(name) == kind in ("car", "drone")
        assert train.kind_of("val/0000/000001") is None and train.kind_of("000001") is None
        assert train.kind_of("train/0007/000001") is None  # no such sequence

    def test_splits_come_from_different_cities(self, prepared):
        seeds = {s: plan_sequence(prepared.generator, s, 0).world.seed for s in prepared.splits}
        assert len(set(seeds.values())) == len(seeds)

    def test_tiny_config_through_hydra(self, compose_cfg):
        cfg = compose_cfg(["data=virtual_city_tiny"])
        src = instantiate(cfg.data)
        assert (src.height, src.width) == (64, 192)
        assert str(src.folder).startswith(cfg.paths.data_dir)


class TestFilesOnDisk:
    def test_poses_round_trip(self, prepared):
        plan = plan_sequence(prepared.generator, "train", 0)
        poses = read_poses(prepared.folder / "train" / "0000" / "poses.txt")
        np.testing.assert_allclose(poses, plan.poses(), atol=1e-9)

    def test_depth_png_round_trip_to_1_256_m(self, prepared):
        g = prepared.generator
        frames = list(render_frames(g, plan_sequence(g, "val", 0)))
        for i, frame in enumerate(frames):
            depth, valid = read_depth_png(prepared.folder / "val" / "0000" / "depth" / f"{i:06d}.png")
            expected = np.isfinite(frame["depth"]) & (frame["depth"] <= g.max_depth_m)
            np.testing.assert_array_equal(valid, expected)
            assert np.abs(depth[valid] - frame["depth"][valid]).max() <= 0.5 / 256 + 1e-6

    def test_same_seed_gives_byte_identical_files(self, prepared, tmp_path):
        again = small(tmp_path)
        again.prepare()
        a, b = prepared.folder, again.folder
        assert a.name == b.name and files_of(a) == files_of(b)
        _, mismatch, errors = filecmp.cmpfiles(a, b, [str(p) for p in files_of(a)], shallow=False)
        assert not mismatch and not errors

    def test_other_seed_other_folder(self, prepared, tmp_path):
        assert small(tmp_path, seed=1).folder.name != prepared.folder.name


class TestResumeAndDamage:
    def test_interrupted_prepare_never_looks_complete(self, tmp_path, monkeypatch):
        src = small(tmp_path, sequences={"train": 2})
        real = source_module.render_frames

        def dying(cfg, plan, device="cpu"):
            for i, frame in enumerate(real(cfg, plan, device)):
                if plan.index == 1 and i == 1:
                    raise KeyboardInterrupt
                yield frame

        monkeypatch.setattr(source_module, "render_frames", dying)
        with pytest.raises(KeyboardInterrupt):
            src.prepare()
        assert not (src.folder / COMPLETE).exists() and not src.is_complete()
        assert (src.folder / "train" / "0000" / MANIFEST).is_file()
        assert not (src.folder / "train" / "0001" / MANIFEST).exists()
        strict = small(tmp_path, sequences={"train": 2}, auto_prepare=False)
        with pytest.raises(DataError, match="task=prepare"):
            strict.dataset("train")
        monkeypatch.setattr(source_module, "render_frames", real)
        kept = (src.folder / "train" / "0000" / "image" / "000000.png").stat().st_mtime_ns
        src.prepare()
        assert src.is_complete()
        assert (src.folder / "train" / "0000" / "image" / "000000.png").stat().st_mtime_ns == kept
        assert len(src.dataset("train")) == 4

    def test_truncated_file_is_named_then_repaired(self, tmp_path):
        src = small(tmp_path, sequences={"train": 1})
        src.prepare()
        image = src.folder / "train" / "0000" / "image" / "000002.png"
        good = image.read_bytes()
        image.write_bytes(good[: len(good) // 2])
        strict = small(tmp_path, sequences={"train": 1}, auto_prepare=False)
        with pytest.raises(DataError, match=r"000002.png: \d+ bytes, the manifest records \d+ \(truncated"):
            strict.dataset("train")
        src.prepare()
        assert image.read_bytes() == good

    def test_corrupt_file_read_error_names_it(self, tmp_path):
        src = small(tmp_path, sequences={"train": 1})
        src.prepare()
        flow = src.folder / "train" / "0000" / "flow" / "000001.png"
        flow.write_bytes(b"not a png at all")
        ds = source_module.VirtualCityDataset(src.folder, "train", 1, 2, 32, 96, 200.0)
        with pytest.raises(DataError, match="000001.png"):
            ds[0]


class TestBadInput:
    def test_unknown_world_option(self, tmp_path):
        with pytest.raises(ConfigError, match=r"world: unknown option\(s\) \['bogus'\]"):
            small(tmp_path, world={"bogus": 1})

    def test_unknown_top_level_option_through_hydra(self, compose_cfg):
        cfg = compose_cfg(["data=virtual_city_tiny", "+data.bogus=1"])
        with pytest.raises(InstantiationException, match="bogus"):
            instantiate(cfg.data)

    def test_bad_effect_value(self, tmp_path):
        with pytest.raises(ConfigError, match="effects.haze_prob"):
            small(tmp_path, effects={"haze_prob": 2.0})

    def test_impossible_resolution(self, tmp_path):
        with pytest.raises(ConfigError, match="resolution"):
            small(tmp_path, render_height=4)

    @pytest.mark.parametrize("size", [(30, 96), (32, 0), (8, 32)])
    def test_item_size_not_a_multiple_of_16(self, tmp_path, size):
        with pytest.raises(ConfigError, match="multiples of 16"):
            small(tmp_path, height=size[0], width=size[1])

    def test_unknown_split(self, prepared):
        with pytest.raises(ConfigError, match="split 'test' unknown"):
            prepared.dataset("test")

    def test_unwritable_folder(self, tmp_path):
        blocker = tmp_path / "a_file"
        blocker.write_text("x")
        with pytest.raises(DataError, match="cannot create the dataset folder"):
            small(blocker / "sub").prepare()


class TestResolution:
    def test_resize_scales_intrinsics_and_flow(self, prepared):
        full = prepared.dataset("train")[0]
        half = small(prepared.root, height=16, width=48, render_height=32, render_width=96).dataset("train")[0]
        K, K2 = full["K"].double(), half["K"].double()
        assert torch.allclose(K2[0, 0], K[0, 0] / 2) and torch.allclose(K2[1, 1], K[1, 1] / 2)
        assert torch.allclose(K2[0, 2], (K[0, 2] + 0.5) / 2 - 0.5)
        assert torch.allclose(K2[1, 2], (K[1, 2] + 0.5) / 2 - 0.5)
        assert half["flow_gt"].shape == (2, 16, 48)
        # torch nearest resampling picks source pixel (2i, 2j) for target (i, j) at scale 1/2.
        np.testing.assert_allclose(half["flow_gt"].numpy(), full["flow_gt"][:, ::2, ::2].numpy() / 2,
                                   atol=1e-6)
        assert torch.equal(half["class_id"], full["class_id"][:, ::2, ::2])

    def test_crop_keeps_pixels_and_shifts_intrinsics(self, prepared):
        full = prepared.dataset("train")[0]
        crop = small(prepared.root, width=64, render_width=96, fit="crop").dataset("train")[0]
        assert torch.equal(crop["image_t"], full["image_t"][:, :, 16:80])
        assert torch.equal(crop["flow_gt"], full["flow_gt"][:, :, 16:80])
        assert torch.allclose(crop["K"][0, 2], full["K"][0, 2] - 16)

    def test_unknown_fit(self, tmp_path):
        with pytest.raises(ConfigError, match="data.fit"):
            small(tmp_path, fit="stretch")


CONF_DATA = Path(__file__).resolve().parents[2] / "conf" / "data"


@pytest.mark.parametrize("name", sorted(p.stem for p in CONF_DATA.glob("virtual_city*.yaml")))
def test_every_virtual_city_yaml_instantiates(compose_cfg, name):
    cfg = compose_cfg([f"data={name}"])
    src = instantiate(cfg.data)
    assert isinstance(src, VirtualCitySource)
    assert src.height % 16 == 0 and src.width % 16 == 0
    assert set(src.splits) == {"train", "val", "test"}
    assert len(src.generator.key()) == 12


@pytest.mark.slow
def test_two_workers_write_the_same_files(prepared, tmp_path):
    parallel = small(tmp_path, workers=2)
    parallel.prepare()
    names = [str(p) for p in files_of(prepared.folder)]
    assert files_of(parallel.folder) == files_of(prepared.folder)
    _, mismatch, errors = filecmp.cmpfiles(prepared.folder, parallel.folder, names, shallow=False)
    assert not mismatch and not errors


@pytest.mark.slow
def test_flow_from_disk_reproduces_frame_t(tmp_path):
    # End to end through the PNG files at 128 x 416: clean frames (no effects), flow quantised to 1/64 px.
    src = small(tmp_path, height=128, width=416, sequences={"train": 2}, frames_per_sequence=2,
                effects=dict(vars(EffectsConfig.none())), drone_fraction=0.5)
    ds = src.dataset("train")
    batch = torch.utils.data.default_collate([ds[i] for i in range(len(ds))])
    mask = batch["flow_valid"]
    assert mask.float().mean() > 0.6
    warped = backward_warp(batch["image_prev"], batch["flow_gt"])
    err_gt = photometric_error(batch["image_t"], warped, mask)
    err_zero = photometric_error(batch["image_t"], batch["image_prev"], mask)
    # At the default resolution texture aliasing leaves about a fifth of the zero-flow error (0.17-0.25 here).
    assert (err_gt < 0.3 * err_zero).all(), (err_gt, err_zero)


def test_motion_blur_is_the_mean_of_subframes(tmp_path):
    fx = dict(vars(EffectsConfig.none()))
    fx.update(motion_blur_prob=1.0, motion_blur_subframes=3, motion_blur_exposure=(0.5, 0.5))
    g = small(tmp_path, sequences={"train": 1}, frames_per_sequence=1, effects=fx).generator
    plan = plan_sequence(g, "train", 0)
    frames = list(render_frames(g, plan))
    renderer = make_renderer(g, plan)
    K = torch.as_tensor(plan.K, dtype=torch.float32)
    subs = [renderer.render(K, torch.as_tensor(plan.trajectory.pose((1 - 0.5 * k / 2) / g.fps),
                                                dtype=torch.float32)).rgb for k in range(3)]
    expected = torch.stack(subs).mean(0).clamp(0, 1).numpy()
    np.testing.assert_allclose(frames[1]["rgb"], expected, atol=1e-5)
    sharp = renderer.render(K, torch.as_tensor(plan.trajectory.pose(1 / g.fps), dtype=torch.float32))
    assert np.abs(frames[1]["rgb"] - sharp.rgb.numpy()).mean() > 1e-3
    np.testing.assert_array_equal(frames[1]["depth"], sharp.depth.numpy())
