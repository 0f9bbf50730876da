"""``task=export``: the TorchScript and ONNX files of a checkpoint, checked against eager, and the metadata JSON a
runtime reads."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from omegaconf import DictConfig, OmegaConf

from fcndepth.checkpoint import save_checkpoint
from fcndepth.errors import ConfigError
from fcndepth.speed.export import max_rel_diff
from tests.conftest import PROJECT_ROOT

MODEL_CONFIG = {
    "_target_": "fcndepth.models.fcn.DepthFCN", "inputs": "image+flow", "widths": [8, 8, 16, 16, 32],
    "decoder_widths": [16, 8], "skip": True, "min_depth_m": 0.5, "max_depth_m": 200.0,
}
META = {
    "inputs": "image+flow", "flow_input": {"scale_rel_width": 0.05, "clip": 1.0},
    "flow": {"_target_": "fcndepth.flow.dis.DISFlow", "preset": "ultrafast", "num_threads": 1},
    "height": 32, "width": 64, "min_depth_m": 0.5, "max_depth_m": 200.0,
    "config_hash": "0123456789abcdef", "model_name": "tiny_skip",
}


def _checkpoint(path: Path) -> Path:
    from fcndepth.checkpoint import build_model_from_config

    torch.manual_seed(0)
    model = build_model_from_config(MODEL_CONFIG)
    # Default-initialised weights everywhere, so the output varies over the image (the zoo's init makes
    # the last layer almost zero, which would make any comparison trivially pass).
    for m in model.modules():
        if m is not model and hasattr(m, "reset_parameters"):
            m.reset_parameters()
    return save_checkpoint(path, {"model": model.state_dict(), "model_config": MODEL_CONFIG, "meta": META})


def _cfg(tmp_path: Path, ckpt: Path | None, **task: object) -> DictConfig:
    cfg = OmegaConf.create({
        "task": OmegaConf.load(PROJECT_ROOT / "conf" / "task" / "export.yaml"), "seed": 0,
        "ckpt": None if ckpt is None else str(ckpt), "paths": {"output_dir": str(tmp_path / "run")},
    })
    cfg.task.update(task)
    return cfg


@pytest.mark.slow
class TestExportTask:
    def test_files_checks_and_metadata(self, tmp_path: Path) -> None:
        from fcndepth.speed.export import onnx_session, run_onnx
        from fcndepth.tasks.export import run

        ckpt = _checkpoint(tmp_path / "ckpts" / "best.pt")
        meta = run(_cfg(tmp_path, ckpt))
        folder = ckpt.parent
        assert (folder / "best.onnx").is_file() and (folder / "best.ts.pt").is_file()
        on_disk = json.loads((folder / "best.export.json").read_text())
        assert on_disk["config_hash"] == "0123456789abcdef" == meta["config_hash"]
        assert on_disk["flow_input"] == {"scale_rel_width": 0.05, "clip": 1.0}
        assert on_disk["depth_range_m"] == [0.5, 200.0]
        spec = on_disk["input"]
        assert spec["channels"] == ["r", "g", "b", "flow_u", "flow_v"]
        assert (spec["height"], spec["width"], spec["multiple_of"], spec["dtype"]) == (32, 64, 16, "float32")
        assert spec["dynamic_hw"] is True and "0.05 * W" in spec["flow"]
        assert on_disk["checks"]["onnx_max_rel_diff"] < 1e-4
        assert (tmp_path / "run" / "export.json").is_file()

        # Independent of the task's own check: reload the files as a runtime would and compare with eager.
        from fcndepth.checkpoint import load_model

        model, _ = load_model(ckpt)
        x = torch.rand(1, 5, 48, 80, generator=torch.Generator().manual_seed(3))
        with torch.inference_mode():
            ref = model(x)
        session = onnx_session(folder / on_disk["files"]["onnx"], threads=1)
        assert max_rel_diff(run_onnx(session, x), ref) < 1e-4
        assert max_rel_diff(torch.jit.load(str(folder / on_disk["files"]["torchscript"]))(x), ref) < 1e-4
        if "torchscript_bf16" in on_disk["files"]:
            bf16 = torch.jit.load(str(folder / on_disk["files"]["torchscript_bf16"]))
            out = bf16(x.to(torch.bfloat16).contiguous(memory_format=torch.channels_last))
            assert out.dtype == torch.float32 and max_rel_diff(out, ref) < 1e-2

    def test_needs_checkpoint(self, tmp_path: Path) -> None:
        from fcndepth.tasks.export import run

        with pytest.raises(ConfigError, match="task=export needs a checkpoint: add ckpt=PATH"):
            run(_cfg(tmp_path, None))

    def test_out_dir_and_no_bf16(self, tmp_path: Path) -> None:
        from fcndepth.tasks.export import run

        ckpt = _checkpoint(tmp_path / "c.pt")
        meta = run(_cfg(tmp_path, ckpt, out_dir=str(tmp_path / "exported"), bf16_torchscript=False))
        assert sorted(p.name for p in (tmp_path / "exported").iterdir()) == ["c.export.json", "c.onnx", "c.ts.pt"]
        assert "torchscript_bf16" not in meta["files"]
