"""The paper's tables as experiments (issue 15): the published values, the table layout, the configs, end to end.

The unit tests build multirun folders as Hydra writes them (``.hydra/{overrides,hydra,config}.yaml`` and a
``sweep.json`` per job) and check the paper-layout tables against values written here by hand. The config tests
compose every paper experiment; the slow tests run each experiment's CLI command on the tiny virtual city and
read the tables its multirun callback wrote.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from hydra.types import RunMode
from omegaconf import OmegaConf

from fcndepth.eval.aggregate import RESULT_FORMAT, STATUS_FILE, aggregate_multirun, collect_jobs
from fcndepth.eval.paper_tables import parse_specs
from fcndepth.eval.paper_values import PAPER_METRICS, TABLES, paper_table
from tests.conftest import SHARED_DATA

PAPER_EXPERIMENTS = ("paper_t1", "paper_t2", "paper_kitti", "paper_kitti_real", "paper_robustness",
                     "paper_robustness_real")
T1 = [{"table": "table1", "by": "model", "columns": {"fcn_image": "single_image", "fcn_flow": "image_flow"}}]
# Table 5's columns after `metric` and `better`: ours beside the paper's, per condition.
TABLE5_COLUMNS = ["ours: plain", "paper: plain", "ours: blur radius 3", "paper: blur radius 3",
                  "ours: blur radius 10", "paper: blur radius 10", "ours: darkened", "paper: darkened"]
KITTI = [{"table": "table3", "by": "experiment/paper_nets",
          "columns": {"image_40m": "single_image", "flow_40m": "image_flow"}},
         {"table": "table4", "by": "experiment/paper_nets", "columns": {"flow_200m": "ours"}}]


# ---------------------------------------------------------------------------------------------------------------
# The published values.


class TestPaperValues:
    def test_spot_values_as_the_issue_gives_them(self):
        assert TABLES["table1"].column("single_image").values["rmse"] == 3.819
        assert TABLES["table1"].column("image_flow").values["si_log"] == 0.055
        assert TABLES["table2"].column("linear_rmse_loss").values["rmse_log"] == 0.416
        assert TABLES["table3"].column("image_flow").values["delta3"] == 0.813
        assert TABLES["table4"].column("eigen").values["rmse"] == 7.156
        assert TABLES["table5"].column("dark").values["si_log"] == 0.346

    def test_the_200m_network_is_one_row_of_tables_4_and_5(self):
        # The paper scores the same network in Table 4 and in Table 5's plain column: two transcriptions agree.
        assert dict(TABLES["table4"].column("ours").values) == dict(TABLES["table5"].column("plain").values)

    def test_tables_1_and_2_give_no_delta3_and_the_kitti_tables_all_six(self):
        for key, table in TABLES.items():
            for col in table.columns:
                expected = set(PAPER_METRICS) - ({"delta3"} if key in ("table1", "table2") else set())
                assert set(col.values) == expected, (key, col.key)

    def test_unknown_table_and_column(self):
        with pytest.raises(ValueError, match="paper table: unknown 'table9'; known: table1, table2"):
            paper_table("table9")
        with pytest.raises(ValueError, match="paper table1: no column 'flow'; columns: single_image, image_flow"):
            paper_table("table1").column("flow")


# ---------------------------------------------------------------------------------------------------------------
# The layout, from multirun folders laid out as Hydra writes them.


def _row(model: str, condition: str = "clean", role: str = "model", **metrics: float) -> dict:
    return {"model": model, "role": role, "condition": condition, **metrics}


def _metrics(d1: float, rmse: float, si: float = 0.1) -> dict:
    return {"delta1": d1, "delta2": d1 + 0.1, "delta3": d1 + 0.2, "rmse": rmse, "rmse_log": 0.3, "si_log": si,
            "abs_rel": 0.2}


def _job(root: Path, num: int, overrides: list[str], choices: dict, rows: list[dict] | None,
         paper_tables: list | None, metrics_text: str = "depth 0.001-40 m, no crop") -> None:
    folder = root / str(num)
    (folder / ".hydra").mkdir(parents=True)
    OmegaConf.save(OmegaConf.create(overrides), folder / ".hydra" / "overrides.yaml")
    OmegaConf.save(OmegaConf.create({"hydra": {"job": {"num": num}, "runtime": {"choices": choices}}}),
                   folder / ".hydra" / "hydra.yaml")
    OmegaConf.save(OmegaConf.create({"paper_tables": paper_tables, "seed": 0}), folder / ".hydra" / "config.yaml")
    if rows is None:
        (folder / STATUS_FILE).write_text(json.dumps({"status": "failed", "error": "RuntimeError: killed"}))
        return
    result = {"format": RESULT_FORMAT, "version": 1, "experiment": "paper", "rows": rows, "columns": ["model"],
              "param": None, "caption": "", "model": {"name": rows[0]["model"]}, "scores": None,
              "protocol": {"data": "virtual city x", "split": "test", "n_frames": 6, "flow": "dis",
                           "metrics_text": metrics_text, "seed": 0, "precision": "fp32", "device": "cpu"}}
    (folder / "sweep.json").write_text(json.dumps(result))


def _multirun(root: Path, task_overrides: list[str], params: dict | None = None) -> None:
    root.mkdir(parents=True, exist_ok=True)
    hydra = {"overrides": {"task": task_overrides}, "sweeper": {"params": params}}
    OmegaConf.save(OmegaConf.create({"hydra": hydra}), root / "multirun.yaml")


def _table(root: Path, key: str) -> dict:
    return json.loads((root / f"paper_{key}.json").read_text())


class TestPaperLayout:
    def test_table_1_from_two_jobs(self, tmp_path):
        _multirun(tmp_path, ["+experiment=paper_t1"], {"model": "fcn_image,fcn_flow"})
        ref = _row("median_depth", role="reference", **_metrics(0.2, 9.0))
        _job(tmp_path, 0, ["model=fcn_image", "+experiment=paper_t1"], {"model": "fcn_image"},
             [_row("fcn_image", **_metrics(0.5, 4.0)), ref], T1)
        _job(tmp_path, 1, ["model=fcn_flow", "+experiment=paper_t1"], {"model": "fcn_flow"},
             [_row("fcn_flow", **_metrics(0.6, 5.0)), ref], T1)
        agg = aggregate_multirun(tmp_path)
        table = _table(tmp_path, "table1")
        assert table["columns"] == ["metric", "better", "ours: single image", "paper: single image",
                                    "ours: image + flow", "paper: image + flow", "median_depth (reference, ours)",
                                    "best (ours)", "best (paper)", "same winner"]
        rows = {r["metric"]: r for r in table["rows"]}
        assert list(rows) == ["delta1", "delta2", "delta3", "rmse", "rmse_log", "si_log"]
        assert rows["delta1"] == {"metric": "delta1", "better": "higher", "ours: single image": 0.5,
                                  "paper: single image": 0.726, "ours: image + flow": 0.6,
                                  "paper: image + flow": 0.774, "median_depth (reference, ours)": 0.2,
                                  "best (ours)": "image + flow", "best (paper)": "image + flow", "same winner": "yes"}
        # RMSE: lower is better; ours 4.0 < 5.0 (single image wins), the paper's 3.478 < 3.819 (image + flow).
        assert (rows["rmse"]["best (ours)"], rows["rmse"]["best (paper)"], rows["rmse"]["same winner"]) == (
            "single image", "image + flow", "no")
        assert rows["delta3"]["paper: single image"] is None  # Table 1 gives no δ < 1.25³
        # Equal values (rmse_log 0.3 in both jobs) have no winner.
        assert rows["rmse_log"]["best (ours)"] is None and rows["rmse_log"]["same winner"] is None
        assert table["caption"].startswith("The paper's Table 1 (Mancini, Costante, Valigi and Ciarfuglia")
        assert "without a square root" in table["caption"]
        for ext in ("md", "csv", "tex"):
            assert (tmp_path / f"paper_table1.{ext}").is_file()
        assert agg.files["paper_table1"] == tmp_path / "paper_table1.md"
        assert "## The paper's Table 1, ours beside it" in (tmp_path / "report.md").read_text()

    def test_two_tables_of_one_multirun_each_take_their_jobs(self, tmp_path):
        _multirun(tmp_path, ["+experiment=paper_kitti"], {"+experiment/paper_nets": "image_40m,flow_40m,flow_200m"})
        for num, (net, d1, ground) in enumerate([("image_40m", 0.3, 0.41), ("flow_40m", 0.4, 0.42),
                                                 ("flow_200m", 0.35, 0.43)]):
            metrics = "depth 0.001-200 m, bottom half" if net == "flow_200m" else "depth 0.001-40 m, bottom half"
            _job(tmp_path, num, [f"+experiment/paper_nets={net}", "+experiment=paper_kitti"],
                 {"experiment/paper_nets": net},
                 [_row(net, **_metrics(d1, 7.0)), _row("ground_plane", role="reference", **_metrics(ground, 9.0))],
                 KITTI, metrics)
        aggregate_multirun(tmp_path)
        table4 = _table(tmp_path, "table4")
        # The 40 m networks belong to Table 3: not in Table 4, whose reference comes from the 200 m job.
        assert table4["columns"] == ["metric", "better", "ours: image + flow, 200 m", "paper: image + flow, 200 m",
                                     "paper: Eigen et al. (trained on KITTI)", "ground_plane (reference, ours)"]
        delta1 = table4["rows"][0]
        assert (delta1["ours: image + flow, 200 m"], delta1["paper: Eigen et al. (trained on KITTI)"],
                delta1["ground_plane (reference, ours)"]) == (0.35, 0.692, 0.43)
        assert "metrics depth 0.001-200 m, bottom half" in table4["caption"]
        assert "presumably the square root" in table4["caption"]  # the note on Eigen et al.'s SI
        table3 = _table(tmp_path, "table3")
        assert [c for c in table3["columns"] if c.startswith("ours")] == ["ours: single image", "ours: image + flow"]
        assert table3["rows"][0]["ground_plane (reference, ours)"] == 0.41

    def test_table_5_by_condition(self, tmp_path):
        spec = [{"table": "table5", "by": "condition",
                 "columns": {"clean": "plain", "paper_blur3": "blur3", "paper_blur10": "blur10", "paper_dark": "dark"}}]
        rows = [_row("fcn_flow", c, **_metrics(d1, 8.0)) for c, d1 in
                [("clean", 0.5), ("paper_blur3", 0.4), ("paper_blur10", 0.3), ("paper_dark", 0.2)]]
        _job(tmp_path, 0, ["+experiment=paper_robustness"], {"model": "fcn_flow"}, rows, spec)
        aggregate_multirun(tmp_path)
        table = _table(tmp_path, "table5")
        assert table["columns"][2:10] == TABLE5_COLUMNS
        delta1 = table["rows"][0]
        assert [delta1[c] for c in table["columns"][2:10]] == [0.5, 0.318, 0.4, 0.244, 0.3, 0.142, 0.2, 0.176]
        # δ1: plain wins in ours; the paper's darkened (.176) beats its blur 10 (.142) but not its plain.
        assert (delta1["best (ours)"], delta1["best (paper)"]) == ("plain", "plain")

    def test_an_unmapped_job_and_a_failed_one(self, tmp_path):
        _multirun(tmp_path, ["model=fcn_image,fcn_flow,fcn_flow_prior", "+experiment=paper_t1"])
        _job(tmp_path, 0, ["model=fcn_image", "+experiment=paper_t1"], {"model": "fcn_image"},
             [_row("fcn_image", **_metrics(0.5, 4.0))], T1)
        _job(tmp_path, 1, ["model=fcn_flow", "+experiment=paper_t1"], {"model": "fcn_flow"}, None, T1)
        _job(tmp_path, 2, ["model=fcn_flow_prior", "+experiment=paper_t1"], {"model": "fcn_flow_prior"},
             [_row("fcn_flow_prior", **_metrics(0.7, 3.0))], T1)
        aggregate_multirun(tmp_path)
        table = _table(tmp_path, "table1")
        # Only one of our columns has a paper counterpart: nothing to rank.
        assert table["columns"] == ["metric", "better", "ours: single image", "paper: single image",
                                    "paper: image + flow", "ours: fcn_flow_prior (not in the paper)"]
        assert table["rows"][0]["ours: fcn_flow_prior (not in the paper)"] == 0.7
        assert "MISSING JOBS: job 1 (model=fcn_flow): failed: RuntimeError: killed." in table["caption"]

    def test_a_multirun_without_paper_tables_writes_none(self, tmp_path):
        _job(tmp_path, 0, ["model=a"], {"model": "a"}, [_row("a", **_metrics(0.5, 4.0))], None)
        agg = aggregate_multirun(tmp_path)
        assert not list(tmp_path.glob("paper_*")) and not [k for k in agg.files if k.startswith("paper_")]

    def test_jobs_of_the_sweepers_own_params_are_expected(self, tmp_path):
        # An experiment's hydra.sweeper.params come before the command line's in each job's overrides; job 1
        # (model=fcn_flow) never started, and the aggregate must say so rather than miss it.
        _multirun(tmp_path, ["+experiment=paper_t1", "seed=0"], {"model": "fcn_image,fcn_flow"})
        _job(tmp_path, 0, ["model=fcn_image", "+experiment=paper_t1", "seed=0"], {"model": "fcn_image"},
             [_row("fcn_image", **_metrics(0.5, 4.0))], T1)
        jobs = collect_jobs(tmp_path)
        assert [(j.index, j.variant, j.result is not None) for j in jobs] == [(0, "model=fcn_image", True),
                                                                             (1, "model=fcn_flow", False)]
        assert "never started" in jobs[1].problem

    def test_a_command_line_value_replaces_the_sweepers_list(self, tmp_path):
        # python -m fcndepth +experiment=paper_t1 model=fcn_image: the sweeper runs one job, model=fcn_image first.
        _multirun(tmp_path, ["+experiment=paper_t1", "model=fcn_image"], {"model": "fcn_image,fcn_flow"})
        _job(tmp_path, 0, ["model=fcn_image", "+experiment=paper_t1"], {"model": "fcn_image"},
             [_row("fcn_image", **_metrics(0.5, 4.0))], T1)
        jobs = collect_jobs(tmp_path)
        assert [(j.index, j.overrides, j.result is not None) for j in jobs] == [
            (0, ["model=fcn_image", "+experiment=paper_t1"], True)]

    @pytest.mark.parametrize(("spec", "message"), [
        ([{"table": "table9", "by": "model", "columns": {"a": "b"}}], "paper table: unknown 'table9'"),
        ([{"table": "table1", "by": "model", "columns": {"fcn_image": "single"}}], "no column 'single'"),
        ([{"table": "table1", "columns": {"fcn_image": "single_image"}}], r"paper_tables\[0\]: expected a mapping"),
        ([{"table": "table1", "by": "model", "columns": {}}], r"paper_tables\[0\].columns: expected a mapping"),
        ({"table": "table1"}, "paper_tables: expected a list"),
    ])
    def test_bad_specs(self, spec, message):
        with pytest.raises(ValueError, match=message):
            parse_specs(spec)


# ---------------------------------------------------------------------------------------------------------------
# The experiments' configs.


@pytest.fixture
def hydra_compose():
    """Return ``f(overrides) -> cfg`` with Hydra's own node (mode, sweeper, callbacks)."""
    GlobalHydra.instance().clear()
    initialize_config_module(config_module="fcndepth.conf", version_base="1.3")
    yield lambda overrides: compose(config_name="config", overrides=overrides, return_hydra_config=True)
    GlobalHydra.instance().clear()


