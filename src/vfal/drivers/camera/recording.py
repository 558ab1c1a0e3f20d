"""Recorded RGB-D streams: the folder layout, a writer and a reader.

A recording is a folder::

    recording.json      format, version, intrinsics, depth encoding, where it came from
    frames.csv          one row per frame: index, capture_time_s, rgb, depth (paths relative
                        to the folder)
    rgb/000000.png      colour, 8-bit RGB PNG (H, W, 3)
    depth/000000.png    depth, 16-bit PNG of depth / depth_unit_m (0 = invalid), or
    depth/000000.npy    float32 depth [m] (0 = invalid), with "depth_encoding": "npy_m"

``recording.json``::

    {"format": "vfal-rgbd", "version": 1,
     "width_px": 320, "height_px": 240,
     "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]],       # [px], OpenCV pinhole, optical frame
     "depth_encoding": "png16",                        # or "npy_m"
     "depth_unit_m": 0.001,                            # png16: metres per count
     "frame_rate_hz": 20.0,                            # nominal
     "clock": "sim",                                   # what capture_time_s was measured on
     "T_base_camera": {"xyz_m": [...], "quat_wxyz": [...]} | null,   # if known
     "T_base_hole": {"xyz_m": [...], "quat_wxyz": [...]} | null,     # a still base's hole
     "source": "vfal record --scenario 1d --seed 1"}

``capture_time_s`` is the exposure time on the recorder's clock (the simulator's, or the host's
monotonic clock for a real camera), strictly increasing; a replay maps it onto its own clock by
an offset (:class:`vfal.drivers.camera.replay.ReplayCamera`). Depth is along the optical axis,
registered to the colour image (the same ``K``). ``T_base_hole`` (optional; a recording of the
simulated fixed base stores it) is the true hole, its entry's centre with +z into the hole, for
a base that did not move while recording: what a fake cell's contact plant puts the hole at
(:mod:`vfal.drivers.fakes.plant`).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from vfal.interfaces import CameraIntrinsics, Clock, RGBDCamera, RGBDFrame
from vfal.spatial import Pose

FORMAT = "vfal-rgbd"
VERSION = 1
DEPTH_ENCODINGS = ("png16", "npy_m")
PNG16_MAX_COUNTS = 65535


class RecordingError(ValueError):
    """A recording that cannot be written or read; the message names the path and problem."""


@dataclass(frozen=True, eq=False)
class RecordingInfo:
    """The contents of ``recording.json`` and ``frames.csv``.

    Attributes:
        path: The recording's folder.
        intrinsics: Image size and ``K`` of every frame.
        depth_encoding: ``png16`` or ``npy_m``.
        depth_unit_m: Metres per count of a ``png16`` depth image.
        frame_rate_hz: Nominal rate [Hz].
        clock: What ``capture_times_s`` were measured on.
        T_base_camera: The camera in the robot base frame, if the recording knows it.
        source: Free text: what made the recording.
        capture_times_s: (N,) capture time of each frame [s], strictly increasing.
        rgb_files, depth_files: Each frame's files, relative to ``path``.
        T_base_hole: The hole in the robot base frame, if the recording knows it and the base
            stood still.
    """

    path: Path
    intrinsics: CameraIntrinsics
    depth_encoding: str
    depth_unit_m: float
    frame_rate_hz: float
    clock: str
    T_base_camera: Pose | None
    source: str
    capture_times_s: NDArray[np.float64]
    rgb_files: tuple[str, ...]
    depth_files: tuple[str, ...]
    T_base_hole: Pose | None = None

    def __len__(self) -> int:
        return len(self.capture_times_s)

    def frame(self, i: int, capture_time_s: float | None = None) -> RGBDFrame:
        """Frame ``i``, stamped ``capture_time_s`` (default: the recorded time)."""
        rgb_p, depth_p = self.path / self.rgb_files[i], self.path / self.depth_files[i]
        bgr = cv2.imread(str(rgb_p), cv2.IMREAD_COLOR)
        if bgr is None:
            raise RecordingError(f"{rgb_p}: cannot read as a colour image")
        W, H = self.intrinsics.width_px, self.intrinsics.height_px
        if bgr.shape != (H, W, 3):
            raise RecordingError(f"{rgb_p}: shape {bgr.shape}, the recording's is {(H, W, 3)}")
        rgb: NDArray[np.uint8] = np.ascontiguousarray(bgr[:, :, ::-1], dtype=np.uint8)
        if self.depth_encoding == "png16":
            raw = cv2.imread(str(depth_p), cv2.IMREAD_UNCHANGED)
            if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
                raise RecordingError(f"{depth_p}: not a single-channel 16-bit PNG")
            depth = raw.astype(np.float32) * np.float32(self.depth_unit_m)
        else:
            try:
                depth = np.load(depth_p, allow_pickle=False)
            except (OSError, ValueError) as e:
                raise RecordingError(f"{depth_p}: cannot read as .npy: {e}") from e
            if depth.dtype != np.float32 or depth.ndim != 2:
                raise RecordingError(f"{depth_p}: expected (H, W) float32, got {depth.dtype}")
        if depth.shape != (H, W):
            raise RecordingError(f"{depth_p}: shape {depth.shape}, the recording's is {(H, W)}")
        t = float(self.capture_times_s[i]) if capture_time_s is None else capture_time_s
        return RGBDFrame(t, rgb, depth, self.intrinsics)


def _pose_json(T: Pose) -> dict[str, list[float]]:
    return {
        "xyz_m": [float(x) for x in T.position_m],
        "quat_wxyz": [float(x) for x in T.quat_wxyz()],
    }


class RecordingWriter:
    """Writes frames into a new recording folder (the layout in the module docstring).

    Args:
        path: The folder; created, and it must not hold a recording already.
        intrinsics: The camera's intrinsics (every frame must have them).
        frame_rate_hz: Nominal rate [Hz].
        clock: What the frames' capture times are measured on (``sim`` or ``host``).
        depth_encoding: ``png16`` (default, the D4xx's own z16 format) or ``npy_m``.
        depth_unit_m: Metres per count for ``png16`` (1 mm: the D4xx default).
        T_base_camera: The camera in the robot base frame, if known.
        T_base_hole: The hole in the robot base frame, if known and the base stands still.
        source: Free text stored with the recording.
    """

    def __init__(
        self,
        path: str | Path,
        intrinsics: CameraIntrinsics,
        frame_rate_hz: float,
        *,
        clock: str = "host",
        depth_encoding: str = "png16",
        depth_unit_m: float = 0.001,
        T_base_camera: Pose | None = None,
        T_base_hole: Pose | None = None,
        source: str = "",
    ) -> None:
        self.path = Path(path)
        if depth_encoding not in DEPTH_ENCODINGS:
            raise RecordingError(
                f"depth_encoding: {depth_encoding!r} is not one of {', '.join(DEPTH_ENCODINGS)}"
            )
        if not (math.isfinite(depth_unit_m) and depth_unit_m > 0):
            raise RecordingError(f"depth_unit_m: {depth_unit_m} must be > 0")
        if not (math.isfinite(frame_rate_hz) and frame_rate_hz > 0):
            raise RecordingError(f"frame_rate_hz: {frame_rate_hz} must be > 0")
        if (self.path / "recording.json").exists():
            raise RecordingError(f"{self.path}: already holds a recording")
        (self.path / "rgb").mkdir(parents=True, exist_ok=True)
        (self.path / "depth").mkdir(exist_ok=True)
        self.intrinsics = intrinsics
        self.depth_encoding = depth_encoding
        self.depth_unit_m = depth_unit_m
        self._rows: list[tuple[int, float, str, str]] = []
        meta: dict[str, Any] = {
            "format": FORMAT,
            "version": VERSION,
            "width_px": intrinsics.width_px,
            "height_px": intrinsics.height_px,
            "K": np.asarray(intrinsics.K, dtype=float).tolist(),
            "depth_encoding": depth_encoding,
            "depth_unit_m": depth_unit_m,
            "frame_rate_hz": frame_rate_hz,
            "clock": clock,
            "T_base_camera": None if T_base_camera is None else _pose_json(T_base_camera),
            "T_base_hole": None if T_base_hole is None else _pose_json(T_base_hole),
            "source": source,
        }
        self._meta = meta

    @property
    def frames(self) -> int:
        return len(self._rows)

    def write(self, frame: RGBDFrame) -> None:
        """Appends one frame (its capture time must be later than the previous one's)."""
        i = len(self._rows)
        t = float(frame.capture_time_s)
        if not math.isfinite(t) or (self._rows and t <= self._rows[-1][1]):
            raise RecordingError(f"frame {i}: capture_time_s {t} is not after the previous")
        H, W = self.intrinsics.height_px, self.intrinsics.width_px
        if frame.rgb.shape != (H, W, 3) or frame.depth_m.shape != (H, W):
            raise RecordingError(
                f"frame {i}: rgb {frame.rgb.shape} / depth {frame.depth_m.shape}, expected "
                f"{(H, W, 3)} / {(H, W)}"
            )
        rgb_rel = f"rgb/{i:06d}.png"
        if not cv2.imwrite(str(self.path / rgb_rel), np.ascontiguousarray(frame.rgb[:, :, ::-1])):
            raise RecordingError(f"{self.path / rgb_rel}: cannot write")
        d = np.where(np.isfinite(frame.depth_m) & (frame.depth_m > 0), frame.depth_m, 0.0)
        if self.depth_encoding == "png16":
            depth_rel = f"depth/{i:06d}.png"
            counts = np.rint(d / self.depth_unit_m)
            # Beyond the format's range is no measurement (as the D4xx reports it), not a clip.
            counts[counts > PNG16_MAX_COUNTS] = 0
            if not cv2.imwrite(str(self.path / depth_rel), counts.astype(np.uint16)):
                raise RecordingError(f"{self.path / depth_rel}: cannot write")
        else:
            depth_rel = f"depth/{i:06d}.npy"
            np.save(self.path / depth_rel, d.astype(np.float32))
        self._rows.append((i, t, rgb_rel, depth_rel))

    def close(self) -> Path:
        """Writes ``frames.csv`` and ``recording.json``; returns the folder."""
        with open(self.path / "frames.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["index", "capture_time_s", "rgb", "depth"])
            for i, t, rgb_rel, depth_rel in self._rows:
                w.writerow([i, repr(t), rgb_rel, depth_rel])
        (self.path / "recording.json").write_text(json.dumps(self._meta, indent=2) + "\n")
        return self.path

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _field(meta: dict[str, Any], key: str, where: Path) -> Any:
    if key not in meta:
        raise RecordingError(f"{where}: missing field {key!r}")
    return meta[key]


def read_recording(path: str | Path) -> RecordingInfo:
    """Reads and checks a recording's ``recording.json`` and ``frames.csv`` (the images are
    read per frame by :meth:`RecordingInfo.frame`).

    Raises:
        RecordingError: A missing folder or file, another format or version, a bad field
            (named, with its value), or capture times that do not increase.
    """
    p = Path(path)
    meta_p = p / "recording.json"
    if not p.is_dir():
        raise RecordingError(f"{p}: no such recording folder")
    try:
        meta = json.loads(meta_p.read_text())
    except OSError as e:
        raise RecordingError(f"{meta_p}: cannot read: {e}") from e
    except json.JSONDecodeError as e:
        raise RecordingError(f"{meta_p}: not valid JSON: {e}") from e
    if not isinstance(meta, dict):
        raise RecordingError(f"{meta_p}: expected a JSON object")
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise RecordingError(
            f"{meta_p}: format {meta.get('format')!r} version {meta.get('version')!r}, "
            f"expected {FORMAT!r} version {VERSION}"
        )
    W, H = _field(meta, "width_px", meta_p), _field(meta, "height_px", meta_p)
    if not (isinstance(W, int) and isinstance(H, int) and W > 0 and H > 0):
        raise RecordingError(f"{meta_p}: width_px, height_px = {W}, {H}: must be integers > 0")
    K = np.asarray(_field(meta, "K", meta_p), dtype=np.float64)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise RecordingError(f"{meta_p}: K = {K.tolist()}: expected a finite 3x3, fx, fy > 0")
    enc = _field(meta, "depth_encoding", meta_p)
    if enc not in DEPTH_ENCODINGS:
        raise RecordingError(
            f"{meta_p}: depth_encoding = {enc!r}: expected one of {', '.join(DEPTH_ENCODINGS)}"
        )
    unit = float(meta.get("depth_unit_m", 0.001))
    rate = float(_field(meta, "frame_rate_hz", meta_p))
    for name, v in (("depth_unit_m", unit), ("frame_rate_hz", rate)):
        if not (math.isfinite(v) and v > 0):
            raise RecordingError(f"{meta_p}: {name} = {v}: must be > 0")
    T, T_hole = (_optional_pose(meta, key, meta_p) for key in ("T_base_camera", "T_base_hole"))
    csv_p = p / "frames.csv"
    try:
        with open(csv_p, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        raise RecordingError(f"{csv_p}: cannot read: {e}") from e
    if not rows:
        raise RecordingError(f"{csv_p}: no frames")
    times, rgbs, depths = [], [], []
    for n, r in enumerate(rows):
        try:
            times.append(float(r["capture_time_s"]))
            rgbs.append(str(r["rgb"]))
            depths.append(str(r["depth"]))
        except (KeyError, TypeError, ValueError) as e:
            raise RecordingError(f"{csv_p}: row {n + 1}: {e}") from e
    t = np.asarray(times)
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        bad = int(np.flatnonzero(~np.isfinite(t) | np.r_[False, np.diff(t) <= 0])[0])
        raise RecordingError(
            f"{csv_p}: capture_time_s of row {bad + 1} = {t[bad]}: times must be finite and "
            "strictly increasing"
        )
    return RecordingInfo(
        p,
        CameraIntrinsics(W, H, K),
        enc,
        unit,
        rate,
        str(meta.get("clock", "")),
        T,
        str(meta.get("source", "")),
        t,
        tuple(rgbs),
        tuple(depths),
        T_hole,
    )


def _optional_pose(meta: dict[str, Any], key: str, where: Path) -> Pose | None:
    tj = meta.get(key)
    if tj is None:
        return None
    try:
        return Pose.from_position_quat_wxyz(tj["xyz_m"], tj["quat_wxyz"])
    except (KeyError, TypeError, ValueError) as e:
        raise RecordingError(f"{where}: {key} = {tj!r}: {e}") from e


def record(camera: RGBDCamera, clock: Clock, writer: RecordingWriter, seconds: float) -> int:
    """Writes the camera's frames for ``seconds`` of ``clock`` time, one per frame period
    (the simulated cell's clock advances the physics; a real camera's capture waits for its
    next frame); returns the number written."""
    if not (math.isfinite(seconds) and seconds > 0):
        raise RecordingError(f"seconds: {seconds} must be > 0")
    period_s = 1.0 / camera.frame_rate_hz
    t_end = clock.now_s() + seconds
    t_next = clock.now_s() + period_s
    while t_next <= t_end + 1e-9:
        clock.sleep_until(t_next)
        writer.write(camera.capture())
        t_next += period_s
    return writer.frames
