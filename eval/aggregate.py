"""Aggregation of a Hydra multirun of sweeps: one table and one comparison figure across the job folders.

A sweep job writes ``sweep.json`` (:data:`RESULT_FILE`) into its output folder. :func:`aggregate_multirun`
reads the job folders of a multirun folder alone (``.hydra/overrides.yaml`` names each job's variant,
``multirun.yaml`` the jobs that were asked for) and writes into the multirun folder:

- ``aggregate.{md,csv,tex,json}``: every job's rows with a ``variant`` column;
- ``aggregate_summary.{md,csv,tex,json}``: one row per job (clean δ1, mean DEE, mCE, mRR, status);
- ``comparison.png``: the variants' curves against the swept parameter, or grouped bars per condition;
- ``paper_<table>.{md,csv,tex,json}``: where the jobs' config lists ``paper_tables``, ours beside the paper's
  published numbers in its layout (:mod:`fcndepth.eval.paper_tables`);
- ``report.md`` linking them, and naming every job that is missing and why.

:class:`AggregateCallback` runs it from Hydra: after every job (so a crashed job never stops the aggregation
of the others; the failure is recorded in that job's ``job_status.json``) and once more at the end.
"""

from __future__ import annotations

import itertools
import logging
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn, JobStatus
from hydra.errors import CompactHydraException
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from fcndepth.errors import DataError, project_error
from fcndepth.eval.paper_tables import write_paper_tables
from fcndepth.eval.plots import plot_grouped_bars, plot_metric_curves
from fcndepth.eval.tables import write_tables
from fcndepth.io.atomic import file_lock, read_json, write_json_atomic, write_text_atomic

log = logging.getLogger(__name__)

RESULT_FILE = "sweep.json"
RESULT_FORMAT = "fcndepth-sweep"
STATUS_FILE = "job_status.json"
CURVE_METRICS = ("delta1", "rmse", "rmse_log", "si_log")
LOCK_FILE = ".aggregate.lock"


@dataclass
class Job:
    """One job of a multirun: its folder (None if it never started), overrides and loaded result."""

    index: int
    overrides: list[str]
    folder: Path | None = None
    result: dict[str, Any] | None = None
    problem: str = ""
    variant: str = ""


@dataclass
class Aggregate:
    """What :func:`aggregate_multirun` found and wrote."""

    folder: Path
    jobs: list[Job] = field(default_factory=list)
    rows: list[dict[str, Any]] = field(default_factory=list)
    summary: list[dict[str, Any]] = field(default_factory=list)
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def missing(self) -> list[Job]:
        """Return the jobs without a usable result."""
        return [j for j in self.jobs if j.result is None]


def load_result(folder: str | os.PathLike) -> dict[str, Any]:
    """Return the sweep result stored in a job folder (``sweep.json``).

    Raises:
        DataError: if the file is missing, corrupt, or not a sweep result.
    """
    path = Path(folder) / RESULT_FILE
    result = read_json(path)
    if not isinstance(result, dict) or result.get("format") != RESULT_FORMAT or "rows" not in result:
        raise DataError(f"{path} is not a sweep result (no format={RESULT_FORMAT!r} with rows)")
    return result


def _override_choices(override: Any) -> list[str]:
    """Return the ``key=value`` strings one parsed override stands for: one, or one per value of a choice sweep.

    Raises:
        ValueError: for a range or interval sweep, whose jobs only the sweeper that ran them can list.
    """
    key = override.get_key_element()
    if not override.is_sweep_override():
        return [f"{key}={override.get_value_element_as_str()}"]
    if not override.is_discrete_sweep():
        raise ValueError(f"{override.input_line!r} is not a list of choices")
    return [f"{key}={value}" for value in override.sweep_string_iterator()]


