"""Frozen, validated configuration of the VFAL controller family.

Every threshold, gain and rate of ``vfal.control`` lives here, with its unit in the field name
and a comment on where the default comes from ("paper" = shared/paper, Method/Experiment
sections; "notes" = shared/reference/method_notes.md; "sim" = the numbers the simulated cell is
built with; "chosen" = the paper is silent, see docs/control.md). A bad value raises
``pydantic.ValidationError`` at construction, naming the field, the value and the allowed range.

Sign convention (``vfal.spatial.wrench``): wrenches are the reaction of the environment on the
tool, in the tool frame, +z = insertion direction, so pushing in reads ``Fz < 0`` and the force
thresholds ``f_max_n`` and ``f_hat_max_n`` are negative.
"""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field, model_validator

from vfal.config import StrictModel


class LMLConfig(StrictModel):
    """The online-learned linear contact model (:mod:`vfal.control.lml`).

    The LML state is scaled (see :mod:`vfal.control.lml`): positions in mm, rotations in deg,
    forces in N, torques in N m. ``Sigma`` is the covariance of G's columns in units of the
    (normalised, =1) measurement noise, so it is dimensionless per N^2 of wrench noise.
    """

    prior_stiffness_n_per_mm: float = Field(1.0, gt=0.0, le=1e4)
    """k0 of the prior G_u = -k0 I for the force rows [N/mm] (notes: 1 N/mm plausible)."""
    prior_rot_stiffness_nm_per_deg: float = Field(0.01, gt=0.0, le=1e3)
    """Prior G_u for the torque rows [N m/deg] (chosen: ~0.6 N m/rad, a compliant nut)."""
    sigma0_pose: float = Field(1e-4, ge=0.0, le=1e6)
    """Initial variance of the pose columns [1/mm^2 | 1/deg^2] (chosen: small, prior G_p = 0)."""
    sigma0_force: float = Field(1e-4, ge=0.0, le=1e6)
    """Initial variance of the force columns [1/N^2] (chosen: keeps G_F = I long)."""
    sigma0_control: float = Field(1.0, ge=0.0, le=1e6)
    """Initial variance of the control columns [1/mm^2 | 1/deg^2] (chosen: stiffness learnt)."""
    sigma0_bias: float = Field(1e-2, ge=0.0, le=1e6)
    """Initial variance of the bias column [-] (chosen)."""
    q_fraction_per_cycle: float = Field(1e-3, ge=0.0, le=1.0)
    """Q = q_fraction_per_cycle * Sigma0: forgetting, prior uncertainty regained in ~1/q cycles
    (chosen: 1000 cycles = 8 s at 125 Hz, a few insertions' worth)."""


