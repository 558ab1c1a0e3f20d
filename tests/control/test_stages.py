"""The stage machine's transitions, dwell times and bounded, counted retries."""

from __future__ import annotations

from vfal.control import Event, Stage, StageInputs, StageMachine

OK = StageInputs(tracking_ok=True)


def _machine(max_retries: int = 2) -> StageMachine:
    # 8 ms cycles; 2-cycle align dwell (16 ms) and 3-cycle reacquire dwell (24 ms).
    return StageMachine(0.008, 0.016, 0.024, max_retries)


def _run_to(m: StageMachine, x: StageInputs, n: int) -> list[Stage]:
    return [m.step(x)[0] for _ in range(n)]


def test_nominal_sequence() -> None:
    m = _machine()
    assert m.step(StageInputs())[0] is Stage.WAIT_TARGET  # nothing tracked yet
    assert m.step(OK)[0] is Stage.APPROACH
    aligned = OK._replace(aligned=True)
    # The dwell must be exceeded: two aligned cycles are not enough, the third descends.
    assert _run_to(m, aligned, 3) == [Stage.APPROACH, Stage.APPROACH, Stage.DESCEND]
    stage, events = m.step(OK._replace(contact=True))
    assert stage is Stage.CONTACT and events == [Event.CONTACT]
    assert m.step(OK)[0] is Stage.INSERT
    stage, events = m.step(OK._replace(complete=True))
    assert stage is Stage.COMPLETE and events == [Event.COMPLETE]
    assert m.step(OK)[0] is Stage.LIFT
    assert m.step(OK)[0] is Stage.LIFT
    assert m.step(OK._replace(motion_done=True))[0] is Stage.DONE
    assert m.step(OK._replace(contact=True))[0] is Stage.DONE  # terminal


def test_alignment_must_be_continuous() -> None:
    m = _machine()
    m.step(OK)
    a = OK._replace(aligned=True)
    seq = [m.step(x)[0] for x in (a, a, OK, a, a, a)]
    assert seq[-1] is Stage.DESCEND and Stage.DESCEND not in seq[:-1]


def test_lost_tracking_retreats_until_reacquired_for_the_dwell() -> None:
    m = _machine()
    m.step(OK)
    stage, events = m.step(StageInputs(tracking_ok=False))
    assert stage is Stage.RETREAT and events == [Event.TRACKING_LOST] and m.retreats == 1
    # A single healthy cycle between losses does not end the retreat.
    seq = [m.step(x)[0] for x in (OK, OK, StageInputs(), OK, OK, OK)]
    assert all(s is Stage.RETREAT for s in seq)
    stage, events = m.step(OK)
    assert stage is Stage.APPROACH and events == [Event.TRACKING_REACQUIRED]


def test_lost_tracking_in_contact_only_for_vision_methods() -> None:
    for vision, expected in ((True, Stage.RETREAT), (False, Stage.INSERT)):
        m = _machine()
        m.step(OK)
        m.step(OK._replace(contact=True))
        assert m.step(StageInputs(vision_in_contact=vision))[0] is expected


def test_jam_lifts_and_retries_are_bounded_and_counted() -> None:
    m = _machine(max_retries=2)
    m.step(OK)
    history = []
    for attempt in range(3):
        m.step(OK._replace(contact=True))
        stage, events = m.step(OK._replace(jam=True, complete=True))  # jam wins over complete
        assert stage is Stage.RECOVERY_LIFT and events == [Event.JAM]
        assert m.step(OK)[0] is Stage.RECOVERY_LIFT  # still lifting
        stage, events = m.step(OK._replace(motion_done=True))
        history.append((stage, events, m.retries))
        if attempt < 2:
            assert stage is Stage.APPROACH and events == [Event.RETRY] and m.retries == attempt + 1
    assert history[-1] == (Stage.FAILED, [Event.RETRIES_EXHAUSTED], 2)
    assert m.step(OK._replace(contact=True))[0] is Stage.FAILED


def test_descent_without_contact_is_a_failed_attempt() -> None:
    m = _machine()
    m.step(OK)
    _run_to(m, OK._replace(aligned=True), 3)
    stage, events = m.step(OK._replace(motion_done=True))
    assert stage is Stage.RECOVERY_LIFT and events == [Event.NO_CONTACT]


def test_an_insert_time_out_ends_the_attempt_as_a_jam_after_exactly_its_cycles() -> None:
    # 0.04 s at 8 ms: 5 cycles in contact (CONTACT and four INSERTs), the sixth lifts.
    m = StageMachine(0.008, 0.016, 0.024, 1, insert_timeout_s=0.04)
    m.step(OK)
    for attempt in range(2):
        seq = [m.step(OK._replace(contact=True))[0], *_run_to(m, OK, 4)]
        assert seq == [Stage.CONTACT] + [Stage.INSERT] * 4
        stage, events = m.step(OK)
        assert stage is Stage.RECOVERY_LIFT and events == [Event.INSERT_TIMEOUT]
        stage, _ = m.step(OK._replace(motion_done=True))
        # A retry starts its own count: the second attempt gets the full 5 cycles again.
        assert stage is (Stage.APPROACH if attempt == 0 else Stage.FAILED)
    assert m.retries == 1


def test_the_insert_time_out_counts_contact_time_only_and_is_off_by_default() -> None:
    m = StageMachine(0.008, 0.016, 0.024, 1, insert_timeout_s=0.04)
    m.step(OK)
    m.step(OK._replace(contact=True))
    _run_to(m, OK, 2)  # 3 cycles in contact
    assert m.step(StageInputs())[0] is Stage.RETREAT  # tracking lost: the count ends here
    _run_to(m, OK, 4)  # reacquired: back to APPROACH
    assert m.stage is Stage.APPROACH
    # A new contact counts from zero: 4 more cycles in it would have passed 0.04 s in all.
    seq = [m.step(OK._replace(contact=True))[0], *_run_to(m, OK, 4)]
    assert seq == [Stage.CONTACT] + [Stage.INSERT] * 4
    assert m.step(OK)[0] is Stage.RECOVERY_LIFT
    # The paper's machine (no time-out) stays in INSERT however long it takes.
    m = _machine()
    m.step(OK)
    m.step(OK._replace(contact=True))
    assert set(_run_to(m, OK, 5000)) == {Stage.INSERT}
