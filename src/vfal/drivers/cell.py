"""The cell file: which controller, which F/T sensor, which tool, which safety limits.

Schema (every field, unit and meaning in docs/hardware.md; example: examples/cell_fake.yaml)::

    name: fake-cell
    controller:
      host: 127.0.0.1          # controller IP (a literal; the only host anything is sent to)
      port: 60015              # Stream Motion UDP port
      rmi_port: 16001          # RMI TCP port (FRC_Connect)
      use_rmi: true            # launch STREAM_MOTN over RMI before streaming
      command_mode: joint      # or cartesian, for the whole session
      start_move: 3            # commands buffered before motion starts
    ft:
      source: stream_motion    # stream_motion | netft | none
    tool:
      T_flange_tool: {xyz_m: [0, 0, 0.2], rpy_deg: [0, 0, 0]}
    safety: {...}              # vfal.safety.SafetyConfig
    vision:                    # the target: synthetic | replay | realsense | external
      source: synthetic        # the fake cell's stand-in for a camera
      T_base_hole: {xyz_m: [0.5, -0.12, 0.26], rpy_deg: [180, 0, 0]}

A camera source (``replay``: a recorded RGB-D stream, examples/cell_replay.yaml; ``realsense``:
a D4xx) runs the CAD estimator on a mesh (``vision.model``). Paths in the file are relative to
the file's folder; ``vfal:NAME`` is a file of the package's data (``vfal:base.stl``). An
``external`` source receives poses from an estimator in another process or on another host
over the external estimator protocol (vfal.drivers.estimator; examples/cell_external.yaml).

:func:`load_cell` reads and validates it; a bad file raises :class:`CellFileError` naming the
file, the field, the value and what is allowed, before anything is opened or sent.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Discriminator, Field, Tag, field_validator, model_validator

from vfal.config import ConfigError, StrictModel, load_yaml_model, validate_model
from vfal.control.methods import method_problem
from vfal.drivers.addresses import ip_literal
from vfal.drivers.camera.realsense import RealSenseConfig
from vfal.drivers.estimator.link import EstimatorLinkConfig
from vfal.drivers.fanuc.rmi import RMI_PORT, RMIConfig
from vfal.drivers.fanuc.stream_motion.client import STREAM_MOTION_PORT, StreamMotionConfig
from vfal.drivers.ft.mounting import SensorMounting
from vfal.drivers.ft.netft import HTTP_PORT, RDT_PORT, NetFTConfig
from vfal.drivers.pose_config import PoseConfig
from vfal.safety import SafetyConfig


class CellFileError(ConfigError):
    """A cell file that cannot be used; the message lists every problem."""


class ControllerSection(StrictModel):
    """The FANUC controller.

    Attributes:
        host: Controller IP address.
        port: Stream Motion UDP port (60015 on a real controller).
        rmi_port: RMI TCP port (16001 on a real controller).
        use_rmi: Launch STREAM_MOTN over RMI before streaming (else it must already run).
        command_mode: ``joint`` or ``cartesian``.
        start_move: Commands buffered before motion starts [1, 9], 8 ms each (default 3:
            24 ms from the first command to the first motion, and from each status to the
            execution of its command). With the default ``runtime.priority: fifo`` 3 gave no
            MOTN-603 on a 2-core host with both cores busy (command latency at most 11 ms of
            the 24 ms; docs/hardware.md, "On a loaded host"); without real-time priority it
            gave MOTN-603 in 3 of 3 sessions there, and 6 or 9 stopped on the loop's own
            watchdog instead.
        limit_margin: Fraction of the controller's threshold tables used (0, 1].
        reply_timeout_s: How long to wait for a query's reply and for the first status after
            the start packet (0, 10] s (0.5: a controller answers within a cycle or two).
        T_userframe_base: Robot base in the controller's active user frame (Cartesian mode).
        T_tool_utool: The controller's active UTOOL in the project's tool frame.
    """

    host: str
    port: int = Field(default=STREAM_MOTION_PORT, ge=1, le=65535)
    rmi_port: int = Field(default=RMI_PORT, ge=1, le=65535)
    use_rmi: bool = True
    command_mode: Literal["joint", "cartesian"] = "joint"
    start_move: int = 3
    limit_margin: float = Field(default=0.95, gt=0.0, le=1.0)
    reply_timeout_s: float = Field(default=0.5, gt=0.0, le=10.0)
    T_userframe_base: PoseConfig = PoseConfig()
    T_tool_utool: PoseConfig = PoseConfig()

    @field_validator("start_move")
    @classmethod
    def _start_move(cls, v: int) -> int:
        return _in_range(v, 1, 9, "commands of 8 ms buffered before motion starts")

    @field_validator("host")
    @classmethod
    def _host(cls, v: str) -> str:
        return ip_literal(v)

    def stream_motion(self, *, request_force: bool) -> StreamMotionConfig:
        return StreamMotionConfig(
            host=self.host,
            port=self.port,
            command_mode=self.command_mode,
            start_move=self.start_move,
            limit_margin=self.limit_margin,
            reply_timeout_s=self.reply_timeout_s,
            request_force=request_force,
            T_userframe_base=self.T_userframe_base,
            T_tool_utool=self.T_tool_utool,
        )

    def rmi(self) -> RMIConfig:
        return RMIConfig(host=self.host, port=self.rmi_port)


class FTSection(StrictModel):
    """The wrist force/torque sensor.

    Attributes:
        source: ``stream_motion`` (status type 204), ``netft`` (ATI RDT) or ``none``.
        host: Net F/T IP address (``netft`` only).
        port: Net F/T RDT UDP port.
        counts_per_force: Net F/T calibration [counts/N]; unset: the sensor's own, read from
            its ``/netftapi2.xml`` at start (a given value must agree with it).
        counts_per_torque: Net F/T calibration [counts/(N m)]; unset: the sensor's own.
        read_calibration: Read the counts and units from the sensor at start (True), or trust
            the two fields above (False: both must then be given).
        http_port: The Net F/T's web server port.
        sample_rate_hz: Net F/T RDT rate set on the sensor [Hz].
        T_tool_sensor: Sensor frame in the tool frame.
        sign: +1 if the sensor reports the environment's push on the tool, -1 if the reaction.
        zero_window: Samples averaged by zero().
    """

    source: Literal["stream_motion", "netft", "none"] = "stream_motion"
    host: str | None = None
    port: int = Field(default=RDT_PORT, ge=1, le=65535)
    counts_per_force: float | None = Field(default=None, gt=0.0)
    counts_per_torque: float | None = Field(default=None, gt=0.0)
    read_calibration: bool = True
    http_port: int = Field(default=HTTP_PORT, ge=1, le=65535)
    sample_rate_hz: float = Field(default=1000.0, gt=0.0, le=7000.0)
    T_tool_sensor: PoseConfig = PoseConfig()
    sign: Literal[1, -1] = 1
    zero_window: int = Field(default=25, ge=1, le=10_000)

    @field_validator("host")
    @classmethod
    def _host(cls, v: str | None) -> str | None:
        return None if v is None else ip_literal(v)

    @model_validator(mode="after")
    def _netft_needs_host(self) -> FTSection:
        if self.source == "netft" and self.host is None:
            raise ValueError("source netft needs ft.host (the sensor's IP address)")
        return self

    def mounting(self) -> SensorMounting:
        return SensorMounting(self.T_tool_sensor.to_pose(), float(self.sign))

    def netft(self) -> NetFTConfig:
        if self.host is None:
            raise ValueError("ft.host is not set")
        return NetFTConfig(
            host=self.host,
            port=self.port,
            counts_per_force=self.counts_per_force,
            counts_per_torque=self.counts_per_torque,
            read_calibration=self.read_calibration,
            http_port=self.http_port,
            sample_rate_hz=self.sample_rate_hz,
        )


class ToolSection(StrictModel):
    """The tool.

    Attributes:
        T_flange_tool: Tool centre point (tip of the held nut, +z = insertion direction)
            relative to the URDF flange frame of crx10ia_l.yaml.
    """

    T_flange_tool: PoseConfig = PoseConfig()


class SyntheticTargetSection(StrictModel):
    """The fake cell's stand-in for a camera: a hole pose in the robot base frame, optionally
    moving, seen with noise and latency (there is no camera on the fake controller).

    The pose at capture time ``t`` is ``T_base_hole`` shifted by
    ``motion_amplitude_m * sin(2 pi t / motion_period_s)`` (base frame), then perturbed by
    white Gaussian noise; it becomes available ``latency_s`` after capture. Defaults are the
    simulator's ``fast`` estimator figures (scenario ``vision`` section).

    Attributes:
        source: ``synthetic``.
        T_base_hole: Hole frame in the base frame: origin at the entry, +z into the hole.
        motion_amplitude_m: Amplitude of a sinusoidal motion per base axis [m].
        motion_period_s: Period of that motion [s].
        rate_hz: Capture rate [Hz] (paper: 20).
        latency_s: Capture-to-availability delay [s].
        position_noise_m: Std of each position component [m].
        rotation_noise_deg: Std of each rotation-vector component [deg].
        seed: Seed of the noise.
    """

    source: Literal["synthetic"] = "synthetic"
    T_base_hole: PoseConfig
    motion_amplitude_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    motion_period_s: float = Field(default=10.0, gt=0.0, le=3600.0)
    rate_hz: float = Field(default=20.0, gt=0.0, le=125.0)
    latency_s: float = Field(default=0.08, ge=0.0, le=0.4)
    position_noise_m: float = Field(default=7e-4, ge=0.0, le=0.01)
    rotation_noise_deg: float = Field(default=0.3, ge=0.0, le=5.0)
    seed: int = Field(default=0, ge=0)

    @field_validator("motion_amplitude_m")
    @classmethod
    def _amplitude(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if not all(math.isfinite(x) and 0.0 <= x <= 0.2 for x in v):
            raise ValueError(f"every component must be in [0, 0.2] m, got {v}")
        return v


PACKAGE_DATA_PREFIX = "vfal:"
"""A path starting with this names a file of the package's data folder (``vfal:base.stl``)."""