class TargetFilterConfig(StrictModel):
    """The latency-compensating constant-velocity target filter (:mod:`.target_filter`)."""

    position_noise_std_m: float = Field(1.5e-3, gt=0.0, le=1.0)
    """Std of a vision position estimate [m] (chosen: FoundationPose-class estimator, ~1-2 mm)."""
    rotation_noise_std_rad: float = Field(0.02, gt=0.0, le=3.2)
    """Std of a vision rotation estimate [rad] (chosen: ~1 deg)."""
    accel_psd_m2_s3: float = Field(6e-3, gt=0.0, le=1e3)
    """White-acceleration spectral density of the position model [m^2/s^3] (chosen: q ~ a^2 T
    for the 3D stage's 0.2 m/s^2 direction changes lasting ~0.15 s; measured over 30 seeds,
    2e-3 gave VFAL 25/30 on 3d and 29/30 on 1d, 6e-3 gave 27/30 and 30/30, 1e-2 with a
    0.7 mm measurement std 26/30 and 20/30: a filter that follows the noise hurts the 1D
    base, docs/control.md)."""
    ang_accel_psd_rad2_s3: float = Field(1e-2, gt=0.0, le=1e3)
    """White angular-acceleration spectral density [rad^2/s^3] (chosen)."""
    initial_speed_std_m_s: float = Field(0.1, gt=0.0, le=10.0)
    """Prior std of the target's speed at the first estimate [m/s] (chosen: sliders < 0.1 m/s)."""
    initial_ang_speed_std_rad_s: float = Field(0.2, gt=0.0, le=100.0)
    """Prior std of the target's angular speed [rad/s] (chosen)."""
    gate_chi2: float = Field(16.27, gt=0.0)
    """Innovation gate per 3-D block (position, rotation): chi^2(3 dof) at 99.9 %."""
    max_consecutive_rejections: int = Field(4, ge=1, le=1000)
    """After this many gated-out estimates in a row the filter re-initialises on the newest
    (chosen: 0.2 s at 20 Hz; the target really jumped)."""
    stale_age_s: float = Field(0.5, gt=0.0, le=60.0)
    """An estimate older than this on arrival (now - capture) is dropped [s] (chosen: 5x the
    worst latency, 100 ms in the sim)."""
    history_window_s: float = Field(1.0, gt=0.0, le=60.0)
    """Estimates are kept this long for re-filtering out-of-order arrivals [s] (chosen)."""
    lost_timeout_s: float = Field(0.4, gt=0.0, le=60.0)
    """Tracking is lost when the newest accepted estimate is older than this [s] (chosen: 8
    missed frames at 20 Hz)."""
    reference_smoothing_s: float = Field(0.05, ge=0.0, le=10.0)
    """Time constant of the smoothed reference the commands follow [s]
    (:meth:`TargetFilter.predict_smoothed`): each folded-in estimate steps the prediction,
    which a position-controlled arm answers with a fast move and an overshoot; the reference
    moves with the predicted rate and closes its gap to the prediction with this time constant
    (chosen: one vision period; on seeds 1000-1099 VFAL gave 3d 91/100 and 1d 99/100 with it,
    85 and 95 without; docs/control.md "Command shaping"). 0 follows the prediction exactly."""
    compensate_latency: bool = True
    """Fold each estimate in at its capture time (paper). False folds it in at its arrival time
    (the uncompensated variant, error ~ v * latency)."""
    nis_ema_alpha: float = Field(0.1, gt=0.0, le=1.0)
    """Smoothing of the normalised innovation squared, per accepted estimate (chosen: ~10)."""


class TrackerConfig(StrictModel):
    """The cross-coupled PD approach tracker (paper, "The approaching stage")."""

    k_vp_s: float = Field(0.016, ge=0.0, le=1.0)
    """K_vp: velocity lead added to the pose target [s] (chosen: two 8 ms cycles of the robot's
    interpolation delay)."""
    k_pp: float = Field(0.1, ge=0.0, le=5.0)
    """K_pp: pose-error overshoot gain [-] (chosen; in the simulated cell larger values amplify
    the 0.7 mm vision noise into mm-scale approach oscillations)."""
    k_pv_per_s: float = Field(0.5, ge=0.0, le=100.0)
    """K_pv: pose error to terminal velocity [1/s] (chosen: 2 s error time constant; 2 /s
    oscillated in the simulated cell, whose controller already takes a terminal velocity)."""
    max_speed_m_s: float = Field(0.25, gt=0.0, le=2.0)
    """Rate limit of the commanded tool position during approach and lift [m/s] (chosen: the
    CRX's collaborative speed is 1 m/s; a quarter of it near a moving part)."""
    max_ang_speed_rad_s: float = Field(0.5, gt=0.0, le=10.0)
    """Rate limit of the commanded tool rotation [rad/s] (chosen)."""
    standoff_m: float = Field(0.02, gt=0.0, le=0.5)
    """Height of the pre-insertion pose above the hole entry, along -z of the hole [m] (chosen)."""
    align_tolerance_m: float = Field(3e-3, gt=0.0, le=0.1)
    """Position error to the pre-insertion pose below which descent starts [m] (chosen)."""
    align_dwell_s: float = Field(0.1, ge=0.0, le=10.0)
    """How long the error must stay below tolerance before descending [s] (chosen)."""
    descend_speed_m_s: float = Field(0.01, gt=0.0, le=0.5)
    """Speed of the descent from the pre-insertion pose to contact [m/s] (chosen: 10 mm/s)."""
    max_descent_below_entry_m: float = Field(0.03, gt=0.0, le=0.5)
    """The descent target stops this far below the entry: no contact by then = not found [m]."""