@pytest.mark.parametrize("experiment", PAPER_EXPERIMENTS)
def test_each_experiment_is_a_multirun_whose_jobs_its_tables_map(hydra_compose, experiment):
    from fcndepth.eval.sweep import parse_conditions

    cfg = hydra_compose([f"+experiment={experiment}"])
    assert cfg.hydra.mode == RunMode.MULTIRUN  # one command, no -m
    assert cfg.hydra.callbacks.aggregate._target_ == "fcndepth.eval.aggregate.AggregateCallback"
    assert cfg.task.name == "sweep"
    specs = parse_specs(cfg.paper_tables)
    assert specs
    params = OmegaConf.to_container(cfg.hydra.sweeper.params) if cfg.hydra.sweeper.params else {}
    for spec in specs:
        if spec.by == "condition":
            produced = [c.label for c in parse_conditions(cfg.task.corruptions)[0]]
            assert list(spec.columns) == produced
        else:
            # The values the sweep gives its jobs are the ones the tables map, each in one table only.
            swept = (params.get(spec.by) or params.get(f"+{spec.by}")).split(",")
            mapped = [k for s in specs for k in s.columns]
            assert sorted(mapped) == sorted(swept) and set(spec.columns) <= set(swept)


def _hash(compose_cfg, overrides):
    from fcndepth.checkpoint import config_hash
    from fcndepth.tasks.sweep import training_view

    return config_hash(training_view(compose_cfg(overrides)))


