"""The scenario schema: one YAML file describes one simulated cell and its randomisation.

Every field has its unit in its name and a documented source (docs/scenarios.md). Values are
validated at load: a bad value fails with a message naming the field, the value and what is
allowed, before anything runs. World parameters are the same for every method: a method never
reads or changes them.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from vfal.config import StrictModel

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]


class Range(StrictModel):
    """A closed interval [low, high] from which a per-trial value is drawn uniformly."""

    low: float
    high: float

    @model_validator(mode="after")
    def _ordered(self) -> Range:
        if self.low > self.high:
            raise ValueError(f"low ({self.low}) must not exceed high ({self.high})")
        return self

    @property
    def mid(self) -> float:
        return 0.5 * (self.low + self.high)


def _range(low: float, high: float) -> Range:
    return Range(low=low, high=high)


class PhysicsConfig(StrictModel):
    timestep_s: Annotated[float, Field(gt=0, le=0.002)] = 0.001
    """MuJoCo step [s]; 1 ms keeps peg-hole penetration below 0.05 mm (measured by the probe).
    The control period and the F/T sample period must be multiples of it."""
    contact_friction: Annotated[float, Field(ge=0, le=2)] = 0.3
    """Coulomb friction nylon nut on steel/ABS panel (handbook range 0.2-0.4)."""


LimitStage = Literal["replan", "saturate"]


class ArmControllerConfig(StrictModel):
    """Emulation of the industrial position controller behind a 125 Hz streaming interface."""

    control_period_s: Annotated[float, Field(gt=0, le=0.1)] = 0.008
    """Command period [s]: FANUC Stream Motion runs at 125 Hz (crx10ia_l.yaml cycle_s)."""
    response_time_s: Annotated[float, Field(gt=0, le=2.0)] = 0.2
    """Lag time [s] of the controller's critically damped reference filter: a target moving at
    v is followed v * response_time_s behind when no terminal velocity is given. Chosen so the
    stock loop (vision latency + this lag) lags the 1D base by 10-20 mm as the paper measured
    ("a 1-2 cm mismatch"); checked by `vfal sim probe` (tracking_lag_mm)."""
    servo_bandwidth_rad_s: Annotated[float, Field(gt=0, le=1000)] = 60.0
    """Natural frequency of the joint position servo [rad/s] (about 10 Hz, a typical industrial
    position loop); critically damped."""
    velocity_scale: Annotated[float, Field(gt=0, le=1)] = 1.0
    """Fraction of the YAML joint velocity, acceleration and jerk limits the controller uses."""
    limit_stage: LimitStage = "saturate"
    """How the controller enforces the joint velocity, acceleration and jerk limits:
    `saturate` (the default since 2026-12-15: the stock filter runs on the
    reference's own state with its jerk, acceleration and velocity clamped, so it equals the
    stock filter wherever no limit binds; it needs `response_time_s` >= 0.15 s, below which its
    clamped jerk rings) or `replan` (Ruckig re-plans toward the stock filter's state each period
    while a limit binds; the default before 2026-12-15). Under `replan` the stage acts in
    every contact period and leaves the filter by millimetres at the tool, and VFAL's results
    on the 1D base depend on it and on where along the track the insertion happens (docs/sim.md,
    "The limit stage")."""

    @model_validator(mode="after")
    def _saturate_settles(self) -> ArmControllerConfig:
        # vfal.sim.position_controller.SATURATE_MIN_RESPONSE_S (tested equal), not imported:
        # the schema loads without the simulator.
        if self.limit_stage == "saturate" and self.response_time_s < 0.15:
            raise ValueError(
                f"limit_stage 'saturate' needs response_time_s >= 0.15 s, got "
                f"response_time_s = {self.response_time_s}"
            )
        return self


PayloadCompensation = Literal["model", "rest"]


class SensorConfig(StrictModel):
    """The wrist F/T sensor (FANUC FS-15iA)."""

    rate_hz: Annotated[float, Field(gt=0, le=1000)] = 250.0
    """Native sample rate [Hz] (paper: 250 Hz sensor averaged to 125 Hz)."""
    delay_s: Annotated[float, Field(ge=0, le=0.1)] = 0.004
    """Transport delay of each sample [s] (one sample period)."""
    force_noise_n: NonNegFloat = 0.15
    """Per-axis white noise std [N]; FS-15iA resolution is of order 0.1 N (datasheet class)."""
    torque_noise_nm: NonNegFloat = 0.005
    """Per-axis white noise std [N m]."""
    bias_force_n: Range = _range(-1.0, 1.0)
    """Per-trial per-axis bias before zeroing [N]."""
    bias_torque_nm: Range = _range(-0.05, 0.05)
    """Per-trial per-axis bias before zeroing [N m]."""
    payload_compensation: PayloadCompensation = "model"
    """How the payload's weight (sensor tool plate, gripper and nut) leaves the reading.
    "model": subtracted at every sample from the simulated mass and centre of mass in the
    present orientation, a perfect gravity model. "rest": not subtracted; the zeroing at rest
    before the approach (at the start pose, as on a real cell) takes it out for that
    orientation only, so a tilt of theta from there leaves m g sin(theta) laterally and
    m g (1 - cos(theta)) axially, with the torque of that force about the centre of mass's
    lever arm (docs/sim.md, "Payload compensation"). "rest" is the real cell's case without a
    calibrated payload model."""


class GripperConfig(StrictModel):
    """The compliant TPU gripper: a 6-DoF spring-damper between the sensor and the nut."""

    lateral_stiffness_n_m: PositiveFloat = 2000.0
    """[N/m]; a soft TPU bowl visibly deforms under a few newtons (paper Fig. 3)."""
    axial_stiffness_n_m: PositiveFloat = 20000.0
    """[N/m]; the bowl is much stiffer along the insertion axis."""
    rotational_stiffness_nm_rad: PositiveFloat = 2.0
    """[N m/rad] about the lateral axes and the insertion axis."""
    damping_ratio: Annotated[float, Field(gt=0, le=2)] = 0.5
    """Damping ratio of each spring axis. TPU is viscoelastic (loss factor ~0.1-0.3) and the
    nut rubs in the bowl's undercut; 0.5 is a plausible lumped value, and matches the paper's
    force graph, whose fin peaks show no ringing."""
    held_mass_kg: PositiveFloat = 0.03
    """Moving mass on the spring: the nut and the compliant part of the bowl [kg]."""
    eject_lateral_force_n: PositiveFloat = 12.0
    """Lateral spring force beyond which the nut pops out of the bowl [N] (trial: 'ejected')."""
    length_m: PositiveFloat = 0.12
    """Flange to nut tip along the tool axis [m]: sensor (0.045) + bowl and nut."""


NutKind = Literal["cylinder", "cross_fin"]


# Defaults per nut kind, applied under the values a scenario gives. The cross-fin nut has
# fewer, smaller fins and lets go more easily than the cylinder nut (paper: "smaller fins and
# is therefore easier to disengage").
NUT_PRESETS: dict[str, dict[str, object]] = {
    "cylinder": {},
    "cross_fin": {
        "fins": 6,
        "fin_pitch_mm": 2.0,
        "fin_radius_mm": 4.1,
        "fin_peak_force_n": {"low": 4.0, "high": 8.0},
        "fin_friction_force_n": {"low": 0.5, "high": 1.0},
        "fin_fold_margin_mm": {"low": 0.2, "high": 0.3},
        "retention_force_n": {"low": 6.0, "high": 10.0},
        "lateral_release_force_n": 15.0,
    },
}


class NutConfig(StrictModel):
    """A Christmas-tree pushnut: core, fins, tip and head. Ranges are drawn per trial."""

    kind: NutKind = "cylinder"
    """cylinder (8 fins, 1D experiments) or cross_fin (smaller fins, 3D experiments)."""

    @model_validator(mode="before")
    @classmethod
    def _preset(cls, data: object) -> object:
        if isinstance(data, dict):
            kind = data.get("kind", "cylinder")
            if isinstance(kind, str) and kind in NUT_PRESETS:
                return {**NUT_PRESETS[kind], **data}
        return data

    fins: Annotated[int, Field(ge=1, le=20)] = 8
    """Number of fins; each gives one axial force peak (paper: 8 for the cylinder nut)."""
    fin_pitch_mm: PositiveFloat = 1.8
    """Axial distance between fins [mm] (typical 6-7 mm fir-tree fasteners: 1.5-2 mm)."""
    core_radius_mm: PositiveFloat = 3.2
    """Radius of the solid core between the fins [mm]; collides with the bore."""
    fin_radius_mm: PositiveFloat = 4.5
    """Outer radius of a fin [mm]; interference with the hole drives the peaks."""
    fin_cone_length_mm: PositiveFloat = 1.2
    """Axial length of each fin's cone, narrow end toward the tip [mm]."""
    tip_length_mm: PositiveFloat = 3.0
    """Finless conical lead-in below the first fin [mm]."""
    tip_radius_mm: PositiveFloat = 1.0
    """Radius of the pointed end of the lead-in [mm]."""
    fin_peak_force_n: Range = _range(8.0, 14.0)
    """Axial force at a fin's widest point passing the hole's edge, aligned [N]."""
    fin_friction_force_n: Range = _range(1.0, 2.0)
    """Axial drag of a fin sliding through the bore [N]."""
    fin_fold_margin_mm: Range = _range(0.25, 0.35)
    """Extra lateral offset of the nut axis the fins absorb before one folds and jams [mm]."""
    jam_stiffness_n_mm: PositiveFloat = 30.0
    """Axial stiffness of a jammed fin [N/mm]."""
    retention_force_n: Range = _range(20.0, 30.0)
    """Pull-back force that makes a fin that passed the panel pop back out [N]."""
    lateral_release_force_n: PositiveFloat = 40.0
    """Lateral load at which a passed fin's retention falls to zero [N]."""
    head_half_size_mm: PositiveFloat = 6.0
    """Half the side of the square head that seats on the panel [mm]."""