class InsertionConfig(StrictModel):
    """The contact-rich insertion stage (paper eq. 1 and 2)."""

    lambda_reg: float = Field(0.1, ge=0.0, le=1e6)
    """lambda of eq. 2 [N^2/mm^2]: weight of the pose regulariser (paper: 0.1)."""
    delta_n: float = Field(1.0, gt=0.0, le=100.0)
    """delta of eq. 1 [N]: the expected force steps deeper by this per cycle (paper: 1)."""
    f_max_n: float = Field(-30.0, lt=0.0, ge=-1000.0)
    """F_max [N], negative (reaction): insertion complete when Fz <= F_max (sim: ~ -30 N)."""
    contact_threshold_n: float = Field(2.5, gt=0.0, le=100.0)
    """Contact when |F_xyz| exceeds this during approach [N] (chosen: 5-8x the sensor noise)."""
    insert_speed_m_s: float = Field(0.005, gt=0.0, le=0.05)
    """Insertion speed along z relative to the hole [m/s] (paper: capped z speed; chosen 5
    mm/s, validated below 50 mm/s)."""
    max_step_lateral_m: float = Field(2e-3, gt=0.0, le=0.01)
    """Step clamp on |u_x|, |u_y| per decision [m] (chosen: 50 mm/s at 125 Hz)."""
    max_step_rotation_rad: float = Field(2e-3, gt=0.0, le=0.1)
    """Step clamp on each rotation component of u per decision [rad] (chosen: 0.25 rad/s)."""
    solve_ridge: float = Field(1e-8, ge=0.0, le=1.0)
    """Tikhonov term added to G_u'G_u so that lambda = 0 stays solvable [N^2/mm^2] (chosen:
    numerical only, 1e-8 of the prior's k0^2 = 1 (N/mm)^2)."""
    axial_stiffness_floor_n_per_mm: float | None = Field(0.1, ge=0.0, le=1e4)
    """Floor of the axial stiffness the solve uses [N/mm]: G_u's z-z entry (the push against the
    z step) at most ``-floor`` in the solve; the learned model itself is not changed. None: the
    learned G_u as it is (the paper's literal solve). (Chosen: a fin's snap-through, where the
    push falls as the nut goes deeper, teaches LML a positive G_zz, and the solve then holds the
    depth: the insertion stalls. 0.1 N/mm = a tenth of the prior's k0; docs/control.md "The
    axial stiffness floor".)"""
    control_rotation: bool = True
    """Let the solve rotate the tool; False keeps the orientation of contact (chosen: on)."""
    lift_height_m: float = Field(0.03, gt=0.0, le=0.5)
    """Lift along -z of the hole after completion or a jam [m] (chosen)."""
    lift_speed_m_s: float = Field(0.02, gt=0.0, le=1.0)
    """Speed of the lift [m/s] (chosen)."""


class FinPeakConfig(StrictModel):
    """The online fin-peak detector (:mod:`vfal.control.fin_peaks`); forces as push = -Fz."""

    prominence_n: float = Field(2.0, gt=0.0, le=100.0)
    """A peak counts when the push force falls this far below its running maximum, and a new
    rise starts when it climbs this far above its running minimum [N] (chosen: sim peaks are
    5-20 N, sensor noise after averaging ~0.3 N)."""
    min_peak_n: float = Field(3.0, ge=0.0, le=1000.0)
    """A peak must reach at least this push force [N] (chosen: below the smallest sim fin)."""
    smoothing_alpha: float = Field(0.5, gt=0.0, le=1.0)
    """EMA weight of the newest sample [-] (chosen: light, 2-cycle smoothing)."""
    expected_peaks: int = Field(8, ge=0, le=100)
    """Fin peaks of a good insertion (paper: 8 for the cylinder nut; fewer for cross-fin)."""
    allowed_missing_peaks: int = Field(1, ge=0, le=100)
    """Peaks that may be missing ("at most one fin outside the hole", paper metric)."""
    f_hat_max_n: float = Field(-25.0, lt=0.0, ge=-1000.0)
    """F_hat_max [N], negative: |Fz| beyond it with too few peaks is a jam (chosen: above the
    largest sim fin peak, 20 N, below |F_max|)."""