def _in_range(v: int, lo: int, hi: int, what: str) -> int:
    if not lo <= v <= hi:
        raise ValueError(f"{v} is outside the allowed range [{lo}, {hi}] ({what})")
    return v


def resolve_path(value: str, base_dir: Path | None) -> Path:
    """A cell file's path: ``vfal:NAME`` in the package's data, else relative to ``base_dir``
    (the cell file's folder) unless absolute."""
    if value.startswith(PACKAGE_DATA_PREFIX):
        return Path(str(resources.files("vfal") / "data" / value[len(PACKAGE_DATA_PREFIX) :]))
    p = Path(value).expanduser()
    return p if p.is_absolute() or base_dir is None else base_dir / p


class CadMeshSection(StrictModel):
    """The tracked object's CAD mesh (vfal.perception.cad_mesh.load_cad_mesh).

    Attributes:
        mesh: STL, OBJ or PLY file (relative to the cell file, or ``vfal:base.stl``).
        unit_m: Metres per file unit (0.001 for a CAD export in mm).
        T_object_hole: The hole frame in the mesh's frame [m]: origin at the entry, +z into
            the hole.
        spacing_m: Surface sample spacing [m]: 2 mm suits the D4xx's depth noise at 0.6 m.
    """

    mesh: str = Field(min_length=1)
    unit_m: float = Field(default=1.0, gt=0.0, le=1.0)
    T_object_hole: PoseConfig
    spacing_m: float = Field(default=0.002, ge=0.0005, le=0.01)