def test_paper_kitti_scores_the_networks_paper_t1_and_t2_train(compose_cfg):
    # Same training-config hash = the same cached weights: KITTI scores Table 1's and Table 2's networks.
    for kitti_net, synthetic_job in [("image_40m", ["+experiment=paper_t1", "model=fcn_image"]),
                                     ("flow_40m", ["+experiment=paper_t1", "model=fcn_flow"]),
                                     ("flow_200m", ["+experiment=paper_t2", "loss=log_rmse"])]:
        for experiment in ("paper_kitti", "paper_kitti_real"):
            assert _hash(compose_cfg, [f"+experiment={experiment}", f"+experiment/paper_nets={kitti_net}"]) == \
                _hash(compose_cfg, synthetic_job), (experiment, kitti_net)
    assert _hash(compose_cfg, ["+experiment=paper_t1", "model=fcn_image"]) != \
        _hash(compose_cfg, ["+experiment=paper_t1", "model=fcn_flow"])
    # Table 5 on real frames scores the same 200 m network as Table 4.
    assert _hash(compose_cfg, ["+experiment=paper_robustness_real", "+experiment/paper_nets=flow_200m"]) == \
        _hash(compose_cfg, ["+experiment=paper_t2", "loss=log_rmse"])


@pytest.mark.parametrize(("overrides", "model", "loss", "depth_m", "crop", "data"), [
    (["+experiment=paper_t1", "model=fcn_image"], "image", "RMSELoss", 40.0, "none", "VirtualCitySource"),
    (["+experiment=paper_t2", "loss=rmse"], "image+flow", "RMSELoss", 200.0, "none", "VirtualCitySource"),
    (["+experiment=paper_kitti", "+experiment/paper_nets=flow_40m"], "image+flow", "RMSELoss", 40.0,
     "bottom_half", "KittiRawSource"),
    (["+experiment=paper_kitti", "+experiment/paper_nets=flow_200m"], "image+flow", "LogRMSELoss", 200.0,
     "bottom_half", "KittiRawSource"),
    (["+experiment=paper_kitti_real", "+experiment/paper_nets=image_40m"], "image", "RMSELoss", 40.0,
     "bottom_half", "KittiObjectSource"),
    (["+experiment=paper_robustness_real", "+experiment/paper_nets=flow_200m"], "image+flow", "LogRMSELoss", 200.0,
     "bottom_half", "KittiObjectSource"),
])
def test_the_protocol_of_each_job(compose_cfg, overrides, model, loss, depth_m, crop, data):
    cfg = compose_cfg(overrides)
    assert cfg.model.inputs == model and cfg.loss._target_.endswith(f".{loss}")
    # Trained to the range it is scored at: the network's output range, the loss mask and the metrics' cap.
    assert cfg.model.max_depth_m == depth_m and cfg.metrics.max_depth_m == depth_m
    assert cfg.metrics.crop == crop and not cfg.metrics.median_scaling
    assert cfg.data._target_.endswith(f".{data}")
    assert not cfg.model.get("ground_prior", False) and not cfg.model.get("camera_channels", False)  # plain nets
    if data == "KittiRawSource":
        assert cfg.data.gt == "dense" and cfg.data.split_files.test == "eigen/test_files.txt"
    if data != "VirtualCitySource":
        assert cfg.task.train_data._target_.endswith(".VirtualCitySource")
        assert (cfg.data.height, cfg.data.width) == (cfg.task.train_data.height, cfg.task.train_data.width)
    if data == "KittiObjectSource":
        assert cfg.data.max_depth_m == 200.0  # LiDAR points to 200 m count


