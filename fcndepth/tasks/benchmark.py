"""``task=benchmark``: every FCN × resolution × backend at batch 1, and the whole real-time pipeline.

For each variant and resolution: parameters, FLOPs counted from the layers, median latency, fps, GFLOP/s
and its share of the fp32 / bf16 matmul peaks measured in the same run, the drift of each backend against
fp32 eager on a fixed input, and (with ``ckpt=PATH``) δ<1.25 on the test split per backend. Then the
pipeline frame → flow → input → model → depth with each variant's fastest backend. See docs/performance.md.
"""

from __future__ import annotations

import logging
import os
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig
from torch.utils.data import default_collate
from tqdm.auto import tqdm

from fcndepth.checkpoint import build_flow_from_meta
from fcndepth.errors import ConfigError
from fcndepth.eval.tables import to_markdown
from fcndepth.flow.normalize import FlowNormalization
from fcndepth.inference import model_input
from fcndepth.options import load, options
from fcndepth.speed.backends import Runner, known_backends
from fcndepth.speed.bench import COLUMNS, Variant, benchmark_cell, default_init
from fcndepth.speed.flops import CONVENTION
from fcndepth.speed.peaks import measure_peaks
from fcndepth.speed.pipeline import STAGES, frame_to_tensor, synthetic_frames, time_pipeline
from fcndepth.speed.report import machine_info, write_report
from fcndepth.speed.threads import torch_threads
from fcndepth.tasks import output_dir

log = logging.getLogger(__name__)

PIPELINE_COLUMNS = ("variant", "resolution", "backend", "flow", *(f"{s}_ms" for s in STAGES), "total_ms",
                    "total_min_ms", "Hz")


def model_names() -> list[str]:
    """Return the names of every yaml in the installed ``conf/model`` folder."""
    return options("model")


def build_variant_model(name: str) -> torch.nn.Module:
    """Return the model ``conf/model/<name>.yaml`` describes.

    Raises:
        ConfigError: if there is no such yaml (the message lists the known ones).
    """
    if name not in model_names():
        raise ConfigError(f"benchmark.variants: unknown model {name!r}; known: {', '.join(model_names())}")
    return instantiate(load("model", name))


def _resolutions(cfg: DictConfig) -> list[tuple[int, int]]:
    out = []
    for res in cfg.task.resolutions:
        if len(res) != 2 or int(res[0]) < 16 or int(res[1]) < 16:
            raise ConfigError(f"benchmark.resolutions: expected [height, width] pairs >= 16, got {list(res)}")
        out.append((int(res[0]), int(res[1])))
    return out


def _delta_fn(cfg: DictConfig, model: torch.nn.Module, meta: dict[str, Any]) -> Any:
    """Return ``f(runner) -> δ<1.25`` on the configured split, inputs assembled once for every backend."""
    source = instantiate(cfg.data)
    if (int(source.height), int(source.width)) != (int(meta["height"]), int(meta["width"])):
        raise ConfigError(
            f"benchmark: checkpoint {cfg.ckpt} was trained at {meta['height']}×{meta['width']} but data "
            f"({source.describe()}) comes at {source.height}×{source.width}; pick the data it was trained on"
        )
    source.prepare()
    dataset = source.dataset(str(cfg.task.accuracy.split))
    limit = cfg.task.accuracy.max_images
    n = len(dataset) if limit is None else min(len(dataset), int(limit))
    flow_backend = None
    if model.inputs == "image+flow":
        # The checkpoint's own flow goes through the allow-list; the config's is the user's.
        flow_backend = (build_flow_from_meta(meta["flow"], cfg.ckpt) if meta.get("flow")
                        else instantiate(cfg.flow))
    flow_norm = FlowNormalization.from_dict(meta["flow_input"])
    samples = []
    for i in tqdm(range(n), desc="benchmark: test inputs", leave=False):
        batch = default_collate([dataset[i]])
        x = model_input(model.inputs, batch["image_t"], batch["image_prev"], flow_backend, flow_norm, batch=batch)
        samples.append((x, batch["depth"], batch["valid"], list(batch["name"])))

    def delta(runner: Runner) -> float:
        evaluator = instantiate(cfg.metrics)
        for x, depth, valid, names in samples:
            evaluator.update(runner.run(x), depth, valid, names)
        return float(evaluator.compute()["delta1"])

    return delta, (int(meta["height"]), int(meta["width"])), source.describe()


def _variants(cfg: DictConfig, notes: list[str]) -> list[Variant]:
    names = list(cfg.task.variants) if cfg.task.variants is not None else model_names()
    variants, left_out = [], []
    for name in names:
        model = build_variant_model(name)
        if not getattr(model, "trainable", False):
            left_out.append(name)
            continue
        variants.append(Variant(name, default_init(model), model.inputs, "default init (untrained)"))
    if left_out:
        notes.append(f"Not timed (reference baselines, not networks): {', '.join(left_out)}.")
    if cfg.ckpt is None:
        notes.append("δ<1.25: no checkpoint (run with ckpt=PATH for δ per backend on the test split).")
        return variants
    from fcndepth.checkpoint import load_model

    model, meta = load_model(cfg.ckpt, "cpu")
    delta, res, described = _delta_fn(cfg, model, meta)
    name = str(meta.get("model_name") or "checkpoint")
    ckpt_variant = Variant(name, model, model.inputs, f"checkpoint epoch {meta.get('epoch')}", delta, res)
    notes.append(f"δ<1.25 of {name} from {cfg.ckpt} on {described}, split {cfg.task.accuracy.split}, "
                 f"at {res[0]}×{res[1]}; delta1_change is against eager fp32.")
    return [v for v in variants if v.name != name] + [ckpt_variant]