def _expected_jobs(folder: Path) -> list[list[str]] | None:
    """Return the override lists of the jobs ``multirun.yaml`` asked for, or None when they cannot be expanded.

    The basic sweeper runs the Cartesian product of the command line's choice lists, the first override varying
    slowest; the overrides are parsed with Hydra's public override grammar and expanded here the same way.
    """
    path = folder / "multirun.yaml"
    if not path.is_file():
        return None
    try:
        from hydra.core.override_parser.overrides_parser import OverridesParser

        cfg = OmegaConf.load(path)
        overrides = [str(o) for o in OmegaConf.to_container(cfg.hydra.overrides.task, resolve=False)]
        # The sweeper's own choice lists (hydra.sweeper.params, set by an experiment) come before the command
        # line's, as the basic sweeper puts them.
        params = OmegaConf.select(cfg, "hydra.sweeper.params")
        if params:
            overrides = [f"{k}={v}" for k, v in OmegaConf.to_container(params, resolve=False).items()] + overrides
        # One choice list per key: a later value of a key replaces an earlier one in its place (the command line's
        # model=X over the experiment's model sweep), as the basic sweeper's ordered dict does.
        by_key: dict[str, list[str]] = {}
        for override in OverridesParser.create().parse_overrides(overrides):
            by_key[override.get_key_element()] = _override_choices(override)
        choices = list(by_key.values())
    except Exception as exc:  # another sweeper's syntax (ranges, optuna): fall back to the folders found
        log.warning("cannot expand the job list of %s (%s); aggregating the job folders found", path, exc)
        return None
    return [list(job) for job in itertools.product(*choices)]


def _job_folders(folder: Path) -> Iterator[tuple[int, Path, list[str]]]:
    for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
        overrides_path = sub / ".hydra" / "overrides.yaml"
        if not overrides_path.is_file():
            continue
        overrides = [str(o) for o in OmegaConf.to_container(OmegaConf.load(overrides_path))]
        hydra_yaml = sub / ".hydra" / "hydra.yaml"
        num = OmegaConf.select(OmegaConf.load(hydra_yaml), "hydra.job.num") if hydra_yaml.is_file() else None
        yield (int(num) if num is not None else -1), sub, overrides


