"""The command line: listings, probes, and bad input as a clear error."""

import json
from pathlib import Path

from typer.testing import CliRunner

from vfal.cli import app

runner = CliRunner()


def test_scenarios_lists_the_builtins() -> None:
    r = runner.invoke(app, ["scenarios", "--json"])
    assert r.exit_code == 0
    names = {row["name"] for row in json.loads(r.stdout)}
    assert {"fixed", "1d", "1d_fast", "3d", "2d_human"} <= names


def test_probe_rejects_a_bad_scenario_before_running(tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text("name: bad\nbase:\n  kind: hovercraft\n")
    r = runner.invoke(app, ["sim", "probe", "--scenario", str(f)])
    assert r.exit_code == 2
    assert "base.kind" in r.output and "hovercraft" in r.output
