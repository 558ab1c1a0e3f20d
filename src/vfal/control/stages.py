"""The stage machine of one insertion task, with the paper's two failure recoveries.

::

    WAIT_TARGET -> APPROACH -> DESCEND -> CONTACT -> INSERT -> COMPLETE -> LIFT -> DONE
                      |  ^        |                    |  |
        lost tracking v  |        v                    |  v jam (|Fz| > |F_hat_max| without
                   RETREAT  RECOVERY_LIFT <------------+    the expected fin peaks), or the
                                                            insert time-out if configured
                (until re-     |  (no contact found
                 acquired)     |   while descending)
                               v
                    APPROACH again (retry counted) or FAILED (retries exhausted)

Contact may also be declared during APPROACH (the paper: contact "during the approaching
stage"). Lost tracking during CONTACT/INSERT retreats only for methods that use vision in
contact. The machine is pure logic: the controller computes the boolean inputs and moves the
robot; dwell times are counted here in cycles.

The insert time-out (``insert_timeout_s``, beyond the paper; None by default, as the paper has
none) ends an attempt that has stayed in CONTACT/INSERT that long without completing or
jamming (a stalled insertion: the solve holding the depth, a nut caught on the chamfer) as a
jam ends it: lift, then a retry counted against ``max_retries``.
"""

from __future__ import annotations

import math
from enum import StrEnum
from typing import NamedTuple


class Stage(StrEnum):
    WAIT_TARGET = "wait_target"
    """No target estimate yet: hold."""
    APPROACH = "approach"
    """Track the pre-insertion pose above the hole."""
    DESCEND = "descend"
    """Track the hole while lowering toward it until contact."""
    CONTACT = "contact"
    """The cycle contact was declared: task frame and model (re)initialised, first decision."""
    INSERT = "insert"
    """Contact-rich insertion (the method's contact policy)."""
    COMPLETE = "complete"
    """The cycle Fz reached F_max."""
    LIFT = "lift"
    """Lift off the installed nut."""
    DONE = "done"
    RETREAT = "retreat"
    """Tracking lost: rise to a safe pose and wait for the target."""
    RECOVERY_LIFT = "recovery_lift"
    """A failed attempt: lift, then re-initialise."""
    FAILED = "failed"
    """Retries exhausted: hold."""


class Event(StrEnum):
    CONTACT = "contact"
    COMPLETE = "complete"
    FIN_PEAK = "fin_peak"
    JAM = "jam"
    INSERT_TIMEOUT = "insert_timeout"
    """CONTACT/INSERT lasted ``insert_timeout_s`` without completion: lift and retry."""
    NO_CONTACT = "no_contact"
    TRACKING_LOST = "tracking_lost"
    TRACKING_REACQUIRED = "tracking_reacquired"
    RETRY = "retry"
    RETRIES_EXHAUSTED = "retries_exhausted"
    FAULT_POSE = "fault_pose"
    """The measured tool pose or twist is not finite: command held."""
    FAULT_WRENCH = "fault_wrench"
    """No finite wrench this cycle: command held."""
    FAULT_CLEARED = "fault_cleared"
    OBSERVATION_REJECTED = "observation_rejected"
    OBSERVATION_STALE = "observation_stale"


class StageInputs(NamedTuple):
    """What the controller observed this cycle, before the transition.

    Attributes:
        tracking_ok: The target filter is initialised and not lost.
        aligned: The tool is within tolerance of the pre-insertion pose.
        contact: |F_xyz| exceeds the contact threshold.
        complete: Fz <= F_max.
        jam: The fin-peak detector flagged a jam and the method acts on it.
        motion_done: The current descent / lift / retreat motion reached its end.
        vision_in_contact: The method needs tracking during CONTACT/INSERT.
    """

    tracking_ok: bool = False
    aligned: bool = False
    contact: bool = False
    complete: bool = False
    jam: bool = False
    motion_done: bool = False
    vision_in_contact: bool = True


def cycles_of(duration_s: float, control_period_s: float) -> int:
    """Whole control cycles that cover ``duration_s`` [s]. The 1e-9 keeps an exact multiple
    from rounding up on the division's float error (0.016 / 0.008 = 2.0000000000000004)."""
    return math.ceil(duration_s / control_period_s - 1e-9)


