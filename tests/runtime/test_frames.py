"""Camera frames handed to a trial's frame sinks: the vision rate, the CAD estimator's own
frames reused, and a trial that renders for its sinks runs exactly as one that does not."""

from typing import Any

import numpy as np
import pytest

from vfal.experiments import TrialRecorder
from vfal.interfaces import RGBDFrame
from vfal.runtime import Cycle, run_trial
from vfal.runtime.frames import TappedCamera
from vfal.runtime.trial import make_vision
from vfal.runtime.vision import CadVision
from vfal.scenario import Scenario, scenario_from_dict
from vfal.sim.cell import SimCell

pytestmark = pytest.mark.render

# Short enough to render cheaply (12 frames), long enough that the controller has tracked
# the hole for a while (target estimates from 0.08 s, motion toward the pre-insertion pose).
SHORT_S = 0.6


def short_fixed() -> Scenario:
    return scenario_from_dict(
        {
            "name": "short_fixed",
            "base": {"kind": "fixed"},
            "nut": {"kind": "cylinder"},
            "trial": {"max_duration_s": SHORT_S},
        }
    )


class FrameList:
    def __init__(self) -> None:
        self.frames: list[tuple[RGBDFrame, Cycle]] = []

    def on_frame(self, frame: RGBDFrame, cycle: Cycle) -> None:
        self.frames.append((frame, cycle))


def test_frames_do_not_change_the_trial_and_come_at_the_vision_rate() -> None:
    scn = short_fixed()
    plain, rendered = TrialRecorder(), TrialRecorder()
    a = run_trial(scn, "vfal", 0, recorder=plain).to_json()
    sink = FrameList()
    b = run_trial(scn, "vfal", 0, recorder=rendered, frame_sinks=[sink]).to_json()
    a.pop("wall_s")
    b.pop("wall_s")
    assert a == b
    # Every recorded column, bit for bit: rendering must not touch the physics or any of the
    # trial's random streams (the results line alone would miss a small drift before contact).
    cols_a: dict[str, Any] = plain.arrays()
    cols_b: dict[str, Any] = rendered.arrays()
    assert cols_a.keys() == cols_b.keys()
    for k in cols_a:
        assert np.array_equal(cols_a[k], cols_b[k], equal_nan=cols_a[k].dtype.kind == "f"), k
    times = np.array([f.capture_time_s for f, _ in sink.frames])
    # One frame per 50 ms tick in [0, SHORT_S), each taken at the first 8 ms cycle at or
    # after its tick, so consecutive frames are 48 or 56 ms apart.
    assert len(times) == round(SHORT_S * scn.camera.rate_hz)
    assert np.all(np.diff(times) > 0.04) and np.all(np.diff(times) < 0.06)
    for frame, cycle in sink.frames:
        assert frame.capture_time_s == cycle.time_s  # captured at the start of its cycle
        assert frame.rgb.shape == (scn.camera.height_px, scn.camera.width_px, 3)


def test_the_cad_estimator_hands_its_own_frames_to_the_tap() -> None:
    cell = SimCell(short_fixed(), 0)
    tap = TappedCamera(cell.camera())
    vision = make_vision(cell, "cad", tap)
    vision.poll(0.0)
    frames = tap.take()
    assert isinstance(vision, CadVision) and vision.camera is tap
    assert len(frames) == 1 and vision.captures == 1  # rendered once, not twice
    assert tap.take() == []