def collect_jobs(folder: str | os.PathLike) -> list[Job]:
    """Return the jobs of the multirun in ``folder``, each with its result or the reason it has none.

    Raises:
        DataError: if ``folder`` does not exist or holds no job folder and no ``multirun.yaml``.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"multirun folder not found: {folder}")
    found = list(_job_folders(folder))
    expected = _expected_jobs(folder)
    if not found and not expected:
        raise DataError(f"{folder} holds no job folders (subfolders with .hydra/overrides.yaml) and no "
                        "multirun.yaml: is it the folder of a multirun (python -m fcndepth -m ...)?")
    jobs: list[Job] = []
    if expected is None:
        jobs = [Job(index=num if num >= 0 else i, overrides=ov, folder=sub) for i, (num, sub, ov) in enumerate(found)]
    else:
        by_overrides = {tuple(ov): sub for _, sub, ov in found}
        jobs = [Job(index=i, overrides=ov, folder=by_overrides.get(tuple(ov))) for i, ov in enumerate(expected)]
    for job in jobs:
        if job.folder is None:
            job.problem = "never started (no job folder)"
            continue
        status_path = job.folder / STATUS_FILE
        status = read_json(status_path) if status_path.is_file() else {}
        try:
            job.result = load_result(job.folder)
        except DataError as exc:
            if status.get("status") == "failed":
                job.problem = f"failed: {status.get('error', 'unknown error')}"
            else:
                job.problem = f"no result ({exc}); the job crashed, was killed or is still running"
    _name_variants(jobs)
    return jobs


def _name_variants(jobs: Sequence[Job]) -> None:
    """Label each job by the overrides in which it differs from the others (``model=fcn_image``)."""
    common = set.intersection(*(set(j.overrides) for j in jobs)) if len(jobs) > 1 else set()
    for job in jobs:
        own = [o for o in job.overrides if o not in common]
        job.variant = " ".join(own) if own else f"job {job.index}"


def _protocol_caption(jobs: Sequence[Job]) -> str:
    """Return the caption of an aggregate: the variants, then the protocol of the first job that finished."""
    done = [j for j in jobs if j.result is not None]
    p = done[0].result.get("protocol") or {}
    flows = {j.variant: (j.result.get("protocol") or {}).get("flow") for j in done}
    flow_text = next(iter(flows.values())) if len(set(flows.values())) == 1 else "; ".join(
        f"{v}: {f}" for v, f in flows.items())
    models = ", ".join(f"{j.variant} ({(j.result.get('model') or {}).get('name')})" for j in done)
    return (f"Variants: {models}. Data: {p.get('data')}, split {p.get('split')!r}, {p.get('n_frames')} frames. "
            f"Metrics: {p.get('metrics_text', p.get('metrics'))}. Flow: {flow_text}. Corruption parameters from "
            f"seed {p.get('seed')}; precision {p.get('precision')} on {p.get('device')}.")


def _summary_row(job: Job) -> dict[str, Any]:
    row: dict[str, Any] = {"job": job.index, "variant": job.variant}
    if job.result is None:
        row["status"] = f"missing: {job.problem}"
        return row
    result = job.result
    own = [r for r in result["rows"] if r.get("role", "model") == "model"]
    clean = next((r for r in own if r.get("condition") == "clean"), None)
    row["model"] = result.get("model", {}).get("name")
    row["conditions"] = len(own)
    row["delta1_clean"] = clean.get("delta1") if clean else None
    row["abs_rel_clean"] = clean.get("abs_rel") if clean else None
    corrupted = [r["dee"] for r in own if r.get("condition") != "clean" and r.get("dee") is not None]
    row["mean_dee"] = sum(corrupted) / len(corrupted) if corrupted else None
    summary = (result.get("scores") or {}).get("summary") or {}
    row["mce"] = summary.get("mce")
    row["mrr"] = summary.get("mrr")
    row["status"] = "ok"
    return row


def _comparison_figure(path: Path, jobs: Sequence[Job], caption: str) -> Path:
    done = [j for j in jobs if j.result is not None]
    params = {(j.result.get("param") or {}).get("column") for j in done}
    if len(params) == 1 and None not in params:
        param = done[0].result["param"]
        column = param["column"]
        series = {}
        references: dict[str, dict[str, float]] = {}
        for job in done:
            rows = [r for r in job.result["rows"] if r.get("role", "model") == "model"]
            series[job.variant] = [(r[column] if r.get("condition") != "clean" else 0.0, r) for r in rows
                                   if r.get(column) is not None or r.get("condition") == "clean"]
            for r in job.result["rows"]:
                if r.get("role") == "reference" and r.get("condition") == "clean":
                    references.setdefault(str(r["model"]), r)
        return plot_metric_curves(path, series, param.get("label", column), CURVE_METRICS, references,
                                  title="Variants compared: depth accuracy against " + param.get("label", column),
                                  caption=caption)
    # No shared parameter: bars of δ1 per condition, in the first job's order.
    groups: list[str] = []
    for job in done:
        for r in job.result["rows"]:
            if r.get("role", "model") == "model" and r["condition"] not in groups:
                groups.append(r["condition"])
    series_bars = {}
    for job in done:
        by_condition = {r["condition"]: r for r in job.result["rows"] if r.get("role", "model") == "model"}
        values = [by_condition.get(g, {}).get("delta1") for g in groups]
        series_bars[job.variant] = [float("nan") if v is None else v for v in values]
    return plot_grouped_bars(path, groups, series_bars, "delta1", title="Variants compared: δ < 1.25 per condition",
                             caption=caption)


def aggregate_multirun(folder: str | os.PathLike) -> Aggregate:
    """Return the aggregate of the multirun in ``folder`` after writing its tables, figure and report there.

    Jobs without a result (crashed, killed, never started) are listed in the summary table and the report
    with the reason; the others are aggregated as usual.

    Raises:
        DataError: if the folder is missing or empty, or no job has a result.
    """
    folder = Path(folder)
    jobs = collect_jobs(folder)
    agg = Aggregate(folder=folder, jobs=jobs)
    done = [j for j in jobs if j.result is not None]
    if not done:
        reasons = "; ".join(f"job {j.index} ({j.variant}): {j.problem}" for j in jobs)
        raise DataError(f"no job in {folder} has a sweep result to aggregate: {reasons}")
    for job in done:
        for r in job.result["rows"]:
            agg.rows.append({"variant": job.variant, **r})
    agg.summary = [_summary_row(j) for j in jobs]
    first = done[0].result
    caption = _protocol_caption(jobs)
    missing_text = "; ".join(f"job {j.index} ({j.variant}) {j.problem}" for j in agg.missing)
    if missing_text:
        caption += f" MISSING JOBS: {missing_text}."
    columns = ["variant", *(first.get("columns") or [])]
    columns += [k for r in agg.rows for k in r if k not in columns]
    with file_lock(folder / LOCK_FILE):
        tables = write_tables(folder / "aggregate", agg.rows, _dedupe(columns), caption=caption)
        summary_tables = write_tables(folder / "aggregate_summary", agg.summary, caption=caption)
        figure = _comparison_figure(folder / "comparison.png", jobs, caption)
        agg.files = {"table": tables["md"], "summary": summary_tables["md"], "figure": figure}
        # The published tables the experiment reproduces (its paper_tables list), ours beside the paper's.
        agg.files.update(write_paper_tables(folder, jobs))
        write_text_atomic(folder / "report.md", _report(agg, first, caption))
        agg.files["report"] = folder / "report.md"
    log.info("aggregated %d of %d jobs into %s", len(done), len(jobs), folder)
    return agg


def _dedupe(columns: Sequence[str]) -> list[str]:
    return list(dict.fromkeys(columns))


def _report(agg: Aggregate, first: dict[str, Any], caption: str) -> str:
    done = len(agg.jobs) - len(agg.missing)
    lines = [f"# Multirun aggregate: {first.get('experiment') or 'sweep'}", "",
             f"{done} of {len(agg.jobs)} jobs aggregated from `{agg.folder}`.", ""]
    if agg.missing:
        lines += ["## Missing jobs", ""]
        lines += [f"- job {j.index} (`{j.variant}`): {j.problem}" for j in agg.missing]
        lines.append("")
    for key, path in agg.files.items():
        if key.startswith("paper_"):
            lines += [f"## The paper's Table {key[len('paper_table'):]}, ours beside it", "",
                      path.read_text(encoding="utf-8"), ""]
    lines += ["## Summary", "", (agg.folder / "aggregate_summary.md").read_text(encoding="utf-8"), "",
              "## Comparison", "", f"![variants compared]({agg.files['figure'].name})", "", caption, "",
              "## All rows", "", "Tables: [Markdown](aggregate.md), [CSV](aggregate.csv), [LaTeX](aggregate.tex), "
              "[JSON](aggregate.json).", "", "## Jobs", ""]
    for job in agg.jobs:
        where = f"[{job.folder.name}/report.md]({job.folder.name}/report.md)" if job.result else job.problem
        lines.append(f"- job {job.index} `{job.variant}`: {where}")
    return "\n".join(lines) + "\n"


def _project_cause(error: BaseException) -> BaseException:
    """Return the project error a failed job stopped on (the CLI raises it as the cause of a compact Hydra error).

    Anything else is returned as it is: a bug keeps its own type in the job's status.
    """
    cause = error.__cause__ if isinstance(error, CompactHydraException) and error.__cause__ is not None else error
    return project_error(cause) or error


class AggregateCallback(Callback):
    """Hydra callback that aggregates a multirun of sweeps into its folder (:func:`aggregate_multirun`).

    In MULTIRUN mode it records each job's status in ``job_status.json`` and re-aggregates after every job,
    so a job that crashes does not stop the aggregation of those that finished (Hydra's sweeper raises before
    ``on_multirun_end`` when a job fails); ``on_multirun_end`` aggregates once more. In RUN mode it does nothing.
    """

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs: Any) -> None:
        """Record the job's status in its folder, then re-aggregate the multirun folder."""
        if OmegaConf.select(config, "hydra.mode") != RunMode.MULTIRUN:
            return
        job_dir = Path(config.hydra.runtime.output_dir)
        if job_return.status == JobStatus.FAILED:
            error = _project_cause(job_return._return_value)
            status = {"status": "failed", "error": f"{type(error).__name__}: {error}"}
        else:
            status = {"status": "completed"}
        write_json_atomic(job_dir / STATUS_FILE, status)
        try:
            self._aggregate(Path(config.hydra.sweep.dir))
        except Exception:  # an aggregation problem must not turn a finished job into a failed one
            log.exception("aggregation of %s after job %s failed", config.hydra.sweep.dir, job_dir.name)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        """Aggregate the multirun folder once every job has returned."""
        self._aggregate(Path(config.hydra.sweep.dir))

    @staticmethod
    def _aggregate(folder: Path) -> None:
        try:
            agg = aggregate_multirun(folder)
        except DataError as exc:  # e.g. no job has finished yet: there is nothing to aggregate
            log.warning("aggregation of %s skipped: %s", folder, exc)
            return
        missing = ", ".join(f"{j.index} ({j.variant})" for j in agg.missing)
        print(f"aggregate of {folder}: {agg.files['report']}" + (f" (missing jobs: {missing})" if missing else ""))