class HoleConfig(StrictModel):
    """The hole in a thin panel on the base."""

    radial_clearance_mm: Annotated[float, Field(gt=0, le=2)] = 0.3
    """Core-to-bore clearance [mm]; sets the hole radius as core_radius + clearance."""
    chamfer_mm: NonNegFloat = 0.8
    """45-degree entry chamfer, radial and axial size [mm]."""
    panel_thickness_mm: PositiveFloat = 2.0
    """Sheet the hole goes through [mm] (fir-tree fasteners: 1-3 mm panels)."""
    ring_segments: Annotated[int, Field(ge=8, le=64)] = 24
    """Boxes per ring of the polygonal bore; 24 keeps the polygon within 0.03 mm of the circle."""


BaseKind = Literal["fixed", "cable_1d", "motor_3d", "human_2d"]


class CableConfig(StrictModel):
    """1D base on a linear track, pulled through an elastic cable."""

    speed_mm_s: NonNegFloat = 40.0
    """Drive speed of the cable's far end [mm/s]; with the stock controller's lag it gives
    the paper's 1-2 cm mismatch."""
    axis_world: tuple[float, float, float] = (0.0, 1.0, 0.0)
    """Track direction in the robot base frame (unit vector after normalisation)."""
    cable_stiffness_n_m: PositiveFloat = 600.0
    """Elastic drive cord [N/m]: a 3 N load stretches it 5 mm."""
    cable_damping_n_s_m: NonNegFloat = 15.0
    """Damping of the cable [N s/m] (lightly damped elastic cord)."""
    track_friction_n: NonNegFloat = 1.5
    """Coulomb friction of the carriage on its track [N]."""
    track_viscous_n_s_m: NonNegFloat = 5.0
    """Viscous drag of the carriage on its track [N s/m]."""
    carriage_mass_kg: PositiveFloat = 1.2
    """Moving mass of the carriage and panel [kg]."""
    speed_jitter: Annotated[float, Field(ge=0, le=1)] = 0.1
    """Relative per-trial variation of the drive speed."""
    start_upstream_s: NonNegFloat = 3.75
    """Where the carriage starts: this long of its drive's travel upstream of
    ``base.hole_position_m``, along the direction a trial draws (speed_mm_s * start_upstream_s
    [mm]; the robot starts above it) [s]. The experiment's design: half a median trial (7.5 s
    on the 40 mm/s base, 7.3 s at 80 mm/s), so that the trial's travel is centred on the
    hole's nominal position, inside the camera's view and the robot's workspace (before
    2026-12-15 the carriage started at the nominal position, and at 80 mm/s it left the
    workspace before most insertions ended; docs/perception.md, "Field of view"). 0: start
    there."""


