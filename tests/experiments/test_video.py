"""``vfal run --video`` and recordings with camera frames: the video's frames and size, the
results unchanged by it, frames round-tripped through the NPZ file and exported to Rerun, and
bad video paths refused before the trial runs."""

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from vfal.cli import app
from vfal.control import ControlCommand, StepInfo
from vfal.control.stages import Stage
from vfal.experiments import TrialRecorder, TrialVideo, VideoError, load_recording, save_rrd
from vfal.experiments.recording import rerun_available
from vfal.interfaces import CameraIntrinsics, RGBDFrame
from vfal.runtime import Cycle
from vfal.scenario import load_scenario
from vfal.spatial import Pose, Wrench

runner = CliRunner()
# A short trial on the fixed base: 10 captures at 20 Hz, about a second of rendering.
SHORT_S = 0.5
SHORT_YAML = f"""name: short_fixed
base:
  kind: fixed
nut:
  kind: cylinder
trial:
  max_duration_s: {SHORT_S}
"""


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("video")
    scn = d / "short.yaml"
    scn.write_text(SHORT_YAML)
    base = ["run", "--method", "vfal", "--scenario", str(scn), "--seed", "1", "--json"]
    plain = runner.invoke(app, base)
    assert plain.exit_code == 0, plain.output
    video, npz = d / "out" / "trial.mp4", d / "trial.npz"
    filmed = runner.invoke(app, [*base, "--video", str(video), "--record", str(npz)])
    assert filmed.exit_code == 0, filmed.output
    return {
        "plain": json.loads(plain.stdout),
        "filmed": json.loads(filmed.stdout),
        "video": video,
        "npz": npz,
        "stderr": filmed.stderr,
    }


def _frames_expected() -> int:
    # One capture per 50 ms tick in [0, SHORT_S) (tests/runtime/test_frames.py).
    return round(SHORT_S * load_scenario("fixed").camera.rate_hz)


@pytest.mark.render
def test_the_video_has_one_frame_per_capture_at_the_camera_size(runs: dict[str, Any]) -> None:
    cam = load_scenario("fixed").camera
    cap = cv2.VideoCapture(str(runs["video"]))
    try:
        assert cap.isOpened()
        assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == _frames_expected()
        assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(cam.rate_hz)
        n = 0
        while True:
            ok, img = cap.read()
            if not ok:
                break
            assert img.shape == (cam.height_px, cam.width_px, 3)
            n += 1
    finally:
        cap.release()
    assert n == _frames_expected()
    assert f"({n} frames)" in runs["stderr"]


@pytest.mark.render
def test_the_video_does_not_change_the_results_line(runs: dict[str, Any]) -> None:
    a, b = dict(runs["plain"]), dict(runs["filmed"])
    a.pop("wall_s")
    b.pop("wall_s")
    assert a == b


