"""The paper's experiments as reproducible benchmark sweeps: registered tables, the sweep
runner (local process pool or Ray), the paper's metrics, reports, plots and trial recordings.

Example:
    vfal bench main --trials 20 --workers 2 --out runs/main
"""

from vfal.experiments.recording import Recording, TrialRecorder, load_recording, save_rrd
from vfal.experiments.results import RESULTS_FILE, ResultsWriter, read_rows
from vfal.experiments.runner import (
    BenchError,
    SweepSummary,
    TrialSpec,
    plan,
    resolve_tables,
    run_spec,
    run_sweep,
)
from vfal.experiments.stats import CellStats, Interval, cell_stats, wilson_interval
from vfal.experiments.tables import TABLES, Cell, TableDef, TableKind, get_table, table_names
from vfal.experiments.video import TrialVideo, VideoError

__all__ = [
    "RESULTS_FILE",
    "TABLES",
    "BenchError",
    "Cell",
    "CellStats",
    "Interval",
    "Recording",
    "ResultsWriter",
    "SweepSummary",
    "TableDef",
    "TableKind",
    "TrialRecorder",
    "TrialSpec",
    "TrialVideo",
    "VideoError",
    "cell_stats",
    "get_table",
    "load_recording",
    "plan",
    "read_rows",
    "resolve_tables",
    "run_spec",
    "run_sweep",
    "save_rrd",
    "table_names",
    "wilson_interval",
]
