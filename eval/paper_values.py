"""The published numbers of Mancini et al. (IROS 2016), the one place the project keeps them.

Source: M. Mancini, G. Costante, P. Valigi, T. A. Ciarfuglia, "Fast Robust Monocular Depth Estimation for
Obstacle Detection with Fully Convolutional Networks", IEEE/RSJ International Conference on Intelligent Robots
and Systems (IROS), 2016: Tables 1-5 (I-V in its numbering), transcribed in issue #15.
:mod:`fcndepth.eval.paper_tables` puts them beside a multirun's own numbers; docs/paper.md lists them with what
each table compares.

Metric keys are the project's (:data:`fcndepth.eval.formulas.METRIC_NAMES`): ``delta1`` .. ``delta3`` (δ < 1.25^k),
``rmse`` (linear, m), ``rmse_log`` (log RMSE) and ``si_log``. The paper's "scale-invariant log" (SI) is Eigen et
al.'s (NIPS 2014) scale-invariant error mean d² − (mean d)², d = ln pred − ln gt, without a square root, which is
what the project's ``si_log`` computes; the paper's own SI values track its log RMSE squared (Table 2:
SI .085, log RMSE .292² = .085). The one exception is the Eigen et al. column of Table 4 (see its note).
A metric a table does not report is absent from its columns (Tables 1-2 give no δ < 1.25³).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from fcndepth.errors import ConfigError

CITATION = (
    'Mancini, Costante, Valigi and Ciarfuglia, "Fast Robust Monocular Depth Estimation for Obstacle Detection with '
    'Fully Convolutional Networks", IROS 2016'
)
#: The metrics the paper reports, in its tables' order.
PAPER_METRICS = ("delta1", "delta2", "delta3", "rmse", "rmse_log", "si_log")


@dataclass(frozen=True)
class PaperColumn:
    """One column of a published table: its key, label, values by metric and notes on single values."""

    key: str
    label: str
    values: Mapping[str, float]
    notes: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class PaperTable:
    """One published table: its number, what it compares, on what data, and its columns in the paper's order."""

    key: str
    number: str
    compares: str
    data: str
    columns: tuple[PaperColumn, ...]

    def column(self, key: str) -> PaperColumn:
        """Return the column ``key``.

        Raises:
            ConfigError: naming the table's columns, for an unknown key.
        """
        for col in self.columns:
            if col.key == key:
                return col
        raise ConfigError(f"paper {self.key}: no column {key!r}; columns: {', '.join(c.key for c in self.columns)}")


def _values(delta1: float, delta2: float, delta3: float | None, rmse: float, rmse_log: float,
            si_log: float) -> Mapping[str, float]:
    values = {"delta1": delta1, "delta2": delta2, "delta3": delta3, "rmse": rmse, "rmse_log": rmse_log,
              "si_log": si_log}
    return MappingProxyType({k: v for k, v in values.items() if v is not None})


_KITTI = ("KITTI raw, Eigen et al.'s test split, ground truth densified with the NYU colorization fill, bottom half "
          "of the image; the networks trained on synthetic frames only, no fine-tuning")
_EIGEN_SI = ("Eigen et al.'s SI (.246) is presumably the square root of the scale-invariant error: the unrooted one "
             "of an image is at most its log MSE, and beside their log RMSE of .270 (.270² = .073) .246 would need "
             "per-image errors spread far beyond their mean; compare it with the square root of si_log, roughly")

TABLES: Mapping[str, PaperTable] = MappingProxyType({
    "table1": PaperTable(
        "table1", "1", "single image against image + optical flow, linear-RMSE loss, depth to 40 m",
        "the paper's synthetic (Unreal Engine) test set, depth capped at 40 m",
        (PaperColumn("single_image", "single image", _values(.726, .924, None, 3.819, .246, .065)),
         PaperColumn("image_flow", "image + flow", _values(.774, .938, None, 3.478, .221, .055)))),
    "table2": PaperTable(
        "table2", "2", "log-RMSE against linear-RMSE training loss, image + flow, depth to 200 m",
        "the paper's synthetic (Unreal Engine) test set, depth to 200 m",
        (PaperColumn("log_rmse_loss", "log-RMSE loss", _values(.643, .887, None, 6.065, .292, .085)),
         PaperColumn("linear_rmse_loss", "linear-RMSE loss", _values(.482, .764, None, 7.004, .416, .154)))),
    "table3": PaperTable(
        "table3", "3", "single image against image + flow on real frames, the networks trained to 40 m",
        _KITTI + ", depth to 40 m",
        (PaperColumn("single_image", "single image", _values(.311, .572, .764, 7.542, .574, .206)),
         PaperColumn("image_flow", "image + flow", _values(.421, .679, .813, 6.863, .504, .205)))),
    "table4": PaperTable(
        "table4", "4", "the 200 m network (image + flow, log-RMSE loss) against Eigen et al. (NIPS 2014), "
        "who trained on KITTI", _KITTI + ", depth to 200 m",
        (PaperColumn("ours", "image + flow, 200 m", _values(.318, .617, .813, 7.508, .524, .196)),
         PaperColumn("eigen", "Eigen et al. (trained on KITTI)", _values(.692, .899, .967, 7.156, .270, .246),
                     notes={"si_log": _EIGEN_SI}))),
    "table5": PaperTable(
        "table5", "5", "the 200 m network on plain, blurred (Gaussian radius 3 and 10 px) and darkened frames "
        "(contrast 0.4, gamma 1.5)", _KITTI + ", depth to 200 m",
        (PaperColumn("plain", "plain", _values(.318, .617, .813, 7.508, .524, .196)),
         PaperColumn("blur3", "blur radius 3", _values(.244, .525, .741, 8.126, .606, .209)),
         PaperColumn("blur10", "blur radius 10", _values(.142, .350, .573, 9.483, .792, .240)),
         PaperColumn("dark", "darkened", _values(.176, .348, .509, 9.645, .923, .346)))),
})


def paper_table(key: str) -> PaperTable:
    """Return the published table ``key`` (``table1`` .. ``table5``).

    Raises:
        ConfigError: naming the known tables, for an unknown key.
    """
    if key not in TABLES:
        raise ConfigError(f"paper table: unknown {key!r}; known: {', '.join(TABLES)}")
    return TABLES[key]