@pytest.mark.render
def test_the_recording_carries_the_frames_of_the_video(runs: dict[str, Any]) -> None:
    rec = load_recording(runs["npz"])
    cam = load_scenario("fixed").camera
    n = _frames_expected()
    h, w = cam.height_px // 2, cam.width_px // 2  # the recorder's default frame_stride 2
    assert rec.n_frames == n
    assert rec["frame_rgb"].shape == (n, h, w, 3) and rec["frame_rgb"].dtype == np.uint8
    assert rec["frame_depth_mm"].shape == (n, h, w) and rec["frame_depth_mm"].dtype == np.uint16
    t = rec["frame_time_s"]
    assert t[0] == 0.0 and np.all(np.diff(t) > 0.04) and np.all(np.diff(t) < 0.06)
    # Every frame time is a cycle time of the recording (captured at a cycle's start).
    assert np.isin(t, rec["time_s"]).all()
    # The table and the base lie 0.4-1.8 m from the camera (scenario camera pose).
    valid = rec["frame_depth_mm"][rec["frame_depth_mm"] > 0]
    assert valid.size and 400 <= valid.min() and valid.max() <= 1800
    r = runner.invoke(app, ["view", str(runs["npz"]), "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["frames"] == n


@pytest.mark.render
@pytest.mark.skipif(not rerun_available(), reason="rerun-sdk is not installed (extra 'viz')")
def test_rerun_export_logs_the_camera_images(runs: dict[str, Any], tmp_path: Path) -> None:
    out = save_rrd(load_recording(runs["npz"]), tmp_path / "t.rrd")
    assert out.stat().st_size > 0
    try:
        from rerun.chunk import RrdReader  # reading back: rerun-sdk 0.41 and later
    except ImportError:
        return
    rows: dict[str, int] = {}
    for chunk in RrdReader(out).stream().collect().stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    assert rows["/camera/rgb"] == rows["/camera/depth"] == _frames_expected()


def _cycle(t: float, fz: float | None) -> Cycle:
    info = StepInfo(float("nan"), None, 0, 0, 0, 0.0, False)
    cmd = ControlCommand(Pose.identity(), np.zeros(6), Stage.INSERT, frozenset(), info)
    wrench = None if fz is None else Wrench(t, np.array([0.0, 0.0, fz, 0.0, 0.0, 0.0]))
    return Cycle(t, wrench, [], cmd, 0.0)


def _frame(t: float, rng: np.random.Generator) -> RGBDFrame:
    rgb = rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 2.0, (6, 8)).astype(np.float32)
    depth[0, 0], depth[0, 2] = 0.0, np.nan  # invalid pixels, both spellings
    K = np.array([[10.0, 0.0, 3.5], [0.0, 10.0, 2.5], [0.0, 0.0, 1.0]])
    return RGBDFrame(t, rgb, depth, CameraIntrinsics(8, 6, K))


def test_recorder_frames_round_trip_through_the_npz_file(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    frames = [_frame(0.05 * k, rng) for k in range(3)]
    rec = TrialRecorder({"method": "m"}, frame_stride=2)
    for f in frames:
        rec.on_frame(f, _cycle(f.capture_time_s, -1.0))
    arrays = rec.arrays()
    out = rec.save(tmp_path / "f")
    with np.load(out, allow_pickle=False) as z:
        loaded = {k: z[k] for k in z.files}
    np.testing.assert_array_equal(loaded["frame_time_s"], [0.0, 0.05, 0.1])
    np.testing.assert_array_equal(loaded["frame_rgb"], [f.rgb[::2, ::2] for f in frames])
    assert loaded["frame_rgb"].dtype == np.uint8 and loaded["frame_depth_mm"].dtype == np.uint16
    depth = loaded["frame_depth_mm"].astype(float) / 1000.0
    truth = np.nan_to_num(np.array([f.depth_m[::2, ::2] for f in frames], float), nan=0.0)
    # Whole millimetres: within half a millimetre (plus float32 rounding) of the rendering.
    np.testing.assert_allclose(depth, truth, atol=0.5e-3 + 1e-6)
    assert depth[0, 0, 0] == 0.0 and depth[0, 0, 1] == 0.0  # both invalid pixels read 0
    # The stored images' intrinsics: pixel (u, v) is pixel (2u, 2v) of the full frame.
    np.testing.assert_array_equal(
        loaded["frame_K"], [[5.0, 0.0, 1.75], [0.0, 5.0, 1.25], [0, 0, 1]]
    )
    assert loaded.keys() == arrays.keys()


def test_an_avi_path_writes_motion_jpeg_with_every_frame(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    path = tmp_path / "v.avi"
    with TrialVideo(path, 64, 48, 20.0) as video:
        for k in range(5):
            rgb = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
            depth = np.ones((48, 64), np.float32)
            frame = RGBDFrame(0.05 * k, rgb, depth, CameraIntrinsics(64, 48, np.eye(3)))
            video.on_frame(frame, _cycle(frame.capture_time_s, None if k == 0 else -2.5))
        with pytest.raises(VideoError, match="expected"):
            video.on_frame(_frame(1.0, rng), _cycle(1.0, 0.0))
    cap = cv2.VideoCapture(str(path))
    try:
        assert int(cap.get(cv2.CAP_PROP_FOURCC)) == cv2.VideoWriter.fourcc(*"MJPG")
        assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == 5
        assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (64, 48)
    finally:
        cap.release()


def test_an_unwritable_video_path_fails_before_the_trial(tmp_path: Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    npz = tmp_path / "never.npz"
    args = ["run", "--scenario", "fixed", "--video", str(blocker / "v.mp4"), "--record", str(npz)]
    r = runner.invoke(app, args)
    assert r.exit_code == 2
    assert "cannot create its folder" in r.output
    assert not npz.exists()  # no trial ran: its recording would have been written


def test_bad_video_options_are_refused(tmp_path: Path) -> None:
    r = runner.invoke(app, ["run", "--scenario", "fixed", "--video", str(tmp_path / "v.gif")])
    assert r.exit_code == 2 and "allowed values ['.mp4', '.avi']" in r.output
    r = runner.invoke(app, ["run", "--scenario", "fixed", "--record-images"])
    assert r.exit_code == 2 and "--record-images needs --record FILE" in r.output
