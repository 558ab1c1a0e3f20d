"""A fake ATI Net F/T on 127.0.0.1: RDT over UDP and its calibration over HTTP."""

from __future__ import annotations

import http.server
import socket
import threading
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from vfal.drivers.ft.netft import (
    CALIBRATION_PATH,
    CMD_START_BUFFERED,
    CMD_START_REALTIME,
    CMD_STOP,
    NetFTConfig,
    NetFTError,
    RDTRecord,
    _six_ints,
    parse_rdt_request,
)

FloatArray = NDArray[np.float64]

SensorWrenchModel = Callable[[float], FloatArray]
"""Time since streaming started [s] -> (6,) sensor-frame wrench [N, N m]."""


def calibration_xml(
    counts_per_force: float,
    counts_per_torque: float,
    force_unit: str = "N",
    torque_unit: str = "Nm",
) -> str:
    """A ``netftapi2.xml`` document with the calibration fields a Net F/T serves."""
    return (
        '<?xml version="1.0"?><netft>'
        f"<cfgcpf>{counts_per_force:g}</cfgcpf><cfgcpt>{counts_per_torque:g}</cfgcpt>"
        f"<scfgfu>{force_unit}</scfgfu><scfgtu>{torque_unit}</scfgtu>"
        "<comrdte>1</comrdte></netft>"
    )


IDLE_WAIT_S = 0.05
"""Longest the serving thread sleeps in its socket between records or while idle [s]."""


class FakeNetFT:
    """A Net F/T on 127.0.0.1: answers RDT start/stop with records at ``rate_hz``, and serves
    its calibration as ``/netftapi2.xml`` on an HTTP port of its own (``http_port``).

    Faithful to the sensor's sequence numbers: ``rdt_sequence`` advances by one per record
    sent (a dropped record leaves a gap), ``ft_sequence`` by the internal rate over the RDT
    rate per record.

    Args:
        wrench_model: The load it reports (sensor frame).
        port, http_port: RDT (UDP) and calibration (HTTP) ports on 127.0.0.1 (0: any free).
        counts_per_force, counts_per_torque: Its calibration.
        force_unit, torque_unit: Its calibration's units (as ``scfgfu``, ``scfgtu``).
        status_fault_at_s: From then on, records carry a non-zero status word.
        ignore_starts: Start requests it ignores before it answers one (a lost request).
        drop_every: Drop every n-th record after sequencing it (lost on the way); 0: none.
        internal_rate_hz: The sensor's internal sample rate (7000 Hz on a Net F/T).
    """

    def __init__(
        self,
        wrench_model: SensorWrenchModel,
        *,
        port: int = 0,
        http_port: int = 0,
        rate_hz: float = 1000.0,
        counts_per_force: float = 1_000_000.0,
        counts_per_torque: float = 1_000_000.0,
        force_unit: str = "N",
        torque_unit: str = "Nm",
        status_fault_at_s: float | None = None,
        ignore_starts: int = 0,
        drop_every: int = 0,
        internal_rate_hz: float = 7000.0,
    ) -> None:
        self._model = wrench_model
        self._rate_hz = rate_hz
        self._cpf, self._cpt = counts_per_force, counts_per_torque
        self._fault_at = status_fault_at_s
        self._ignore_starts = ignore_starts
        self._drop_every = drop_every
        self._ft_per_record = max(1, round(internal_rate_hz / rate_hz))
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", port))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.requests: list[tuple[int, int]] = []
        self.dropped = 0
        body = calibration_xml(counts_per_force, counts_per_torque, force_unit, torque_unit)
        self.http_requests = 0
        fake = self

        class _Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                fake.http_requests += 1
                if self.path.split("?", 1)[0] != CALIBRATION_PATH:
                    self.send_error(404)
                    return
                data = body.encode()
                self.send_response(200)
                self.send_header("Content-Type", "text/xml")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args: object) -> None:
                pass

        self._http = http.server.ThreadingHTTPServer(("127.0.0.1", http_port), _Handler)
        self._http_thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        return int(self._sock.getsockname()[1])

    @property
    def http_port(self) -> int:
        return int(self._http.server_address[1])

    def config(self, **kw: object) -> NetFTConfig:
        """A :class:`NetFTConfig` that reaches this fake (RDT and HTTP ports)."""
        return NetFTConfig(host="127.0.0.1", port=self.port, http_port=self.http_port, **kw)

    def __enter__(self) -> FakeNetFT:
        self._thread = threading.Thread(target=self._serve, name="fake-netft", daemon=True)
        self._thread.start()
        self._http_thread = threading.Thread(
            target=self._http.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True
        )
        self._http_thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._http.shutdown()
        self._http.server_close()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        # Requests already in the socket's buffer (a client's stop sent just before this exit,
        # while the serving thread was descheduled) are recorded too: ``requests`` holds every
        # request sent before the fake closed, however the threads were scheduled.
        self._sock.setblocking(False)
        while True:
            try:
                data = self._sock.recv(64)
            except OSError:  # BlockingIOError: the buffer is empty
                break
            try:
                self.requests.append(parse_rdt_request(data))
            except NetFTError:
                pass
        self._sock.close()

    def _serve(self) -> None:
        peer: tuple[str, int] | None = None
        t0 = 0.0
        k = 0
        ignored = 0
        while not self._stop.is_set():
            # Sleeps in the socket until a request comes or the next record is due (never
            # longer than IDLE_WAIT_S, so that close() is seen): no polling between records.
            wait = IDLE_WAIT_S
            if peer is not None:
                wait = min(wait, t0 + k / self._rate_hz - time.monotonic())
            try:
                if wait > 0.0:
                    self._sock.settimeout(wait)
                else:
                    self._sock.setblocking(False)
                data, addr = self._sock.recvfrom(64)
                command, count = parse_rdt_request(data)
                self.requests.append((command, count))
                if command in (CMD_START_REALTIME, CMD_START_BUFFERED):
                    if ignored < self._ignore_starts:
                        ignored += 1
                    elif peer is None:
                        peer, t0, k = addr, time.monotonic(), 0
                elif command == CMD_STOP:
                    peer = None
            except (TimeoutError, BlockingIOError, NetFTError):
                pass
            if peer is None:
                continue
            now = time.monotonic()
            while t0 + k / self._rate_hz <= now:
                t = k / self._rate_hz
                w = np.asarray(self._model(t), dtype=np.float64)
                counts = np.concatenate([w[:3] * self._cpf, w[3:] * self._cpt])
                status = 0x80000000 if self._fault_at is not None and t >= self._fault_at else 0
                rec = RDTRecord(k, k * self._ft_per_record, status, _six_ints(np.rint(counts)))
                k += 1
                if self._drop_every and k % self._drop_every == 0:
                    self.dropped += 1
                    continue
                try:
                    self._sock.sendto(rec.to_bytes(), peer)
                except OSError:
                    peer = None
                    break
