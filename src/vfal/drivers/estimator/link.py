"""The receiver's end of the external estimator protocol (:mod:`.protocol`): a UDP socket
connected to the estimator's address, PINGs on a period (subscription and clock
exchange, :mod:`.clock_sync`), and every POSE checked before it is handed on.

A POSE is dropped, counted by reason, and never reaches the controller when
(:func:`check_pose`): its header or size is wrong (``size``, ``magic``, ``version``,
``type``), a number is not finite (``not_finite``), its confidence is outside [0, 1]
(``confidence_range``), its quaternion is not unit within ``quaternion_norm_tolerance``
(``quaternion_norm``, unless LOST), no clock exchange has completed yet (``unsynced``), its
capture time on the receiver's clock is later than its arrival beyond the clock's uncertainty
and ``future_tolerance_s`` (``future``) or earlier than ``max_age_s`` before it (``too_old``),
or its sequence is not after the last one accepted (``out_of_order``: a duplicated or
reordered datagram).
"""

from __future__ import annotations

import socket
import threading
from collections import Counter, deque
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from vfal.config import StrictModel
from vfal.drivers.addresses import IPLiteral
from vfal.drivers.estimator import protocol as proto
from vfal.drivers.estimator.clock_sync import ClockSync, sample
from vfal.drivers.socket_thread import SocketThread
from vfal.interfaces import Clock

ESTIMATOR_PORT = 60600
"""The protocol's default UDP port (the server's)."""
SEQUENCE_HALF = 1 << 31


class EstimatorLinkConfig(StrictModel):
    """Where the estimator is and what the receiver accepts from it.

    Attributes:
        host: The estimator's IP address (the only one PINGs go to and POSEs come from).
        port: Its UDP port.
        sync_period_s: Time between PINGs [s]: each refreshes the subscription and the clock
            offset; 0.5 s keeps a 50 ppm drift between two hosts' clocks under 25 us.
        sync_window: Recent exchanges the offset is taken from (the smallest round trip).
        max_age_s: A POSE captured longer than this before it arrives is dropped [s]
            (the cell file's largest accepted vision latency).
        future_tolerance_s: Slack beyond the clock's uncertainty before a capture time after
            the arrival counts as in the future [s] (timer resolution, 1 ms).
        quaternion_norm_tolerance: Largest | |q| - 1 | accepted; the receiver renormalises
            within it (float32 round trips of a unit quaternion stay under 1e-6).
        min_confidence: A POSE below this confidence is handed on as lost.
        recv_timeout_s: Longest the receive thread blocks before checking for a PING due [s].
    """

    host: IPLiteral = "127.0.0.1"
    port: int = Field(default=ESTIMATOR_PORT, ge=1, le=65535)
    sync_period_s: float = Field(default=0.5, gt=0.0, le=10.0)
    sync_window: int = Field(default=8, ge=1, le=256)
    max_age_s: float = Field(default=0.4, gt=0.0, le=2.0)
    future_tolerance_s: float = Field(default=0.001, ge=0.0, le=0.1)
    quaternion_norm_tolerance: float = Field(default=1e-3, gt=0.0, le=0.1)
    min_confidence: float = Field(default=0.5, ge=0.0, le=1.0)
    recv_timeout_s: float = Field(default=0.01, gt=0.0, le=1.0)


@dataclass(frozen=True)
class ReceivedPose:
    """A POSE that passed every check.

    Attributes:
        message: As sent (quaternion renormalised).
        capture_time_s: Its capture time on the receiver's clock [s].
        received_s: When it arrived, receiver clock [s].
        lost: LOST flagged, or confidence under ``min_confidence``.
    """

    message: proto.PoseMessage
    capture_time_s: float
    received_s: float
    lost: bool


def sequence_after(seq: int, last: int | None) -> bool:
    """``seq`` is later than ``last`` in 32-bit serial-number arithmetic (RFC 1982)."""
    if last is None:
        return True
    d = (seq - last) & 0xFFFFFFFF
    return 0 < d < SEQUENCE_HALF


