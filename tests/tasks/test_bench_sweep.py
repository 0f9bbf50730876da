"""``task=bench_sweep``: its per-image KITTI-C reference against our ops, and the task on the tiny virtual city (the
fixture ``tiny`` of tests/tasks/conftest.py)."""

from __future__ import annotations

import pytest

from fcndepth.errors import ConfigError
from fcndepth.eval.sweep import parse_conditions
from fcndepth.tasks import run_task
from tests.tasks.helpers import TINY
from tests.training_helpers import PairDataset


class TestBenchReference:
    """The KITTI-C side of task=bench_sweep corrupts with per-image Pillow / numpy: it must match our ops."""

    @pytest.mark.parametrize("entry", ["paper_blur3", "paper_dark", {"name": "gamma", "severities": [4]},
                                       {"name": "contrast", "severities": [2]}])
    def test_reference_matches_the_pair_corruption(self, entry):
        import numpy as np

        from fcndepth.tasks.bench_sweep import reference_op

        cond = parse_conditions([entry])[0][1]
        image = PairDataset(n=1, height=48, width=64)[0]["image_t"]
        image_u8 = np.clip(np.rint(image.permute(1, 2, 0).numpy() * 255), 0, 255).astype(np.uint8)
        ours, _ = cond.build()(image[None], image[None])
        ref = reference_op(cond)(image_u8).astype(np.float64) / 255.0
        diff = np.abs(ours[0].permute(1, 2, 0).numpy() - ref)
        assert diff.mean() < 2.0 / 255 and diff.max() < 12.0 / 255

    def test_no_reference(self):
        from fcndepth.tasks.bench_sweep import reference_op

        with pytest.raises(ConfigError, match=r"no per-image reference for .fog s1. \(PairFog\)"):
            reference_op(parse_conditions([{"name": "fog", "severities": [1]}])[0][1])


@pytest.mark.slow
def test_bench_sweep_runs_and_workflows_agree(tiny):
    compose, ckpt, _ = tiny
    result = run_task(compose([f"ckpt={ckpt}", "task=bench_sweep", "task.max_frames=2",
                           "task.corruptions=[paper_blur3,paper_dark]"], experiment=None, base=TINY[:-1]))
    sweep, kittic = result["rows"]
    assert sweep["frames"] == kittic["frames"] == 2 and sweep["conditions"] == 3
    assert sweep["frame_conditions_per_s"] == pytest.approx(6 / sweep["total_s"])
    assert sweep["speedup"] == pytest.approx(kittic["total_s"] / sweep["total_s"])
    clean = result["agreement"][0]
    assert clean["condition"] == "clean" and clean["delta1_sweep"] == clean["delta1_kittic"]
    for row in result["agreement"][1:]:
        assert row["delta1_sweep"] == pytest.approx(row["delta1_kittic"], abs=0.02)


def test_bench_sweep_needs_a_run(tiny):
    compose, ckpt, _ = tiny
    with pytest.raises(ConfigError, match=r"task.repeats: expected an integer >= 1, got 0"):
        run_task(compose([f"ckpt={ckpt}", "task=bench_sweep", "task.repeats=0"], experiment=None, base=TINY[:-1]))
