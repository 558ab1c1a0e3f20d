"""The session's layout on the host: the cyclic GC kept out of the control cycle, the
scheduling (SCHED_FIFO, nice, CPU affinity) applied or its refusal noted, and the cell-file
fields that choose them. No timing here (benchmarks/loaded_loop.py measures it)."""

from __future__ import annotations

import gc
import os
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from tests.runtime.test_loop import FakeClock, NoVision, Robot, Sensor

from vfal.control import ControlCommand, StepInfo
from vfal.control.stages import Stage
from vfal.drivers.cell import CellFileError, cell_from_dict, load_cell
from vfal.runtime import ControlLoop
from vfal.runtime.layout import IdleCollector, apply_scheduling, restore_scheduling


class Garbage:
    """A controller that leaves cyclic garbage behind and records any collection that
    starts while its step runs."""

    def __init__(self) -> None:
        self.in_step = False
        self.collections_in_step = 0
        self.collections_outside = 0

    def on_gc(self, phase: str, info: dict[str, Any]) -> None:
        if phase != "start":
            return
        if self.in_step:
            self.collections_in_step += 1
        else:
            self.collections_outside += 1

    def step(self, now_s, tool_state, wrench, new_observations):  # type: ignore[no-untyped-def]
        self.in_step = True
        try:
            for _ in range(300):  # well past generation 0's threshold every few cycles
                a: list[Any] = []
                a.append(a)
            return ControlCommand(
                tool_state.T_base_tool,
                np.zeros(6),
                Stage.APPROACH,
                frozenset(),
                StepInfo(0.0, None, 0, 0, 0, 0.0, False),
            )
        finally:
            self.in_step = False


@pytest.fixture
def garbage() -> Iterator[Garbage]:
    g = Garbage()
    was_enabled = gc.isenabled()
    gc.enable()
    gc.callbacks.append(g.on_gc)
    try:
        yield g
    finally:
        gc.callbacks.remove(g.on_gc)
        gc.unfreeze()
        (gc.enable if was_enabled else gc.disable)()


def _loop(controller: Garbage, idle: Any = None) -> ControlLoop:
    return ControlLoop(Robot(), Sensor(), NoVision(), FakeClock(), controller, 0.008, idle=idle)


def test_cpythons_own_collector_runs_inside_the_cycle(garbage: Garbage) -> None:
    # The check below can see a collection in the cycle: without the idle collector there is one.
    loop = _loop(garbage)
    for _ in range(50):
        loop.cycle()
    assert garbage.collections_in_step > 0


def test_idle_collector_keeps_collections_out_of_the_cycle(garbage: Garbage) -> None:
    loop = _loop(garbage)
    collector = IdleCollector(loop.clock, min_slack_s=0.003)
    loop.idle = collector.idle
    collector.start()
    try:
        assert not gc.isenabled()
        for _ in range(50):
            loop.cycle()
    finally:
        collector.stop()
    assert garbage.collections_in_step == 0
    assert collector.collections > 0  # in the idle time instead (the fake clock has slack)
    assert gc.isenabled()


def test_idle_collector_skips_a_cycle_without_slack(garbage: Garbage) -> None:
    loop = _loop(garbage)
    collector = IdleCollector(loop.clock, min_slack_s=0.009)  # more than a whole period
    loop.idle = collector.idle
    collector.start()
    try:
        for _ in range(50):
            loop.cycle()
    finally:
        collector.stop()
    assert garbage.collections_in_step == 0
    assert collector.collections == 0 and collector.skipped_no_slack > 0


def test_idle_collector_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match=r"min_slack_s: 0.5 is outside \[0, 0.1\] s"):
        IdleCollector(FakeClock(), min_slack_s=0.5)
    with pytest.raises(ValueError, match="gen1_every: 0 must be >= 1"):
        IdleCollector(FakeClock(), gen1_every=0)


def test_fifo_refused_falls_back_to_nice_with_a_note(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*a: Any) -> None:
        raise PermissionError(1, "Operation not permitted")

    niced: list[int] = []
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.setattr(os, "setpriority", lambda which, who, n: niced.append(n))
    logged: list[str] = []
    st = apply_scheduling("fifo", fifo_priority=50, nice=-7, log=logged.append)
    assert niced == [-7] and st.applied == ["nice -7"]
    assert len(st.notes) == 1 and "priority fifo 50: refused" in st.notes[0]
    assert "trying nice -7" in st.notes[0] and logged == st.notes


def test_nice_refused_runs_at_the_default_priority(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*a: Any) -> None:
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(os, "setpriority", refuse)
    st = apply_scheduling("nice", nice=-10)
    assert st.applied == [] and st.nice is None
    assert st.notes == [
        "priority nice -10: refused ([Errno 13] Permission denied); running at the default priority"
    ]


def test_unknown_cpu_is_noted_and_the_affinity_kept() -> None:
    before = os.sched_getaffinity(0)
    st = apply_scheduling("normal", cpus=[1000])
    assert os.sched_getaffinity(0) == before
    assert st.applied == [] and "cpus: [1000] refused" in st.notes[0]


def test_scheduling_applied_and_restored(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[Any, ...]] = []
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: calls.append(("sched", a[1])))
    monkeypatch.setattr(os, "sched_getscheduler", lambda pid: os.SCHED_OTHER)
    cpus = sorted(os.sched_getaffinity(0))[:1]
    st = apply_scheduling("fifo", fifo_priority=42, cpus=cpus)
    try:
        assert st.notes == [] and st.applied == ["cpus " + str(cpus), "SCHED_FIFO 42"]
        assert calls == [("sched", os.SCHED_FIFO)] and os.sched_getaffinity(0) == set(cpus)
    finally:
        restore_scheduling(st)
    assert calls[-1] == ("sched", os.SCHED_OTHER) and st.cpus == os.sched_getaffinity(0)


def _example() -> dict[str, Any]:
    return load_cell("examples/cell_fake.yaml").model_dump(mode="json")


@pytest.mark.parametrize(
    ("section", "field", "value", "expected"),
    [
        ("controller", "start_move", 0, "0 is outside the allowed range [1, 9]"),
        ("controller", "start_move", 12, "12 is outside the allowed range [1, 9]"),
        ("runtime", "fifo_priority", 0, "0 is outside the allowed range [1, 99]"),
        ("runtime", "nice", 30, "30 is outside the allowed range [-20, 19]"),
        ("runtime", "priority", "rt", "allowed values: 'normal', 'nice' or 'fifo'"),
        ("runtime", "gc", "off", "allowed values: 'auto' or 'idle'"),
        ("runtime", "streaming", "fork", "allowed values: 'thread' or 'process'"),
        ("runtime", "cpus", [-1], "CPU numbers [-1] must be in [0, 1023]"),
    ],
)
def test_layout_fields_name_field_value_and_range(
    section: str, field: str, value: Any, expected: str
) -> None:
    data = _example()
    data.setdefault(section, {})[field] = value
    with pytest.raises(CellFileError) as e:
        cell_from_dict(data, "cell.yaml")
    assert f"{section}.{field} = {value!r}: " in str(e.value) and expected in str(e.value)


def test_layout_defaults() -> None:
    data = _example()
    data.pop("runtime", None)
    cell = cell_from_dict(data)
    rt = cell.runtime
    assert (rt.gc, rt.priority, rt.fifo_priority, rt.nice) == ("idle", "fifo", 50, -10)
    assert rt.streaming == "thread"
    assert rt.cpus is None
