"""Trial recordings: an observer that :func:`vfal.runtime.trial.run_trial` calls once per
control cycle and once per event, saved as a columnar NPZ file (NumPy only) for analysis, and
exported to Rerun (.rrd) for viewing when ``rerun-sdk`` is installed.

Per control cycle (N rows): the time, stage, measured tool pose, commanded pose and terminal
twist, the raw wrench (the newest sensor sample the loop averaged this cycle) and the averaged
wrench, the newest target estimate and its age, the hole's true pose, which fins are through
the panel. Events (M rows): time, name and detail (contact, fin peaks, recoveries, completion,
the trial's outcome). Poses are in the robot base (= world) frame, positions [m], quaternions
[w, x, y, z]; wrenches [N, N m] in the tool frame.

Camera frames (K rows, only when the recorder is also one of the trial's frame sinks, see
:func:`vfal.runtime.run_trial`): capture time, RGB (uint8) and depth (uint16, mm, 0 where
invalid), every ``frame_stride``-th pixel of each row and column, and the intrinsics of the
stored images.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from vfal.control.stages import Stage

if TYPE_CHECKING:
    from vfal.interfaces import RGBDFrame
    from vfal.runtime.loop import Cycle
    from vfal.sim.cell import SimCell
    from vfal.spatial import Wrench

STAGE_NAMES = tuple(s.value for s in Stage)
_NAN3 = np.full(3, np.nan)
_NAN4 = np.full(4, np.nan)
_NAN6 = np.full(6, np.nan)
# Depth is stored in whole millimetres (the depth noise is 0.5 mm at 0.5 m, scenario camera);
# uint16 holds the camera's 5 m range (vfal.sim.camera.FAR_M).
DEPTH_MM_PER_M = 1000.0
DEPTH_MM_MAX = np.iinfo(np.uint16).max


class TrialRecorder:
    """Collects one trial's cycles and events, and its camera frames when it is also a frame
    sink of the trial; :meth:`save` writes the NPZ file.

    The raw samples: at the first cycle the recorder wraps the cell's sensor ``read()`` (the
    loop's wrench source) with a pass-through that keeps the newest sample, so the first
    cycle's raw column is NaN.

    Args:
        meta: Stored as ``meta_json`` (method, scenario, seed, and the results line).
        frame_stride: Keep every n-th pixel of each row and column of a camera frame (2: the
            default 320 x 240 camera is stored at 160 x 120, a quarter of the bytes; plain
            subsampling, so that depth is never averaged across an object's edge).
    """

    def __init__(self, meta: dict[str, Any] | None = None, frame_stride: int = 2):
        if frame_stride < 1:
            raise ValueError(f"frame_stride: {frame_stride} must be >= 1")
        self.meta: dict[str, Any] = dict(meta or {})
        self.frame_stride = frame_stride
        self._frames: dict[str, list[Any]] = {}
        self._frame_K: NDArray[np.float64] | None = None
        self._rows: dict[str, list[Any]] = {}
        self._events: list[tuple[float, str, str]] = []
        self._last_raw: NDArray[np.float64] = _NAN6
        self._n_raw = 0
        self._tee_installed = False
        self._est: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None

    def _install_tee(self, cell: SimCell) -> None:
        sensor = cell.ft
        read = sensor.read

        def tee() -> list[Wrench]:
            samples = read()
            # Counted since the last recorded cycle: the safety layer reads the sensor more
            # than once per cycle, and a later empty read must not hide the cycle's samples.
            self._n_raw += len(samples)
            if samples:
                self._last_raw = samples[-1].wrench_tool.copy()
            return samples

        sensor.read = tee  # type: ignore[method-assign]
        self._tee_installed = True

    def _put(self, name: str, value: Any) -> None:
        self._rows.setdefault(name, []).append(value)

    def on_cycle(self, cell: SimCell, cycle: Cycle) -> None:
        """Called by the trial after each control cycle."""
        if not self._tee_installed:
            self._install_tee(cell)
            raw, n_raw = _NAN6, 0
        else:
            raw, n_raw = self._last_raw, self._n_raw
            self._last_raw, self._n_raw = _NAN6, 0
        cmd = cycle.command
        for obs in cycle.observations:
            if not obs.lost and (self._est is None or obs.capture_time_s >= self._est[0]):
                T = obs.T_base_hole
                self._est = (obs.capture_time_s, T.position_m.copy(), T.quat_wxyz())
        tool = cell.robot.tool_state().T_base_tool
        hole = cell.hole_pose()
        self._put("time_s", cycle.time_s)
        self._put("late_s", cycle.late_s)
        self._put("stage", STAGE_NAMES.index(cmd.stage.value))
        self._put("tool_pos_m", tool.position_m.copy())
        self._put("tool_quat_wxyz", tool.quat_wxyz())
        self._put("cmd_pos_m", cmd.T_base_tool_target.position_m.copy())
        self._put("cmd_quat_wxyz", cmd.T_base_tool_target.quat_wxyz())
        self._put("cmd_twist", np.asarray(cmd.twist_base_tool_terminal, float).copy())
        self._put("wrench_raw", raw)
        self._put("n_raw_samples", n_raw)
        self._put("wrench_avg", _NAN6 if cycle.wrench is None else cycle.wrench.wrench_tool.copy())
        if self._est is None:
            self._put("est_pos_m", _NAN3)
            self._put("est_quat_wxyz", _NAN4)
            self._put("est_age_s", np.nan)
        else:
            self._put("est_pos_m", self._est[1])
            self._put("est_quat_wxyz", self._est[2])
            self._put("est_age_s", cycle.time_s - self._est[0])
        self._put("tracking_age_s", cmd.info.tracking_age_s)
        self._put("hole_pos_m", hole.position_m.copy())
        self._put("hole_quat_wxyz", hole.quat_wxyz())
        self._put("fins_through", cell.pushnut.state.through.copy())
        self._put("fin_peaks", cmd.info.fin_peaks)

    def on_event(self, time_s: float, name: str, detail: str = "") -> None:
        """Called by the trial for each controller event and once at the end (``end``)."""
        self._events.append((float(time_s), str(name), str(detail)))

    def on_frame(self, frame: RGBDFrame, cycle: Cycle) -> None:
        """Called by the trial for each camera frame when the recorder is a frame sink."""
        s = self.frame_stride
        depth_mm = np.nan_to_num(frame.depth_m[::s, ::s], nan=0.0) * DEPTH_MM_PER_M
        K = frame.intrinsics.K.copy()
        K[:2] /= s  # pixel (s u, s v) of the full frame is pixel (u, v) of the stored one
        f = self._frames
        f.setdefault("frame_time_s", []).append(frame.capture_time_s)
        f.setdefault("frame_rgb", []).append(np.ascontiguousarray(frame.rgb[::s, ::s]))
        f.setdefault("frame_depth_mm", []).append(
            np.clip(np.round(depth_mm), 0, DEPTH_MM_MAX).astype(np.uint16)
        )
        self._frame_K = K

    def arrays(self) -> dict[str, NDArray[Any]]:
        out: dict[str, NDArray[Any]] = {k: np.asarray(v) for k, v in self._rows.items()}
        out.update({k: np.asarray(v) for k, v in self._frames.items()})
        if self._frame_K is not None:
            out["frame_K"] = self._frame_K
        out["stage_names"] = np.asarray(STAGE_NAMES)
        out["event_time_s"] = np.asarray([e[0] for e in self._events], float)
        out["event_name"] = np.asarray([e[1] for e in self._events], str)
        out["event_detail"] = np.asarray([e[2] for e in self._events], str)
        out["meta_json"] = np.asarray(json.dumps(self.meta))
        return out

    def save(self, path: Path) -> Path:
        """Writes the NPZ file (``.npz`` appended when missing); returns its path."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **self.arrays())  # type: ignore[arg-type]
        return path


class Recording:
    """A loaded recording: the NPZ file's columns by name, plus ``meta`` and helpers."""

    def __init__(self, arrays: dict[str, NDArray[Any]]):
        self.arrays = arrays
        self.meta: dict[str, Any] = json.loads(str(arrays["meta_json"]))

    def __getitem__(self, name: str) -> NDArray[Any]:
        return self.arrays[name]

    @property
    def n_cycles(self) -> int:
        return len(self.arrays["time_s"])

    @property
    def n_frames(self) -> int:
        """Camera frames stored (0 for a recording without images)."""
        return len(self.arrays.get("frame_time_s", ()))

    def stages(self) -> list[str]:
        names = self.arrays["stage_names"]
        return [str(names[i]) for i in self.arrays["stage"]]

    def events(self) -> list[tuple[float, str, str]]:
        a = self.arrays
        return [
            (float(t), str(n), str(d))
            for t, n, d in zip(a["event_time_s"], a["event_name"], a["event_detail"], strict=True)
        ]

    def lateral_error_mm(self) -> NDArray[np.float64]:
        """Tracking error: the tool's offset from the hole axis, in the hole's xy plane [mm]."""
        from scipy.spatial.transform import Rotation

        R = Rotation.from_quat(self.arrays["hole_quat_wxyz"], scalar_first=True).as_matrix()
        d = self.arrays["tool_pos_m"] - self.arrays["hole_pos_m"]
        local = np.einsum("nji,nj->ni", R, d)
        out: NDArray[np.float64] = 1e3 * np.hypot(local[:, 0], local[:, 1])
        return out

    def summary(self) -> dict[str, Any]:
        """What ``vfal view`` prints."""
        t = self.arrays["time_s"]
        stages: dict[str, float] = {}
        dt = np.diff(t, append=t[-1]) if len(t) else t
        for s, d in zip(self.stages(), dt, strict=True):
            stages[s] = stages.get(s, 0.0) + float(d)
        w = self.arrays["wrench_avg"]
        counts: dict[str, int] = {}
        for _, n, _ in self.events():
            counts[n] = counts.get(n, 0) + 1
        return {
            **{k: v for k, v in self.meta.items() if k != "result"},
            "cycles": self.n_cycles,
            "frames": self.n_frames,
            "duration_s": float(t[-1] - t[0]) if len(t) else 0.0,
            "time_in_stage_s": {k: round(v, 3) for k, v in stages.items()},
            "max_abs_force_n": float(np.nanmax(np.abs(w[:, :3]))) if len(w) else None,
            "max_lateral_error_mm": float(np.max(self.lateral_error_mm())) if len(t) else None,
            "fins_through_at_end": int(self.arrays["fins_through"][-1].sum()) if len(t) else 0,
            "events": counts,
            "outcome": self.meta.get("result", {}).get("failure_reason") or "success",
        }


def load_recording(path: Path) -> Recording:
    with np.load(Path(path), allow_pickle=False) as z:
        return Recording({k: z[k] for k in z.files})


def rerun_available() -> bool:
    try:
        import rerun  # noqa: F401
    except ImportError:
        return False
    return True


def save_rrd(rec: Recording, path: Path) -> Path:
    """Exports a recording to a Rerun file (``rerun FILE`` opens it).

    Raises:
        RuntimeError: rerun-sdk is not installed.
    """
    try:
        import rerun as rr
    except ImportError:
        raise RuntimeError("rerun-sdk is not installed: pip install 'rerun-sdk>=0.20'") from None
    path = Path(path)
    stream = rr.RecordingStream("vfal_trial")
    stream.save(str(path))
    a = rec.arrays
    times = [rr.TimeColumn("time", duration=a["time_s"])]
    for i, name in enumerate(("fx", "fy", "fz", "tx", "ty", "tz")):
        for src in ("avg", "raw"):
            stream.send_columns(
                f"wrench/{src}/{name}", times, rr.Scalars.columns(scalars=a[f"wrench_{src}"][:, i])
            )
    for col, entity in (
        ("stage", "stage"),
        ("est_age_s", "vision/estimate_age_s"),
        ("fin_peaks", "fins/peaks"),
    ):
        stream.send_columns(entity, times, rr.Scalars.columns(scalars=a[col].astype(float)))
    stream.send_columns(
        "fins/through",
        times,
        rr.Scalars.columns(scalars=a["fins_through"].sum(axis=1).astype(float)),
    )
    stream.send_columns(
        "tracking/lateral_error_mm", times, rr.Scalars.columns(scalars=rec.lateral_error_mm())
    )
    for col, entity in (
        ("tool_pos_m", "world/tool"),
        ("hole_pos_m", "world/hole"),
        ("est_pos_m", "world/estimate"),
        ("cmd_pos_m", "world/command"),
    ):
        stream.send_columns(
            entity,
            times,
            rr.Points3D.columns(positions=a[col]).partition(np.ones(len(a[col]), int)),
        )
    for t, name, detail in rec.events():
        stream.set_time("time", duration=t)
        stream.log("events", rr.TextLog(f"{name} {detail}".strip()))
    if rec.n_frames:
        frames = zip(a["frame_time_s"], a["frame_rgb"], a["frame_depth_mm"], strict=True)
        for t, rgb, depth in frames:
            stream.set_time("time", duration=float(t))
            stream.log("camera/rgb", rr.Image(rgb, color_model="RGB"))
            stream.log("camera/depth", rr.DepthImage(depth, meter=DEPTH_MM_PER_M))
    stream.flush()
    return path