class Segment(StrictModel):
    """One leg of a piecewise-linear trajectory."""

    velocity_mm_s: tuple[float, float, float]
    """Stage velocity during this leg [mm/s], world x y z."""
    duration_s: PositiveFloat
    """How long the leg lasts [s]; the legs repeat."""


class MotorConfig(StrictModel):
    """3D motorised slider on a preprogrammed piecewise-linear trajectory."""

    segments: tuple[Segment, ...] = (
        Segment(velocity_mm_s=(20.0, 10.0, 0.0), duration_s=3.0),
        Segment(velocity_mm_s=(-15.0, 15.0, 3.0), duration_s=3.0),
        Segment(velocity_mm_s=(10.0, -20.0, -3.0), duration_s=3.0),
    )
    """The legs of the trajectory, repeated; the default changes direction on every axis."""
    acceleration_mm_s2: PositiveFloat = 200.0
    """Stage acceleration at direction changes [mm/s^2]."""
    stiffness_n_m: PositiveFloat = 200000.0
    """Servo stiffness of a lead-screw stage [N/m]: stiff, as the paper says."""
    carriage_mass_kg: PositiveFloat = 2.0
    """Moving mass of the stage's top and panel [kg]."""
    speed_scale: Range = _range(0.8, 1.2)
    """Per-trial scale of all segment velocities."""
    start_phase_s: Range = _range(0.0, 3.0)
    """Per-trial time offset into the trajectory [s]. The default spans the first leg only, so
    the time a method's insertion begins decides which of the legs' direction changes it meets
    (docs/control.md, VFAL+: the standoff)."""


