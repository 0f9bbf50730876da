"""``task=predict``'s run folder (issue 16.9): nothing written before every frame and name is checked, a reused
folder refused or cleared on request, bad numbers as ConfigErrors naming the option.

Each test failed before the fix (a damaged frame 10 of 10 left 9 depth PNGs and no CSV, a second run mixed its
files with the first's, ``task.batch_size=0`` raised torch's ValueError).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from fcndepth.errors import ConfigError, DataError
from fcndepth.io.png import write_rgb
from fcndepth.tasks import predict
from tests.predict_helpers import ZERO_FLOW, folder_cfg, random_frames, small_checkpoint


class TestRunFolder:
    """#16.9: nothing is written before every frame and output name is checked; a reused folder; bad numbers."""

    def _setup(self, tmp_path: Path, n: int = 3) -> tuple[Path, Path]:
        return small_checkpoint(tmp_path, ZERO_FLOW), random_frames(tmp_path, n)

    def _cfg(self, compose_cfg, tmp_path: Path, ckpt: Path, folder: Path, *extra: str):
        return folder_cfg(compose_cfg, ckpt, folder, "task.batch_size=1", "task.video=false", *extra)

    def test_a_corrupt_last_frame_writes_nothing(self, compose_cfg, tmp_path):
        ckpt, folder = self._setup(tmp_path, 10)  # more than the first few frames the input check reads
        last = folder / "9.png"
        data = bytearray(last.read_bytes())
        data[len(data) // 2] ^= 0x40  # inside the image data: the header still reads, the chunk's CRC fails
        last.write_bytes(bytes(data))
        with pytest.raises(DataError, match=r"9\.png"):
            predict.run(self._cfg(compose_cfg, tmp_path, ckpt, folder))
        written = [p.relative_to(tmp_path / "run") for p in (tmp_path / "run").rglob("*") if p.is_file()]
        assert written == []

    def test_two_frames_with_one_output_name_write_nothing(self, compose_cfg, tmp_path):
        ckpt, folder = self._setup(tmp_path, 1)
        (folder / "0.png").rename(folder / "a b.png")
        write_rgb(folder / "a_b.png", np.random.default_rng(1).random((32, 64, 3)))
        with pytest.raises(DataError, match=r"'a b\.png' and 'a_b\.png' .*'a_b'"):
            predict.run(self._cfg(compose_cfg, tmp_path, ckpt, folder))
        assert not any(p.is_file() for p in (tmp_path / "run").rglob("*"))

    def test_a_reused_folder_is_refused_then_cleared_on_request(self, compose_cfg, tmp_path):
        ckpt, folder = self._setup(tmp_path)
        predict.run(self._cfg(compose_cfg, tmp_path, ckpt, folder))
        run = tmp_path / "run"
        assert (run / "depth" / "2.png").is_file()
        (run / "notes.txt").write_text("mine\n")
        (folder / "2.png").unlink()
        with pytest.raises(ConfigError, match=rf"{run} already holds .*predictions\.csv.*hydra\.run\.dir=.*"
                                              r"task\.overwrite=true"):
            predict.run(self._cfg(compose_cfg, tmp_path, ckpt, folder))
        assert (run / "depth" / "2.png").is_file()  # refused: the earlier outputs are untouched
        predict.run(self._cfg(compose_cfg, tmp_path, ckpt, folder, "task.overwrite=true"))
        assert sorted(p.name for p in (run / "depth").iterdir()) == ["0.png", "1.png"]
        assert len(list(csv.DictReader((run / "predictions.csv").open()))) == 2
        assert (run / "notes.txt").read_text() == "mine\n"  # not the task's: kept

    def test_overwrite_keeps_the_old_outputs_when_a_frame_is_bad(self, compose_cfg, tmp_path):
        ckpt, folder = self._setup(tmp_path, 10)
        predict.run(self._cfg(compose_cfg, tmp_path, ckpt, folder))
        before = {p: p.read_bytes() for p in (tmp_path / "run").rglob("*") if p.is_file()}
        write_rgb(folder / "0.png", np.zeros((32, 64, 3)))  # new pixels: a rerun would change outputs
        (folder / "9.png").write_bytes((folder / "9.png").read_bytes()[:-20])  # cut short
        with pytest.raises(DataError, match=r"9\.png"):
            predict.run(self._cfg(compose_cfg, tmp_path, ckpt, folder, "task.overwrite=true"))
        assert {p: p.read_bytes() for p in (tmp_path / "run").rglob("*") if p.is_file()} == before

    @pytest.mark.parametrize(
        ("option", "match"),
        [("task.batch_size=0", r"task\.batch_size: expected an integer >= 1, got 0"),
         ("task.batch_size=1.5", r"task\.batch_size: expected an integer >= 1, got 1\.5"),
         ("task.num_workers=-1", r"task\.num_workers: expected an integer >= 0, got -1"),
         ("task.preview_frames=-2", r"task\.preview_frames: expected an integer >= 0, got -2"),
         ("task.max_frames=0", r"task\.max_frames: expected null or an integer >= 1, got 0"),
         ("task.colour_min_depth_m=0", r"task\.colour_min_depth_m: expected a depth > 0"),
         ("task.colour_max_depth_m=0.5", r"task\.colour_max_depth_m: expected null or a depth > "
                                         r"task\.colour_min_depth_m \(1\.0\), got 0\.5"),
         ("task.fps=0", r"task\.fps: expected null or a frame rate > 0"),
         ("task.view_scale=0", r"task\.view_scale: expected null or an integer >= 1, got 0"),
         ("task.video=maybe", r"task\.video: expected true or false, got 'maybe'")],
    )
    def test_bad_numbers_are_config_errors_naming_the_option(self, compose_cfg, tmp_path, option, match):
        ckpt, folder = self._setup(tmp_path, 2)
        with pytest.raises(ConfigError, match=match):
            predict.run(self._cfg(compose_cfg, tmp_path, ckpt, folder, option))
        assert not (tmp_path / "run" / "predictions.csv").exists()
