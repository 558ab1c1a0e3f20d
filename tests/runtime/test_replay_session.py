"""`vfal robot --cell` with `vision: {source: replay}` (examples/cell_replay.yaml) against the
fake controller: a recorded RGB-D stream of the simulated 1D base, tracked by the CAD estimator
on the base's mesh, drives the VFAL controller.

What the end-to-end test shows: the recording is played on the session's clock, every frame's
estimate carries its recorded capture time (plus one offset), the estimated hole follows the
simulator's true hole at those times, the estimates reach the controller's target filter, the
arm leaves WAIT_TARGET for the approach, and the session stops safely (braked to rest,
``is_last`` and the stop packet sent) when the recording ends. The recording does not follow
the fake arm and the fake has no contact physics, so no insertion happens.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from vfal.cli import app
from vfal.drivers.cell import CellFileError, load_cell
from vfal.drivers.fakes.rmi import FakeRMIServer

from .test_realtime import TEST_START_MOVE, fake_for_cell, robot, wait_until

pytestmark = [pytest.mark.realtime, pytest.mark.render]
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "cell_replay.yaml"
RECORD_S = 2.0
SEED = 1


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rec") / "base_1d"
    args = ["record", "--scenario", "1d", "--seed", str(SEED), "--seconds", str(RECORD_S)]
    result = CliRunner().invoke(app, [*args, "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out


def _cell(tmp_path: Path, recording: Path, **vision: Any) -> Path:
    data = yaml.safe_load(EXAMPLE.read_text())
    data["vision"] |= {"recording": str(recording), **vision}
    data["controller"]["start_move"] = TEST_START_MOVE
    # Shared 2-core machine (as tests/runtime/test_realtime.py), here with the estimator's
    # registrations in the same process: scheduling hiccups are not what this test is about.
    data["runtime"] = {"max_late_s": 0.2, "max_state_age_s": 0.3}
    data["safety"]["force"]["max_wrench_age_s"] = 0.3
    p = tmp_path / "cell.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _true_hole_positions(times_s: np.ndarray) -> np.ndarray:
    """The simulator's hole at the recorded capture times (same scenario and seed)."""
    from vfal.scenario import load_scenario
    from vfal.sim.cell import SimCell

    cell = SimCell(load_scenario("1d"), seed=SEED)
    out = []
    for t in times_s:
        cell.sleep_until(float(t))
        assert abs(cell.now_s() - t) < 1e-9
        out.append(cell.hole_pose().position_m)
    return np.array(out)


def test_vfal_robot_runs_from_a_replayed_recording(tmp_path: Path, recording: Path) -> None:
    from vfal.drivers.camera import read_recording

    with fake_for_cell() as fake, FakeRMIServer(fake) as rmi:
        p = _cell(tmp_path, recording)
        data = yaml.safe_load(p.read_text())
        data["controller"] |= {"port": fake.port, "rmi_port": rmi.port}
        p.write_text(yaml.safe_dump(data))
        code, s, out = robot("--cell", str(p), "--seconds", "20", "--json")
        assert wait_until(lambda: fake.stop_received)
    assert code == 0, out
    assert s is not None
    assert s["stop_reason"] == "vision_ended", s["stop_detail"]
    assert s["watchdog"]["rest_s"] is not None  # braked to rest before the stop packet
    assert fake.alarms == [] and fake.last_command_received
    v = s["vision"]
    assert v["source"] == "replay" and v["ended"] and v["errors"] == 0, v["last_error"]
    rec = read_recording(recording)
    # Frames are played at their recorded times on the session's clock: each estimate's
    # capture time is a recorded time plus the one offset (float64 sums of times under 100 s:
    # 1e-9 s is far above rounding).
    est = np.array(v["estimates"], dtype=float)
    t_rec = est[:, 0] - v["clock_offset_s"]
    i = np.searchsorted(rec.capture_times_s, t_rec - 1e-9)
    assert np.allclose(rec.capture_times_s[i], t_rec, atol=1e-9)
    assert np.all(np.diff(i) > 0)
    # The initial registration ran before the session (about 1 s); tracking then costs
    # 7-9 ms a frame on a quiet host (measured: 39 of 40 frames), and the worker takes the
    # newest frame after each estimate, so it skips frames only while the host starves its
    # process: 31 of 40 on a loaded CI host (40 ms per estimate), 23 of 40 and 4 of 40 here
    # beside two busy loops (166 ms per estimate). Where an estimate took less than the
    # recording's 50 ms frame period (p50), the worker could keep up: at least 40 % of the
    # frames, which still fails one that stalls for a second of the 2 s recording or takes
    # one frame in three. A starved host's rate is a benchmark's figure
    # (benchmarks/loaded_loop.py, vision_frames_per_s); there the worker must still go on
    # past its first frame.
    assert v["initial_registration"]["lost"] is False
    could_keep_up = v["compute_p50_ms"] < 50.0
    assert v["frames"] >= (0.4 * len(rec) if could_keep_up else 2), (
        v["frames"],
        v["compute_p50_ms"],
    )
    good = est[:, 4] == 0
    assert good.sum() >= 0.9 * len(est)
    # The hole in the base frame from each replayed frame, against the simulator's truth at
    # that frame's recorded time: the CAD estimator's goals on this base (median 1 mm,
    # p95 3 mm; tests/perception/test_cad_tracking.py).
    err = np.linalg.norm(est[good, 1:4] - _true_hole_positions(t_rec[good]), axis=1)
    assert np.median(err) < 1e-3 and np.percentile(err, 95) < 3e-3
    # The estimates reached the controller's target filter, and it acted on them.
    assert s["target_filter"]["accepted"] >= 0.8 * good.sum()
    assert s["stage_reached"] in ("approach", "descend", "contact")


