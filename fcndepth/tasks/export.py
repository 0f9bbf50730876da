"""``task=export ckpt=PATH``: TorchScript + ONNX next to the checkpoint, a metadata JSON, numerical checks.

Files written beside ``PATH`` (``<stem>`` is its name without ``.pt``):

- ``<stem>.onnx``: ONNX (opset ≥ 17), input ``x`` (1, C, H, W) fp32, output ``depth`` (1, 1, H, W) metres;
- ``<stem>.ts.pt``: frozen TorchScript (``torch.jit.load`` alone), same input and output;
- ``<stem>.bf16.ts.pt``: the same in bf16 (input bf16 channels_last, output fp32), where the CPU has bf16;
- ``<stem>.export.json``: what a runtime needs to feed the model (channels, image scaling, flow convention
  and normalisation, size granularity), the depth range, the training config's hash, and the checks.

The checks run ONNX Runtime and the TorchScript files against eager fp32 at the checkpoint's resolution and,
for dynamic H and W, at a second one. A failing fp32 check removes the files and raises.
"""

from __future__ import annotations

import copy
import logging
import os
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig

from fcndepth.checkpoint import load_model
from fcndepth.device import cpu_has_fast_bf16
from fcndepth.errors import ConfigError, DataError
from fcndepth.eval.tables import to_markdown
from fcndepth.io.atomic import write_json_atomic
from fcndepth.speed.export import (
    INPUT_NAME,
    OUTPUT_NAME,
    export_onnx,
    export_torchscript,
    max_rel_diff,
    multiple_of,
    onnx_session,
    run_onnx,
)
from fcndepth.speed.threads import torch_threads
from fcndepth.tasks import output_dir

log = logging.getLogger(__name__)

FORMAT = "fcndepth-export"
VERSION = 1
CHANNELS = {"image": ["r", "g", "b"], "image+flow": ["r", "g", "b", "flow_u", "flow_v"]}


def example_input(channels: int, height: int, width: int, clip: float, seed: int = 0) -> torch.Tensor:
    """Return a fixed (1, C, H, W) check input: RGB uniform in [0, 1], flow channels uniform in [-clip, clip]."""
    gen = torch.Generator().manual_seed(seed)
    x = torch.rand(1, channels, height, width, generator=gen)
    x[:, 3:] = (x[:, 3:] * 2.0 - 1.0) * clip
    return x


def input_spec(meta: dict[str, Any], channels: int, step: int, dynamic_hw: bool) -> dict[str, Any]:
    """Return the JSON description of the network input a runtime must build."""
    flow = meta["flow_input"]
    spec = {
        "name": INPUT_NAME, "layout": "NCHW", "dtype": "float32", "batch": 1,
        "channels": CHANNELS.get(meta["inputs"], [f"c{i}" for i in range(channels)]),
        "height": int(meta["height"]), "width": int(meta["width"]), "dynamic_hw": dynamic_hw,
        "multiple_of": step,
        "image": "RGB, float32 = uint8 / 255, values in [0, 1]",
    }
    if meta["inputs"] == "image+flow":
        spec["flow"] = (
            "optical flow in pixels on frame t's grid pointing to where each pixel lies in frame t-1 "
            "(channel u = right, v = down; OpenCV DIS: calc(gray_t, gray_prev)), normalised as "
            f"clip(flow_px / ({flow['scale_rel_width']} * W), -{flow['clip']}, {flow['clip']}) with W the "
            "input width in pixels"
        )
    return spec


