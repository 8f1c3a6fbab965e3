"""Metrics, checks, plots and the reproduction report of a run.

Declared once, here, before any result was looked at:

- the steady window is ``t >= STEADY_FROM`` (8 s): after the transient from the initial error;
- chattering of a signal: total variation per second of its high-frequency part (the signal minus its centred
  moving average over ``SMOOTH_STEPS`` communication steps), over the steady window;
- check thresholds per scenario (:data:`THRESHOLDS`): agreement with the monolithic reference of the same scenario
  and coupling to 1e-9 m; s(t0) = 0 exactly for ISMC; position error within 1 mm for ``nominal``.
"""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports
from .checks import CHECK_NAMES, THRESHOLDS, check_dir, checks, evaluate_run
from .metrics import (
    METRIC_DEFINITIONS, METRIC_NAMES, METRIC_UNITS, METRICS, STEADY_FROM, chattering, metrics, metrics_record,
    position_error,
)
# plots and the report are imported on first use (a run's evaluation needs neither)
__getattr__, __dir__ = lazy_exports(__name__, {
    "plots": ("compare_runs", "plot_dir"),
    "report": ("CLAIMS", "render_html", "render_markdown", "summary_blocks", "summary_markdown", "verdicts",
               "write_report"),
})
if TYPE_CHECKING:
    from .plots import compare_runs, plot_dir
    from .report import CLAIMS, render_html, render_markdown, summary_blocks, summary_markdown, verdicts, write_report

__all__ = [
    "STEADY_FROM", "METRICS", "METRIC_UNITS", "METRIC_DEFINITIONS", "metrics_record", "METRIC_NAMES", "CHECK_NAMES",
    "THRESHOLDS", "CLAIMS", "metrics", "checks", "evaluate_run", "check_dir", "plot_dir", "write_report", "verdicts",
    "summary_markdown", "summary_blocks", "render_markdown", "render_html", "position_error", "chattering",
    "compare_runs",
]