class StageMachine:
    """Transitions of :class:`Stage` (see the module docstring).

    Args:
        control_period_s: Cycle time [s], to count dwell times in cycles.
        align_dwell_s: Time the tool must stay aligned before descending [s].
        reacquire_dwell_s: Time tracking must stay healthy before leaving RETREAT [s].
        max_retries: Failed attempts allowed before FAILED.
        insert_timeout_s: Longest time in CONTACT/INSERT of one attempt [s] (None: no limit).

    Attributes:
        stage: Current stage.
        retries: Failed attempts re-initialised so far (each counted once).
        retreats: Times tracking was lost and the robot retreated.
    """

    def __init__(
        self,
        control_period_s: float,
        align_dwell_s: float,
        reacquire_dwell_s: float,
        max_retries: int,
        insert_timeout_s: float | None = None,
    ) -> None:
        self._align_cycles = cycles_of(align_dwell_s, control_period_s)
        # Cycles in CONTACT/INSERT after which the attempt ends.
        self._insert_cycles = (
            None if insert_timeout_s is None else cycles_of(insert_timeout_s, control_period_s)
        )
        self._reacquire_cycles = cycles_of(reacquire_dwell_s, control_period_s)
        self.max_retries = max_retries
        self.reset()

    def reset(self) -> None:
        self.stage = Stage.WAIT_TARGET
        self.retries = 0
        self.retreats = 0
        self._dwell = 0
        self._in_contact = 0

    def step(self, x: StageInputs) -> tuple[Stage, list[Event]]:
        """Advances one cycle; returns the stage for this cycle and the events of the step."""
        s, events = self.stage, []
        new = s
        if s is Stage.WAIT_TARGET:
            if x.tracking_ok:
                new = Stage.APPROACH
        elif s in (Stage.APPROACH, Stage.DESCEND):
            if not x.tracking_ok:
                new = Stage.RETREAT
                events.append(Event.TRACKING_LOST)
            elif x.contact:
                new = Stage.CONTACT
                events.append(Event.CONTACT)
            elif s is Stage.APPROACH:
                self._dwell = self._dwell + 1 if x.aligned else 0
                if x.aligned and self._dwell > self._align_cycles:
                    new = Stage.DESCEND
            elif x.motion_done:
                new = Stage.RECOVERY_LIFT
                events.append(Event.NO_CONTACT)
        elif s in (Stage.CONTACT, Stage.INSERT):
            new = Stage.INSERT
            self._in_contact += 1
            if x.jam:
                new = Stage.RECOVERY_LIFT
                events.append(Event.JAM)
            elif x.complete:
                new = Stage.COMPLETE
                events.append(Event.COMPLETE)
            elif x.vision_in_contact and not x.tracking_ok:
                new = Stage.RETREAT
                events.append(Event.TRACKING_LOST)
            elif self._insert_cycles is not None and self._in_contact >= self._insert_cycles:
                new = Stage.RECOVERY_LIFT
                events.append(Event.INSERT_TIMEOUT)
        elif s is Stage.COMPLETE:
            new = Stage.LIFT
        elif s is Stage.LIFT:
            if x.motion_done:
                new = Stage.DONE
        elif s is Stage.RETREAT:
            self._dwell = self._dwell + 1 if x.tracking_ok else 0
            if x.tracking_ok and self._dwell > self._reacquire_cycles:
                new = Stage.APPROACH
                events.append(Event.TRACKING_REACQUIRED)
        elif s is Stage.RECOVERY_LIFT and x.motion_done:
            if self.retries < self.max_retries:
                self.retries += 1
                new = Stage.APPROACH
                events.append(Event.RETRY)
            else:
                new = Stage.FAILED
                events.append(Event.RETRIES_EXHAUSTED)
        if new is not s:
            self._dwell = 0
            if new not in (Stage.CONTACT, Stage.INSERT):
                self._in_contact = 0
            if new is Stage.RETREAT:
                self.retreats += 1
        self.stage = new
        return new, events
