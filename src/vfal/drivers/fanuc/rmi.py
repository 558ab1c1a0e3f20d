"""FANUC RMI (Remote Motion Interface, option R912): setup moves and launching STREAM_MOTN.

JSON objects, one per line ending in CRLF, over TCP (shared/reference/fanuc_stream_motion.md).
``FRC_Connect`` on port 16001 answers with a second port *on the same host*, which carries the
session. The reference names only ``FRC_Connect``, ``FRC_Initialize`` and ``FRC_LinearMotion``
with a ``SequenceID``; the other names and fields below are FANUC's public RMI names as we know
them (``FRC_Disconnect``, ``FRC_Abort``, ``FRC_Reset``, ``FRC_GetStatus``,
``FRC_ReadJointAngles``, ``FRC_ReadCartesianPosition``, ``FRC_JointMotionJRep``, ``FRC_Call``;
fields ``ErrorID``, ``PortNumber``, ``GroupMask``, ``JointAngle`` {J1..J9}, ``Position``
{X Y Z W P R}, ``SpeedType`` ``mmSec``/``Percent``, ``TermType`` ``FINE``): check them against
the R912 manual of the controller's software release before first use.

Command replies come back in order; instruction replies (``"Instruction"`` with its
``SequenceID``) come back when the instruction completes, so :meth:`RMIClient.call_program`
does not wait for its own (STREAM_MOTN only returns when streaming ends).
"""

from __future__ import annotations

import json
import socket
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from vfal.config import StrictModel
from vfal.drivers.addresses import IPLiteral
from vfal.drivers.fanuc.stream_motion.units import (
    joints_deg,
    joints_rad,
    pose_to_xyzwpr,
    xyzwpr_to_pose,
)
from vfal.spatial import Pose

FloatArray = NDArray[np.float64]
RMI_PORT = 16001
STREAM_PROGRAM = "STREAM_MOTN"
_WPR = ("X", "Y", "Z", "W", "P", "R")


class RMIError(RuntimeError):
    """The controller refused a request (``ErrorID`` != 0), or could not be reached."""


class RMIConfig(StrictModel):
    """RMI settings.

    Attributes:
        host: Controller IP address (a literal; no name lookup).
        port: The FRC_Connect port.
        timeout_s: Wait for a reply or a completed setup move [s].
        max_linear_speed_mm_s: Refuse setup moves faster than this [mm/s].
        max_joint_speed_percent: Refuse joint moves faster than this [% of rated].
        group: Motion group of the arm.
        utool, uframe: Tool and user frame numbers of Cartesian setup moves.
    """

    host: IPLiteral
    port: int = Field(default=RMI_PORT, ge=1, le=65535)
    timeout_s: float = Field(default=30.0, gt=0.0, le=600.0)
    max_linear_speed_mm_s: float = Field(default=100.0, gt=0.0, le=750.0)
    max_joint_speed_percent: float = Field(default=20.0, gt=0.0, le=100.0)
    group: int = Field(default=1, ge=1, le=8)
    utool: int = Field(default=1, ge=0, le=10)
    uframe: int = Field(default=0, ge=0, le=9)


class _LineSocket:
    """CRLF-delimited JSON over one TCP connection."""

    def __init__(self, sock: socket.socket, timeout_s: float) -> None:
        self.sock = sock
        self.sock.settimeout(timeout_s)
        self._buf = b""

    def send(self, obj: dict[str, Any]) -> None:
        self.sock.sendall(json.dumps(obj).encode() + b"\r\n")

    def recv(self) -> dict[str, Any]:
        while b"\r\n" not in self._buf:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("connection closed by the peer")
            self._buf += chunk
        line, self._buf = self._buf.split(b"\r\n", 1)
        obj = json.loads(line)
        if not isinstance(obj, dict):
            raise ValueError(f"not a JSON object: {line!r}")
        return obj

    def close(self) -> None:
        self.sock.close()


