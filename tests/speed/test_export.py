"""Export functions: TorchScript + ONNX files, ONNX Runtime against eager (the task and the metadata JSON a runtime
reads: tests/tasks/test_export.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from fcndepth.errors import ConfigError
from fcndepth.speed.export import (
    export_onnx,
    export_torchscript,
    max_rel_diff,
    multiple_of,
    onnx_session,
    run_onnx,
)
from tests.speed.nets import TinyDepthNet


class TestExportFunctions:
    def test_onnx_dynamic_matches_eager(self, tmp_path: Path) -> None:
        net, x = TinyDepthNet().eval(), torch.rand(1, 5, 16, 24)
        info = export_onnx(net, x, tmp_path / "m.onnx", opset=17)
        assert info["opset"] == 17
        session = onnx_session(tmp_path / "m.onnx", threads=1)
        for shape in ((1, 5, 16, 24), (1, 5, 32, 20)):
            y = torch.rand(shape)
            assert max_rel_diff(run_onnx(session, y), net(y)) < 1e-4

    def test_onnx_file_is_valid(self, tmp_path: Path) -> None:
        import onnx

        export_onnx(TinyDepthNet().eval(), torch.rand(1, 5, 16, 24), tmp_path / "m.onnx")
        proto = onnx.load(str(tmp_path / "m.onnx"))
        onnx.checker.check_model(proto)
        assert max(o.version for o in proto.opset_import if o.domain in ("", "ai.onnx")) >= 17
        assert [i.name for i in proto.graph.input] == ["x"] and [o.name for o in proto.graph.output] == ["depth"]

    def test_torchscript_round_trip(self, tmp_path: Path) -> None:
        net, x = TinyDepthNet().eval(), torch.rand(1, 5, 16, 24)
        export_torchscript(net, x, tmp_path / "m.ts.pt")
        loaded = torch.jit.load(str(tmp_path / "m.ts.pt"))
        y = torch.rand(1, 5, 16, 24)
        torch.testing.assert_close(loaded(y), net(y))

    def test_multiple_of(self) -> None:
        assert multiple_of(TinyDepthNet().eval(), torch.rand(1, 5, 16, 24)) == 4

    def test_max_rel_diff(self) -> None:
        ref = torch.tensor([1.0, 2.0, 4.0])
        assert max_rel_diff(ref.clone(), ref) == 0.0
        assert max_rel_diff(torch.tensor([1.0, 2.2, 4.0]), ref) == pytest.approx(0.1)
        with pytest.raises(ConfigError, match="cannot compare outputs of shapes"):
            max_rel_diff(ref, ref[:2])

    def test_opset_too_old(self, tmp_path: Path) -> None:
        with pytest.raises(ConfigError, match="export.opset: expected >= 17, got 13"):
            export_onnx(TinyDepthNet(), torch.rand(1, 5, 8, 8), tmp_path / "m.onnx", opset=13)