class HumanConfig(StrictModel):
    """2D base pushed by hand: smooth random velocity (Ornstein-Uhlenbeck)."""

    speed_rms_mm_s: NonNegFloat = 20.0
    """RMS speed of the hand's random velocity per axis [mm/s]."""
    correlation_time_s: PositiveFloat = 1.0
    """Correlation time of the hand's velocity [s]."""
    stiffness_n_m: PositiveFloat = 3000.0
    """Arm-and-hand impedance holding the base [N/m]."""
    carriage_mass_kg: PositiveFloat = 1.5
    """Moving mass of the hand-held base [kg]."""
    max_excursion_mm: PositiveFloat = 80.0
    """Soft bound on how far the hand wanders from the start [mm]."""


class BaseConfig(StrictModel):
    kind: BaseKind = "fixed"
    """Which base: fixed, cable_1d, motor_3d or human_2d."""
    hole_position_m: tuple[float, float, float] = (0.62, 0.0, 0.10)
    """Nominal hole entry centre in the robot base frame [m]: where the hole is at t = 0 (the
    start offset aside), except on the 1D base, whose carriage starts upstream of it
    (``cable.start_upstream_s``)."""
    cable: CableConfig = CableConfig()
    """Used when kind is cable_1d."""
    motor: MotorConfig = MotorConfig()
    """Used when kind is motor_3d."""
    human: HumanConfig = HumanConfig()
    """Used when kind is human_2d."""
    start_offset_mm: Range = _range(-5.0, 5.0)
    """Per-trial offset of the base's start position along each moving axis [mm]."""


_D435_FOCAL_PX = 447.0
_LEGACY_NOISE_RANGE_M = 0.5  # the range the older depth_noise_m was given at [m]
_D435_BASELINE_M = 0.050


