"""Every result carries the environment it was measured in; a sweep does not mix two."""

import json
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
import scipy
from typer.testing import CliRunner

import vfal
from vfal.cli import app
from vfal.experiments import BenchError, read_rows, resolve_tables, run_sweep
from vfal.experiments.environment import environment, scenario_hash
from vfal.experiments.report import write_report
from vfal.scenario import load_scenario

from . import fakes


def test_environment_names_the_versions_in_use() -> None:
    env = environment(load_scenario("1d"))
    assert env["mujoco"] == mujoco.__version__
    assert env["numpy"] == np.__version__
    assert env["scipy"] == scipy.__version__
    assert env["vfal"] == vfal.__version__
    assert {"git_commit", "git_dirty", "python", "platform", "scenario_sha256"} <= set(env)
    # The tests run from a checkout (CI's is a clone): the commit is a 40-hex SHA.
    assert re.fullmatch(r"[0-9a-f]{40}", env["git_commit"])
    assert env["git_dirty"] in (True, False)


def test_scenario_hash_follows_every_resolved_field() -> None:
    a, b = load_scenario("1d"), load_scenario("1d")
    assert scenario_hash(a) == scenario_hash(b)
    slower = a.model_copy(update={"base": a.base.model_copy(update={"kind": "fixed"})})
    assert scenario_hash(slower) != scenario_hash(a)
    assert scenario_hash(load_scenario("1d_fast")) != scenario_hash(a)


def test_each_results_line_carries_the_environment(tmp_path: Path) -> None:
    run_sweep(resolve_tables(["main"]), 1, tmp_path, trial_fn=fakes.fake_trial)
    rows = read_rows(tmp_path / "results.jsonl")
    assert rows and all(r["environment"]["mujoco"] == mujoco.__version__ for r in rows)
    by_scn = {r["scenario"]: r["environment"]["scenario_sha256"] for r in rows}
    assert by_scn["1d"] == scenario_hash(load_scenario("1d"))
    assert by_scn["3d"] == scenario_hash(load_scenario("3d"))
    report = write_report(tmp_path, plots=False).read_text()
    assert "## Environment" in report and mujoco.__version__ in report


def _rewrite(path: Path, **env_changes: object) -> None:
    rows = [json.loads(x) for x in path.read_text().splitlines()]
    for r in rows:
        if env_changes.get("drop"):
            r.pop("environment")
        else:
            r["environment"].update(env_changes)
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


@pytest.mark.parametrize(
    "change, match, flagged",
    [
        ({"mujoco": "0.0.0"}, r"mujoco: '0\.0\.0' on file", "measured in 2 environments"),
        ({"scenario_sha256": "0" * 64}, "scenario '1d' changed", "appears with 2 definitions"),
        ({"drop": True}, "carries no environment", "measured in 2 environments"),
    ],
)
def test_resuming_into_another_environment_is_refused_unless_allowed(
    tmp_path: Path, change: dict[str, object], match: str, flagged: str
) -> None:
    tables = resolve_tables(["main"])
    run_sweep(tables, 2, tmp_path, limit=4, trial_fn=fakes.fake_trial)
    results = tmp_path / "results.jsonl"
    _rewrite(results, **change)
    before = results.read_text()
    with pytest.raises(BenchError, match=match):
        run_sweep(tables, 2, tmp_path, trial_fn=fakes.fake_trial)
    assert results.read_text() == before  # refused before any trial ran: nothing lost
    s = run_sweep(tables, 2, tmp_path, trial_fn=fakes.fake_trial, allow_mixed=True)
    assert s.ran == 20 - 4
    report = write_report(tmp_path, plots=False).read_text()
    assert flagged in report


def test_cli_run_json_carries_the_environment() -> None:
    out = CliRunner().invoke(
        app, ["run", "--method", "admittance", "--scenario", "fixed", "--seed", "0", "--json"]
    )
    assert out.exit_code == 0, out.output
    line = json.loads(out.output.strip().splitlines()[-1])
    assert line["environment"]["mujoco"] == mujoco.__version__
    assert line["environment"]["scenario_sha256"] == scenario_hash(load_scenario("fixed"))
