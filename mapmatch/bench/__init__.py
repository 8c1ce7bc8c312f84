"""Benchmark building blocks shared by the map plugins' ``mapmatch bench`` commands.

* :mod:`.metrics` — the success criterion, angle errors, summaries and percentiles;
* :mod:`.report` — Markdown tables and the report files (Markdown + JSON);
* :mod:`.figures` — the paper-style PNG figures (matplotlib, Agg backend);
* :mod:`.progress` — a tqdm progress bar that is off when stderr is not a terminal;
* :mod:`.runner` — a process pool whose workers build their state once;
* :mod:`.yardstick` — a fixed workload that measures the machine's speed during a run;
* :mod:`.arguments` — an argument parser that fails with one line and exit status 2.

Nothing here is imported by ``mapmatch`` itself: the bench is opt-in.
"""

from .metrics import (
    SUCCESS_DEG,
    SUCCESS_M,
    angle_error_deg,
    error_summary,
    percentile,
    position_error_m,
    precision_recall,
    recovery_frames,
    rounds,
    stage_summary,
    success,
    trackable_frames,
)

__all__ = [
    "SUCCESS_DEG", "SUCCESS_M", "angle_error_deg", "error_summary", "percentile", "position_error_m",
    "precision_recall", "recovery_frames", "trackable_frames", "rounds", "stage_summary", "success",
]