class _CameraSource(StrictModel):
    """Fields every camera source shares.

    Attributes:
        model: The object's CAD mesh.
        T_base_camera: The camera's optical frame in the robot base frame (from
            ``vfal calibrate``); a replay may take it from the recording instead.
        rate_hz: Estimates per second [Hz] (paper: 20); at most the camera's frame rate.
        latency_s: Capture-to-availability delay given to the controller [s]; unset: the
            estimator's measured compute time (the real delay).
    """

    model: CadMeshSection
    T_base_camera: PoseConfig | None = None
    rate_hz: float = Field(default=20.0, gt=0.0, le=60.0)
    latency_s: float | None = Field(default=None, ge=0.0, le=0.4)


class ReplayVisionSection(_CameraSource):
    """A recorded RGB-D stream played on the session's clock (vfal.drivers.camera.replay).

    Attributes:
        source: ``replay``.
        recording: The recording's folder (layout: docs/perception.md, "Recordings").
        loop: Play it again after the last frame; else the session stops there
            (``stop_reason: vision_ended``).
    """

    source: Literal["replay"]
    recording: str = Field(min_length=1)
    loop: bool = False


class RealSenseVisionSection(_CameraSource):
    """An Intel RealSense D4xx (vfal.drivers.camera.realsense; pip install 'vfal[realsense]').

    Attributes:
        source: ``realsense``.
        camera: Its streams and limits.
    """

    source: Literal["realsense"]
    camera: RealSenseConfig = RealSenseConfig()

    @model_validator(mode="after")
    def _needs_calibration(self) -> RealSenseVisionSection:
        if self.T_base_camera is None:
            raise ValueError("source realsense needs vision.T_base_camera (vfal calibrate)")
        if self.rate_hz > self.camera.fps:
            raise ValueError(f"rate_hz = {self.rate_hz} is over the camera's {self.camera.fps} fps")
        return self