class RecoveryConfig(StrictModel):
    """Failure recovery (paper, end of Method)."""

    max_retries: int = Field(3, ge=0, le=100)
    """Jam recoveries allowed per task before giving up (chosen)."""
    retreat_height_m: float = Field(0.05, gt=0.0, le=1.0)
    """Lost tracking: rise this far along -z of the tool to the safe pose [m] (chosen)."""
    reacquire_dwell_s: float = Field(0.1, ge=0.0, le=10.0)
    """Tracking must be healthy this long before leaving the retreat [s] (chosen: 2 frames)."""
    insert_timeout_s: float | None = Field(None, gt=0.0, le=600.0)
    """Longest time one attempt may stay in contact (CONTACT/INSERT) without completing or
    jamming before it ends as a jam does, lift and retry [s] (beyond the paper, which has no
    such limit: None, no limit; the cells of ``vfal robot`` set one, ``task.insert_timeout_s``)."""


class AdaptiveLambdaConfig(StrictModel):
    """Adaptive lambda (beyond the paper), see docs/control.md.

    lambda = lambda_min + (lambda_max - lambda_min) * mu * rho with the motion factor
    mu = |v| / (|v| + speed_half_m_s) and the predictability rho = min(1, sigma_ref^2 /
    sigma_eff^2), sigma_eff^2 the filter's predicted position variance at execution time
    inflated by the innovation statistics (NIS / dof when above 1).
    """

    lambda_min: float = Field(0.01, ge=0.0, le=1e6)
    """Floor [N^2/mm^2] (paper's ablation range: 0.01)."""
    lambda_max: float = Field(1.0, ge=0.0, le=1e6)
    """Ceiling [N^2/mm^2] (paper's ablation range: 1)."""
    speed_half_m_s: float = Field(0.01, gt=0.0, le=1.0)
    """Target speed at which the motion factor is one half [m/s] (chosen)."""
    sigma_ref_m: float = Field(1.5e-3, gt=0.0, le=1.0)
    """Position std at which the prediction counts as fully trusted [m] (chosen: vision noise)."""

    @model_validator(mode="after")
    def _ordered(self) -> AdaptiveLambdaConfig:
        if self.lambda_min > self.lambda_max:
            raise ValueError(
                f"lambda_min={self.lambda_min} must be <= lambda_max={self.lambda_max}"
            )
        return self


class ContactPolicy(StrEnum):
    """What decides the motion in the contact stage."""

    VISION = "vision"
    """The approach tracker keeps following the hole and descends: no force in the decision."""
    FORCE = "force"
    """The (vision-regularised) force solve of eq. 2."""


class TerminalVelocity(StrEnum):
    """Where the terminal velocity of each contact-stage cycle comes from."""

    FILTER = "filter"
    """The target filter's predicted velocity at execution time (paper, VFAL)."""
    PRE_CONTACT = "pre_contact"
    """The filter's velocity predicted at contact, held (force-only methods, notes)."""


class MethodConfig(StrictModel):
    """The knobs that distinguish the named methods (:mod:`vfal.control.methods`)."""

    name: str = "vfal"
    contact_policy: ContactPolicy = ContactPolicy.FORCE
    learn_online: bool = True
    """Update G with LML every decision (False: G stays at the prior G0)."""
    adaptive_lambda: bool = False
    """Replace the fixed lambda by the adaptive rule of :class:`AdaptiveLambdaConfig`."""
    decide_on_vision: bool = False
    """Synchronous: a new decision only on cycles where a new estimate arrived (blocking on the
    pose estimator), the command is held in between."""
    contact_latency_compensation: bool = True
    """False: in contact the pose target comes from a filter that folds each estimate in at its
    arrival, not its capture (the blocking pipelines, which have no asynchronous filter); the
    shared approach stage keeps the compensated filter."""
    force_at_vision_rate: bool = False
    """The wrench is sampled only on cycles where a new estimate arrived and held in between."""
    terminal_velocity: TerminalVelocity = TerminalVelocity.FILTER
    jam_recovery: bool = True
    """Act on the fin-peak detector's jam flag (lift, re-initialise)."""
    retreat_on_lost_in_contact: bool = True
    """Retreat when tracking is lost during contact (methods that use vision in contact)."""
    lateral_relief: bool = False
    """In contact, move with the lateral contact force beyond a deadband
    (:class:`LateralReliefConfig`; beyond the paper)."""
    surface_search: bool = False
    """In contact, while the tip presses on the panel beside the bore (the tool not below the
    estimated entry plane), back off to a light touch and let the vision term slide it to the
    hole instead of pushing on to a jam (:class:`SurfaceSearchConfig`; beyond the paper)."""
    contact_tracking: bool = False
    """In contact, once a fin is through, take the terminal velocity's lateral part from the
    held nut's motion measured through the gripper's spring, not from vision
    (:class:`ContactTrackingConfig`, :mod:`vfal.control.contact_tracker`; beyond the paper)."""