class RMIClient:
    """Synchronous RMI client for setup (not for servoing: far too slow for 125 Hz)."""

    def __init__(self, config: RMIConfig) -> None:
        self.config = config
        self._conn: _LineSocket | None = None
        self._seq = 0
        self._acks: dict[int, dict[str, Any]] = {}

    # ----------------------------------------------------------------- session

    def connect(self) -> None:
        """FRC_Connect on the well-known port, then the session on the port it names."""
        first = self._open(self.config.port)
        try:
            first.send({"Communication": "FRC_Connect"})
            reply = first.recv()
        except (OSError, ValueError) as e:
            raise RMIError(f"FRC_Connect to {self.config.host}:{self.config.port}: {e}") from e
        finally:
            first.close()
        self._check(reply, "FRC_Connect")
        port = reply.get("PortNumber")
        if not isinstance(port, int) or not 1 <= port <= 65535:
            raise RMIError(f"FRC_Connect answered an invalid PortNumber {port!r}")
        self._conn = self._open(port)

    def initialize(self) -> None:
        self._command({"Command": "FRC_Initialize", "GroupMask": 1 << (self.config.group - 1)})

    def reset(self) -> None:
        self._command({"Command": "FRC_Reset"})

    def abort(self) -> None:
        self._command({"Command": "FRC_Abort"})

    def status(self) -> dict[str, Any]:
        return self._command({"Command": "FRC_GetStatus"})

    def close(self) -> None:
        if self._conn is not None:
            try:
                self._conn.send({"Communication": "FRC_Disconnect"})
            except OSError:
                pass
            self._conn.close()
            self._conn = None

    def __enter__(self) -> RMIClient:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----------------------------------------------------------------- reads

    def joint_positions_rad(self) -> FloatArray:
        r = self._command({"Command": "FRC_ReadJointAngles", "Group": self.config.group})
        angles = r.get("JointAngle", {})
        return joints_rad([float(angles[f"J{i}"]) for i in range(1, 7)])

    def tool_pose(self) -> Pose:
        """The controller's current TCP in its active user frame (mm/deg -> SI)."""
        r = self._command({"Command": "FRC_ReadCartesianPosition", "Group": self.config.group})
        pos = r.get("Position", {})
        return xyzwpr_to_pose([float(pos[k]) for k in _WPR])

    # ----------------------------------------------------------------- setup moves

    def move_joints(self, q_rad: FloatArray, speed_percent: float) -> None:
        """Joint move to ``q_rad`` (6,), waits for completion."""
        if not 0 < speed_percent <= self.config.max_joint_speed_percent:
            raise ValueError(
                f"speed_percent: {speed_percent} is outside (0, "
                f"{self.config.max_joint_speed_percent}] %"
            )
        q = joints_deg(np.asarray(q_rad, dtype=np.float64).reshape(6))
        angles = {f"J{i + 1}": float(q[i]) for i in range(6)} | {"J7": 0.0, "J8": 0.0, "J9": 0.0}
        seq = self._instruction(
            {
                "Instruction": "FRC_JointMotionJRep",
                "JointAngle": angles,
                "SpeedType": "Percent",
                "Speed": speed_percent,
                "TermType": "FINE",
            }
        )
        self.wait_instruction(seq)

    def move_linear(self, T_uframe_tool: Pose, speed_mm_s: float) -> None:
        """Linear move of the TCP to ``T_uframe_tool``, waits for completion."""
        if not 0 < speed_mm_s <= self.config.max_linear_speed_mm_s:
            raise ValueError(
                f"speed_mm_s: {speed_mm_s} is outside (0, {self.config.max_linear_speed_mm_s}] mm/s"
            )
        xyzwpr = pose_to_xyzwpr(T_uframe_tool)
        seq = self._instruction(
            {
                "Instruction": "FRC_LinearMotion",
                "Configuration": {
                    "UToolNumber": self.config.utool,
                    "UFrameNumber": self.config.uframe,
                    "Front": 1,
                    "Up": 1,
                    "Left": 0,
                    "Flip": 0,
                    "Turn4": 0,
                    "Turn5": 0,
                    "Turn6": 0,
                },
                "Position": {k: float(v) for k, v in zip(_WPR, xyzwpr, strict=True)},
                "SpeedType": "mmSec",
                "Speed": speed_mm_s,
                "TermType": "FINE",
            }
        )
        self.wait_instruction(seq)

    def call_program(self, name: str = STREAM_PROGRAM) -> int:
        """Starts a teach-pendant program; returns its SequenceID without waiting."""
        return self._instruction({"Instruction": "FRC_Call", "ProgramName": name})

    def wait_instruction(self, seq: int) -> dict[str, Any]:
        deadline = time.monotonic() + self.config.timeout_s
        while seq not in self._acks:
            if time.monotonic() > deadline:
                raise RMIError(f"instruction {seq} not completed within {self.config.timeout_s} s")
            self._absorb(self._recv())
        ack = self._acks.pop(seq)
        self._check(ack, str(ack.get("Instruction")))
        return ack

    # ----------------------------------------------------------------- internals

    def _open(self, port: int) -> _LineSocket:
        try:
            sock = socket.create_connection((self.config.host, port), timeout=self.config.timeout_s)
        except OSError as e:
            raise RMIError(f"cannot reach RMI at {self.config.host}:{port}: {e}") from e
        return _LineSocket(sock, self.config.timeout_s)

    def _recv(self) -> dict[str, Any]:
        if self._conn is None:
            raise RMIError("not connected: call connect() first")
        try:
            return self._conn.recv()
        except (OSError, ValueError) as e:
            raise RMIError(f"RMI session with {self.config.host}: {e}") from e

    def _absorb(self, reply: dict[str, Any]) -> dict[str, Any] | None:
        """Files an instruction ack; returns any other reply."""
        if "Instruction" in reply and "SequenceID" in reply:
            self._acks[int(reply["SequenceID"])] = reply
            return None
        return reply

    def _command(self, request: dict[str, Any]) -> dict[str, Any]:
        if self._conn is None:
            raise RMIError("not connected: call connect() first")
        name = request["Command"]
        self._conn.send(request)
        while True:
            reply = self._absorb(self._recv())
            if reply is not None and reply.get("Command") == name:
                return self._check(reply, name)

    def _instruction(self, request: dict[str, Any]) -> int:
        if self._conn is None:
            raise RMIError("not connected: call connect() first")
        self._seq += 1
        self._conn.send({"Instruction": request["Instruction"], "SequenceID": self._seq} | request)
        return self._seq

    @staticmethod
    def _check(reply: dict[str, Any], what: str) -> dict[str, Any]:
        err = reply.get("ErrorID", 0)
        if err != 0:
            raise RMIError(f"{what} refused by the controller: ErrorID {err}")
        return reply
