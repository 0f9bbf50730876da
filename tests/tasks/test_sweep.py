"""``task=sweep``: condition parsing, the engine against the evaluation loop, determinism, bad input, and (with the
virtual-city data) the task end to end, including a two-job joblib multirun."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from fcndepth.errors import ConfigError
from fcndepth.eval.formulas import METRIC_NAMES
from fcndepth.eval.metrics import DepthEvaluator
from fcndepth.eval.sweep import Condition, SweptModel, parse_conditions, result_rows, run_sweep
from fcndepth.evaluation import evaluate_model, make_loader
from fcndepth.flow.dis import DISFlow
from fcndepth.flow.normalize import FlowNormalization
from tests.tasks.helpers import TINY
from tests.training_helpers import PairDataset, small_model

BLUR = {"name": "gaussian_blur", "param": "radius_px", "values": [0, 1, 3], "column": "blur_radius_px",
        "clean_value": 0}


class TestConditions:
    def test_parameter_values_and_clean_value(self):
        conditions, param = parse_conditions([BLUR])
        assert [c.label for c in conditions] == ["clean", "gaussian_blur radius_px=1", "gaussian_blur radius_px=3"]
        assert conditions[2].params == (("radius_px", 3.0),) and conditions[2].value == 3.0
        assert param.column == "blur_radius_px" and param.clean_value == 0.0

    def test_severities_presets_and_all(self):
        conditions, param = parse_conditions([{"name": "gamma", "severities": [1, 5]}, "paper_dark"])
        assert [(c.corruption, c.severity) for c in conditions] == [(None, None), ("gamma", 1), ("gamma", 5),
                                                                    ("paper_dark", None)]
        assert param is None
        every, _ = parse_conditions([{"name": "all", "severities": [2], "exclude": ["gamma"]}])
        names = {c.corruption for c in every[1:]}
        assert "gaussian_blur" in names and "gamma" not in names and "paper_blur3" not in names

    def test_unknown_corruption_lists_known_ones(self):
        with pytest.raises(ValueError, match=r"task.corruptions\[0\]: unknown corruption 'fgo'; known corruptions: "
                                             r".*gaussian_blur.*paper_dark"):
            parse_conditions(["fgo"])

    @pytest.mark.parametrize("severity", [0, 6])
    def test_severity_outside_1_to_5(self, severity):
        with pytest.raises(ValueError, match=f"severity must lie in 1-5, got {severity}"):
            parse_conditions([{"name": "gamma", "severities": [1, severity]}])

    def test_other_bad_entries(self):
        with pytest.raises(ValueError, match="has severity levels; write"):
            parse_conditions(["gamma"])
        with pytest.raises(ValueError, match=r"unknown keys \['severity'\]"):
            parse_conditions([{"name": "gamma", "severity": 2}])
        with pytest.raises(ValueError, match="needs a non-empty list 'values'"):
            parse_conditions([{"name": "gaussian_blur", "param": "radius_px"}])
        with pytest.raises(ValueError, match="conditions listed twice"):
            parse_conditions(["paper_dark", "paper_dark"])
        with pytest.raises(ValueError, match=r"exclude: unknown corruptions \['nope'\]"):
            parse_conditions([{"name": "all", "severities": [1], "exclude": ["nope"]}])

    def test_seed_depends_on_condition_and_batch_only(self):
        c = Condition("fog s1", "fog", 1)
        assert c.seed(0, 3) == Condition("fog s1", "fog", 1).seed(0, 3)
        assert len({c.seed(0, 3), c.seed(1, 3), c.seed(0, 4), Condition("fog s2").seed(0, 3)}) == 4


class CountingDataset(PairDataset):
    """PairDataset that counts item loads."""

    loads = 0

    def __getitem__(self, i):
        CountingDataset.loads += 1
        return super().__getitem__(i)


class RecordingFlow:
    """A flow backend that records the frames it was given (and delegates to DIS)."""

    name, needs_batch = "dis", False

    def __init__(self):
        self.inner, self.calls = DISFlow(), []

    def __call__(self, image_t, image_prev, batch=None):
        self.calls.append((image_t.clone(), image_prev.clone()))
        return self.inner(image_t, image_prev, batch=batch)


def _models():
    return small_model(0).eval(), FlowNormalization()


def _sweep(conditions, seed=0, dataset=None, flow=None, models=None, per_pass=64):
    flow_model, norm = _models()
    dataset = dataset or PairDataset(n=4)
    models = models or [SweptModel("small", "model", flow_model, norm)]
    return run_sweep(models, conditions, make_loader(dataset, 2), lambda: DepthEvaluator(max_depth_m=200.0),
                     flow or DISFlow(), torch.device("cpu"), seed, progress=False,
                     max_images_per_pass=per_pass), models


class TestRunSweep:
    def test_clean_row_equals_the_evaluation_loop(self):
        conditions, _ = parse_conditions(["paper_blur3"])
        outcome, models = _sweep(conditions)
        expected = evaluate_model(models[0].model, make_loader(PairDataset(n=4), 2), DepthEvaluator(max_depth_m=200.0),
                                  DISFlow(), FlowNormalization(), torch.device("cpu"), progress=False)
        got = outcome.evaluators[("small", "clean")].compute()
        assert got == expected
        blurred = outcome.evaluators[("small", "paper_blur3")].compute()
        assert blurred["abs_rel"] != got["abs_rel"]

    def test_each_batch_loaded_once_and_flow_recomputed_from_corrupted_frames(self):
        from fcndepth.augment.registry import build_corruption

        conditions, _ = parse_conditions(["paper_dark", "paper_blur10"])
        CountingDataset.loads = 0
        flow = RecordingFlow()
        outcome, _ = _sweep(conditions, dataset=CountingDataset(n=4), flow=flow)
        assert CountingDataset.loads == 4
        # Per batch: one flow computation for the clean frames, one for both corrupted conditions stacked.
        assert len(flow.calls) == 2 * 2
        first = PairDataset(n=4)
        image_t = torch.stack([first[0]["image_t"], first[1]["image_t"]])
        image_prev = torch.stack([first[0]["image_prev"], first[1]["image_prev"]])
        dark_t, dark_prev = build_corruption("paper_dark")(image_t, image_prev)
        blur_t, blur_prev = build_corruption("paper_blur10")(image_t, image_prev)
        torch.testing.assert_close(flow.calls[0][0], image_t)
        torch.testing.assert_close(flow.calls[1][0], torch.cat([dark_t, blur_t]))
        torch.testing.assert_close(flow.calls[1][1], torch.cat([dark_prev, blur_prev]))
        assert outcome.evaluations == 12 and outcome.n_frames == 4

    def test_stacking_conditions_does_not_change_the_numbers(self):
        conditions, _ = parse_conditions(["paper_dark", "paper_blur10"])
        flow = RecordingFlow()
        alone, _ = _sweep(conditions, per_pass=1, flow=flow)
        assert len(flow.calls) == 2 * 3  # one pass per condition
        stacked, _ = _sweep(conditions)
        for key, evaluator in alone.evaluators.items():
            a, b = evaluator.compute(), stacked.evaluators[key].compute()
            assert a == pytest.approx(b, rel=1e-5, abs=1e-7), key

    def test_same_seed_same_numbers_other_seed_other_numbers(self):
        conditions, _ = parse_conditions([{"name": "motion_blur", "severities": [5]}])
        a = _sweep(conditions, seed=0)[0].evaluators[("small", "motion_blur s5")].compute()
        b = _sweep(conditions, seed=0)[0].evaluators[("small", "motion_blur s5")].compute()
        c = _sweep(conditions, seed=1)[0].evaluators[("small", "motion_blur s5")].compute()
        assert a == b
        assert a != c  # the motion direction is drawn from the seeded generator

    def test_rows(self):
        conditions, param = parse_conditions([BLUR])
        outcome, models = _sweep(conditions)
        rows = result_rows(outcome, models, conditions, METRIC_NAMES, param)
        assert [r["blur_radius_px"] for r in rows] == [0.0, 1.0, 3.0]
        r = rows[1]
        assert r["dee"] == pytest.approx((r["abs_rel"] - r["delta1"] + 1) / 2) and r["n_images"] == 4

    def test_obstacles_are_scored_against_one_truth_per_batch(self):
        import numpy as np

        from fcndepth.eval.object_distance import ObjectTruth
        from fcndepth.eval.obstacle_report import ObstacleEvaluator
        from fcndepth.eval.obstacles import FrameTruth, ObstacleSettings
        from fcndepth.evaluation import ObstacleHook

        class Truths:
            """A car at the image centre 15 m away, an obstacle 8 m away in every sector; counts its calls."""

            calls = 0

            def __call__(self, batch):
                Truths.calls += 1
                h, w = batch["depth"].shape[-2:]
                car = ObjectTruth("car", 1, 15.0, "instance", np.array([w // 2, w // 2 + 1]), np.array([h // 2] * 2), 2)
                return [FrameTruth(str(n), [car], (h, w), np.full(4, 8.0), class_mask=np.ones((h, w), bool))
                        for n in batch["name"]]

        settings = ObstacleSettings(sectors=4)
        conditions, param = parse_conditions([BLUR])
        flow_model, norm = _models()
        models = [SweptModel("small", "model", flow_model, norm)]
        loader = make_loader(PairDataset(n=4), 2)
        outcome = run_sweep(models, conditions, loader, lambda: DepthEvaluator(max_depth_m=200.0), DISFlow(),
                            torch.device("cpu"), 0, progress=False, obstacle_truths=Truths(),
                            obstacle_settings=settings)
        assert Truths.calls == 2  # once per batch, not per condition
        by_hand = ObstacleEvaluator(settings)
        evaluate_model(flow_model, loader, DepthEvaluator(max_depth_m=200.0), DISFlow(), norm, torch.device("cpu"),
                       on_batch=ObstacleHook(Truths(), by_hand), progress=False)
        assert outcome.obstacles[("small", "clean")].summary() == pytest.approx(by_hand.summary(), nan_ok=True)
        rows = result_rows(outcome, models, conditions, METRIC_NAMES, param)
        assert [r["object_n"] for r in rows] == [4, 4, 4]
        assert rows[0]["object_mean_rel_err"] == pytest.approx(by_hand.summary()["object_mean_rel_err"])
        assert {"alarm_recall_10m", "alarm_precision_10m"} <= set(rows[2])
        with pytest.raises(ConfigError, match="needs obstacle_settings"):
            run_sweep(models, conditions, loader, lambda: DepthEvaluator(), None, torch.device("cpu"), 0,
                      progress=False, obstacle_truths=Truths())

    def test_clean_only_models_skip_corrupted_conditions(self):
        flow_model, norm = _models()
        models = [SweptModel("small", "model", flow_model, norm),
                  SweptModel("ref", "reference", small_model(2).eval(), norm, clean_only=True)]
        conditions, _ = parse_conditions(["paper_dark"])
        outcome, _ = _sweep(conditions, models=models)
        assert set(outcome.evaluators) == {("small", "clean"), ("small", "paper_dark"), ("ref", "clean")}


# ---------------------------------------------------------------------------------------------------------------
# The task end to end on the tiny virtual city, with the default model trained once (1 epoch) and cached
# (the fixtures ``composer`` and ``tiny`` of tests/tasks/conftest.py).

def _run(cfg):
    from fcndepth.tasks import run_task

    return run_task(cfg)


@pytest.mark.slow
class TestSweepTask:
    def test_default_model_is_trained_once_then_reused(self, tiny, caplog):
        from fcndepth.tasks.sweep import default_checkpoint

        compose, ckpt, root = tiny
        assert ckpt.is_file() and str(ckpt).startswith(str(root / "data" / "cache" / "default_models"))
        before = ckpt.stat().st_mtime_ns
        with caplog.at_level("INFO"):
            assert default_checkpoint(compose()) == ckpt
        assert ckpt.stat().st_mtime_ns == before
        assert "using the cached default model" in caplog.text

    def test_clean_row_equals_task_evaluate(self, tiny):
        from fcndepth.io.atomic import read_json

        compose, ckpt, _ = tiny
        sweep = _run(compose([f"ckpt={ckpt}"]))
        # The sweep's reference rows (task.references of conf/task/sweep.yaml), not evaluate's longer default list.
        evaluate = _run(compose([f"ckpt={ckpt}", "task=evaluate", "task.progress=false",
                                 "task.references=[median_depth,ground_plane]"], experiment=None))
        rows = {(r["model"], r["condition"]): r for r in sweep["rows"]}
        for model, metrics in evaluate["metrics"].items():
            row = rows[(model, "clean")]
            assert {k: row[k] for k in METRIC_NAMES} == {k: metrics[k] for k in METRIC_NAMES}, model
        out = sweep["files"]
        assert read_json(out["result"])["param"]["column"] == "blur_radius_px"
        for key in ("table", "curves", "report"):
            assert (Path(out[key])).is_file()
        for ext in ("md", "csv", "tex", "json"):
            assert Path(out["table"]).with_suffix("." + ext).is_file()
        assert "\\toprule" in Path(out["table"]).with_suffix(".tex").read_text()

    def test_obstacle_columns_agree_with_task_evaluate_and_the_data(self, tiny):
        import json

        import numpy as np
        from hydra.utils import instantiate

        from fcndepth.virtual_city.classes import CLASS_NAMES

        compose, ckpt, _ = tiny
        sweep = _run(compose([f"ckpt={ckpt}", "task.references=[]"]))
        evaluate = _run(compose([f"ckpt={ckpt}", "task=evaluate", "task.progress=false", "task.references=[]", "~real"],
                                experiment=None))
        # Every rendered car, pole, tree and person instance with 10 valid pixels or more within 80 m, counted from
        # the items.
        dataset = instantiate(compose().data).dataset("test")
        expected = 0
        for i in range(len(dataset)):
            item = dataset.load(i, frozenset({"class", "instance"}))
            ids, cls = item["instance_id"][0].numpy(), item["class_id"][0].numpy()
            depth, valid = item["depth"][0].numpy(), item["valid"][0].numpy() & (ids > 0)
            for instance in np.unique(ids[valid]):
                on = valid & (ids == instance)
                kind = CLASS_NAMES[np.bincount(cls[on]).argmax()]
                counted = kind in ("car", "pole", "tree", "person")
                expected += int(on.sum() >= 10 and counted and np.median(depth[on]) <= 80.0)
        assert expected > 0
        name = sweep["rows"][0]["model"]
        assert {r["object_n"] for r in sweep["rows"]} == {expected}
        summary = evaluate["obstacles"]["metrics"][name]
        assert summary["object_n"] == expected
        clean = next(r for r in sweep["rows"] if r["condition"] == "clean")
        for key in ("object_mean_rel_err", "alarm_recall_10m", "alarm_precision_10m"):
            assert clean[key] == pytest.approx(summary[key], rel=1e-6, nan_ok=True), key
        out = Path(evaluate["report"]).parent
        for stem in ("objects", "sectors", "alarms"):
            assert (out / f"results_obstacles_{stem}.csv").is_file()
        assert (out / "figures" / "obstacles.png").is_file() and "## Obstacles" in Path(evaluate["report"]).read_text()
        assert json.loads((out / "metrics.json").read_text())["obstacles"]["metrics"][name]["object_n"] == expected
        files = sweep["files"]
        assert Path(files["obstacle_curves"]).is_file()
        records = Path(files["obstacle_records"]).read_text().splitlines()
        assert len(records) == 1 + expected * len(sweep["rows"])
        assert "alarm_recall_10m" in Path(files["table"]).read_text()

    def test_same_seed_twice_gives_identical_numbers(self, tiny):
        compose, ckpt, _ = tiny
        over = [f"ckpt={ckpt}", "task.max_frames=3", "task.corruptions=[{name:motion_blur,severities:[5]}]"]
        a = _run(compose(over))["rows"]
        b = _run(compose(over))["rows"]
        assert a == b

    def test_severity_sweep_writes_scores_and_heatmap(self, tiny):
        from fcndepth.io.atomic import read_json

        compose, ckpt, _ = tiny
        result = _run(compose([f"ckpt={ckpt}", "task.max_frames=2",
                               "task.corruptions=[{name:gamma,severities:[1,5]},{name:darken,severities:[2]}]"],
                              experiment="robustness_suite"))
        scores = result["scores"]
        assert [r["corruption"] for r in scores["rows"]] == ["gamma", "darken"]
        assert scores["summary"]["baseline"] == "ground_plane" and scores["summary"]["mce"] is not None
        rows = {(r["model"], r["condition"]): r for r in result["rows"]}
        name = result["rows"][0]["model"]  # the checkpoint's model name (the class name under the compose API)
        gamma = [rows[(name, f"gamma s{s}")]["dee"] for s in (1, 5)]
        assert scores["rows"][0]["dee"] == pytest.approx(sum(gamma) / 2)
        assert Path(result["files"]["heatmap"]).is_file() and Path(result["files"]["scores"]).is_file()
        assert read_json(result["files"]["result"])["scores"]["summary"]["mrr"] == pytest.approx(
            scores["summary"]["mrr"])

    def test_gt_flow_is_reported_as_not_corrupted(self, tiny):
        compose, ckpt, _ = tiny
        result = _run(compose([f"ckpt={ckpt}", "flow=gt", "task.max_frames=2", "task.references=[]"]))
        model_rows = [r for r in result["rows"] if r["role"] == "model"]
        assert all(r["flow"] == "gt (ground truth, NOT corrupted)" for r in model_rows)
        caption = Path(result["files"]["table"]).read_text()
        assert "NOT corrupted" in caption

    def test_zero_flow_is_reported_as_no_motion(self, tiny):
        compose, ckpt, _ = tiny
        result = _run(compose([f"ckpt={ckpt}", "flow=zero", "task.max_frames=2", "task.references=[]",
                               "task.corruptions=[paper_blur10]"]))
        model_rows = {r["condition"]: r for r in result["rows"] if r["role"] == "model"}
        assert model_rows["clean"]["flow"] == "zero (the same under every corruption: no motion cue)"
        assert "recomputed" not in Path(result["files"]["table"]).read_text()

    def test_checkpoint_for_another_input_kind(self, tiny):
        compose, ckpt, _ = tiny
        with pytest.raises(ValueError, match=r"trained for inputs 'image\+flow' but the config's model takes 'image'"):
            _run(compose([f"ckpt={ckpt}", "model=fcn_image"]))

    def test_paper_layout(self, tiny):
        compose, ckpt, _ = tiny
        result = _run(compose([f"ckpt={ckpt}", "task.max_frames=2"], experiment="paper_robustness"))
        table = Path(result["files"]["paper_table"]).with_suffix(".json")
        import json

        data = json.loads(table.read_text())
        assert data["columns"][:6] == ["metric", "better", "clean", "paper_blur3", "paper_blur10", "paper_dark"]
        assert [r["metric"] for r in data["rows"]] == list(METRIC_NAMES)
        assert Path(result["files"]["conditions"]).is_file()


class TestBadInput:
    def test_unknown_corruption_fails_before_any_work(self, composer):
        compose, _ = composer
        with pytest.raises(ValueError, match="unknown corruption 'blurr'; known corruptions: brightness"):
            _run(compose(["ckpt=/nonexistent.pt", "task.corruptions=[blurr]"]))

    def test_severity_outside_1_to_5(self, composer):
        compose, _ = composer
        with pytest.raises(ValueError, match=r"task.corruptions\[0\].severities: severity must lie in 1-5, got 7"):
            _run(compose(["ckpt=/nonexistent.pt", "task.corruptions=[{name:fog,severities:[7]}]"]))

    def test_missing_checkpoint(self, composer):
        compose, _ = composer
        with pytest.raises(ValueError, match="checkpoint not found: /nonexistent.pt"):
            _run(compose(["ckpt=/nonexistent.pt", "task.references=[]"]))



def _cli(args, cwd):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "fcndepth", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.slow
class TestMultirun:
    def test_two_job_joblib_multirun_and_aggregate(self, tiny, tmp_path):
        import json

        from fcndepth.eval.aggregate import aggregate_multirun

        _, _, root = tiny
        sweep_dir = tmp_path / "multi"
        proc = _cli(["-m", "model=fcn_flow_small,fcn_image", "+experiment=blur_sweep", "hydra/launcher=joblib",
                     "hydra.launcher.n_jobs=2", *(o for o in TINY if not o.startswith("model=")),
                     "task.max_frames=2", "task.references=[]",
                     f"paths.data_dir={root / 'data'}", f"hydra.sweep.dir={sweep_dir}"], tmp_path)
        assert proc.returncode == 0, proc.stderr[-3000:]
        summary = json.loads((sweep_dir / "aggregate_summary.json").read_text())["rows"]
        assert [(r["variant"], r["status"]) for r in summary] == [("model=fcn_flow_small", "ok"),
                                                                  ("model=fcn_image", "ok")]
        assert (sweep_dir / "comparison.png").is_file() and (sweep_dir / "report.md").is_file()
        rows = json.loads((sweep_dir / "aggregate.json").read_text())["rows"]
        job_rows = json.loads((sweep_dir / "1" / "sweep.json").read_text())["rows"]
        assert [r for r in rows if r["variant"] == "model=fcn_image"] == [
            {"variant": "model=fcn_image", **r} for r in job_rows]
        first = (sweep_dir / "aggregate.md").read_text()
        (sweep_dir / "aggregate.md").unlink()
        aggregate_multirun(sweep_dir)
        assert (sweep_dir / "aggregate.md").read_text() == first

    def test_crashed_job_does_not_stop_the_aggregate(self, tiny, tmp_path):
        import json

        _, ckpt, root = tiny
        sweep_dir = tmp_path / "multi"
        proc = _cli(["-m", "task.split=test,nosuchsplit", "+experiment=blur_sweep", *TINY, f"ckpt={ckpt}",
                     "task.max_frames=2", "task.references=[]", f"paths.data_dir={root / 'data'}",
                     f"hydra.sweep.dir={sweep_dir}"], tmp_path)
        assert proc.returncode != 0  # Hydra reports the failed job
        summary = json.loads((sweep_dir / "aggregate_summary.json").read_text())["rows"]
        assert summary[0]["status"] == "ok"
        assert summary[1]["variant"] == "task.split=nosuchsplit"
        assert summary[1]["status"].startswith("missing: failed: ConfigError: task.split")
        assert "job 1 (`task.split=nosuchsplit`): failed" in (sweep_dir / "report.md").read_text()


def test_models_need_distinct_names():
    model, norm = _models()
    with pytest.raises(ValueError, match=r"models need distinct names for their rows, got \['a', 'a'\]"):
        run_sweep([SweptModel("a", "model", model, norm), SweptModel("a", "baseline", model, norm)],
                  parse_conditions([])[0], make_loader(PairDataset(n=2), 2), DepthEvaluator, None,
                  torch.device("cpu"), 0, progress=False)
