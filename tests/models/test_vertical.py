"""The vertical world (fcndepth.models.vertical): the recurrence, the ground target, the head, the trainer term."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from fcndepth.checkpoint import config_hash
from fcndepth.errors import ConfigError, DataError, ShapeError
from fcndepth.flow.normalize import FlowNormalization
from fcndepth.losses import LogRMSELoss
from fcndepth.models.camera import street_depth, tilted_road_depth
from fcndepth.models.fcn import DepthFCN
from fcndepth.models.vertical import (
    PRIOR_CLASSES,
    ground_loss,
    ground_probability,
    ground_target,
    pop_ground_logit,
    recording_ground,
    vertical_world_log_depth,
)
from fcndepth.training.settings import TrainerSettings
from fcndepth.training.trainer import Trainer
from fcndepth.virtual_city import classes as C
from tests.training_helpers import ZeroFlow, meta

K = torch.tensor([[[40.0, 0.0, 31.5], [0.0, 40.0, 7.5], [0.0, 0.0, 1.0]]])


def numpy_recurrence(p: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The recurrence row by row in float64: L[H-1] = a[H-1], L[y] = p a + (1 - p) L[y+1]."""
    out = np.empty_like(a)
    out[..., -1, :] = a[..., -1, :]
    for y in range(a.shape[-2] - 2, -1, -1):
        out[..., y, :] = p[..., y, :] * a[..., y, :] + (1 - p[..., y, :]) * out[..., y + 1, :]
    return out


def small_vw(**kw) -> DepthFCN:
    torch.manual_seed(0)
    return DepthFCN(inputs="image+flow", widths=(8, 8, 16, 16, 32), decoder_widths=(16, 8), camera_channels=True,
                    vertical_world=True, **kw)