class ContactTrackingConfig(StrictModel):
    """The contact tracker (beyond the paper, :mod:`vfal.control.contact_tracker`): the nut's
    lateral position ``t_xy + F_xy / k`` from the tool point and the lateral force, filtered
    with a constant-velocity model, in task-frame millimetres."""

    gripper_lateral_stiffness_n_per_mm: float = Field(2.0, gt=0.0, le=1e4)
    """k, the compliant gripper's lateral stiffness [N/mm]: a property of the tool, measured
    once by pushing the held nut sideways against a gauge (chosen: the simulated TPU bowl's
    2000 N/m; on seeds 1000-1099 of 2d_human_agile / 3d_agile 1.5 and 3 N/mm, a k 25 % low or
    50 % high, gave 69 / 94 and 76 / 95 of 100 against 77 / 93: docs/control.md, VFAL+)."""
    accel_psd_mm2_s3: float = Field(1000.0, gt=0.0, le=1e9)
    """White-acceleration spectral density of the nut's lateral motion [mm^2/s^3] (chosen on
    seeds 1000-1099 with ``measurement_std_mm``: q / r^2 from 500 to 2.8e5 /s^3 gave 59-77 of 100
    on 2d_human_agile and 93-95 on 3d_agile, the slower filters the better on the former; the
    table in docs/control.md, VFAL+)."""
    measurement_std_mm: float = Field(1.0, gt=0.0, le=100.0)
    """Std of one measurement of the nut's position [mm] (chosen: the nut's play in the bore
    as the fins pass, about 1 mm, dominates the sensor noise over k, ~0.05 mm)."""
    initial_speed_std_mm_s: float = Field(30.0, gt=0.0, le=1e4)
    """Std of the initial velocity about the vision filter's at engagement [mm/s] (chosen: the
    vision filter's velocity error at the agile bases' direction changes; 10 and 60 gave 77 and
    74 of 100 on 2d_human_agile, 93 on 3d_agile)."""
    min_fin_peaks: int = Field(1, ge=0, le=100)
    """The tracker engages once this many fin peaks are counted in the attempt: a fin through
    the panel means the nut is in the bore, which holds it (chosen: with the first filter tried,
    q 6400 mm^2/s^3 and r 0.3 mm, on seeds 1000-1099 of 2d_human_agile, 0, engaging at contact,
    which reads a tip dragged on the panel as the hole, gave 53 of 100 against 68 at 1; 2 gave
    64)."""


class LateralReliefConfig(StrictModel):
    """Lateral relief in contact (beyond the paper, :mod:`vfal.control.lateral_relief`)."""

    deadband_n: float = Field(2.0, ge=0.0, le=100.0)
    """Lateral contact force below which the relief adds nothing [N] (chosen: a sixth of the
    simulated gripper's 12 N ejection force, above the lateral friction and the averaged
    sensor noise, ~0.1 N, of an insertion that goes well)."""
    gain_m_s_per_n: float = Field(0.01, gt=0.0, le=1.0)
    """Relief velocity per newton beyond the deadband [m/s/N] (chosen on seeds 1000-1019 of
    3d_agile: 0.005, 0.01 and 0.02 gave 3, 12 and 12 successes of 20; 0.02 cost 2d_human two;
    docs/control.md, "VFAL+")."""


