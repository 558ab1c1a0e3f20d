"""A fake FANUC RMI server on 127.0.0.1 for tests, sharing the arm of a fake controller."""

from __future__ import annotations

import socket
import threading
from typing import Any

from vfal.drivers.fakes.fanuc import FakeController
from vfal.drivers.fanuc.rmi import _WPR, STREAM_PROGRAM, _LineSocket
from vfal.drivers.fanuc.stream_motion.units import (
    joints_deg,
    joints_rad,
    pose_to_xyzwpr,
    xyzwpr_to_pose,
)
from vfal.kinematics import Chain, load_crx10ia_l, solve_ik

NOT_INITIALIZED_ERROR_ID = 2556950
"""ErrorID the fake answers to a motion before FRC_Initialize (a fake-only figure)."""
UNREACHABLE_ERROR_ID = 2556951
"""ErrorID the fake answers to a Cartesian target without an IK solution (fake-only)."""


class FakeRMIServer:
    """An RMI server on 127.0.0.1 for tests, sharing the arm of a :class:`FakeController`.

    Moves complete instantly (the fake arm jumps there: fine for setup, never used while a
    Stream Motion session runs). ``FRC_Call("STREAM_MOTN")`` launches the program on the fake
    controller and is acknowledged at once.
    """

    def __init__(self, controller: FakeController, port: int = 0) -> None:
        self.controller = controller
        self.chain = Chain(load_crx10ia_l(), controller.config.T_flange_tool)
        self._listen = socket.create_server(("127.0.0.1", port))
        self._listen.settimeout(0.05)
        self._session = socket.create_server(("127.0.0.1", 0))
        self._session.settimeout(0.05)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.initialized = False
        self.log: list[dict[str, Any]] = []

    @property
    def port(self) -> int:
        return int(self._listen.getsockname()[1])

    def __enter__(self) -> FakeRMIServer:
        self._thread = threading.Thread(target=self._serve, name="fake-rmi", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._listen.close()
        self._session.close()

    def _accept(self, server: socket.socket) -> _LineSocket | None:
        while not self._stop.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            return _LineSocket(conn, 0.05)
        return None

    def _serve(self) -> None:
        while not self._stop.is_set():
            first = self._accept(self._listen)
            if first is None:
                return
            try:
                req = self._recv(first)
                if req is not None and req.get("Communication") == "FRC_Connect":
                    port = int(self._session.getsockname()[1])
                    first.send(
                        {
                            "Communication": "FRC_Connect",
                            "ErrorID": 0,
                            "PortNumber": port,
                            "MajorVersion": 1,
                            "MinorVersion": 0,
                        }
                    )
            finally:
                first.close()
            conn = self._accept(self._session)
            if conn is None:
                return
            try:
                self._session_loop(conn)
            finally:
                conn.close()

    def _recv(self, conn: _LineSocket) -> dict[str, Any] | None:
        while not self._stop.is_set():
            try:
                return conn.recv()
            except TimeoutError:
                continue
            except (OSError, ValueError):
                return None
        return None

    def _session_loop(self, conn: _LineSocket) -> None:
        while (req := self._recv(conn)) is not None:
            self.log.append(req)
            if req.get("Communication") == "FRC_Disconnect":
                return
            conn.send(self._answer(req))

    def _answer(self, req: dict[str, Any]) -> dict[str, Any]:
        if "Command" in req:
            name = req["Command"]
            out: dict[str, Any] = {"Command": name, "ErrorID": 0}
            if name == "FRC_Initialize":
                self.initialized = True
                out["GroupMask"] = req.get("GroupMask", 1)
            elif name in ("FRC_Abort", "FRC_Reset"):
                self.initialized = name == "FRC_Reset" and self.initialized
            elif name == "FRC_GetStatus":
                out |= {"ServoReady": 1, "TPMode": 0, "RMIMotionStatus": 0, "ProgramStatus": 0}
            elif name == "FRC_ReadJointAngles":
                q = joints_deg(self.controller.joint_positions_rad())
                out["JointAngle"] = {f"J{i + 1}": float(q[i]) for i in range(6)}
            elif name == "FRC_ReadCartesianPosition":
                T = self.chain.fk(self.controller.joint_positions_rad())
                out["Position"] = dict(zip(_WPR, map(float, pose_to_xyzwpr(T)), strict=True))
            return out
        name = req.get("Instruction", "")
        ack: dict[str, Any] = {
            "Instruction": name,
            "SequenceID": req.get("SequenceID"),
            "ErrorID": 0,
        }
        if not self.initialized:
            ack["ErrorID"] = NOT_INITIALIZED_ERROR_ID
        elif name == "FRC_JointMotionJRep":
            a = req["JointAngle"]
            self.controller.set_joint_positions_rad(joints_rad([a[f"J{i}"] for i in range(1, 7)]))
        elif name == "FRC_LinearMotion":
            p = req["Position"]
            T = xyzwpr_to_pose([p[k] for k in _WPR])
            ik = solve_ik(self.chain, T, self.controller.joint_positions_rad())
            if ik.converged:
                self.controller.set_joint_positions_rad(ik.q)
            else:
                ack["ErrorID"] = UNREACHABLE_ERROR_ID
        elif name == "FRC_Call" and req.get("ProgramName") == STREAM_PROGRAM:
            self.controller.launch_program()
        return ack