def test_bad_replay_fields_are_refused_before_motion(tmp_path: Path, recording: Path) -> None:
    with pytest.raises(CellFileError, match=r"vision\.replay\.rate_hz = 500"):
        load_cell(_cell(tmp_path, recording, rate_hz=500))
    with pytest.raises(CellFileError, match=r"vision\.replay\.model\.unit_m = 0"):
        data = yaml.safe_load(_cell(tmp_path, recording).read_text())
        data["vision"]["model"]["unit_m"] = 0
        (tmp_path / "c2.yaml").write_text(yaml.safe_dump(data))
        load_cell(tmp_path / "c2.yaml")
    with fake_for_cell() as fake:
        p = _cell(tmp_path, tmp_path / "no_recording")
        data = yaml.safe_load(p.read_text())
        data["controller"] |= {"port": fake.port, "use_rmi": False}
        p.write_text(yaml.safe_dump(data))
        code, s, _ = robot("--cell", str(p), "--seconds", "1", "--json")
        assert code == 2 and s is not None and "no such recording folder" in s["reason"]
        data["vision"]["recording"] = str(recording)
        data["vision"]["model"]["mesh"] = str(tmp_path / "base.step")
        p.write_text(yaml.safe_dump(data))
        code, s, _ = robot("--cell", str(p), "--seconds", "1", "--json")
        assert code == 2 and s is not None and "unsupported mesh type '.step'" in s["reason"]
    assert fake.sessions == 0 and fake.commands_received == 0


def test_realsense_source_needs_a_calibration_and_a_rate_the_camera_gives() -> None:
    data = yaml.safe_load(EXAMPLE.read_text())
    data["vision"] = {"source": "realsense", "model": data["vision"]["model"]}
    from vfal.drivers.cell import cell_from_dict

    with pytest.raises(CellFileError, match=r"needs vision\.T_base_camera"):
        cell_from_dict(data, "cell.yaml")
    data["vision"] |= {
        "T_base_camera": {"xyz_m": [0.6, -0.5, 0.45], "rpy_deg": [-122, 0, 0]},
        "camera": {"fps": 15},
        "rate_hz": 20,
    }
    with pytest.raises(CellFileError, match=r"rate_hz = 20\.0 is over the camera's 15 fps"):
        cell_from_dict(data, "cell.yaml")
    data["vision"]["camera"] = {"fps": 25}
    with pytest.raises(CellFileError, match=r"vision\.realsense\.camera\.fps = 25"):
        cell_from_dict(data, "cell.yaml")
    data["vision"]["camera"] = {"fps": 30}
    cell = cell_from_dict(data, "cell.yaml")
    assert cell.vision is not None and cell.vision.source == "realsense"
    json.dumps(cell.model_dump())  # a plain document (what --dry-run would print)