def _fixed_input(variant: Variant, height: int, width: int, flow_backend: Any, flow_norm: FlowNormalization,
                 seed: int) -> torch.Tensor:
    frames = synthetic_frames(height, width, count=2, seed=seed)
    image_prev, image_t = frame_to_tensor(frames[0]), frame_to_tensor(frames[1])
    return model_input(variant.inputs, image_t, image_prev, flow_backend, flow_norm)


def run(cfg: DictConfig) -> dict[str, Any]:
    """Run the benchmark of ``cfg.task`` and write its tables and chart; return a summary dict.

    Returns:
        ``{"rows": [...], "pipeline": [...], "peaks": {...}, "paths": {...}}``.

    Raises:
        ConfigError: on an unknown variant or backend, a bad resolution, or runs < 1.
    """
    threads = int(cfg.task.threads) if cfg.task.threads is not None else (os.cpu_count() or 1)
    with torch_threads(threads):
        return _run(cfg, threads)


def _run(cfg: DictConfig, threads: int) -> dict[str, Any]:
    task = cfg.task
    unknown = sorted(set(task.backends) - set(known_backends()))
    if unknown:
        raise ConfigError(f"benchmark.backends: unknown {unknown}; known: {', '.join(known_backends())}")
    resolutions = _resolutions(cfg)
    notes = [f"{CONVENTION}.", "Latency: median of "
             f"{task.runs} calls after {task.warmup} warm-up calls, batch 1; fps = 1000 / latency_ms; "
             "drift_max_rel: max |out − eager fp32| / eager fp32 on a fixed input (textured frames + flow)."]
    info = machine_info(threads)
    variants = _variants(cfg, notes)
    flow_backend = instantiate(cfg.flow)
    flow_norm = instantiate(cfg.flow_input)
    print(f"benchmark: measuring matmul peaks ({task.peaks.size}², {threads} threads)")
    peaks = measure_peaks(int(task.peaks.size), int(task.peaks.repeats))
    rows: list[dict[str, Any]] = []
    pipeline_rows: list[dict[str, Any]] = []
    bar = tqdm(total=len(variants) * len(resolutions) * len(task.backends), desc="benchmark")
    for variant in variants:
        for h, w in resolutions:
            x = _fixed_input(variant, h, w, flow_backend, flow_norm, int(cfg.seed))
            cell_rows, best = benchmark_cell(variant, x, list(task.backends), peaks, int(task.runs),
                                             int(task.warmup), threads,
                                             progress=lambda s: (bar.set_postfix_str(s), bar.update(1)))
            rows += cell_rows
            if task.pipeline.enabled and best is not None:
                frames = synthetic_frames(h, w, count=8, seed=int(cfg.seed))
                timing = time_pipeline(best, variant.inputs, flow_backend, flow_norm, frames,
                                       int(task.pipeline.steps), int(task.pipeline.warmup))
                pipeline_rows.append({
                    "variant": variant.name, "resolution": f"{h}×{w}", "backend": best.name,
                    "flow": repr(flow_backend) if variant.inputs == "image+flow" else "none (image only)",
                    **{f"{s}_ms": v for s, v in timing.stage_ms.items()}, "total_ms": timing.total_ms,
                    "total_min_ms": timing.total_min_ms, "Hz": timing.hz,
                })
    bar.close()
    info["load_avg_1min_end"] = os.getloadavg()[0]
    if pipeline_rows:
        notes.append(f"Pipeline: median over {task.pipeline.steps} frames of a panning texture; each variant "
                     "with its fastest backend at that resolution; frame_in = uint8 RGB → float tensor.")
    paths = write_report(output_dir(cfg), rows, COLUMNS, pipeline_rows, PIPELINE_COLUMNS, info, peaks, notes)
    print(to_markdown(rows, COLUMNS, digits=3))
    if pipeline_rows:
        print(to_markdown(pipeline_rows, PIPELINE_COLUMNS, digits=3))
    print(f"peaks: fp32 {peaks['fp32']:.0f} GFLOP/s, bf16 {peaks['bf16'] or float('nan'):.0f} GFLOP/s; "
          f"load average {info['load_avg_1min_start']:.2f} → {info['load_avg_1min_end']:.2f}")
    print(f"benchmark written to {paths['report.md'].parent}")
    return {"rows": rows, "pipeline": pipeline_rows, "peaks": peaks, "paths": {k: str(v) for k, v in paths.items()}}
