"""``task=bench_corruptions`` end to end on tiny frames, its interleaved timing and its source frame."""

from __future__ import annotations

import csv

import numpy as np

from fcndepth.tasks import run_task


def test_bench_corruptions_writes_tables(compose_cfg, capsys):
    cfg = compose_cfg([
        "task=bench_corruptions", "task.height=32", "task.width=48", "task.batch_size=2", "task.repeats=1",
        "task.corruptions=[gaussian_blur,paper_dark,jpeg]", "task.severities=[1,5]", "device=cpu",
    ])
    result = run_task(cfg)
    assert result["rows"] == 5
    out = cfg.paths.output_dir
    with open(f"{out}/bench_corruptions.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["corruption"], r["severity"]) for r in rows] == [
        ("gaussian_blur", "1"), ("gaussian_blur", "5"), ("paper_dark", "preset"), ("jpeg", "1"), ("jpeg", "5")]
    for r in rows:
        assert float(r["ours_ms"]) > 0 and float(r["reference_ms"]) > 0
        assert abs(float(r["speedup"]) - float(r["reference_ms"]) / float(r["ours_ms"])) < 1e-6
    assert rows[0]["reference"] == "Pillow GaussianBlur"
    assert "| gaussian_blur | 1 |" in capsys.readouterr().out


def test_timings_alternate_between_ours_and_the_reference():
    from fcndepth.tasks.bench_corruptions import _time_interleaved

    calls, synced = [], []
    fns = [lambda: calls.append("ours"), lambda: calls.append("reference")]
    timings = _time_interleaved(fns, 3, [lambda: synced.append("ours"), lambda: synced.append("reference")])
    # one warm-up call each, then ours, reference, ours, ... each followed by its own sync
    assert calls == ["ours", "reference"] * 4 and synced == calls
    assert len(timings) == 2 and all(0 <= best <= median for best, median in timings)


def test_source_frame_comes_from_the_configured_folder(tmp_path):
    from PIL import Image

    from fcndepth.tasks.bench_corruptions import load_frame

    rgb = np.zeros((8, 12, 3), np.uint8)
    rgb[:, :, 1] = 200
    Image.fromarray(rgb).save(tmp_path / "000000.png")
    frame, source = load_frame(None, 8, 12, str(tmp_path))
    assert source == "KITTI 000000.png" and np.array_equal(frame, rgb)
    frame, source = load_frame(None, 8, 12, str(tmp_path / "absent"))
    assert source.startswith("scikit-image astronaut") and frame.shape == (8, 12, 3)
