"""Every backend in conf/flow: the interface, the sign/grid convention, and recovery of known motions."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from fcndepth.augment.warp import backward_warp, photometric_error
from fcndepth.errors import ConfigError
from fcndepth.flow.base import check_source_for, to_gray_uint8
from fcndepth.flow.dis import DISFlow
from fcndepth.flow.gt import GroundTruthFlow
from fcndepth.flow.registry import build_backend, known_backends
from fcndepth.flow.synthetic import rotation_flow, textured_image, translation_flow, warp_pair
from fcndepth.flow.tvl1 import TVL1Flow
from fcndepth.flow.zero import ZeroFlow
from fcndepth.io.flow_files import read_flo
from fcndepth.io.png import read_rgb
from tests.conftest import shared_path

# Backends that compute flow from the frames (gt reads the batch; zero has no motion to find).
COMPUTED = [n for n in known_backends() if n not in ("gt", "zero")]
FAST_TVL1 = {"num_warp": 3, "num_iter": 10}
# EPE bounds (px) on the synthetic motions below. Ultrafast DIS matches 8 px patches at a quarter of the
# resolution without variational refinement, so it is coarse (measured 0.15-0.5 px); TV-L1 is near exact.
MAX_EPE_PX = {"dis": 0.6, "dis_fast": 0.4, "dis_medium": 0.12, "tvl1": 0.05, "tvl1_cached": 0.05}


@pytest.fixture(params=known_backends())
def backend_name(request):
    return request.param


def build(name, tmp_path):
    return build_backend(name, {"paths": {"cache_dir": str(tmp_path / "cache")}})


def exact_batch(image_t, flow):
    return {"flow_gt": flow, "flow_valid": torch.ones_like(flow[:, :1], dtype=torch.bool), "image_t": image_t}


def interior_epe(flow, truth, margin=12):
    err = (flow - truth).norm(dim=1)[:, margin:-margin, margin:-margin]
    return float(err.mean())


def rubberwhale(scale=1.0):
    """Return (frame10, frame11, gt flow frame10 -> frame11 as (1, 2, H, W), valid (1, 1, H, W))."""
    load = [read_rgb(shared_path("middlebury_flow", f"RubberWhale{i}.png")) for i in (1, 2)]
    f10, f11 = (torch.from_numpy(x).permute(2, 0, 1)[None].contiguous() for x in load)
    flow, valid = read_flo(shared_path("middlebury_flow", "RubberWhale.flo"))
    flow = torch.from_numpy(flow).permute(2, 0, 1)[None]
    valid = torch.from_numpy(valid)[None, None]
    if scale != 1.0:
        size = (round(f10.shape[2] * scale), round(f10.shape[3] * scale))
        f10, f11 = (F.interpolate(x, size=size, mode="area") for x in (f10, f11))
        flow = torch.where(valid, flow, 0.0)
        flow = F.interpolate(flow, size=size, mode="area") * scale
        valid = F.interpolate(valid.float(), size=size, mode="area") > 0.999
    return f10, f11, flow, valid


class TestInterface:
    def test_smoke_and_cardinality(self, backend_name, tmp_path):
        backend = build(backend_name, tmp_path)
        prev = textured_image(32, 48, seed=1).repeat(2, 1, 1, 1)
        truth = translation_flow(32, 48, 1.0, 0.0).repeat(2, 1, 1, 1)
        image_t, _ = warp_pair(prev, truth)
        flow = backend(image_t, prev, exact_batch(image_t, truth))
        assert flow.shape == (2, 2, 32, 48)
        assert flow.dtype == torch.float32 and flow.device == image_t.device
        assert torch.isfinite(flow).all()
        assert isinstance(backend.name, str) and backend.name
        assert backend.needs_batch == (backend_name == "gt")

    def test_noncontiguous_and_grayscale(self, backend_name, tmp_path):
        backend = build(backend_name, tmp_path)
        prev = textured_image(32, 48, seed=2)
        truth = translation_flow(32, 48, -1.0, 0.5)
        image_t, _ = warp_pair(prev, truth)
        batch = exact_batch(image_t, truth)
        ref = backend(image_t, prev, batch)
        nc_t, nc_prev = (x.permute(0, 2, 3, 1).contiguous().permute(0, 3, 1, 2) for x in (image_t, prev))
        assert not nc_t.is_contiguous()
        torch.testing.assert_close(backend(nc_t, nc_prev, batch), ref)
        gray = backend(image_t.mean(1, keepdim=True), prev.mean(1, keepdim=True), batch)
        assert gray.shape == ref.shape

    def test_config_key_is_stable_and_tracks_settings(self, backend_name, tmp_path):
        a, b = build(backend_name, tmp_path), build(backend_name, tmp_path)
        assert a.config_key() == b.config_key()
        assert len(a.config_key()) == 16
        # Different settings, different keys (a cached backend shares the key of the one it wraps).
        plain = [n for n in known_backends() if not n.endswith("_cached")]
        assert len({build(n, tmp_path).config_key() for n in plain}) == len(plain)

    def test_exceptions(self, backend_name, tmp_path):
        backend = build(backend_name, tmp_path)
        a = torch.rand(1, 3, 16, 20)
        with pytest.raises(ValueError, match=r"differ in size"):
            backend(a, torch.rand(1, 3, 16, 24))
        with pytest.raises(ValueError, match=r"image_t is colour .* but image_prev is grayscale"):
            backend(a, torch.rand(1, 1, 16, 20))
        with pytest.raises(ValueError, match=r"image_prev: expected shape"):
            backend(a, torch.rand(3, 16, 20))
        with pytest.raises(ValueError, match=r"values in \[0, 1\]"):
            backend(a, a * 255)
        with pytest.raises(ValueError, match=r"1 \(grayscale\) or 3 \(RGB\) channels"):
            backend(torch.rand(1, 2, 16, 20), torch.rand(1, 2, 16, 20))

    def test_pickles(self, backend_name, tmp_path):
        backend = build(backend_name, tmp_path)
        img = textured_image(24, 32)
        backend(img, img, exact_batch(img, torch.zeros(1, 2, 24, 32)))
        clone = pickle.loads(pickle.dumps(backend))
        assert clone.config_key() == backend.config_key()


class TestGroundTruth:
    def test_returns_batch_flow(self):
        img = torch.rand(2, 3, 8, 10)
        flow = torch.randn(2, 2, 8, 10, dtype=torch.float64)
        out = GroundTruthFlow()(img, img, {"flow_gt": flow})
        assert out.dtype == torch.float32
        torch.testing.assert_close(out, flow.float())

    def test_missing_flow_is_a_config_error(self):
        img = torch.rand(1, 3, 8, 10)
        with pytest.raises(ConfigError, match="flow=gt needs a dataset with ground-truth flow; this data has none"):
            GroundTruthFlow()(img, img, {"image_t": img})
        with pytest.raises(ConfigError, match="no batch given"):
            GroundTruthFlow()(img, img)
        with pytest.raises(ValueError, match=r'batch\["flow_gt"\] has shape'):
            GroundTruthFlow()(img, img, {"flow_gt": torch.zeros(1, 2, 8, 11)})

    def test_check_source_for(self):
        with pytest.raises(ConfigError, match="flow=gt needs a dataset with ground-truth flow; KITTI raw has none"):
            check_source_for(GroundTruthFlow(), frozenset(), "KITTI raw")
        check_source_for(GroundTruthFlow(), frozenset({"flow_gt"}), "virtual city")
        check_source_for(ZeroFlow(), frozenset(), "KITTI raw")


def test_zero_is_zero():
    img = torch.rand(2, 3, 8, 10)
    assert not ZeroFlow()(img, torch.rand(2, 3, 8, 10)).any()


def test_bad_settings():
    with pytest.raises(ConfigError, match="flow.preset: expected one of"):
        DISFlow("slow")
    with pytest.raises(ConfigError, match="flow.num_iter"):
        TVL1Flow(num_iter=0)
    with pytest.raises(ConfigError, match="flow.attachment"):
        TVL1Flow(attachment=-1)
    with pytest.raises(ConfigError, match="unknown backend 'brox'"):
        build_backend("brox")


def test_gray_matches_opencv():
    import cv2

    rgb = (np.random.default_rng(0).random((9, 11, 3)) * 255).round().astype(np.uint8)
    ours = to_gray_uint8(torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255)[0]
    assert np.abs(ours.astype(int) - cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(int)).max() <= 1


def tvl1_fast_if(name, backend):
    """TV-L1 with fewer warps keeps the suite fast; the default settings run in the evaluation task."""
    return TVL1Flow(**FAST_TVL1) if name == "tvl1" else backend


class TestKnownMotion:
    """Frame t is frame t-1 warped by an exact flow; the backend must find that flow."""

    @pytest.mark.parametrize("name", COMPUTED)
    @pytest.mark.parametrize(("u_px", "v_px"), [(2.5, -1.5), (-4.0, 3.0)])
    def test_translation(self, name, u_px, v_px, tmp_path):
        backend = tvl1_fast_if(name, build(name, tmp_path))
        prev = textured_image(96, 128, seed=3)
        truth = translation_flow(96, 128, u_px, v_px)
        image_t, _ = warp_pair(prev, truth)
        epe = interior_epe(backend(image_t, prev), truth)
        bound = MAX_EPE_PX.get(name, 0.6)
        assert epe < bound, f"{name}: EPE {epe:.3f} px (bound {bound}) on a ({u_px}, {v_px}) px translation"

    @pytest.mark.parametrize("name", COMPUTED)
    def test_rotation(self, name, tmp_path):
        backend = tvl1_fast_if(name, build(name, tmp_path))
        prev = textured_image(96, 128, seed=4)
        truth = rotation_flow(96, 128, 3.0)  # up to 4 px at the corners
        image_t, _ = warp_pair(prev, truth)
        epe = interior_epe(backend(image_t, prev), truth)
        zero_epe = interior_epe(torch.zeros_like(truth), truth)
        bound = MAX_EPE_PX.get(name, 0.6)
        assert epe < bound, f"{name}: EPE {epe:.3f} px (bound {bound}) on a 3 degree rotation"
        assert epe < 0.35 * zero_epe

    def test_rotation_flow_by_hand(self):
        flow = rotation_flow(3, 3, 90.0)
        # The centre stays; the pixel right of it (x=2, y=1) lies above the centre in frame t-1 (x=1, y=0).
        torch.testing.assert_close(flow[0, :, 1, 1], torch.zeros(2), atol=1e-6, rtol=0)
        torch.testing.assert_close(flow[0, :, 1, 2], torch.tensor([-1.0, -1.0]), atol=1e-6, rtol=0)


class TestConventionOnRubberWhale:
    """Middlebury's GT is frame10 -> frame11 on frame10's grid; in our convention that is
    backend(image_t=frame10, image_prev=frame11): frame 11 plays frame "t-1" (see docs/flow.md)."""

    def test_gt_flo_is_our_convention_with_frame11_as_prev(self):
        f10, f11, flow, valid = rubberwhale()
        warped = backward_warp(f11, torch.where(valid, flow, 0.0))
        assert photometric_error(f10, warped, valid) < 0.5 * photometric_error(f10, f11, valid)
        # The opposite sign (the mistake this test guards against) makes things worse than no flow.
        wrong = backward_warp(f11, torch.where(valid, -flow, 0.0))
        assert photometric_error(f10, wrong, valid) > photometric_error(f10, f11, valid)

    @pytest.mark.parametrize("name", COMPUTED)
    def test_warp_lowers_photometric_error(self, name, tmp_path):
        backend = tvl1_fast_if(name, build(name, tmp_path))
        # TV-L1 at half size (4x faster; still 2.3 px of motion) keeps the suite fast.
        f10, f11, gt, valid = rubberwhale(scale=0.5 if name.startswith("tvl1") else 1.0)
        flow = backend(f10, f11)
        err_flow = float(photometric_error(f10, backward_warp(f11, flow), valid))
        err_zero = float(photometric_error(f10, f11, valid))
        assert err_flow < 0.5 * err_zero, f"{name}: photometric error {err_flow:.4f} vs zero flow {err_zero:.4f}"
        epe = float((flow - gt).norm(dim=1, keepdim=True)[valid].mean())
        assert epe < 0.6 * float(gt.norm(dim=1, keepdim=True)[valid].mean()), f"{name}: EPE {epe:.3f}"


def test_dis_pair_workers_give_the_same_flow_as_one_pass():
    import pickle

    from fcndepth.flow.dis import DISFlow

    g = torch.Generator().manual_seed(0)
    prev = torch.nn.functional.avg_pool2d(torch.rand(5, 3, 64, 96, generator=g), 5, 1, 2)
    cur = torch.roll(prev, shifts=(1, 3), dims=(2, 3))
    one = DISFlow(pair_workers=1)(cur, prev)
    three = DISFlow(pair_workers=3)
    assert torch.equal(three(cur, prev), one)
    # A pickled backend (data-loader workers) rebuilds its threads and DIS objects.
    again = pickle.loads(pickle.dumps(three))
    assert torch.equal(again(cur, prev), one)
    assert torch.equal(DISFlow(pair_workers=1)(cur[:1], prev[:1]), one[:1])
    with pytest.raises(ConfigError, match="flow.pair_workers"):
        DISFlow(pair_workers=0)
