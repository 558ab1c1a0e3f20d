"""Loop jitter of a 125 Hz runtime streaming to the fake controller (in its own process).

The loop is what item 5's runtime will be, minus the VFAL controller (not wired yet): a
trivial hold controller commands the start pose every cycle through the safety layer and the
Stream Motion client. Jitter is the lateness of each wake-up against its 8 ms schedule; a
missed deadline is a cycle whose work ended after the next cycle's start.

Examples:
    .venv/bin/python benchmarks/stream_jitter.py --seconds 10
    .venv/bin/python benchmarks/stream_jitter.py --seconds 60 --cpu-load 2 --json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from vfal.drivers.cell import cell_from_dict, load_cell
from vfal.drivers.fanuc.stream_motion.client import StreamMotionClient
from vfal.drivers.realtime_clock import MonotonicClock
from vfal.kinematics import Chain, load_crx10ia_l
from vfal.safety import SafetyLayer

EXAMPLE_CELL = Path(__file__).resolve().parents[1] / "examples" / "cell_fake.yaml"
BURNER = "while True: pass"


def run(seconds: float, cpu_load: int, start_move: int, spin_ms: float) -> dict[str, object]:
    cmd = [sys.executable, "-m", "vfal.drivers.cli", "fake-controller", "--port", "0"]
    cmd += ["--seconds", str(seconds + 10.0), "--summary-json"]
    fake = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    burners = [subprocess.Popen([sys.executable, "-c", BURNER]) for _ in range(cpu_load)]
    try:
        assert fake.stderr is not None
        port = int(fake.stderr.readline().strip().rsplit(":", 1)[1])
        data = load_cell(EXAMPLE_CELL).model_dump(mode="json")
        data["controller"] |= {"port": port, "start_move": start_move}
        cell = cell_from_dict(data)
        chain = Chain(load_crx10ia_l(), cell.tool.T_flange_tool.to_pose())
        client = StreamMotionClient(cell.controller.stream_motion(request_force=False), chain)
        client.connect()
        client.start()
        layer = SafetyLayer(
            client, cell.safety, chain=chain, q_seed_rad=client.joint_positions_rad()
        )
        T_hold = layer.tool_state().T_base_tool
        clock = MonotonicClock(spin_s=spin_ms / 1000.0)
        dt = layer.control_period_s
        n = round(seconds / dt)
        late = np.zeros(n)
        work = np.zeros(n)
        t0 = clock.now_s() + dt
        for k in range(n):
            t_k = t0 + k * dt
            clock.sleep_until(t_k)
            woke = clock.now_s()
            layer.tool_state()
            layer.command(T_hold, np.zeros(6))  # the hold controller
            late[k] = woke - t_k
            work[k] = clock.now_s() - woke
        client.stop()
        client.close()
        out, _ = fake.communicate(timeout=seconds + 20.0)
        summary = json.loads(out.strip().splitlines()[-1])
    finally:
        for p in [fake, *burners]:
            p.kill()
    missed = int(np.sum(late + work > dt))
    st = client.stats
    return {
        "seconds": seconds,
        "cpu_load_processes": cpu_load,
        "start_move": start_move,
        "spin_ms": spin_ms,
        "cycles": n,
        "packets_sent": st.packets_sent,
        "packets_received": st.packets_received,
        "alarms": [a["code"] for a in summary["alarms"]],
        "client_faults": st.faults,
        "missed_deadlines": missed,
        "jitter_p50_ms": float(np.percentile(late, 50) * 1e3),
        "jitter_p99_ms": float(np.percentile(late, 99) * 1e3),
        "jitter_max_ms": float(np.max(late) * 1e3),
        "work_p50_ms": float(np.percentile(work, 50) * 1e3),
        "work_p99_ms": float(np.percentile(work, 99) * 1e3),
        "work_max_ms": float(np.max(work) * 1e3),
        "sequence_gaps": st.sequence_gaps,
        "gap_commands_sent": st.gap_commands_sent,
        "fake_stalls": summary["stalls"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="streaming time [s]")
    ap.add_argument("--cpu-load", type=int, default=0, help="CPU-burning processes beside it")
    ap.add_argument("--start-move", type=int, default=3, help="commands buffered (1-9)")
    ap.add_argument("--spin-ms", type=float, default=1.0, help="clock spin before a deadline")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    if args.seconds <= 0 or args.cpu_load < 0:
        ap.error("--seconds must be > 0 and --cpu-load >= 0")
    # Driver threads share the interpreter with the loop; 0.5 ms GIL slices, as in the fake.
    sys.setswitchinterval(0.0005)
    result = run(args.seconds, args.cpu_load, args.start_move, args.spin_ms)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>22}: {v:.3f}" if isinstance(v, float) else f"{k:>22}: {v}")


if __name__ == "__main__":
    main()
