"""`vfal robot --cell examples/cell_plant.yaml` end to end against the fakes with the contact
plant (vfal.drivers.fakes.plant), as the example's comment runs it: `vfal fake-controller
--plant` in its own process (the controller, its RMI server and a Net F/T reporting the
pushnut's wrench at the fake arm's pose), vision from the recorded still base through the CAD
estimator. The session runs approach -> descend -> contact -> insert (the fin peaks) ->
complete -> lift -> done with the nut seated; with --duration-s it inserts, lifts and starts
again until the time is up."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from itertools import pairwise
from pathlib import Path
from typing import Any

import pytest
import yaml

from .test_realtime import robot

pytestmark = pytest.mark.realtime
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "cell_plant.yaml"


def _fifo() -> None:
    # The fake stands in for a controller on its own hardware, which never runs late: as
    # benchmarks/loaded_loop.py runs it (SCHED_FIFO 70 where the host permits it).
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(70))
    except (OSError, AttributeError):
        pass


@contextmanager
def plant_cell(tmp_path: Path, seconds: float) -> Iterator[tuple[Path, dict[str, Any]]]:
    """The example's fakes in their own process on free ports, the example cell pointed at
    them; the fakes' summary (plant counters included) is filled in on exit."""
    cmd = [sys.executable, "-m", "vfal.drivers.cli", "fake-controller", "--plant", str(EXAMPLE)]
    cmd += ["--free-ports", "--summary-json", "--seconds", str(seconds)]
    fake = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_fifo
    )
    summary: dict[str, Any] = {}
    try:
        assert fake.stderr is not None
        # "fake controller on H:P, RMI on H:Q, Net F/T on H:R (HTTP S)"
        banner = fake.stderr.readline().strip()
        sm, rmi, netft, http = (int(x) for x in re.findall(r"(?::|HTTP )(\d+)", banner))
        data = yaml.safe_load(EXAMPLE.read_text())
        data["vision"]["recording"] = str(EXAMPLE.parent / data["vision"]["recording"])
        data["controller"] |= {"port": sm, "rmi_port": rmi}
        data["ft"] |= {"port": netft, "http_port": http}
        # Shared 2-core machine (as tests/runtime/test_realtime.py): scheduling hiccups of
        # 0.1-0.2 s are not what this test is about.
        data["runtime"] = {"max_late_s": 0.2, "max_state_age_s": 0.3}
        data["safety"]["force"]["max_wrench_age_s"] = 0.3
        p = tmp_path / "cell.yaml"
        p.write_text(yaml.safe_dump(data))
        yield p, summary
        out, _ = fake.communicate(timeout=seconds + 30.0)
        summary |= json.loads(out.strip().splitlines()[-1])
    finally:
        fake.kill()


# A 60 s stream (75 s with the fakes' start and end): with the slow tests, as the one below.
# A CI host once ended it with a controller fault 0.5 s into the task, the client on time by
# its own clock (jitter under 3 ms, no missed deadline): a host that stalls one process for a
# cycle, which a wall-clock test cannot rule out. The deterministic closed loop through the
# same plant is tests/drivers/test_plant.py's, in every run.
@pytest.mark.slow
def test_a_replay_session_with_the_plant_ends_seated_with_every_fin_peak(tmp_path: Path) -> None:
    with plant_cell(tmp_path, 70.0) as (cell, fake):
        code, s, out = robot("--cell", str(cell), "--seconds", "60", "--json")
    assert code == 0, (fake.get("alarms"), fake.get("stalls"), out)
    assert s is not None
    assert s["stop_reason"] == "completed", s["stop_detail"]
    assert s["stages"][-3:] == ["complete", "lift", "done"]
    assert s["inserted"] and s["stage_reached"] == "done"
    # Every fin of the cylinder nut (the fixed scenario's 8) is counted. Over wall-clock
    # streaming the detector also counts wobbles of the contact loop (3-9 N between the fins'
    # 10-15 N), with the fake on time and no missed deadline too (the commands' 24 ms
    # pipeline against the plant's stiff springs): 8-15 peaks per task measured on this
    # 2-core host, 21 in one task that pressed its released nut again. At most three per fin:
    # a detector that counted the force's cycle-to-cycle noise would count hundreds. The
    # exact count in a deterministic closed loop is tests/drivers/test_plant.py's.
    assert 8 <= s["fin_peaks"] <= 3 * 8, (s["fin_peaks"], fake["stalls"])
    # The plant seated the nut and the bowl let go of it on the lift; nothing ejected.
    assert fake["plant"] == {"insertions": 1, "ejections": 0}
    assert fake["alarms"] == [] and s["alarms"] == []
    assert s["corridor_peak_mm"] < 10.0  # inside the corridor throughout


# A 45 s stream: the longest of the real-time tests, and the most exposed to a host that
# stalls the fake for 0.1 s (a controller fault ends the session); with the slow tests.
@pytest.mark.slow
def test_duration_repeats_the_task_until_the_time_is_up(tmp_path: Path) -> None:
    with plant_cell(tmp_path, 90.0) as (cell, fake):
        code, s, out = robot("--cell", str(cell), "--duration-s", "45", "--json")
    assert code == 0, out
    assert s is not None
    assert s["stop_reason"] == "time_limit", s["stop_detail"]
    tasks = s["tasks"]
    done = [t for t in tasks if t["end"] == "completed"]
    # A task takes 10-25 s from wait_target to done on this machine (more with a recovery):
    # the first completes, the next starts where it ended, and each completed one seated a
    # nut in the plant (a fresh nut loaded above the hole in between).
    assert tasks[0]["end"] == "completed" and len(tasks) >= 2
    assert all(b["start_s"] == a["end_s"] for a, b in pairwise(tasks))
    assert fake["plant"]["insertions"] >= len(done) >= 1
    # Every fin counted in each completed task, with the contact loop's wobbles
    # (docs/hardware.md, "With contact").
    assert all(8 <= t["fin_peaks"] <= 3 * 8 for t in done)  # as in the test above
    assert fake["alarms"] == []


def test_a_bad_duration_or_a_controller_without_reset_is_refused(tmp_path: Path) -> None:
    from vfal.drivers.cell import load_cell
    from vfal.runtime.robot_session import RobotSession

    code, s, _ = robot("--cell", str(EXAMPLE), "--duration-s", "0", "--json")
    assert code == 2 and s is not None and "--duration-s: 0.0 must be > 0" in s["reason"]

    class NoReset:
        def step(self, *args: Any) -> Any: ...

    with pytest.raises(ValueError, match=r"repeat: the controller has no reset\(\)"):
        RobotSession(load_cell(EXAMPLE), controller=NoReset(), repeat=True)