class CameraConfig(StrictModel):
    width_px: Annotated[int, Field(ge=16, le=4096)] = 320
    """Image width [px]."""
    height_px: Annotated[int, Field(ge=16, le=4096)] = 240
    """Image height [px]."""
    fovy_deg: Annotated[float, Field(gt=1, lt=179)] = 58.0
    """Vertical field of view [deg] (RealSense D435 depth: 58 deg)."""
    position_m: tuple[float, float, float] = (0.62, -0.55, 0.45)
    """Camera centre in the robot base frame [m] (on a table stand beside the base)."""
    look_at_m: tuple[float, float, float] = (0.62, 0.0, 0.10)
    """Point the optical axis passes through [m]."""
    rate_hz: Annotated[float, Field(gt=0, le=120)] = 20.0
    """Vision rate (paper: 20 Hz)."""
    depth_baseline_m: PositiveFloat = _D435_BASELINE_M
    """Stereo baseline of the depth imagers [m] (RealSense D435: 50 mm, D400 datasheet). The
    depth noise (vfal.sim.camera) follows Intel's formula for D400 active stereo (A.
    Grunnet-Jepsen, J. Sweetser, J. Woodfill, "Tuning depth cameras for best performance",
    Intel white paper): per-pixel RMS error = z^2 * subpixel / (focal_px * baseline), set by
    the physical imager whatever the render resolution; about 1.5 mm at the base's 0.65 m."""
    depth_focal_native_px: PositiveFloat = _D435_FOCAL_PX
    """Focal length of the depth imager at its native resolution [px]: the D435 at its
    recommended 848x480 with 87 deg HFOV, (848 / 2) / tan(87 deg / 2) = 446.8 px."""
    depth_subpixel_rms_px: NonNegFloat = 0.08
    """RMS disparity error of the stereo matching [native px]: the tuning white paper's typical
    0.08 for a D4xx on a well-textured (projector-lit) target; 0 turns depth noise off. An
    older file's `depth_noise_m` (the std at 0.5 m of a noise growing with range squared) is
    read as this field: depth_noise_m * focal_px * baseline / (0.5 m)^2."""
    depth_correlation_native_px: NonNegFloat = 4.0
    """Correlation length of the depth noise [native px]: the lag at which neighbouring
    pixels' errors correlate by 1/e (Gaussian correlation, exp(-d^2 / L^2), converted to
    render pixels by the ratio of the focal lengths). Chosen, not measured: the matcher
    aggregates each pixel's cost over a window (a 7x7 box on the R200; semi-global matching
    and edge-preserving aggregation on the D4: L. Keselman et al., "Intel RealSense
    stereoscopic depth cameras", CVPR workshops 2017), and white noise averaged over a 7 px
    box (std 2 px, as a Gaussian of sigma 2 px) decorrelates to 1/e at about 4 px. 0 gives
    independent pixels."""
    depth_unit_m: NonNegFloat = 0.001
    """Depth quantisation step [m]: the D435's z16 depth stream at its default depth scale of
    0.001 m; 0 leaves depth unquantised."""

    @model_validator(mode="before")
    @classmethod
    def _legacy_depth_noise(cls, data: object) -> object:
        if isinstance(data, dict) and "depth_noise_m" in data:
            if "depth_subpixel_rms_px" in data:
                raise ValueError("give depth_subpixel_rms_px or the older depth_noise_m, not both")
            data = dict(data)
            sigma_05 = data.pop("depth_noise_m")
            if isinstance(sigma_05, (int, float)):
                focal = data.get("depth_focal_native_px", _D435_FOCAL_PX)
                baseline = data.get("depth_baseline_m", _D435_BASELINE_M)
                data["depth_subpixel_rms_px"] = (
                    sigma_05 * focal * baseline / _LEGACY_NOISE_RANGE_M**2
                )
            else:
                data["depth_subpixel_rms_px"] = sigma_05  # let the field report the type
        return data


EstimatorName = Literal["cad", "fast"]