# ---------------------------------------------------------------------------------------------------------------
# End to end: each experiment's command on the tiny virtual city, read back from its multirun folder.

TINY = ["trainer=tiny", "trainer.epochs=1", "trainer.progress=false", "task.progress=false"]


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    # One thread per process: the tiny networks gain nothing from two, and the tests share the CPU.
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "fcndepth", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600, env=env)


@pytest.fixture(scope="module")
def cli_root(tmp_path_factory) -> Path:
    """One data folder for the module, so that the networks paper_t1 and paper_t2 train are cached for the rest."""
    return tmp_path_factory.mktemp("paper")


def _experiment(root: Path, name: str, extra: list[str]) -> tuple[Path, subprocess.CompletedProcess]:
    out = root / name
    proc = _cli([f"+experiment={name}", *TINY, *extra, f"paths.data_dir={root / 'data'}",
                 f"paths.log_dir={root / 'logs'}", f"hydra.sweep.dir={out}"], root)
    return out, proc


def _job_rows(folder: Path) -> list[dict]:
    return json.loads((folder / "sweep.json").read_text())["rows"]


@pytest.fixture(scope="module")
def t1_run(cli_root):
    out, proc = _experiment(cli_root, "paper_t1", ["data=virtual_city_tiny"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def t2_run(cli_root):
    out, proc = _experiment(cli_root, "paper_t2", ["data=virtual_city_tiny", "task.references=[]"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def _ours(table: dict, column: str) -> list:
    return [r[column] for r in table["rows"]]


@pytest.mark.slow
def test_paper_t1_end_to_end(t1_run):
    table = _table(t1_run, "table1")
    assert table["columns"][:6] == ["metric", "better", "ours: single image", "paper: single image",
                                    "ours: image + flow", "paper: image + flow"]
    # Ours are the jobs' own clean rows (the sweeper ran model=fcn_image first), the paper's the published ones.
    image = next(r for r in _job_rows(t1_run / "0") if r["role"] == "model")
    assert image["model"] == "fcn_image"
    assert _ours(table, "ours: single image") == [image[m] for m in PAPER_METRICS]
    assert _ours(table, "paper: image + flow") == [0.774, 0.938, None, 3.478, 0.221, 0.055]
    assert "metrics depth 0.001-40 m, no crop" in table["caption"]
    summary = json.loads((t1_run / "aggregate_summary.json").read_text())["rows"]
    assert [(r["variant"], r["status"]) for r in summary] == [("model=fcn_image", "ok"), ("model=fcn_flow", "ok")]


@pytest.mark.slow
def test_paper_t2_end_to_end(t2_run):
    table = _table(t2_run, "table2")
    assert table["columns"] == ["metric", "better", "ours: log-RMSE loss", "paper: log-RMSE loss",
                                "ours: linear-RMSE loss", "paper: linear-RMSE loss", "best (ours)", "best (paper)",
                                "same winner"]
    log_rmse = next(r for r in _job_rows(t2_run / "0") if r["role"] == "model")
    assert _ours(table, "ours: log-RMSE loss") == [log_rmse[m] for m in PAPER_METRICS]
    assert _ours(table, "paper: linear-RMSE loss") == [0.482, 0.764, None, 7.004, 0.416, 0.154]
    assert "metrics depth 0.001-200 m, no crop" in table["caption"]


def _on_shared_frames(root: Path, name: str, cached: int) -> Path:
    """Run experiment ``name`` on the shared KITTI object frames; check that it scored ``cached`` networks from
    the cache paper_t1 and paper_t2 filled and trained none; return its multirun folder."""
    frames = SHARED_DATA / "kitti_object"
    if not frames.is_dir():
        pytest.skip(f"real sample data not found at {frames}")
    out, proc = _experiment(root, name, ["data@task.train_data=virtual_city_tiny", f"data.root={frames}"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    log = proc.stdout + proc.stderr
    assert log.count("using the cached default model") == cached and "training the default model" not in log
    return out


@pytest.mark.slow
def test_paper_kitti_real_scores_the_cached_networks(cli_root, t1_run, t2_run):
    out = _on_shared_frames(cli_root, "paper_kitti_real", cached=3)
    table3, table4 = _table(out, "table3"), _table(out, "table4")
    assert table3["columns"][2:6] == ["ours: single image", "paper: single image", "ours: image + flow",
                                      "paper: image + flow"]
    assert table4["columns"][2:5] == ["ours: image + flow, 200 m", "paper: image + flow, 200 m",
                                      "paper: Eigen et al. (trained on KITTI)"]
    flow_200m = next(r for r in _job_rows(out / "2") if r["role"] == "model")
    assert _ours(table4, "ours: image + flow, 200 m") == [flow_200m[m] for m in PAPER_METRICS]
    assert _ours(table4, "paper: Eigen et al. (trained on KITTI)") == [0.692, 0.899, 0.967, 7.156, 0.270, 0.246]
    assert "kitti_object" in table4["caption"] and "depth 0.001-200 m, bottom half" in table4["caption"]
    assert "depth 0.001-40 m, bottom half" in table3["caption"]


@pytest.mark.slow
def test_paper_robustness_real_scores_the_cached_200m_network(cli_root, t2_run):
    out = _on_shared_frames(cli_root, "paper_robustness_real", cached=1)
    table = _table(out, "table5")
    assert table["columns"][2:10] == TABLE5_COLUMNS
    rows = {r["condition"]: r for r in _job_rows(out / "0") if r["role"] == "model"}
    for condition, column in [("clean", "ours: plain"), ("paper_blur3", "ours: blur radius 3"),
                              ("paper_dark", "ours: darkened")]:
        assert _ours(table, column) == [rows[condition][m] for m in PAPER_METRICS]
    assert rows["clean"]["n_images"] == 8
    assert "kitti_object" in table["caption"] and "depth 0.001-200 m, bottom half" in table["caption"]


@pytest.mark.slow
def test_paper_kitti_without_kitti_raw_fails_at_once_naming_the_folder(tmp_path):
    out = tmp_path / "multi"
    proc = _cli(["+experiment=paper_kitti", "data.root=KITTI_RAW", *TINY, f"paths.data_dir={tmp_path / 'data'}",
                 f"hydra.sweep.dir={out}"], tmp_path)
    assert proc.returncode != 0
    assert "error: data.root: KITTI raw folder KITTI_RAW does not exist" in proc.stderr.splitlines()
    assert "Traceback" not in proc.stderr
    # Before any training: the networks' cache was never touched.
    assert not (tmp_path / "data" / "cache" / "default_models").exists()
    statuses = [json.loads((out / str(i) / STATUS_FILE).read_text())["status"] for i in range(3)]
    assert statuses == ["failed"] * 3


@pytest.mark.slow
def test_paper_robustness_end_to_end(cli_root):
    out, proc = _experiment(cli_root, "paper_robustness", ["data=virtual_city_tiny", "model=fcn_flow_small",
                                                           "task.references=[]"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    table = _table(out, "table5")
    assert table["columns"][2:10] == TABLE5_COLUMNS
    rows = {r["condition"]: r for r in _job_rows(out / "0") if r["role"] == "model"}
    for condition, column in [("clean", "ours: plain"), ("paper_blur10", "ours: blur radius 10"),
                              ("paper_dark", "ours: darkened")]:
        assert _ours(table, column) == [rows[condition][m] for m in PAPER_METRICS]
    assert _ours(table, "paper: blur radius 3") == [0.244, 0.525, 0.741, 8.126, 0.606, 0.209]
    # The job folder keeps the sweep's own paper-layout table (metric rows x condition columns).
    assert (out / "0" / "tables" / "paper_table.md").is_file()


@pytest.mark.slow
def test_flow_is_free_end_to_end(cli_root):
    out, proc = _experiment(cli_root, "flow_is_free", ["data=virtual_city_tiny", "model=fcn_flow_small",
                                                       "task.references=[]"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = {r["variant"]: r for r in json.loads((out / "aggregate_summary.json").read_text())["rows"]}
    assert sorted(summary) == ["flow=dis", "flow=gt", "flow=zero"]
    assert all(r["status"] == "ok" and r["conditions"] == 20 for r in summary.values())
    flows = {}
    for job in ("0", "1", "2"):
        rows = [r for r in _job_rows(out / job) if r["role"] == "model"]
        assert [r["condition"] for r in rows][:4] == ["clean", "paper_blur3", "paper_blur10", "paper_dark"]
        flows[job] = {r["flow"] for r in rows}
    assert flows == {"0": {"dis (recomputed from the corrupted frames)"}, "1": {"gt (ground truth, NOT corrupted)"},
                     "2": {"zero (the same under every corruption: no motion cue)"}}
    # Each job's summary is its own sweep's clean row.
    clean = {job: next(r for r in _job_rows(out / job) if r["role"] == "model" and r["condition"] == "clean")
             for job in ("0", "1", "2")}
    for job, variant in (("0", "flow=dis"), ("1", "flow=gt"), ("2", "flow=zero")):
        assert summary[variant]["delta1_clean"] == pytest.approx(clean[job]["delta1"])
