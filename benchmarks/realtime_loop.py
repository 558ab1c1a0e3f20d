"""The real-time loop with the full VFAL controller, streaming to the fake controller in its
own process (`vfal fake-controller`), alone or beside CPU-burning processes.

The session is `vfal robot`'s (RobotSession: RMI launch, Stream Motion, zeroing, safety layer,
vision worker with the example cell's synthetic target, VFALController(method_config("vfal"))),
except that the controller is reset whenever its task ends so that it stays in the loop for
the whole run. The fake's force data stop at ``--seconds`` (`--force-lost-at`): the run ends on
the stale-sensor watchdog, which gives the time from the fault to the braking command.

Reported: cycle lateness (jitter) p50/p99/max, missed deadlines (cycles > half a period late),
the controller's step time, packets, alarms (the fake's), and fault-to-stop times.

On a shared machine the default watchdog (24 ms late, 50 ms stale F/T, 48 ms stale status)
may end a run early; ``--max-late-ms``, ``--max-wrench-age-ms`` and ``--max-state-age-ms``
relax it to measure the whole run.

Examples:
    .venv/bin/python benchmarks/realtime_loop.py --seconds 10
    .venv/bin/python benchmarks/realtime_loop.py --seconds 60 --cpu-load 2 --json
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from vfal.control import VFALController, method_config
from vfal.control.stages import Stage
from vfal.drivers.cell import cell_from_dict, load_cell
from vfal.runtime.robot_session import RobotSession

EXAMPLE_CELL = Path(__file__).resolve().parents[1] / "examples" / "cell_fake.yaml"
BURNER = "while True: pass"
SETUP_S = 1.0  # RMI, queries, settling and zeroing before the loop starts [s], generous


class Repeating(VFALController):
    """The VFAL controller, reset to a new task when one ends (DONE or FAILED)."""

    tasks = 0

    def step(self, now_s, tool_state, wrench, new_observations=()):  # type: ignore[no-untyped-def]
        cmd = super().step(now_s, tool_state, wrench, new_observations)
        if cmd.stage in (Stage.DONE, Stage.FAILED):
            self.tasks += 1
            self.reset()
        return cmd


def run(
    seconds: float,
    cpu_load: int,
    start_move: int,
    max_late_ms: float,
    max_age_ms: float,
    max_state_ms: float,
) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "vfal.drivers.cli", "fake-controller", "--port", "0"]
    cmd += ["--rmi-port", "0", "--require-program", "--force", "--summary-json"]
    cmd += ["--force-lost-at", str(seconds + SETUP_S), "--seconds", str(seconds + 15.0)]
    fake = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    burners = [subprocess.Popen([sys.executable, "-c", BURNER]) for _ in range(cpu_load)]
    try:
        assert fake.stderr is not None
        banner = fake.stderr.readline().strip()  # fake controller on H:P, RMI on H:Q
        ports = [int(part.rsplit(":", 1)[1]) for part in banner.split(", ")]
        data = load_cell(EXAMPLE_CELL).model_dump(mode="json")
        data["controller"] |= {"port": ports[0], "rmi_port": ports[1], "start_move": start_move}
        data["runtime"] = {"max_late_s": max_late_ms / 1e3, "max_state_age_s": max_state_ms / 1e3}
        data["safety"]["force"]["max_wrench_age_s"] = max_age_ms / 1e3
        cell = cell_from_dict(data)
        controller = Repeating(method_config("vfal"))
        session = RobotSession(cell, controller=controller, stop_at_task_end=False)
        s = session.run(seconds + SETUP_S + 5.0).to_json()
        fake.send_signal(signal.SIGINT)  # the fake prints its summary on Ctrl-C
        out, _ = fake.communicate(timeout=20.0)
        fake_summary = json.loads(out.strip().splitlines()[-1])
    finally:
        for p in [fake, *burners]:
            p.kill()
    wd = s["watchdog"] or {}
    return {
        "seconds": seconds,
        "cpu_load_processes": cpu_load,
        "start_move": start_move,
        "max_late_ms": max_late_ms,
        "max_wrench_age_ms": max_age_ms,
        "max_state_age_ms": max_state_ms,
        "cycles": s["cycles"],
        "loop_s": s["duration_s"],
        "tasks_ended": controller.tasks,
        "stages": sorted(set(s["stages"])),
        "stop_reason": s["stop_reason"],
        "missed_deadlines": s["missed_deadlines"],
        "jitter_p50_ms": s["jitter_p50_ms"],
        "jitter_p99_ms": s["jitter_p99_ms"],
        "jitter_max_ms": s["jitter_max_ms"],
        "jitter_histogram": s["jitter_histogram"],
        "controller_step_p50_ms": s["controller_step_p50_ms"],
        "controller_step_p99_ms": s["controller_step_p99_ms"],
        "controller_step_max_ms": s["controller_step_max_ms"],
        "stale_fault_to_stop_command_ms": wd.get("fault_to_stop_command_ms"),
        "stop_command_to_rest_ms": wd.get("stop_command_to_rest_ms"),
        "packets_sent": s["packets_sent"],
        "packets_received": s["packets_received"],
        "client_faults": s["alarms"],
        "alarms": [a["code"] for a in fake_summary["alarms"]],
        "fake_stalls": fake_summary["stalls"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0, help="loop time before the fault [s]")
    ap.add_argument("--cpu-load", type=int, default=0, help="CPU-burning processes beside it")
    ap.add_argument("--start-move", type=int, default=3, help="commands buffered (1-9)")
    ap.add_argument("--max-late-ms", type=float, default=24.0, help="watchdog: late cycle [ms]")
    ap.add_argument("--max-wrench-age-ms", type=float, default=50.0, help="stale F/T [ms]")
    ap.add_argument("--max-state-age-ms", type=float, default=48.0, help="stale status [ms]")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    if args.seconds <= 0 or args.cpu_load < 0:
        ap.error("--seconds must be > 0 and --cpu-load >= 0")
    result = run(
        args.seconds,
        args.cpu_load,
        args.start_move,
        args.max_late_ms,
        args.max_wrench_age_ms,
        args.max_state_age_ms,
    )
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>32}: {v:.3f}" if isinstance(v, float) else f"{k:>32}: {v}")


if __name__ == "__main__":
    main()