class SurfaceSearchConfig(StrictModel):
    """The surface search in contact (beyond the paper; docs/control.md, "VFAL+")."""

    push_n: float = Field(4.0, gt=0.0, le=100.0)
    """Push (-Fz) above which a tool that is not below the entry plane backs off [N] (chosen on
    seeds 1000-1099 of 2d_human_agile: 3, 4 and 6 N gave 48, 56 and 54 of 100; above the 2.5 N
    contact threshold, below the smallest fin peak)."""
    depth_m: float = Field(1.5e-3, ge=0.0, le=0.02)
    """The tool counts as on the surface while its depth below the estimated entry plane is
    under this [m] (chosen: half the nut's 3 mm finless lead-in, which is in the bore before
    the first fin bears, so no fin acts above it; the estimate's depth noise is ~0.2 mm; 2.5 mm
    gave 50 of 100 against 56 on the seeds above)."""
    max_s: float = Field(3.0, gt=0.0, le=60.0)
    """Longest the search may back off per attempt (cycles pressing above ``push_n``); after
    it the insertion pushes on as VFAL's does, to a jam and a lift [s] (chosen on seeds
    1000-1099 of 2d_human_agile: 1 s and 3 s gave 56 and 61 of 100; docs/control.md, VFAL+)."""


class ControllerConfig(StrictModel):
    """Everything :class:`vfal.control.VFALController` needs."""

    control_period_s: float = Field(0.008, gt=0.0, le=1.0)
    """Control cycle [s] (paper: 125 Hz)."""
    execution_lead_s: float = Field(0.008, ge=0.0, le=1.0)
    """Execution time of a cycle's command = now + this [s] (chosen: one period, the target is
    reached at the end of the cycle)."""
    vision_period_s: float = Field(0.05, gt=0.0, le=10.0)
    """Nominal period of the pose estimator [s] (paper: 20 Hz); the synchronous methods scale
    their per-decision steps by it."""
    terminal_velocity_smoothing_s: float = Field(0.1, ge=0.0, le=10.0)
    """Time constant of a first-order low-pass on every commanded terminal twist [s] (chosen:
    the cell's limit stage turns 2 mm/s steps of the terminal velocity into 8 mm reference
    excursions, a 0.1 s low-pass keeps them below 1 mm; docs/control.md "Command shaping")."""
    contact_command_smoothing_s: float = Field(0.05, ge=0.0, le=10.0)
    """Contact stage: the commanded pose moves from the previous command (advanced by its
    terminal velocity) toward ``measured pose + u`` with this time constant [s] (chosen; 0
    commands ``measured + u`` directly; docs/control.md "Command shaping")."""
    contact_velocity_gain_per_s: float = Field(12.0, ge=0.0, le=125.0)
    """Contact stage: the shaped lateral and rotational control u also enters the terminal
    velocity as ``gain * u`` [1/s] (chosen by sweep, docs/control.md "Command shaping": 4 /s
    left the tool behind at the 3D base's direction changes, 16 /s oscillated, and u/T, i.e.
    125 /s, made the fixed base unstable)."""
    learn_executed_offset: bool = True
    """The LML learning pair's control is the offset the tool really made relative to the
    hole's predicted motion (measured), not the commanded u (chosen: the position controller
    executes a commanded offset over ~0.2 s, so the commanded u taught G_u ~ -0.04 N/mm and
    handed the solve to the vision term; docs/control.md "Command shaping")."""
    method: MethodConfig = MethodConfig()
    lml: LMLConfig = LMLConfig()
    target_filter: TargetFilterConfig = TargetFilterConfig()
    tracker: TrackerConfig = TrackerConfig()
    insertion: InsertionConfig = InsertionConfig()
    fin_peaks: FinPeakConfig = FinPeakConfig()
    recovery: RecoveryConfig = RecoveryConfig()
    lateral_relief: LateralReliefConfig = LateralReliefConfig()
    surface_search: SurfaceSearchConfig = SurfaceSearchConfig()
    contact_tracking: ContactTrackingConfig = ContactTrackingConfig()
    adaptive_lambda: AdaptiveLambdaConfig = AdaptiveLambdaConfig()

    @model_validator(mode="after")
    def _consistent(self) -> ControllerConfig:
        f_max = self.insertion.f_max_n
        f_hat = self.fin_peaks.f_hat_max_n
        if not f_max < f_hat < 0.0:
            raise ValueError(
                f"fin_peaks.f_hat_max_n={f_hat} must lie in (insertion.f_max_n={f_max}, 0): "
                "a jam is flagged before insertion completes"
            )
        if self.vision_period_s < self.control_period_s:
            raise ValueError(
                f"vision_period_s={self.vision_period_s} must be >= "
                f"control_period_s={self.control_period_s}"
            )
        return self