def _check(fn: Any, model: torch.nn.Module, *xs: torch.Tensor) -> float:
    """Return the largest max relative difference of ``fn`` to eager ``model`` over the inputs ``xs``."""
    with torch.inference_mode():
        return max(max_rel_diff(fn(x).float(), model(x).float()) for x in xs)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Export ``cfg.ckpt`` and write its metadata; return the metadata dict (also printed as a table).

    Raises:
        ConfigError: if no checkpoint is given or the opset is below 17.
        CheckpointError: if the checkpoint cannot be loaded.
        DataError: if an export fails or an fp32 export differs from eager by more than ``rtol_fp32``.
    """
    if cfg.ckpt is None:
        raise ConfigError("task=export needs a checkpoint: add ckpt=PATH (a .pt written by task=train)")
    threads = int(cfg.task.threads) if cfg.task.threads is not None else (os.cpu_count() or 1)
    with torch_threads(threads):
        return _run(cfg, threads)


def _run(cfg: DictConfig, threads: int) -> dict[str, Any]:
    task = cfg.task
    ckpt = Path(cfg.ckpt)
    model, meta = load_model(ckpt, "cpu")
    model.eval()
    folder = Path(task.out_dir) if task.out_dir is not None else ckpt.parent
    stem = folder / (ckpt.name[: -len(".pt")] if ckpt.name.endswith(".pt") else ckpt.name)
    paths = {"onnx": Path(f"{stem}.onnx"), "torchscript": Path(f"{stem}.ts.pt"),
             "torchscript_bf16": Path(f"{stem}.bf16.ts.pt"), "metadata": Path(f"{stem}.export.json")}
    h, w = int(meta["height"]), int(meta["width"])
    c = int(model.in_channels)
    x = example_input(c, h, w, float(meta["flow_input"]["clip"]), int(cfg.seed))
    # Another input of the same size: a tracer that baked a value into a constant is right only on ``x``.
    x_other = example_input(c, h, w, float(meta["flow_input"]["clip"]), int(cfg.seed) + 2)
    step = multiple_of(model, x)
    # A second size, different in both axes and in aspect, to verify that H and W are really dynamic.
    x2 = example_input(c, h + step, w + 3 * step, float(meta["flow_input"]["clip"]), int(cfg.seed) + 1)

    onnx_info = export_onnx(model, x, paths["onnx"], opset=int(task.opset), dynamic_hw=bool(task.dynamic_hw))
    export_torchscript(model, x, paths["torchscript"])
    session = onnx_session(paths["onnx"], threads)
    scripted = torch.jit.load(str(paths["torchscript"]))
    checks: dict[str, Any] = {"rtol_fp32": float(task.rtol_fp32), "rtol_bf16": float(task.rtol_bf16)}
    checks["onnx_max_rel_diff"] = _check(lambda t: run_onnx(session, t), model, x, x_other)
    checks["torchscript_max_rel_diff"] = _check(scripted, model, x, x_other)
    dynamic = {}
    for name, fn in (("onnx", lambda t: run_onnx(session, t)), ("torchscript", scripted)):
        try:
            checks[f"{name}_max_rel_diff_at_{h + step}x{w + 3 * step}"] = diff = _check(fn, model, x2)
            dynamic[name] = diff <= float(task.rtol_fp32)
        except Exception as exc:  # a static export fails at another size; that is the answer
            dynamic[name] = False
            log.info("%s export is not dynamic in H, W: %s", name, exc)
    failed = [k for k in ("onnx_max_rel_diff", "torchscript_max_rel_diff") if checks[k] > float(task.rtol_fp32)]
    if failed:
        for key in ("onnx", "torchscript"):
            paths[key].unlink(missing_ok=True)
        raise DataError(f"export of {ckpt}: {', '.join(failed)} above rtol_fp32={task.rtol_fp32}: "
                        f"{ {k: checks[k] for k in failed} }; exported files removed")

    files = {"onnx": paths["onnx"].name, "torchscript": paths["torchscript"].name}
    if task.bf16_torchscript and cpu_has_fast_bf16():
        xb = x.to(torch.bfloat16).contiguous(memory_format=torch.channels_last)
        model_bf16 = copy.deepcopy(model).to(torch.bfloat16).to(memory_format=torch.channels_last)
        export_torchscript(model_bf16, xb, paths["torchscript_bf16"])
        scripted_bf16 = torch.jit.load(str(paths["torchscript_bf16"]))
        checks["torchscript_bf16_max_rel_diff"] = _check(
            lambda t: scripted_bf16(t.to(torch.bfloat16).contiguous(memory_format=torch.channels_last)), model, x,
            x_other)
        if checks["torchscript_bf16_max_rel_diff"] <= float(task.rtol_bf16):
            files["torchscript_bf16"] = paths["torchscript_bf16"].name
        else:
            paths["torchscript_bf16"].unlink(missing_ok=True)
            checks["torchscript_bf16"] = "removed: drift above rtol_bf16"
    elif task.bf16_torchscript:
        checks["torchscript_bf16"] = "skipped: this CPU has no native bf16"

    import onnxruntime

    metadata = {
        "format": FORMAT, "version": VERSION, "files": files,
        "input": input_spec(meta, c, step, dynamic_hw=all(dynamic.values())),
        "input_torchscript_bf16": "the same input as bfloat16 in channels_last memory format; output float32",
        "dynamic_hw": dynamic,
        "output": {"name": OUTPUT_NAME, "shape": [1, 1, "H", "W"], "dtype": "float32",
                   "unit": "metres, camera z (not range)"},
        "flow_input": dict(meta["flow_input"]), "flow_backend": meta.get("flow"),
        "depth_range_m": [float(meta["min_depth_m"]), float(meta["max_depth_m"])],
        "config_hash": meta["config_hash"], "model_name": meta.get("model_name"),
        "checkpoint": str(ckpt), "epoch": meta.get("epoch"),
        "onnx": onnx_info, "checks": checks,
        "versions": {"torch": torch.__version__, "onnxruntime": onnxruntime.__version__},
    }
    write_json_atomic(paths["metadata"], metadata)
    write_json_atomic(output_dir(cfg) / "export.json", {**metadata, "folder": str(folder)})
    rows = [{"file": v, "check": k.replace("_max_rel_diff", ""), "max_rel_diff": checks.get(f"{k}_max_rel_diff")}
            for k, v in files.items()]
    print(to_markdown(rows, ("file", "check", "max_rel_diff"), digits=8,
                      caption=f"Exported {ckpt} to {folder} (metadata {paths['metadata'].name}); "
                              f"dynamic H, W: {dynamic}; tolerance fp32 {task.rtol_fp32}, bf16 {task.rtol_bf16}."))
    return metadata