class ExternalVisionSection(EstimatorLinkConfig):
    """A pose estimator in another process or on another host, over the external estimator
    protocol (vfal.drivers.estimator; docs/hardware.md, "External estimator protocol"). Its
    POSE is the object in the camera frame; the hole in the base frame is
    ``T_base_camera @ T_camera_object @ T_object_hole``. With both left at identity the
    estimator sends the hole in the robot base frame itself.

    Attributes:
        source: ``external``.
        T_base_camera: The camera's optical frame in the robot base frame (vfal calibrate).
        T_object_hole: The hole frame on the tracked object: origin at the entry, +z into the
            hole.
        sync_timeout_s: Longest wait for the first clock exchange before the session is
            refused [s].
    """

    source: Literal["external"]
    T_base_camera: PoseConfig = PoseConfig()
    T_object_hole: PoseConfig = PoseConfig()
    sync_timeout_s: float = Field(default=2.0, gt=0.0, le=30.0)


def _vision_source(v: Any) -> str:
    if isinstance(v, dict):
        return str(v.get("source", "synthetic"))
    return str(getattr(v, "source", "synthetic"))


VisionSection = Annotated[
    Annotated[SyntheticTargetSection, Tag("synthetic")]
    | Annotated[ReplayVisionSection, Tag("replay")]
    | Annotated[RealSenseVisionSection, Tag("realsense")]
    | Annotated[ExternalVisionSection, Tag("external")],
    Discriminator(_vision_source),
]
CAMERA_SOURCES = ("replay", "realsense")


class RuntimeSection(StrictModel):
    """Watchdog thresholds of the real-time loop (vfal.runtime.watchdog.WatchdogConfig).

    Attributes:
        max_late_s: A control cycle starting later than this after its deadline stops the
            task [s] (3 cycles at 125 Hz).
        max_state_age_s: The newest robot status older than this stops the task [s].
        brake_timeout_s: Longest deceleration before the loop ends anyway [s].
        check_timeout_s: Longest wait of each dry-run check for its service's answer [s]
            (a controller, sensor or estimator on the cell's network answers within
            milliseconds; the NetFT's web server takes the longest, a few hundred).
        gc: ``idle``: the cyclic garbage collector runs only in a control cycle's idle time
            (setup objects frozen, automatic collection off during the loop); ``auto``:
            CPython's own, at any allocation in any thread (vfal.runtime.layout).
        priority: Scheduling of the session's threads: ``fifo`` (SCHED_FIFO at
            ``fifo_priority``, as ``chrt -f``), ``nice`` (nice value ``nice``) or ``normal``.
            Refused by the host (no CAP_SYS_NICE): the session goes on, ``fifo`` falling back
            to ``nice``, and says so in the summary's ``layout.notes``.
        fifo_priority: SCHED_FIFO priority [1, 99] (``priority: fifo``).
        nice: Nice value [-20, 19] (``priority: nice``, or ``fifo`` refused).
        cpus: CPUs the session's threads may run on (unset: all).
        streaming: Where the Stream Motion client (its replies to the controller, IK and
            tracker) runs: ``thread``, a thread of the session's process, sharing the
            interpreter lock with the control loop and vision; ``process``, a child process
            exchanging targets and state with the loop through shared memory, with its own
            lock, the same ``priority`` and ``gc`` (vfal.runtime.stream_process).
    """

    max_late_s: float = Field(default=0.024, gt=0.0, le=0.5)
    max_state_age_s: float = Field(default=0.048, gt=0.0, le=1.0)
    brake_timeout_s: float = Field(default=2.0, gt=0.0, le=30.0)
    check_timeout_s: float = Field(default=1.0, gt=0.0, le=10.0)
    gc: Literal["auto", "idle"] = "idle"
    priority: Literal["normal", "nice", "fifo"] = "fifo"
    fifo_priority: int = 50
    nice: int = -10
    cpus: tuple[int, ...] | None = Field(default=None, min_length=1)
    streaming: Literal["thread", "process"] = "thread"

    @field_validator("fifo_priority")
    @classmethod
    def _fifo_priority(cls, v: int) -> int:
        return _in_range(v, 1, 99, "SCHED_FIFO priority")

    @field_validator("nice")
    @classmethod
    def _nice(cls, v: int) -> int:
        return _in_range(v, -20, 19, "nice value")

    @field_validator("cpus")
    @classmethod
    def _cpus(cls, v: tuple[int, ...] | None) -> tuple[int, ...] | None:
        if v is not None and any(c < 0 or c > 1023 for c in v):
            raise ValueError(f"CPU numbers {list(v)} must be in [0, 1023]")
        return v