def check_pose(
    msg: proto.PoseMessage,
    received_s: float,
    sync: ClockSync,
    last_sequence: int | None,
    cfg: EstimatorLinkConfig,
) -> ReceivedPose | str:
    """The checked pose, or the reason it is dropped (module docstring)."""
    if not proto.values_finite(msg):
        return "not_finite"
    if not 0.0 <= msg.confidence <= 1.0:
        return "confidence_range"
    norm = float(np.linalg.norm(msg.quat_wxyz))
    if not msg.lost and abs(norm - 1.0) > cfg.quaternion_norm_tolerance:
        return "quaternion_norm"
    if not sync.synced:
        return "unsynced"
    t_cap = sync.to_receiver_s(msg.capture_time_s)
    if t_cap > received_s + sync.uncertainty_s + cfg.future_tolerance_s:
        return "future"
    if received_s - t_cap > cfg.max_age_s:
        return "too_old"
    if not sequence_after(msg.sequence, last_sequence):
        return "out_of_order"
    lost = msg.lost or msg.confidence < cfg.min_confidence
    if not lost:
        q = msg.quat_wxyz / norm
        msg = proto.PoseMessage(
            msg.sequence, msg.capture_time_s, msg.position_m, q, msg.confidence, False
        )
    return ReceivedPose(msg, t_cap, received_s, lost)


class EstimatorLink(SocketThread):
    """The receive thread: PINGs every ``sync_period_s``, PONGs folded into the clock
    estimate, POSEs checked and queued in arrival order for :meth:`take`.

    Args:
        cfg: Address and acceptance rules.
        clock: The receiver's clock (the session's).
    """

    def __init__(self, cfg: EstimatorLinkConfig, clock: Clock) -> None:
        super().__init__("vfal-estimator")
        self.cfg = cfg
        self.clock = clock
        self.sync = ClockSync(cfg.sync_window)
        self.dropped: Counter[str] = Counter()
        self.received = 0
        self.accepted = 0
        self.pings_sent = 0
        self.pongs = 0
        self._pings: dict[int, float] = {}
        self._last_sequence: int | None = None
        self._queue: deque[ReceivedPose] = deque(maxlen=256)
        self._lock = threading.Lock()
        family = socket.AF_INET6 if ":" in cfg.host else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_DGRAM)

    def start(self) -> EstimatorLink:
        # Connected: the kernel delivers only datagrams from the estimator's address.
        self._sock.connect((self.cfg.host, self.cfg.port))
        self._sock.settimeout(self.cfg.recv_timeout_s)
        super().start()
        return self

    def wait_synced(self, timeout_s: float) -> bool:
        """Blocks until a clock exchange has completed, at most ``timeout_s`` [s]."""
        deadline = self.clock.now_s() + timeout_s
        while not self.sync.synced and self.clock.now_s() < deadline:
            self._stop.wait(0.005)
        return self.sync.synced

    def take(self) -> list[ReceivedPose]:
        """The checked poses received since the last call, in arrival order."""
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        return out

    def summary(self) -> dict[str, object]:
        s = self.sync
        return {
            "received": self.received,
            "accepted": self.accepted,
            "dropped": dict(self.dropped),
            "pings_sent": self.pings_sent,
            "pongs": self.pongs,
            "clock_offset_s": s.offset_s if s.synced else None,
            "clock_uncertainty_s": s.uncertainty_s if s.synced else None,
        }

    def _ping(self) -> None:
        seq = self.pings_sent
        t0 = self.clock.now_s()
        try:
            self._sock.send(proto.pack(proto.Ping(seq, t0)))
        except OSError:
            return  # nobody listening yet (ICMP refusal): the next period retries
        self.pings_sent += 1
        self._pings[seq & 0xFFFFFFFF] = t0
        if len(self._pings) > 4 * self.cfg.sync_window:
            self._pings.pop(next(iter(self._pings)))

    def _serve(self) -> None:
        next_ping = self.clock.now_s()
        while not self._stop.is_set():
            if self.clock.now_s() >= next_ping:
                self._ping()
                next_ping += self.cfg.sync_period_s
            try:
                data = self._sock.recv(2048)
            except (TimeoutError, ConnectionRefusedError):
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            self._handle(data, self.clock.now_s())

    def _handle(self, data: bytes, t_s: float) -> None:
        try:
            msg = proto.unpack(data)
        except proto.ProtocolError as e:
            self.received += 1
            self.dropped[e.reason] += 1
            return
        if isinstance(msg, proto.Pong):
            t0 = self._pings.pop(msg.sequence, None)
            # Only the echo of a PING this link sent, with its own t0, counts as an exchange.
            if t0 is not None and t0 == msg.t0_s:
                self.pongs += 1
                self.sync = self.sync.add(sample(msg.t0_s, msg.t1_s, msg.t2_s, t_s))
            return
        if not isinstance(msg, proto.PoseMessage):
            return  # a PING sent to the receiver: not its role
        self.received += 1
        r = check_pose(msg, t_s, self.sync, self._last_sequence, self.cfg)
        if isinstance(r, str):
            self.dropped[r] += 1
            return
        self._last_sequence = msg.sequence
        self.accepted += 1
        with self._lock:
            self._queue.append(r)
