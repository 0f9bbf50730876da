"""``task=predict`` writes the ground mask of a vertical-world network (``ground/<frame>.png``)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import torch

from fcndepth.checkpoint import save_checkpoint
from fcndepth.data.folder import default_intrinsics
from fcndepth.io.png import read_rgb, read_uint8_png
from fcndepth.models.fcn import DepthFCN
from fcndepth.tasks import predict
from tests.predict_helpers import folder_cfg, random_frames, small_checkpoint
from tests.training_helpers import SMALL_MODEL, meta

VW_MODEL = {**SMALL_MODEL, "vertical_world": True}


def _vw_checkpoint(tmp_path: Path) -> tuple[Path, DepthFCN]:
    """Return a small vertical-world checkpoint whose ground logit varies over the frame, and its model."""
    torch.manual_seed(0)
    model = DepthFCN(**{k: v for k, v in VW_MODEL.items() if k != "_target_"})
    with torch.no_grad():
        model.up3.weight.normal_(std=2.0)  # untrained, p would be sigmoid(3) almost everywhere
        model.up3.bias.zero_()
    ckpt = save_checkpoint(tmp_path / "vw.pt", {"model": model.state_dict(), "model_config": VW_MODEL,
                                                "meta": {**meta(), "flow": {"_target_": "fcndepth.flow.zero.ZeroFlow"},
                                                         "single_frames": True}})
    return ckpt, model.eval()


def test_ground_mask_is_the_last_layers_logit(compose_cfg, tmp_path):
    ckpt, model = _vw_checkpoint(tmp_path)
    folder = random_frames(tmp_path, 2)
    out = tmp_path / "out"
    predict.run(folder_cfg(compose_cfg, ckpt, folder, "flow=zero", "task.flow_from=config",
                           f"paths.output_dir={out}"))
    rows = list(csv.DictReader((out / "predictions.csv").open()))
    # The logit straight from the last transposed convolution (channel 1), by a hook: not the code under test.
    seen = []
    model.up3.register_forward_hook(lambda mod, args, result: seen.append(result[:, 1].detach()))
    spread = []
    for row in rows:
        image = torch.from_numpy(read_rgb(folder / row["name"])).permute(2, 0, 1)[None].float()
        K = torch.from_numpy(default_intrinsics(32, 64).astype(np.float32))[None]
        with torch.no_grad():
            model(torch.cat([image, torch.zeros(1, 2, 32, 64)], 1), K)
        expected = 1.0 / (1.0 + np.exp(-seen[-1][0].double().numpy()))
        mask = read_uint8_png(out / row["ground_png"])
        assert row["ground_png"] == f"ground/{Path(row['name']).stem}.png" and mask.shape == (32, 64)
        assert np.abs(mask - expected * 255.0).max() <= 0.5 + 1e-3
        assert float(row["ground_fraction"]) == np.mean(expected > 0.5)
        spread.append(int(mask.max()) - int(mask.min()))
    assert min(spread) > 50  # the test has a mask to read, not a constant
    # preview.png shows it right of the depth: RGB | depth | mask, 4 px apart, a 12 px label above each frame.
    preview = np.rint(read_rgb(out / "preview.png") * 255).astype(int)
    first = read_uint8_png(out / rows[0]["ground_png"])
    assert preview.shape[1] == 3 * 64 + 2 * 4
    assert np.array_equal(preview[12:44, 136:, 0], first) and np.array_equal(preview[12:44, 136:, 2], first)
    # The head keeps nothing once predict is done (the logit is recorded only inside it).
    assert all(m.last_ground_logit is None and not m.record for m in [model.vertical])


def test_no_ground_mask_without_a_vertical_world(compose_cfg, tmp_path):
    ckpt = small_checkpoint(tmp_path, {"_target_": "fcndepth.flow.zero.ZeroFlow"}, single_frames=True)
    out = tmp_path / "out"
    predict.run(folder_cfg(compose_cfg, ckpt, random_frames(tmp_path, 1), f"paths.output_dir={out}"))
    header = (out / "predictions.csv").read_text().splitlines()[0].split(",")
    assert "ground_png" not in header and "ground_fraction" not in header and not (out / "ground").exists()
