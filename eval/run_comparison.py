"""Training runs side by side: synthetic and real-frame δ<1.25 against the training frames seen and the time.

Each run folder is one ``train_eval`` (or ``evaluate`` of a trained checkpoint) output: ``metrics.json`` (the
synthetic split, ``by_kind`` and ``real`` tables), ``train.json`` (steps, seconds) and ``.hydra/config.yaml``
(the training set's size, the batch size). Nothing is recomputed: the figures are the reports' own numbers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure
from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter
from omegaconf import OmegaConf

from fcndepth.errors import DataError
from fcndepth.io.atomic import atomic_path, read_json

COLUMNS = ("run", "model", "train_frames", "images_seen", "train_minutes", "synthetic_delta1", "car_delta1",
           "real_delta1", "real_abs_rel", "real_si_log", "real_ground_plane_delta1")
# Added by ``task=compare_runs task.latency.enabled=true``: each run's best.pt timed at batch 1.
LATENCY_COLUMNS = ("resolution", "latency_ms", "fps", "latency_backend")
# The paper's speed claim (Mancini et al., IROS 2016): about 300 frames/s on a Tesla K40.
PAPER_HZ = 300.0


def run_row(folder: Path, label: str | None = None) -> dict[str, Any]:
    """Return one row of :data:`COLUMNS` for the run ``folder`` (NaN where a table is missing; ``car_delta1`` is the
    whole split's where the set has no drone flights, ``data.drone_fraction: 0``).

    Raises:
        DataError: when the folder has no ``metrics.json`` or no resolved config.
    """
    metrics = read_json(folder / "metrics.json")
    cfg_path = folder / ".hydra" / "config.yaml"
    if not cfg_path.is_file():
        raise DataError(f"{folder}: no .hydra/config.yaml (not a run folder of this toolkit)")
    cfg = OmegaConf.load(cfg_path)
    model = str(metrics["model"])
    train = read_json(folder / "train.json") if (folder / "train.json").is_file() else {}
    sequences = OmegaConf.select(cfg, "data.sequences.train", default=None)
    per_seq = OmegaConf.select(cfg, "data.frames_per_sequence", default=None)
    batch = OmegaConf.select(cfg, "trainer.batch_size", default=None)
    nan = math.nan
    kinds = metrics.get("by_kind", {})
    synthetic = _number(metrics["metrics"][model].get("delta1"))
    car = _number(kinds.get(f"{model} (car)", {}).get("delta1"))
    if not kinds and OmegaConf.select(cfg, "data.drone_fraction", default=None) == 0:
        car = synthetic  # a set without drone flights: its whole split is the car split
    real = metrics.get("real", {}).get("metrics", {})
    return {
        "run": label or folder.name,
        "model": model,
        "train_frames": int(sequences) * int(per_seq) if sequences is not None and per_seq is not None else nan,
        "images_seen": int(train["steps"]) * int(batch) if train.get("steps") and batch else nan,
        "train_minutes": float(train["seconds"]) / 60 if train.get("seconds") else nan,
        "synthetic_delta1": synthetic,
        "car_delta1": car,
        "real_delta1": _number(real.get(model, {}).get("delta1")),
        "real_abs_rel": _number(real.get(model, {}).get("abs_rel")),
        "real_si_log": _number(real.get(model, {}).get("si_log")),
        "real_ground_plane_delta1": _number(real.get("ground_plane", {}).get("delta1")),
    }


def _number(value: Any) -> float:
    """Return ``value`` as a float, NaN where it is missing (``null`` in the JSON, or absent)."""
    return math.nan if value is None else float(value)


def comparison_figure(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """Write δ<1.25 (synthetic car split and real frames) against images seen and training minutes; return path."""
    fig = Figure(figsize=(11, 4.2))
    axes = fig.subplots(1, 2)
    for ax, x_key, x_label in ((axes[0], "images_seen", "training images seen (steps × batch)"),
                               (axes[1], "train_minutes", "training time (min, data preparation included)")):
        series = (("real_delta1", "o", "real KITTI frames"), ("car_delta1", "s", "synthetic car split"))
        for key, marker, label in series:
            pts = [(r[x_key], r[key], r["run"]) for r in rows if not (math.isnan(r[x_key]) or math.isnan(r[key]))]
            if pts:
                ax.scatter([p[0] for p in pts], [p[1] for p in pts], marker=marker, label=label)
                for x, y, name in pts:
                    ax.annotate(name, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
        flat = [r["real_ground_plane_delta1"] for r in rows if not math.isnan(r["real_ground_plane_delta1"])]
        if flat:
            ax.axhline(flat[0], color="grey", linestyle="--", label="flat road (ground_plane) on the real frames")
        ax.set_xlabel(x_label)
        ax.set_ylabel("δ < 1.25")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower right")
    fig.suptitle("Depth accuracy against training, trained on the virtual city only")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return path


def latency_figure(rows: Sequence[dict[str, Any]], path: Path, machine: str) -> Path:
    """Write real-frame δ<1.25 against batch-1 latency (log axis), the paper's 300 Hz marked; return ``path``.

    ``rows`` need ``latency_ms`` and ``real_delta1``; ``machine`` names the CPU in the title.
    """
    fig = Figure(figsize=(8.5, 5.2))
    ax = fig.subplots()
    pts = [r for r in rows if not (math.isnan(r.get("latency_ms", math.nan)) or math.isnan(r["real_delta1"]))]
    ax.scatter([r["latency_ms"] for r in pts], [r["real_delta1"] for r in pts], marker="o", zorder=3,
               label="network (real KITTI frames)")
    # Labels alternate above and below their points, so that neighbours do not print over each other.
    for i, r in enumerate(sorted(pts, key=lambda r: r["real_delta1"])):
        ax.annotate(f"{r['run']} ({r['model']}, {r.get('resolution', '')})", (r["latency_ms"], r["real_delta1"]),
                    textcoords="offset points", xytext=(5, 5 if i % 2 == 0 else -11), fontsize=7)
    ax.axvline(1000.0 / PAPER_HZ, color="tab:red", linestyle=":",
               label=f"paper: about {PAPER_HZ:.0f} Hz ({1000.0 / PAPER_HZ:.2f} ms) on a Tesla K40")
    flat = [r["real_ground_plane_delta1"] for r in rows if not math.isnan(r["real_ground_plane_delta1"])]
    if flat:
        ax.axhline(flat[0], color="grey", linestyle="--", label="flat road (ground_plane)")
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(FixedLocator([1, 2, 3, 5, 10, 20, 30, 50, 100, 200]))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.margins(x=0.15, y=0.12)
    ax.set_xlabel("batch-1 latency of the network (ms, log scale; fastest backend of each)")
    ax.set_ylabel("δ < 1.25 on real frames")
    ax.set_title(f"Accuracy against speed, trained on the virtual city only\n{machine}", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3, frameon=False)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return path
