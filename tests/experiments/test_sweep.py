"""`vfal bench sweep`: variants validated before any trial, the swept value in every line, a
resumable sweep, and its report."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from vfal.cli import app
from vfal.experiments import read_rows, run_sweep
from vfal.experiments.sweep import (
    SweepError,
    parse_values,
    sweep_tables,
    variant,
    write_sweep_report,
)
from vfal.scenario import load_scenario

from . import fakes


def test_values_parse_as_yaml_scalars() -> None:
    assert parse_values("0, 0.5,2,true,null") == [0, 0.5, 2, True, None]
    for bad in ("", "1,,2", "1,1"):
        with pytest.raises(SweepError, match="--values"):
            parse_values(bad)


def test_variant_sets_the_field_and_names_itself() -> None:
    base = load_scenario("1d")
    v = variant(base, "vision.calibration_error_mm", 0.5)
    assert v.vision.calibration_error_mm == 0.5 and v.name == "1d@vision.calibration_error_mm=0.5"
    # Everything else is the base's.
    assert v.model_dump(exclude={"name", "vision"}) == base.model_dump(exclude={"name", "vision"})


def test_a_bad_field_or_value_is_refused_naming_it() -> None:
    base = load_scenario("1d")
    with pytest.raises(SweepError, match=r"vision has no field 'calibration_err'.*fields"):
        variant(base, "vision.calibration_err", 0.5)
    with pytest.raises(SweepError, match=r"physics.timestep_s = 0.5"):
        variant(base, "physics.timestep_s", 0.5)


def test_a_sweep_writes_the_value_in_every_line_and_resumes(tmp_path: Path) -> None:
    defs, fields = sweep_tables(
        "1d", "vision.latency_s", [0.04, 0.08, 0.16], ["vision", "vfal"], tmp_path
    )
    first = run_sweep(defs, 3, tmp_path, limit=7, trial_fn=fakes.fake_trial, line_fields=fields)
    assert first.ran == 7
    again = run_sweep(defs, 3, tmp_path, trial_fn=fakes.fake_trial, line_fields=fields)
    assert again.skipped == 7 and again.ran == 3 * 2 * 3 - 7
    rows = read_rows(tmp_path / "results.jsonl")
    assert len(rows) == 18
    assert {r["sweep"]["value"] for r in rows} == {0.04, 0.08, 0.16}
    assert all(r["scenario"] == f"1d@vision.latency_s={r['sweep']['value']}" for r in rows)
    # The variants on disk load as scenarios with their value.
    files = sorted((tmp_path / "scenarios").iterdir())
    assert [load_scenario(p).vision.latency_s for p in files] == [0.04, 0.08, 0.16]
    text = write_sweep_report(tmp_path, plots=False).read_text()
    # fake_trial: even seeds succeed (seed 2 never approaches): 1 of 2 approached, per cell.
    assert "| vision | 50% [" in text and "vision.latency_s = 0.16" in text
    assert "| C11 |" in text and "## Environment" in text


def test_cli_refuses_bad_sweeps_before_any_trial(tmp_path: Path) -> None:
    run = CliRunner().invoke
    r = run(app, ["bench", "sweep", "--scenario", "1d", "--param", "vision.nope", "--values",
                  "1", "--method", "vfal", "--out", str(tmp_path)])  # fmt: skip
    assert r.exit_code == 2 and "no field 'nope'" in r.output
    r = run(app, ["bench", "sweep", "--scenario", "1d", "--values", "1", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "needs --scenario, --param and --values" in r.output
    r = run(app, ["bench", "main", "--param", "x", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "belong to `vfal bench sweep`" in r.output
    assert not (tmp_path / "results.jsonl").exists()