class TaskSection(StrictModel):
    """The insertion task's settings that belong to the cell rather than to the method.

    Attributes:
        method: The controller's method (a name of ``vfal.control.method_names()``: ``vfal``,
            the paper's, or ``vfal_plus``, this project's, for instance; or a variant of one,
            ``NAME[field=value,...]``, :mod:`vfal.control.methods`).
        insert_timeout_s: Longest time one attempt may stay in contact without completing or
            jamming; then it ends as a jam does (lift, re-approach, a retry counted against
            ``max_retries``) [s]; null: no limit (the paper's VFAL has none, and a stalled
            insertion then holds the arm against the part until the session's time is up).
            Default 15 s: a cylinder nut's insertion takes 4-6 s at the controller's 5 mm/s
            (its 20 mm at 5 mm/s, and the fins' holds) on the fakes' plant and in the
            simulated cell, so 15 s is about three of them.
        max_retries: Failed attempts (jams, time-outs, no contact found) before the task
            fails (the controller's ``recovery.max_retries``).
    """

    method: str = "vfal"
    insert_timeout_s: float | None = Field(default=15.0, gt=0.0, le=600.0)
    max_retries: int = Field(default=3, ge=0, le=100)

    @field_validator("method")
    @classmethod
    def _known_method(cls, v: str) -> str:
        if (problem := method_problem(v)) is not None:
            raise ValueError(problem)
        return v


class CellConfig(StrictModel):
    """A whole cell. See the module docstring and docs/hardware.md."""

    name: str = Field(min_length=1)
    controller: ControllerSection
    ft: FTSection = FTSection()
    tool: ToolSection = ToolSection()
    safety: SafetyConfig = SafetyConfig()
    vision: VisionSection | None = None
    runtime: RuntimeSection = RuntimeSection()
    task: TaskSection = TaskSection()

    @model_validator(mode="after")
    def _target_in_workspace(self) -> CellConfig:
        if not isinstance(self.vision, SyntheticTargetSection):
            return self
        p = self.vision.T_base_hole.xyz_m
        a = self.vision.motion_amplitude_m
        box = self.safety.workspace
        for i, axis in enumerate("xyz"):
            if not (box.min_m[i] <= p[i] - a[i] and p[i] + a[i] <= box.max_m[i]):
                raise ValueError(
                    f"vision.T_base_hole {axis} = {p[i]} m (+- {a[i]} m of motion) leaves "
                    f"safety.workspace [{box.min_m[i]}, {box.max_m[i]}] m"
                )
        return self

    def addresses(self) -> list[tuple[str, int, str]]:
        """Every (host, port, protocol) a driver built from this cell may send to."""
        out = [(self.controller.host, self.controller.port, "udp")]
        if self.controller.use_rmi:
            out.append((self.controller.host, self.controller.rmi_port, "tcp"))
        if self.ft.source == "netft" and self.ft.host is not None:
            out.append((self.ft.host, self.ft.port, "udp"))
            if self.ft.read_calibration:
                out.append((self.ft.host, self.ft.http_port, "tcp"))  # its /netftapi2.xml
        if isinstance(self.vision, ExternalVisionSection):
            out.append((self.vision.host, self.vision.port, "udp"))
        return out


def _resolve_vision_paths(data: dict[str, Any], base_dir: Path) -> dict[str, Any]:
    """The file's ``vision`` paths made absolute from ``base_dir`` (``vfal:`` names kept)."""
    v = data.get("vision")
    if not isinstance(v, dict) or v.get("source") not in CAMERA_SOURCES:
        return data
    v = dict(v)
    if isinstance(v.get("recording"), str):
        v["recording"] = str(resolve_path(v["recording"], base_dir))
    m = v.get("model")
    if isinstance(m, dict) and isinstance(m.get("mesh"), str):
        if not m["mesh"].startswith(PACKAGE_DATA_PREFIX):
            v["model"] = m | {"mesh": str(resolve_path(m["mesh"], base_dir))}
    return data | {"vision": v}


def cell_from_dict(data: Any, source: str = "<dict>", base_dir: Path | None = None) -> CellConfig:
    """Validates a cell; ``base_dir``: the folder relative paths in it start from."""
    if base_dir is not None and isinstance(data, dict):
        data = _resolve_vision_paths(data, base_dir)
    return validate_model(CellConfig, data, source, kind="cell file", error=CellFileError)


def load_cell(path: str | Path) -> CellConfig:
    """Reads and validates a cell file; raises :class:`CellFileError` on any problem."""
    p = Path(path)
    base_dir = p.resolve().parent
    return load_yaml_model(
        CellConfig,
        p,
        kind="cell file",
        error=CellFileError,
        prepare=lambda data: _resolve_vision_paths(data, base_dir),
    )
