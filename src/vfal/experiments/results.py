"""``results.jsonl``: one JSON object per trial, appended and flushed as each finishes, so a
sweep killed midway loses at most the trials in flight.

A line is keyed by (table, method, scenario, seed, lambda); a restarted sweep skips the keys
already present. A line cut short by a kill (no closing newline, not valid JSON) is dropped
when the file is opened again.

The one name lambda has: from ``vfal run --lambda`` through ``run_trial(lambda_reg=...)``,
``method_config(lambda_reg=...)`` and ``InsertionConfig.lambda_reg`` to the solve it is
``lambda_reg`` (``TrialResult.lambda_reg``, ``StepInfo.lambda_reg``); the results file's
column stays ``lambda`` (``TrialResult.to_json`` maps it), because existing results files and
the resume key above read it under that name.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TextIO

RESULTS_FILE = "results.jsonl"

REQUIRED_FIELDS = (
    "table",
    "method",
    "scenario",
    "seed",
    "lambda",
    "approached",
    "inserted",
    "success",
    "wrench_mse",
    "force_mse",
    "torque_mse",
    "duration_s",
    "failure_reason",
    "recoveries",
)

Key = tuple[str, str, str, int, float]


def row_key(row: Mapping[str, Any]) -> Key:
    """The resume key of a results line."""
    return (row["table"], row["method"], row["scenario"], int(row["seed"]), float(row["lambda"]))


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The complete lines of a results file (a torn last line is skipped)."""
    if not path.exists():
        return []
    out = []
    with path.open() as f:
        for line in f:
            if not line.endswith("\n"):
                break  # torn by a kill mid-write
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue
    return out


class ResultsWriter:
    """Appends results lines to ``DIR/results.jsonl``, flushed and fsynced one by one.

    Opening it rewrites the file without torn or malformed lines, so what follows is
    appended to whole lines.
    """

    def __init__(self, out_dir: Path):
        self.path = out_dir / RESULTS_FILE
        rows = read_rows(self.path)
        text = self.path.read_text() if self.path.exists() else ""
        if text.count("\n") != len(rows) or (text and not text.endswith("\n")):
            tmp = self.path.with_suffix(".jsonl.tmp")
            tmp.write_text("".join(json.dumps(r) + "\n" for r in rows))
            os.replace(tmp, self.path)
        self.rows = rows
        self._f: TextIO = self.path.open("a")

    def done_keys(self) -> set[Key]:
        return {row_key(r) for r in self.rows}

    def append(self, row: Mapping[str, Any]) -> None:
        self._f.write(json.dumps(row) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())
        self.rows.append(dict(row))

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def iter_cell_rows(
    rows: list[dict[str, Any]], method: str, scenario: str, lambda_: float
) -> Iterator[dict[str, Any]]:
    """One line per seed of a cell, from any table (cells shared by tables ran once)."""
    seen: set[int] = set()
    for r in rows:
        if (
            r["method"] == method
            and r["scenario"] == scenario
            and float(r["lambda"]) == lambda_
            and int(r["seed"]) not in seen
        ):
            seen.add(int(r["seed"]))
            yield r