class VisionConfig(StrictModel):
    estimator: EstimatorName = "fast"
    """Pose estimator of a trial: "cad" (registration of the CAD model on rendered RGB-D
    frames, vfal.perception.CadPoseEstimator) or "fast" (ground truth plus the noise, latency
    and dropouts below, for large sweeps); `--estimator NAME` on trial commands overrides it."""
    latency_s: Annotated[float, Field(ge=0, le=1)] = 0.08
    """Capture-to-availability latency of a pose estimate [s], for both estimators (the
    configured latency of reproducible sweeps): the deployment pipeline of the paper's cell,
    FoundationPose tracking at about 32 Hz on an RTX 3090 (31 ms) plus the camera's transfer and
    the segmentation. The CAD estimator's own compute on this project's 2-core CPU is 9-19 ms
    (``fit_latency_s`` of benchmarks/perception.py); that figure is not used here, so the
    simulated cell keeps the paper's latency whichever CPU runs it. With
    ``latency_jitter_s`` the mean of a per-frame delay. Plausible range for a real cell: the
    D435's colour capture-to-host latency of about 66 ms (realsense-ros issue 2686) plus
    FoundationPose's 31 ms, about 0.1 s."""
    position_noise_mm: NonNegFloat = 0.23
    """Per-axis std of a pose estimate's position [mm] (the fast estimator's). Fitted to the CAD
    estimator's measured errors on rendered frames with the camera's depth noise: the
    built-in scenarios set their own fit (0.08-0.23 mm); this default is the largest of them,
    the hand-pushed 2D base's (docs/perception.md)."""
    rotation_noise_deg: NonNegFloat = 0.21
    """Std of a pose estimate's rotation per axis [deg]; fitted as ``position_noise_mm`` (the
    built-ins: 0.12-0.21 deg; this default the largest)."""
    dropout_probability: Annotated[float, Field(ge=0, le=1)] = 0.02
    """Chance a frame gives no estimate (chosen, not fitted: the CAD estimator lost no
    unoccluded frame in 1000, so this stands for the camera's and the pipeline's dropped frames
    and exercises the filter's handling of gaps). Independent per frame (fast estimator), or,
    with ``dropout_burst_frames``, the long-run fraction of frames lost in bursts (both
    estimators). A dropped frame delivers nothing."""
    calibration_error_mm: NonNegFloat = 0.0
    """Per-axis std of the camera-to-robot calibration's translation error [mm], drawn once
    per trial from the trial's seed and applied, for both estimators, as a rigid error of the
    camera pose the pipeline believes in (``T_base_camera @ dT``), so with
    ``calibration_error_deg`` its effect on an estimate grows with the lever arm from the
    camera. 0: the simulated cell's own AprilTag calibration, which measures 0.03 mm (`vfal
    calibrate`), is taken as exact. Plausible range for the paper's setup: AprilTag eye-to-hand
    calibration with a RealSense gives held-out errors of 0.6-3.9 mm over three robots with the
    camera 0.7-1.7 m away (arXiv 2504.20584, Table I), a per-axis std of about 0.35-2.3 mm (the
    norm is sqrt(3) std); the < 0.3 mm of arXiv 2407.16041 needs an industrial 3D scanner.
    docs/perception.md, "Real-cell uncertainty model"."""
    calibration_error_deg: NonNegFloat = 0.0
    """Per-axis std of the calibration's rotation error [deg], drawn once per trial, applied
    about the camera: at the base's 0.65 m range 0.1 deg moves every estimate by 1.1 mm. 0: as
    ``calibration_error_mm``. Plausible range: about 0.05-0.3 deg, the rotation that at the
    base's range gives the held-out 0.6-3.9 mm of arXiv 2504.20584 alone (the source reports
    the errors as distances); 0.25 deg is arXiv 2407.16041's scanner-based figure."""
    depth_scale_error_fraction: Annotated[float, Field(ge=0, le=0.2)] = 0.0
    """Std of the per-trial depth scale error s [fraction], drawn once per trial from its own
    stream: a point at range r along its camera ray is measured at (1 + s) r (the fast
    estimator's hole position; every pixel of the CAD estimator's depth images).
    Plausible range 0-0.02: the D400 datasheet gives an absolute depth accuracy within 2% up to
    2 m (Intel RealSense D400 Series Product Family Datasheet); at the base's 0.65 m, 2% is
    13 mm along the ray. 0: off."""
    estimator_offset_mm: Annotated[float, Field(ge=0, le=50)] = 0.0
    """Per-axis std of the pose estimator's own position offset [mm] in the camera's optical
    frame (fast estimator), drawn once per trial from its own stream: the part of the error
    that persists through a trial. Plausible range 0-7 mm: FoundationPose's tracking ADD AUC
    (0-10 cm) is 96.0 on YCB-Video (Wen et al., CVPR 2024, arXiv 2312.08344, Table 5) and 93.1
    on YCBInEOAT (Table 4), a mean error of about (1 - AUC) x 100 mm = 4-7 mm (ADD-S: 97.9 and
    96.4, 2-4 mm), bias and noise together. 0: off."""
    per_trial_bias_scale: Annotated[float, Field(ge=0, le=10)] = 1.0
    """Factor [-] on the stds of every per-trial bias above (``calibration_error_mm``,
    ``calibration_error_deg``, ``depth_scale_error_fraction``, ``estimator_offset_mm``): the
    one scalar the real-cell protocol may fit (docs/experiments.md, "The real-cell profile").
    1: the biases as given."""
    correlated_position_noise_mm: Annotated[float, Field(ge=0, le=50)] = 0.0
    """Stationary per-axis std [mm] of the estimate's correlated position noise (fast
    estimator): a first-order (Ornstein-Uhlenbeck) process per camera axis with correlation
    time ``noise_correlation_time_s``, sampled exactly at the frame times, on top of the white
    ``position_noise_mm``. Plausible range 0-7 mm: the FoundationPose figures of
    ``estimator_offset_mm`` bound bias and noise together. 0: off."""
    correlated_rotation_noise_deg: Annotated[float, Field(ge=0, le=30)] = 0.0
    """Stationary per-axis std [deg] of the correlated rotation noise (rotation vector in the
    camera frame), the process of ``correlated_position_noise_mm``. Plausible range 0-2 deg
    (this project's CAD estimator: 0.11-0.21 deg white on renders, docs/perception.md; no
    rotation-only figure in the FoundationPose paper). 0: off."""
    noise_correlation_time_s: Annotated[float, Field(ge=0, le=60)] = 0.0
    """Correlation time tau [s] of the correlated noise: frames dt apart correlate by
    exp(-dt / tau). No published figure; a tracker that starts each frame from the last pose
    carries its error over, so tau spans one frame period (0.05 s at 20 Hz, nearly white) to
    the trial's length (~10 s, nearly a per-trial bias). 0: independent frames."""
    latency_jitter_s: Annotated[float, Field(ge=0, le=0.5)] = 0.0
    """Std of the per-frame capture-to-availability delay [s] (both estimators): each frame's
    delay is drawn from a gamma law with mean ``latency_s`` and this std (never negative), so
    estimates may arrive out of order (the target filter re-folds them within its
    ``history_window_s``). Plausible range 0.001-0.015 s: RealSense colour frames on a host
    arrive with a 4-5 ms std of their spacing (realsense-ros issue 1366), the D435's colour
    capture-to-host latency is about 66 ms and depth about 9 ms (realsense-ros issue 2686), and
    this project's CAD estimator takes 9-19 ms median, 33-70 ms p95 (docs/perception.md). 0:
    every estimate ``latency_s`` after capture."""
    dropout_burst_frames: Annotated[float, Field(ge=1, le=1000)] | None = None
    """Mean length of a burst of dropped frames [frames] (both estimators): frames are lost by
    a two-state Markov chain (Gilbert-Elliott, every frame of the bad state lost) with this
    mean burst length and a long-run drop fraction of ``dropout_probability``, from its own
    stream. Needs ``dropout_probability`` < 1 and at least f / (1 - f) frames for the fraction
    f. No published figure for the paper's pipeline; a RealSense over USB drops frames in runs
    under load, and a tracker that loses the object stays lost until it re-registers (several
    frames). None: independent dropouts (fast estimator only)."""
    view_margin_fraction: Annotated[float, Field(ge=0, lt=0.5)] | None = 0.12
    """Where the fast estimator sees the hole: only while the hole's centre projects inside
    the camera's image by at least this fraction of the image height from every edge (and in
    front of the camera); a frame outside gives a lost estimate, as an occlusion does. Measured
    with the CAD estimator (docs/perception.md, "Field of view"): in VFAL's closed loop on the
    1D base (seeds 39 and 50) its tracking was lost with the hole's centre 27-30 px of 240
    (0.11-0.125 of the height) from the image's bottom edge, the gripper above the hole
    covering part of the base; on the base alone, with the arm away, it loses the base at 3-6
    px. None: the fast estimator sees the hole wherever it is (the behaviour before
    2026-12-15)."""

    @model_validator(mode="after")
    def _processes_defined(self) -> VisionConfig:
        # The rules of vfal.perception.vision_errors (BurstDropouts, LatencyJitter; tested
        # equal), not imported: the schema loads without perception.
        if self.latency_jitter_s > 0 and self.latency_s == 0:
            raise ValueError(
                f"latency_jitter_s = {self.latency_jitter_s} needs latency_s > 0 (the jittered "
                f"delay's mean), got latency_s = {self.latency_s}"
            )
        if self.dropout_burst_frames is not None:
            f, burst = self.dropout_probability, self.dropout_burst_frames
            if f >= 1:
                raise ValueError(
                    f"dropout_burst_frames = {burst} needs dropout_probability < 1, got {f}"
                )
            low = max(1.0, f / (1.0 - f))
            if burst < low:
                raise ValueError(
                    f"dropout_burst_frames = {burst}: must be >= {low:.6g} frames (>= 1, and "
                    f">= f / (1 - f) for dropout_probability f = {f})"
                )
        return self


