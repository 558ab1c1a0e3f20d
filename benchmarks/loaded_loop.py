"""`vfal robot` on a loaded host: streaming sessions against the fake controller (each in its
own process) with every core kept busy by CPU-burning processes, per start-up buffering
(`controller.start_move`) and process/thread layout (`runtime.gc`, `runtime.priority`).

Layouts (``--layouts``, comma-separated):

    plain      gc auto, priority normal: CPython's collector anywhere, default scheduling
    gc         gc idle (collections only in a cycle's slack), priority normal
    nice       gc auto, nice -10
    fifo       gc auto, SCHED_FIFO 50 (refused by the host: falls back to nice, noted)
    gc+fifo    gc idle, SCHED_FIFO 50
    gc+fifo+proc  as gc+fifo, with the Stream Motion client in its own process
               (`runtime.streaming: process`: shared memory with the control loop)

The control loop, the Stream Motion receive thread and the vision worker are `vfal robot`'s
process (``runtime.streaming: thread``; with ``+proc`` the client is in a child process of it);
the fake controller is another; the burners (``--load-procs``, default one per core) are
others. The fake stands in for a controller on its own hardware, which never runs late,
so it runs at SCHED_FIFO 70 where permitted (``--fake-priority normal``: the host's default).

The layouts take turns session by session. Per layout (over ``--sessions`` sessions of
``--seconds`` each; each run also records the 1-minute load average at its end): MOTN-603
count (the fake's alarms), sessions that ended on a fault, missed deadlines (cycles > half a
period late) and
cycle lateness p50/p99/max [ms] (the loop's jitter; worst session's p99 and max), the
controller step p99, command latency p50/p99/max [ms] (the fake: arrival of each command
minus the send time of the status it answers; a command is due ``start_move`` cycles after
that status) and commands too late for their slot, and the start-up cost of the buffering:
``start_move x 8 ms`` before the first commanded motion is executed. With ``+proc``, the
exchange's own cost as the child measures it (``layout.streaming_hops``): command pickup (the
loop's write to the child's ``client.command``) and state publication (a status's receipt to
the end of its publication for the loop), worst session's p99 and max [ms].

``--cell plant``: the sessions run `examples/cell_plant.yaml` against `vfal fake-controller
--plant` (the contact plant, a fake Net F/T, vision from the recorded still base through the CAD
estimator in its own process) with `vfal robot --duration-s`, so each session inserts, lifts and
starts again for its whole length; per session also the tasks completed and the plant's seated
nuts. ``--cell fake`` (default): `examples/cell_fake.yaml` (synthetic vision, no contact: the
task fails after three descents and the session ends there).

Examples:
    .venv/bin/python benchmarks/loaded_loop.py --seconds 60 --sessions 5 --start-move 3 \
        --layouts gc+fifo --cell plant
    .venv/bin/python benchmarks/loaded_loop.py --seconds 20 --sessions 3
    .venv/bin/python benchmarks/loaded_loop.py --seconds 60 --sessions 2 --start-move 9 \\
        --layouts gc+fifo
    .venv/bin/python benchmarks/loaded_loop.py --seconds 60 --sessions 5 --start-move 3 \\
        --layouts gc+fifo,gc+fifo+proc
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CELLS = {"fake": EXAMPLES / "cell_fake.yaml", "plant": EXAMPLES / "cell_plant.yaml"}
BURNER = "while True: pass"
PERIOD_MS = 8.0
LAYOUTS: dict[str, dict[str, Any]] = {
    "plain": {"gc": "auto", "priority": "normal", "streaming": "thread"},
    "gc": {"gc": "idle", "priority": "normal", "streaming": "thread"},
    "nice": {"gc": "auto", "priority": "nice", "streaming": "thread"},
    "fifo": {"gc": "auto", "priority": "fifo", "streaming": "thread"},
    "gc+fifo": {"gc": "idle", "priority": "fifo", "streaming": "thread"},
    "gc+fifo+proc": {"gc": "idle", "priority": "fifo", "streaming": "process"},
}


def _fake_priority(priority: str) -> Any:
    """A preexec_fn that puts the fake controller at SCHED_FIFO 70 (all its threads)."""
    if priority == "normal":
        return None

    def set_fifo() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(70))
        except (OSError, AttributeError):
            pass  # reported from the parent: see fake_scheduling

    return set_fifo


FAKE_EXTRA_S = 20.0  # the fake ends by itself this long after a session's length [s]


def _fake_summary(fake: subprocess.Popen[str], seconds: float) -> str:
    """The fake's stdout: it prints its summary on Ctrl-C, or at its own end (a Ctrl-C that
    went unanswered, seen now and then while the host is loaded)."""
    for _ in range(2):
        fake.send_signal(signal.SIGINT)
        try:
            return fake.communicate(timeout=5.0)[0]
        except subprocess.TimeoutExpired:
            pass
    return fake.communicate(timeout=seconds + FAKE_EXTRA_S + 10.0)[0]


def steal_s() -> float | None:
    """CPU time the hypervisor took from this virtual machine's CPUs, all of them, since boot
    [s] (``steal`` in /proc/stat; None where there is none to read). Every thread of the
    session stalls while its CPU is stolen, whatever its priority."""
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def session(
    seconds: float, start_move: int, layout: dict[str, Any], fake_priority: str, cell: str
) -> dict[str, Any]:
    steal0 = steal_s()
    cmd = [sys.executable, "-m", "vfal.drivers.cli", "fake-controller"]
    if cell == "plant":
        cmd += ["--plant", str(CELLS[cell]), "--free-ports"]
    else:
        cmd += ["--port", "0", "--rmi-port", "0", "--require-program", "--force"]
    cmd += ["--summary-json", "--seconds", str(seconds + FAKE_EXTRA_S)]
    fake = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_fake_priority(fake_priority),
    )
    try:
        fake_policy = os.sched_getscheduler(fake.pid)
        assert fake.stderr is not None
        # fake controller on H:P, RMI on H:Q[, Net F/T on H:R (HTTP S)]
        banner = fake.stderr.readline().strip()
        ports = [int(x) for x in re.findall(r"(?::|HTTP )(\d+)", banner)]
        data = yaml.safe_load(CELLS[cell].read_text())
        data["controller"] |= {"port": ports[0], "rmi_port": ports[1], "start_move": start_move}
        if cell == "plant":
            data["ft"] |= {"port": ports[2], "http_port": ports[3]}
            data["vision"]["recording"] = str(CELLS[cell].parent / data["vision"]["recording"])
        data["runtime"] = dict(layout)
        with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
            yaml.safe_dump(data, f)
            cell_path = f.name
        argv = [sys.executable, "-m", "vfal.cli", "robot", "--cell", cell_path]
        length = ["--duration-s" if cell == "plant" else "--seconds", str(seconds)]
        robot = subprocess.run(
            [*argv, *length, "--json"],
            capture_output=True,
            text=True,
            timeout=seconds + 60.0,
        )
        os.unlink(cell_path)
        out = _fake_summary(fake, seconds)
        fake_summary = json.loads(out.strip().splitlines()[-1])
    finally:
        fake.kill()
    lines = [ln for ln in robot.stdout.strip().splitlines() if ln.startswith("{")]
    s = json.loads(lines[-1]) if lines else {"refused": True, "stderr": robot.stderr[-2000:]}
    alarms = [a["code"] for a in fake_summary["alarms"]]
    return {
        "exit_code": robot.returncode,
        "stop_reason": s.get("stop_reason"),
        "stop_detail": s.get("stop_detail"),
        "duration_s": s.get("duration_s", 0.0),
        "cycles": s.get("cycles", 0),
        "missed_deadlines": s.get("missed_deadlines", 0),
        "jitter_p50_ms": s.get("jitter_p50_ms"),
        "jitter_p99_ms": s.get("jitter_p99_ms"),
        "jitter_max_ms": s.get("jitter_max_ms"),
        "controller_step_p99_ms": s.get("controller_step_p99_ms"),
        "layout": s.get("layout"),
        "client_faults": s.get("alarms", []),
        "alarms": alarms,
        "motn_603": alarms.count("MOTN-603"),
        # What the fake said and when [s into its session], and what the client saw of the
        # sequence: a status it never received, or a command it never sent, ends in MOTN-603.
        "alarm_details": [(a["code"], a["message"], a["time_s"]) for a in fake_summary["alarms"]],
        "sequence_gaps": s.get("sequence_gaps"),
        "commands_after_alarm": fake_summary.get("commands_after_alarm"),
        "command_timeouts": s.get("command_timeouts"),
        "fake_stalls": fake_summary["stalls"],
        "fake_scheduling": "SCHED_FIFO 70" if fake_policy == os.SCHED_FIFO else "SCHED_OTHER",
        "command_latency_ms": fake_summary.get("command_latency_ms"),
        "commands_too_late": fake_summary.get("commands_too_late"),
        "refused": s.get("refused", False),
        "tasks_completed": sum(1 for t in s.get("tasks", []) if t.get("end") == "completed"),
        "fin_peaks": [t.get("fin_peaks") for t in s.get("tasks", []) if t.get("end")],
        "plant": fake_summary.get("plant"),
        "loadavg_1min_after": os.getloadavg()[0],
        "cpu_steal_s": None if steal0 is None or (st := steal_s()) is None else st - steal0,
        "streaming_hops": (s.get("layout") or {}).get("streaming_hops"),
        # The vision worker's throughput: frames estimated and per-estimate compute (a
        # synthetic source reports none).
        "vision_frames": (s.get("vision") or {}).get("frames"),
        "vision_compute_p50_ms": (s.get("vision") or {}).get("compute_p50_ms"),
        "vision_compute_max_ms": (s.get("vision") or {}).get("compute_max_ms"),
    }


def aggregate(name: str, start_move: int, runs: list[dict[str, Any]]) -> dict[str, Any]:
    def worst(key: str) -> float | None:
        vals = [r[key] for r in runs if r[key] is not None]
        return max(vals) if vals else None

    lat = [r["command_latency_ms"] or {} for r in runs]
    hops = [r["streaming_hops"] for r in runs if r["streaming_hops"]]

    def worst_hop(kind: str, key: str) -> float | None:
        return max((h[kind][key] for h in hops), default=None)

    faults = [r for r in runs if r["exit_code"] != 0]
    return {
        "layout": name,
        "start_move": start_move,
        "startup_buffering_ms": start_move * PERIOD_MS,
        "sessions": len(runs),
        "motn_603": sum(r["motn_603"] for r in runs),
        "sessions_with_motn_603": sum(1 for r in runs if r["motn_603"]),
        "sessions_faulted": len(faults),
        "stop_reasons": [r["stop_reason"] for r in runs],
        "missed_deadlines": sum(r["missed_deadlines"] for r in runs),
        "cycles": sum(r["cycles"] for r in runs),
        "loop_s": sum(r["duration_s"] or 0.0 for r in runs),
        "cycle_late_p50_ms": float(np.median([r["jitter_p50_ms"] or 0.0 for r in runs])),
        "cycle_late_p99_ms_worst": worst("jitter_p99_ms"),
        "cycle_late_max_ms": worst("jitter_max_ms"),
        "controller_step_p99_ms_worst": worst("controller_step_p99_ms"),
        "command_latency_p50_ms": float(np.median([x.get("p50", 0.0) for x in lat])),
        "command_latency_p99_ms_worst": max((x.get("p99", 0.0) for x in lat), default=0.0),
        "command_latency_max_ms": max((x.get("max", 0.0) for x in lat), default=0.0),
        "commands_too_late": sum(r["commands_too_late"] or 0 for r in runs),
        "fake_stalls": sum(r["fake_stalls"] for r in runs),
        "command_pickup_p99_ms_worst": worst_hop("command_pickup", "p99_ms"),
        "command_pickup_max_ms": worst_hop("command_pickup", "max_ms"),
        "state_publish_p99_ms_worst": worst_hop("state_publish", "p99_ms"),
        "state_publish_max_ms": worst_hop("state_publish", "max_ms"),
        "cpu_steal_s": [r["cpu_steal_s"] for r in runs],
        "vision_frames": sum(r["vision_frames"] or 0 for r in runs),
        "vision_frames_per_s": sum(r["vision_frames"] or 0 for r in runs)
        / max(sum(r["duration_s"] or 0.0 for r in runs), 1e-9),
        "vision_compute_p50_ms": float(
            np.median([r["vision_compute_p50_ms"] or 0.0 for r in runs])
        ),
        "vision_compute_max_ms": worst("vision_compute_max_ms"),
        "layout_notes": sorted({n for r in runs for n in ((r["layout"] or {}).get("notes", []))}),
        "runs": runs,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0, help="each session's length [s]")
    ap.add_argument("--sessions", type=int, default=3, help="sessions per layout")
    ap.add_argument("--start-move", default="3,6,9", help="start_move values, comma-separated")
    ap.add_argument("--layouts", default="plain,gc+fifo", help=f"of {', '.join(LAYOUTS)}")
    ap.add_argument("--load-procs", type=int, default=os.cpu_count() or 2, help="CPU burners")
    ap.add_argument("--fake-priority", choices=("fifo", "normal"), default="fifo")
    ap.add_argument("--cell", choices=tuple(CELLS), default="fake", help="see the docstring")
    args = ap.parse_args()
    names = [x.strip() for x in args.layouts.split(",") if x.strip()]
    bad = [n for n in names if n not in LAYOUTS]
    if bad or args.seconds <= 0 or args.sessions < 1 or args.load_procs < 0:
        ap.error(f"unknown layouts {bad}, or --seconds/--sessions/--load-procs out of range")
    moves = [int(x) for x in args.start_move.split(",")]
    burners = [subprocess.Popen([sys.executable, "-c", BURNER]) for _ in range(args.load_procs)]
    results = []
    load_before = os.getloadavg()
    t0 = time.monotonic()
    try:
        time.sleep(1.0)
        for sm in moves:
            # The layouts take turns, session by session: a change in the host's load while
            # the benchmark runs falls on all of them alike.
            runs: dict[str, list[dict[str, Any]]] = {name: [] for name in names}
            for _ in range(args.sessions):
                for name in names:
                    runs[name].append(
                        session(args.seconds, sm, LAYOUTS[name], args.fake_priority, args.cell)
                    )
            for name in names:
                results.append(aggregate(name, sm, runs[name]))
                r = results[-1]
                print(
                    f"start_move {sm} {name}: MOTN-603 {r['motn_603']}, missed "
                    f"{r['missed_deadlines']}, faulted {r['sessions_faulted']}, late p99 "
                    f"{r['cycle_late_p99_ms_worst']}, cmd latency max "
                    f"{r['command_latency_max_ms']:.1f} ms",
                    file=sys.stderr,
                )
    finally:
        for p in burners:
            p.kill()
    out = {
        "date": time.strftime("%Y-%m-%d"),
        "cpus": os.cpu_count(),
        "load_procs": args.load_procs,
        "loadavg_before": load_before,
        "loadavg_after": os.getloadavg(),
        "seconds_per_session": args.seconds,
        "cell": args.cell,
        "wall_s": time.monotonic() - t0,
        "layouts": results,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
