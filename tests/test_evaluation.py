"""predict_depth (one input path for every caller) and the shared evaluation loop."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from fcndepth.device import cpu_has_fast_bf16
from fcndepth.errors import ConfigError, DataError
from fcndepth.eval.metrics import DepthEvaluator
from fcndepth.evaluation import ExampleCollector, evaluate_model, make_loader, model_config_by_name, reference_models
from fcndepth.flow.normalize import FlowNormalization
from fcndepth.flow.zero import ZeroFlow
from fcndepth.inference import predict_depth, prepare_model
from fcndepth.models.fcn import DepthFCN
from tests.training_helpers import H, PairDataset, W, small_model


class ConstantFlow:
    """A flow backend returning the same (u, v) everywhere and counting its calls."""

    name = "constant"
    needs_batch = False

    def __init__(self, u: float, v: float) -> None:
        self.u, self.v, self.calls = u, v, 0

    def __call__(self, image_t, image_prev, batch=None):
        """Return (B, 2, H, W) filled with (u, v)."""
        self.calls += 1
        b, _, h, w = image_t.shape
        return torch.tensor([self.u, self.v]).view(1, 2, 1, 1).expand(b, 2, h, w).clone()


class TestPredictDepth:
    def test_flow_model_sees_image_and_normalised_flow(self):
        model = small_model(2).eval()
        image = torch.rand(2, 3, H, W)
        flow = ConstantFlow(u=2.0 * W, v=-0.01 * W)  # u beyond the clip, v inside it
        got = predict_depth(model, image, image, flow, FlowNormalization(0.05, 1.0))
        by_hand = torch.cat([image, torch.full((2, 1, H, W), 1.0), torch.full((2, 1, H, W), -0.2)], dim=1)
        torch.testing.assert_close(got, model(by_hand))
        assert flow.calls == 1 and got.dtype == torch.float32

    def test_image_model_never_computes_flow(self):
        model = DepthFCN(inputs="image", widths=(8, 8, 8, 8, 8), decoder_widths=(8, 8)).eval()
        flow = ConstantFlow(0.0, 0.0)
        out = predict_depth(model, torch.rand(1, 3, H, W), torch.rand(1, 3, H, W), flow, FlowNormalization())
        assert out.shape == (1, 1, H, W) and flow.calls == 0

    def test_flow_model_without_backend(self):
        with pytest.raises(ConfigError, match="need a flow backend"):
            predict_depth(small_model(), torch.rand(1, 3, H, W), torch.rand(1, 3, H, W), None, FlowNormalization())

    def test_bad_precision_and_frames(self):
        x = torch.rand(1, 3, H, W)
        with pytest.raises(ConfigError, match="precision: expected fp32 or bf16"):
            predict_depth(small_model(), x, x, ZeroFlow(), FlowNormalization(), precision="auto")
        with pytest.raises(ValueError, match="image_prev"):
            predict_depth(small_model(), x, x * 2, ZeroFlow(), FlowNormalization())

    @pytest.mark.skipif(not cpu_has_fast_bf16(), reason="this CPU has no fast bf16")
    def test_bf16_close_to_fp32(self):
        model = small_model(3).eval()
        x = torch.rand(2, 3, H, W)
        ref = predict_depth(model, x, x, ZeroFlow(), FlowNormalization())
        fast = predict_depth(prepare_model(small_model(3), torch.device("cpu"), "bf16"), x, x, ZeroFlow(),
                             FlowNormalization(), precision="bf16")
        assert fast.dtype == torch.float32
        torch.testing.assert_close(fast, ref, rtol=0.05, atol=0.0)


class TestEvaluateModel:
    def test_equals_the_evaluator_fed_by_hand(self):
        data = PairDataset(5, seed=4)
        model = small_model(5).eval()
        got = evaluate_model(model, make_loader(data, 2), DepthEvaluator(max_depth_m=200.0), ZeroFlow(),
                             FlowNormalization(), torch.device("cpu"), progress=False)
        ev = DepthEvaluator(max_depth_m=200.0)
        for i in range(len(data)):
            item = data[i]
            x = torch.cat([item["image_t"], torch.zeros(2, H, W)])[None]
            with torch.no_grad():
                ev.update(model(x), item["depth"][None], item["valid"][None], [item["name"]])
        assert got == pytest.approx(ev.compute(), rel=1e-6)

    def test_flow_sees_the_loaded_frames(self):
        # Corrupted frames are the sweep's loop (tests/tasks/test_sweep.py checks that flow is computed from them).
        seen = []

        def spy(image_t, image_prev, batch=None):
            seen.append((image_t.clone(), image_prev.clone()))
            return torch.zeros(image_t.shape[0], 2, *image_t.shape[-2:])

        data = PairDataset(2)
        evaluate_model(small_model().eval(), make_loader(data, 2), DepthEvaluator(max_depth_m=200.0), spy,
                       FlowNormalization(), torch.device("cpu"), progress=False)
        batch = next(iter(make_loader(data, 2)))
        torch.testing.assert_close(seen[0][0], batch["image_t"])
        torch.testing.assert_close(seen[0][1], batch["image_prev"])

    def test_examples_are_kept(self):
        keep = ExampleCollector(3, stride=2)
        evaluate_model(small_model().eval(), make_loader(PairDataset(7), 2), DepthEvaluator(max_depth_m=200.0),
                       ZeroFlow(), FlowNormalization(), torch.device("cpu"), on_batch=keep, progress=False)
        assert [e["name"] for e in keep.examples] == ["0000", "0002", "0004"]
        assert keep.examples[0]["pred"].shape == (H, W) and keep.examples[0]["image"].shape == (3, H, W)

    def test_empty_data(self):
        with pytest.raises(DataError, match="evaluation dataset is empty"):
            make_loader(PairDataset(0), 2)


class TestReferences:
    CFG = OmegaConf.create({"model": {"_target_": "x"}, "data": {"max_depth_m": 200.0}})

    def test_model_yaml_by_name(self):
        node = model_config_by_name(self.CFG, "ground_plane")
        assert node._target_ == "fcndepth.models.baselines.GroundPlane"

    def test_unknown_name_lists_the_known_ones(self):
        with pytest.raises(ConfigError, match=r"no conf/model/nope.yaml\); known: .*fcn_flow"):
            model_config_by_name(self.CFG, "nope")

    def test_median_depth_is_fitted_on_the_training_frames(self):
        data = PairDataset(3)
        models = reference_models(self.CFG, ["median_depth"], data, torch.device("cpu"))
        values = np.concatenate([data[i]["depth"][data[i]["valid"]].numpy() for i in range(3)])
        assert float(models["median_depth"].median_depth_m) == pytest.approx(float(np.median(values)), rel=1e-6)

    def test_median_depth_without_training_split_is_skipped(self):
        assert reference_models(self.CFG, ["median_depth"], None, torch.device("cpu")) == {}


def test_load_only_reaches_through_subsets_and_leaves_other_datasets_whole():
    from torch.utils.data import Subset

    from fcndepth.evaluation import LoadOnly, evaluation_fields
    from fcndepth.flow.dis import DISFlow
    from fcndepth.flow.gt import GroundTruthFlow

    class Loadable(torch.utils.data.Dataset):
        def __len__(self):
            return 4

        def __getitem__(self, i):
            return self.load(i, frozenset({"frames", "flow", "class"}))

        def load(self, i, fields):
            return {"index": i, "fields": fields}

    fields = evaluation_fields(DISFlow())
    assert fields == frozenset({"frames"})
    assert evaluation_fields(GroundTruthFlow()) == frozenset({"frames", "flow"})
    assert evaluation_fields(None) == frozenset({"frames"})
    nested = LoadOnly(Subset(Subset(Loadable(), [3, 1, 2]), [2, 0]), fields)
    assert len(nested) == 2
    assert nested[0] == {"index": 2, "fields": fields} and nested[1] == {"index": 3, "fields": fields}
    plain = LoadOnly(Subset([{"a": 1}, {"a": 2}], [1]), fields)
    assert plain[0] == {"a": 2}


class TestEvaluationContext:
    """fcndepth.eval_setup.evaluation_context: the setup of evaluate, sweep, bench_sweep and predict."""

    @staticmethod
    def _cfg(compose_cfg, root, *extra):
        return compose_cfg(["data=folder", f"data.root={root}", "data.height=32", "data.width=64", "device=cpu",
                            "flow=zero", *extra])

    def test_model_data_flow_and_loader(self, compose_cfg, tmp_path):
        from fcndepth.eval_setup import evaluation_context
        from tests.predict_helpers import ZERO_FLOW, random_frames, small_checkpoint

        ckpt, folder = small_checkpoint(tmp_path, ZERO_FLOW), random_frames(tmp_path, 3)
        ctx = evaluation_context(self._cfg(compose_cfg, folder), ckpt, split=None, precision="fp32", max_frames=2)
        assert (ctx.name, ctx.ckpt, ctx.split, ctx.precision, ctx.folder) == ("small", ckpt, "test", "fp32", folder)
        assert len(ctx.dataset) == 2 and isinstance(ctx.flow_backend, ZeroFlow) and ctx.fields == {"frames"}
        assert not ctx.model.training and ctx.flow_norm == FlowNormalization()
        assert next(iter(ctx.loader(2)))["image_t"].shape == (2, 3, H, W)

    def test_flow_modes(self, compose_cfg, tmp_path):
        from fcndepth.errors import CheckpointError
        from fcndepth.eval_setup import evaluation_context
        from tests.predict_helpers import ZERO_FLOW, random_frames, small_checkpoint

        ckpt, cfg = small_checkpoint(tmp_path, ZERO_FLOW), self._cfg(compose_cfg, random_frames(tmp_path, 2), "flow=gt")
        with pytest.raises(CheckpointError, match=r"small.pt \(small\) cannot be evaluated on this data: flow=gt "
                                                  "needs a dataset with ground-truth flow"):
            evaluation_context(cfg, ckpt, split="test", precision="fp32")
        with pytest.raises(ConfigError, match="flow=gt needs a dataset with ground-truth flow") as caught:
            evaluation_context(cfg, ckpt, split="test", precision="fp32", flow="always")
        assert not isinstance(caught.value, CheckpointError)
        assert evaluation_context(cfg, ckpt, split="test", precision="fp32", flow="none").flow_backend is None
        with pytest.raises(ConfigError, match="flow must be one of"):
            evaluation_context(cfg, ckpt, split="test", precision="fp32", flow="sometimes")

    def test_options_then_checkpoint_then_data(self, compose_cfg, tmp_path):
        from fcndepth.errors import CheckpointError
        from fcndepth.eval_setup import evaluation_context
        from tests.predict_helpers import ZERO_FLOW, random_frames, small_checkpoint

        ckpt, absent = small_checkpoint(tmp_path, ZERO_FLOW), self._cfg(compose_cfg, tmp_path / "absent")
        called = []
        with pytest.raises(ConfigError, match="precision: expected auto, bf16 or fp32"):
            evaluation_context(absent, lambda: called.append(1) or ckpt, split="test", precision="fp64")
        assert not called  # a default model would be trained only once the options are known to be good
        with pytest.raises(CheckpointError, match="checkpoint not found"):
            evaluation_context(absent, tmp_path / "nope.pt", split="test", precision="fp32")

        def refuse(meta, path):
            raise CheckpointError(f"refused {path.name} ({meta['model_name']})")

        with pytest.raises(CheckpointError, match=r"refused small.pt \(small\)"):
            evaluation_context(absent, ckpt, split="test", precision="fp32", check_model=refuse)
        with pytest.raises(DataError, match="does not exist"):
            evaluation_context(absent, ckpt, split="test", precision="fp32")
        with pytest.raises(ConfigError, match=r"task.split: .* has no split 'val'; splits: \['test'\]"):
            evaluation_context(self._cfg(compose_cfg, random_frames(tmp_path, 2)), ckpt, split="val",
                               precision="fp32")