class OcclusionEvent(StrictModel):
    """An object passing between the camera and the base."""

    start_s: NonNegFloat
    """When the occluder starts to block the camera's view of the base [s]."""
    duration_s: PositiveFloat
    """How long the view stays blocked [s]."""


StartPose = Literal["above_true_hole", "above_nominal_hole"]


class TrialConfig(StrictModel):
    max_duration_s: PositiveFloat = 20.0
    """A trial that has not ended by then fails with reason 'timeout' [s]."""
    approach_height_mm: PositiveFloat = 30.0
    """Start height of the nut tip above the hole [mm]."""
    start_lateral_error_mm: Range = _range(0.0, 0.0)
    """Per-trial lateral start error radius [mm] for scripted probes."""
    start_pose: StartPose = "above_true_hole"
    """Where the tool starts, ``approach_height_mm`` above a hole pose, aligned with it.
    "above_true_hole": the true hole at t = 0 (after the trial's start offset, the 1D base's
    upstream start and the other per-trial draws), so the approach starts on the hole, which
    a real cell cannot know. "above_nominal_hole": the hole's nominal pose
    (``base.hole_position_m``, the base's joints at zero), a fixed predefined pose, the same
    for every seed, as on the paper's cell; the approach then has to find the hole by vision,
    and approach-stage failures (reported apart, as the paper does) can happen."""