class TestRecurrence:
    @pytest.mark.parametrize("height", [1, 2, 5, 16, 33])
    def test_matches_a_row_by_row_float64_loop(self, height):
        g = np.random.default_rng(height)
        p = g.uniform(0, 1, (2, 1, height, 3))
        a = g.normal(2.0, 1.0, (2, 1, height, 3))
        got = vertical_world_log_depth(torch.from_numpy(p), torch.from_numpy(a)).numpy()
        np.testing.assert_allclose(got, numpy_recurrence(p, a), rtol=1e-12, atol=1e-12)

    def test_a_wall_takes_the_road_depth_where_it_stands(self):
        road = street_depth(K, 1, 16, 64, 1.65, 80.0, 0.0, torch.device("cpu"))
        ground = torch.ones(1, 1, 16, 64)
        ground[..., 2:12, 10:20] = 0.0  # an upright surface from row 2 down to row 11, on the road at row 12
        depth = vertical_world_log_depth(ground, torch.log(road)).exp()
        # Hand computation: the road at row 12 is 1.65 * 40 / (12 - 7.5) = 14.667 m.
        assert torch.allclose(depth[0, 0, 2:12, 10:20], torch.full((10, 10), 1.65 * 40 / 4.5))
        assert torch.allclose(depth[..., 12:, :], road[..., 12:, :])
        assert torch.allclose(depth[..., :, 20:], road[..., :, 20:])

    def test_no_ground_anywhere_is_the_bottom_row_everywhere(self):
        road = street_depth(K, 1, 16, 64, 1.65, 80.0, 0.0, torch.device("cpu"))
        depth = vertical_world_log_depth(torch.zeros(1, 1, 16, 64), torch.log(road)).exp()
        assert torch.allclose(depth, road[..., -1:, :].expand_as(depth))

    def test_a_traced_scan_holds_for_taller_frames(self):
        # An ONNX export traces the scan at the example's height; a column upright over 299 rows must still reach
        # its ground row at the bottom.
        traced = torch.jit.trace(vertical_world_log_depth, (torch.rand(1, 1, 16, 4), torch.randn(1, 1, 16, 4)))
        p = torch.zeros(1, 1, 300, 4)
        a = torch.randn(1, 1, 300, 4)
        assert torch.equal(traced(p, a), a[:, :, -1:].expand_as(a))

    def test_gradients_match_finite_differences(self):
        g = torch.Generator().manual_seed(0)
        p = torch.rand(1, 1, 7, 2, generator=g, dtype=torch.float64, requires_grad=True)
        a = torch.randn(1, 1, 7, 2, generator=g, dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(vertical_world_log_depth, (p, a))


class TestGroundTarget:
    def test_each_class(self):
        ids = torch.arange(C.NUM_CLASSES).view(1, 1, 1, -1)
        target = ground_target(ids)[0, 0, 0].tolist()
        expected = [1.0 if k in (C.GROUND, C.ROAD, C.SIDEWALK, C.SKY) else 0.0 for k in range(C.NUM_CLASSES)]
        assert target == expected
        assert set(PRIOR_CLASSES) == {C.GROUND, C.ROAD, C.SIDEWALK, C.SKY}

    def test_loss_is_the_binary_cross_entropy(self):
        logit = torch.tensor([[[[2.0, -1.0, 0.5, -3.0]]]])
        ids = torch.tensor([[[[C.ROAD, C.CAR, C.SKY, C.POLE]]]])
        z, t = logit.double().numpy().ravel(), np.array([1.0, 0.0, 1.0, 0.0])
        expected = np.mean(np.log1p(np.exp(-z)) * t + np.log1p(np.exp(z)) * (1 - t))
        assert float(ground_loss(logit, ids)) == pytest.approx(expected, rel=1e-6)


class TestHead:
    def test_a_certain_ground_everywhere_predicts_the_flat_road(self):
        net = small_vw().eval()
        with torch.no_grad():
            net.up3.weight.zero_()
            net.up3.bias.copy_(torch.tensor([0.0, 30.0]))
            depth = net(torch.rand(1, 5, 16, 64), K)
        road = street_depth(K, 1, 16, 64, 1.65, 80.0, 0.0, torch.device("cpu"))
        assert torch.allclose(depth, road, rtol=1e-3)

    def test_the_untrained_network_is_near_the_flat_road_and_keeps_its_logit_only_in_training(self):
        net = small_vw()
        x = torch.rand(2, 5, 16, 64)
        depth = net(x, K.expand(2, 3, 3))
        road = street_depth(K, 2, 16, 64, 1.65, 80.0, 0.0, torch.device("cpu"))
        assert float((torch.log(depth.detach()) - torch.log(road)).abs().median()) < 0.1
        logit = pop_ground_logit(net)
        assert logit.shape == (2, 1, 16, 64) and float(logit.mean()) == pytest.approx(3.0, abs=0.05)
        assert pop_ground_logit(net) is None  # popped
        net.eval()
        net(x, K.expand(2, 3, 3))
        assert pop_ground_logit(net) is None

    def test_torchscript_equals_eager(self):
        net = small_vw().eval()
        x = torch.rand(1, 5, 16, 64)
        assert torch.allclose(torch.jit.script(net)(x, K), net(x, K))

    def test_replaces_the_ground_prior(self):
        with pytest.raises(ConfigError, match="vertical_world replaces model.ground_prior"):
            small_vw(ground_prior=True)

    def test_checks_the_intrinsics(self):
        with pytest.raises(ShapeError, match="K"):
            small_vw()(torch.rand(1, 5, 16, 64), torch.zeros(2, 3, 3))


class TestTrainerTerm:
    def trainer(self, tmp_path, weight, **model_kw):
        trainer = Trainer(model=small_vw(**model_kw), loss_fn=LogRMSELoss(0.5, 200.0),
                       settings=TrainerSettings(epochs=1, batch_size=2, optimizer="adam", lr=1e-3, precision="fp32",
                                                progress=False, ground_weight=weight),
                       flow_backend=ZeroFlow(), flow_norm=FlowNormalization(), device=torch.device("cpu"),
                       out_dir=tmp_path, meta=meta(), model_config={}, seed=0)
        trainer.scheduler = torch.optim.lr_scheduler.LambdaLR(trainer.optimizer, lambda step: 1.0)  # fit's job
        return trainer

    def batch(self, with_classes=True):
        g = torch.Generator().manual_seed(1)
        b = {"image_t": torch.rand(2, 3, 16, 64, generator=g), "depth": torch.rand(2, 1, 16, 64, generator=g) * 30 + 2,
             "valid": torch.ones(2, 1, 16, 64, dtype=torch.bool), "K": K.expand(2, 3, 3).clone()}
        b["image_prev"] = b["image_t"].clone()
        if with_classes:
            ids = torch.full((2, 1, 16, 64), C.ROAD)
            ids[..., :8, :] = C.BUILDING
            b["class_id"] = ids
        return b

    def test_the_step_loss_is_depth_loss_plus_weighted_cross_entropy(self, tmp_path):
        trainer = self.trainer(tmp_path, 2.5)
        batch = self.batch()
        before = copy.deepcopy(trainer.model)
        got = trainer._train_step(batch)
        x = torch.cat([batch["image_t"], torch.zeros(2, 2, 16, 64)], dim=1)
        depth = before(x, batch["K"])
        z = pop_ground_logit(before).detach().double().numpy().ravel()
        t = (batch["class_id"] != C.BUILDING).double().numpy().ravel()
        bce = np.mean(np.log1p(np.exp(-z)) * t + np.log1p(np.exp(z)) * (1 - t))
        expected = float(LogRMSELoss(0.5, 200.0)(depth, batch["depth"], batch["valid"])) + 2.5 * bce
        assert got == pytest.approx(expected, rel=1e-5)

    def test_without_classes_it_says_what_to_do(self, tmp_path):
        with pytest.raises(DataError, match="ground_weight=0"):
            self.trainer(tmp_path, 1.0)._train_step(self.batch(with_classes=False))
        assert self.trainer(tmp_path / "off", 0.0)._train_step(self.batch(with_classes=False)) > 0

    def test_a_bad_weight_names_the_option(self):
        with pytest.raises(ConfigError, match="trainer.ground_weight"):
            TrainerSettings(ground_weight=-1.0)


class TestCarCameraWarning:
    def test_names_the_options_and_the_drone_share(self, capsys):
        from omegaconf import OmegaConf

        from fcndepth.training.distributed import DistInfo
        from fcndepth.training.run import car_camera_options, warn_car_camera_options

        anchored = DepthFCN(inputs="image", widths=(8, 8, 16, 16, 32), road_anchor=True)
        assert car_camera_options(small_vw()) == ["model.vertical_world"]
        assert car_camera_options(anchored) == ["model.road_anchor"]
        assert car_camera_options(DepthFCN(inputs="image", widths=(8, 8, 16, 16, 32))) == []
        warn_car_camera_options(small_vw(), OmegaConf.create({"data": {"drone_fraction": 0.3}}), DistInfo())
        out = capsys.readouterr().out
        assert "model.vertical_world" in out and "data.drone_fraction=0.3" in out and "1.65 m" in out
        warn_car_camera_options(small_vw(), OmegaConf.create({"data": {"drone_fraction": 0.0}}), DistInfo())
        warn_car_camera_options(small_vw(), OmegaConf.create({"data": {"root": "kitti"}}), DistInfo())
        assert capsys.readouterr().out == ""


def test_without_the_residual_the_depth_is_the_vertical_world_alone():
    torch.manual_seed(0)
    net = DepthFCN(inputs="image", widths=(8, 8, 16, 16, 32), decoder_widths=(16, 8), camera_channels=True,
                   vertical_world=True, vertical_residual=False).eval()
    with torch.no_grad():
        net.up3.bias[0] = 5.0  # a residual that would move every depth
        x = torch.rand(1, 3, 16, 64)
        depth = net(x, K)
        logit = net.up3(net.up2(net.up1(net.features(net.cues.append(x, K))[4])))[:, 1:2]
    expected = net.vertical.log_depth(logit, K).exp()
    assert torch.allclose(depth, expected, rtol=1e-4)


def numpy_contact_recurrence(p: np.ndarray, a: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Row by row in float64: a ground pixel hands ``c`` up, keeps ``a``; the bottom row takes ``a``."""
    handed = numpy_recurrence(p, c)
    out = np.empty_like(a)
    out[..., -1, :] = a[..., -1, :]
    for y in range(a.shape[-2] - 1):
        out[..., y, :] = p[..., y, :] * a[..., y, :] + (1 - p[..., y, :]) * handed[..., y + 1, :]
    return out


class TestContactAtTheEdge:
    @pytest.mark.parametrize("height", [1, 2, 7, 33])
    def test_matches_a_row_by_row_float64_loop(self, height):
        g = np.random.default_rng(10 + height)
        shape = (2, 1, height, 3)
        p, a, c = g.uniform(0, 1, shape), g.normal(2, 1, shape), g.normal(2, 1, shape)
        got = vertical_world_log_depth(*(torch.from_numpy(x) for x in (p, a, c))).numpy()
        np.testing.assert_allclose(got, numpy_contact_recurrence(p, a, c), rtol=1e-12, atol=1e-12)

    def test_the_road_through_a_rows_top_edge(self):
        half = street_depth(K, 1, 16, 4, 1.65, 80.0, 0.0, torch.device("cpu"), -0.5)[0, 0, :, 0]
        # Hand computation: row 12's top edge is at v = 11.5, 4 rows below c_y = 7.5: 1.65 * 40 / 4 = 16.5 m; row 8's
        # top edge is on the horizon, capped at 80 m.
        assert float(half[12]) == pytest.approx(16.5)
        assert float(half[8]) == pytest.approx(80.0)
        tilted = tilted_road_depth(K, torch.zeros(1, 2), 16, 4, 1.65, 80.0, -0.5)[0, 0, :, 0]
        assert torch.allclose(tilted, half)

    def test_a_wall_stands_where_its_lowest_row_meets_the_road(self):
        net = small_vw(vertical_residual=False, vertical_contact="edge").eval()
        logit = torch.full((1, 1, 16, 64), 30.0)
        logit[..., 2:12, 10:20] = -30.0  # upright from row 2 down to row 11, on the road at row 12
        depth = net.vertical.log_depth(logit, K).exp()
        # Rows 11 and 12 meet at v = 11.5: 1.65 * 40 / (11.5 - 7.5) = 16.5 m (the pixel centre of row 12: 14.667 m).
        assert torch.allclose(depth[0, 0, 2:12, 10:20], torch.full((10, 10), 16.5))
        road = street_depth(K, 1, 16, 64, 1.65, 80.0, 0.0, torch.device("cpu"))
        assert torch.allclose(depth[..., 12:, :], road[..., 12:, :])  # the ground keeps its own depth
        assert torch.allclose(depth[..., :, 20:], road[..., :, 20:])

    def test_torchscript_equals_eager(self):
        net = small_vw(vertical_contact="edge").eval()
        x = torch.rand(1, 5, 16, 64)
        assert torch.allclose(torch.jit.script(net)(x, K), net(x, K))
        assert "contact='edge'" in repr(net.vertical)

    def test_an_unknown_contact_names_the_option(self):
        with pytest.raises(ConfigError, match="model.vertical_contact.*centre, edge.*'top'"):
            small_vw(vertical_contact="top")


def numpy_sky_world(g: np.ndarray, s: np.ndarray, road: np.ndarray, far: float) -> np.ndarray:
    """Float64, row by row: the ground's scan where the road lies nearer than ``far``, then ``far`` blended in pixel
    by pixel with the sky's probability."""
    ground = np.where(road < far, g, 0.0)
    return s * np.log(far) + (1 - s) * numpy_recurrence(ground, np.log(road))


def logit(q: float) -> float:
    return float(np.log(q / (1 - q)))


class TestSkyChannel:
    """``model.vertical_sky``: a third score, the sky's, that does not compound row after row."""

    def test_matches_a_row_by_row_float64_loop(self):
        net = small_vw(vertical_residual=False, vertical_sky=True).eval()
        g = np.random.default_rng(4)
        zg, zs = g.normal(0, 2, (2, 1, 16, 64)), g.normal(-1, 2, (2, 1, 16, 64))
        got = net.vertical.log_depth(torch.from_numpy(zg).float(), K.expand(2, 3, 3),
                                     sky_logit=torch.from_numpy(zs).float())
        road = street_depth(K.expand(2, 3, 3), 2, 16, 64, 1.65, 80.0, 0.0, torch.device("cpu")).double().numpy()
        sig = lambda z: 1 / (1 + np.exp(-z))  # noqa: E731
        want = numpy_sky_world(sig(zg), sig(zs), road, 80.0)
        np.testing.assert_allclose(got.numpy(), want, rtol=1e-5, atol=1e-5)

    def test_an_unsure_wall_keeps_its_contact_all_the_way_up(self):
        # A wall from row 0 down to row 11 on the road at row 12 (14.667 m), which the network calls sky with 5 %.
        net = small_vw(vertical_residual=False, vertical_sky=True).eval()
        ground = torch.full((1, 1, 16, 64), 30.0)
        ground[..., :12, :] = -30.0
        sky = torch.full((1, 1, 16, 64), -30.0)
        sky[..., :12, :] = logit(0.05)
        depth = net.vertical.log_depth(ground, K, sky_logit=sky).exp()[0, 0, :12, 0]
        # Hand computation: every wall row is exp(0.05 ln 80 + 0.95 ln 14.667) = 16.02 m.
        contact = np.log(1.65 * 40 / 4.5)
        assert torch.allclose(depth, torch.full((12,), float(np.exp(0.05 * np.log(80) + 0.95 * contact))))
        # One "takes the prior" score of 5 % a row fades the wall's top towards the road's depth in each row, 80 m
        # above the horizon: 0.95^12 of the contact's weight is left at row 0.
        one = small_vw(vertical_residual=False).eval().vertical
        top = float(one.log_depth(torch.where(ground > 0, ground, logit(0.05)), K).exp()[0, 0, 0, 0])
        road = street_depth(K, 1, 16, 64, 1.65, 80.0, 0.0, torch.device("cpu"))[0, 0, :, 0].double().numpy()
        p = np.where(np.arange(16) < 12, 0.05, 1.0).reshape(16, 1)
        assert top == pytest.approx(float(np.exp(numpy_recurrence(p, np.log(road).reshape(16, 1))[0, 0])), rel=1e-4)
        assert top > 25.0 > 17.0 > float(depth[0])

    def test_ground_above_the_horizon_is_not_ground(self):
        # Rows 0-7 lie above the horizon (c_y = 7.5): a ground score there cannot place the road; the wall above it
        # keeps its contact at row 12.
        net = small_vw(vertical_residual=False, vertical_sky=True).eval()
        ground = torch.full((1, 1, 16, 64), 30.0)
        ground[..., :12, :] = -30.0
        ground[..., 3, :] = 30.0
        sky = torch.full((1, 1, 16, 64), -30.0)
        depth = net.vertical.log_depth(ground, K, sky_logit=sky).exp()[0, 0, :12, 0]
        assert torch.allclose(depth, torch.full((12,), 1.65 * 40 / 4.5))
        old = net.vertical.log_depth(ground, K).exp()[0, 0, :4, 0]  # without a sky score: row 3 takes 80 m
        assert torch.allclose(old, torch.full((4,), 80.0))

    def test_the_loss_is_the_sum_of_two_cross_entropies(self):
        z = torch.tensor([[[[2.0, -1.0, 0.5, -3.0]], [[-2.0, 1.5, 0.3, -0.7]]]])  # (1, 2, 1, 4): ground, sky
        ids = torch.tensor([[[[C.ROAD, C.CAR, C.SKY, C.SIDEWALK]]]])
        bce = lambda z, t: np.mean(np.log1p(np.exp(-z)) * t + np.log1p(np.exp(z)) * (1 - t))  # noqa: E731
        zz = z.double().numpy()[0, :, 0]
        expected = bce(zz[0], np.array([1.0, 0.0, 0.0, 1.0])) + bce(zz[1], np.array([0.0, 0.0, 1.0, 0.0]))
        assert float(ground_loss(z, ids)) == pytest.approx(expected, rel=1e-6)

    def test_the_untrained_head_is_near_the_flat_road_and_keeps_both_logits(self):
        net = small_vw(vertical_sky=True)
        x = torch.rand(2, 5, 16, 64)
        log_depth = torch.log(net(x, K.expand(2, 3, 3)).detach())
        road = torch.log(street_depth(K.expand(2, 3, 3), 2, 16, 64, 1.65, 80.0, 0.0, torch.device("cpu")))
        # Below the horizon the road (ground 95 %); above it, sky 5 % over the nearest road row within 80 m below the
        # horizon, row 9 (44 m at this coarse K; about 73 m at KITTI's 128 x 416).
        assert float((log_depth[..., 9:, :] - road[..., 9:, :]).abs().median()) < 0.1
        above = 0.05 * np.log(80.0) + 0.95 * float(road[0, 0, 9, 0])
        assert float((log_depth[..., :9, :] - above).abs().median()) < 0.1
        logits = pop_ground_logit(net)
        assert logits.shape == (2, 2, 16, 64)
        assert float(logits[:, 0].mean()) == pytest.approx(3.0, abs=0.05)
        assert float(logits[:, 1].mean()) == pytest.approx(-3.0, abs=0.05)

    def test_the_mask_picture_takes_sky_or_ground(self):
        net = small_vw(vertical_sky=True).eval()
        with recording_ground(net):
            net.vertical(torch.tensor([0.0, logit(0.2), logit(0.5)]).view(1, 3, 1, 1).expand(1, 3, 16, 64), K)
            prob = ground_probability(net)
        assert torch.allclose(prob, torch.full((1, 1, 16, 64), 0.5 + 0.5 * 0.2))

    def test_torchscript_equals_eager_and_the_trainer_steps(self, tmp_path):
        net = small_vw(vertical_sky=True).eval()
        x = torch.rand(1, 5, 16, 64)
        assert torch.allclose(torch.jit.script(net)(x, K), net(x, K))
        assert "sky=True" in repr(net.vertical) and net.up3.out_channels == 3
        step = TestTrainerTerm()
        trainer = step.trainer(tmp_path, 1.0, vertical_sky=True)
        batch = step.batch()
        before = copy.deepcopy(trainer.model)
        got = trainer._train_step(batch)
        depth = before(torch.cat([batch["image_t"], torch.zeros(2, 2, 16, 64)], dim=1), batch["K"])
        expected = LogRMSELoss(0.5, 200.0)(depth, batch["depth"], batch["valid"]) + \
            ground_loss(pop_ground_logit(before), batch["class_id"])
        assert got == pytest.approx(float(expected), rel=1e-5)

    def test_needs_the_vertical_world_and_is_neutral_in_the_hash(self):
        with pytest.raises(ConfigError, match="model.vertical_sky.*vertical_world: true"):
            DepthFCN(inputs="image", widths=(8, 8, 16, 16, 32), vertical_sky=True)
        run = {"model": {"vertical_world": True}}
        assert config_hash({"model": {"vertical_world": True, "vertical_sky": False}}) == config_hash(run)
        assert config_hash({"model": {"vertical_world": True, "vertical_sky": True}}) != config_hash(run)