class Scenario(StrictModel):
    """One simulated cell. See docs/scenarios.md for every field's unit, meaning and source."""

    name: str
    """Scenario name (shown in results)."""
    description: str = ""
    """One line on what the scenario is."""
    seed: Annotated[int, Field(ge=0)] = 0
    """Default trial seed; a trial's seed fixes the base trajectory, the nut's draws and the
    noise."""
    physics: PhysicsConfig = PhysicsConfig()
    """MuJoCo stepping and contact."""
    controller: ArmControllerConfig = ArmControllerConfig()
    """The arm's industrial position controller."""
    sensor: SensorConfig = SensorConfig()
    """The wrist force/torque sensor."""
    gripper: GripperConfig = GripperConfig()
    """The compliant TPU gripper holding the nut."""
    nut: NutConfig = NutConfig()
    """The pushnut."""
    hole: HoleConfig = HoleConfig()
    """The hole in the base's panel."""
    base: BaseConfig = BaseConfig()
    """The base and its motion."""
    camera: CameraConfig = CameraConfig()
    """The table-mounted RGB-D camera."""
    vision: VisionConfig = VisionConfig()
    """Pose-estimate timing and errors."""
    occlusions: tuple[OcclusionEvent, ...] = ()
    """Objects passing between camera and base."""
    trial: TrialConfig = TrialConfig()
    """The trial's start and limits."""

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        dt = self.physics.timestep_s
        period = self.controller.control_period_s
        sample = 1.0 / self.sensor.rate_hz
        for name, value in (
            ("controller.control_period_s", period),
            ("1 / sensor.rate_hz", sample),
        ):
            ratio = value / dt
            if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
                raise ValueError(
                    f"{name} ({value}) must be a whole multiple of physics.timestep_s ({dt})"
                )
        ratio = period / sample
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"controller.control_period_s ({period}) must be a whole multiple of the F/T "
                f"sample period 1 / sensor.rate_hz ({sample})"
            )
        if self.nut.fin_radius_mm <= self.nut.core_radius_mm + self.hole.radial_clearance_mm:
            raise ValueError(
                f"nut.fin_radius_mm ({self.nut.fin_radius_mm}) must exceed the hole radius "
                f"core_radius_mm + radial_clearance_mm "
                f"({self.nut.core_radius_mm + self.hole.radial_clearance_mm}) or no fin engages"
            )
        if self.nut.tip_radius_mm >= self.nut.core_radius_mm:
            raise ValueError(
                f"nut.tip_radius_mm ({self.nut.tip_radius_mm}) must be below core_radius_mm "
                f"({self.nut.core_radius_mm})"
            )
        return self
