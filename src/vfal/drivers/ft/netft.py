"""ATI Net F/T over RDT (Raw Data Transfer, UDP port 49152); its fake is in
:mod:`vfal.drivers.fakes.netft`.

RDT, as ATI publishes it (Net F/T manual, "RDT interface"), all fields big-endian:

* request, 8 bytes: u16 ``command_header`` = 0x1234, u16 ``command`` (0x0000 stop streaming,
  0x0002 start real-time streaming, 0x0003 buffered, 0x0042 set software bias), u32
  ``sample_count`` (0 = until stopped);
* record, 36 bytes: u32 ``rdt_sequence``, u32 ``ft_sequence``, u32 ``status`` (0 = healthy),
  i32 Fx Fy Fz Tx Ty Tz in counts; force = counts / counts_per_force, torque = counts /
  counts_per_torque (the calibration's figures, shown on the sensor's web page; 1e6 for N and
  N m on a default calibration).

The driver zeroes in software (:class:`~vfal.drivers.ft.base.BiasedWrenchBuffer`), not with
0x0042, so that both F/T sources zero the same way. A record with a non-zero status word is a
sensor fault (saturation, failed gauge, ...): it is dropped and counted, never delivered.

Sequence numbers: ``rdt_sequence`` counts the records the sensor sent, one per record, so a
jump in it is records lost on the way (``lost_records``) and a step back is a late or
duplicated datagram (dropped, ``stale_records``); ``ft_sequence`` counts the sensor's internal
samples (7000 Hz on a Net F/T), so it advances by the internal rate over the RDT rate per record
and says nothing about losses.

Calibration: the counts per force and per torque belong to the sensor's active calibration,
which it serves over HTTP as ``/netftapi2.xml`` (``cfgcpf``, ``cfgcpt``, and the units
``scfgfu``, ``scfgtu``). ``start()`` reads them from there (``read_calibration``, the default):
a cell file that names counts must agree with the sensor, and units other than N and N m are
refused, since a wrong count silently rescales every force and the force abort with it.
"""

from __future__ import annotations

import socket
import struct
import threading
import urllib.request
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from vfal.config import StrictModel
from vfal.drivers.addresses import IPLiteral
from vfal.drivers.ft.base import BiasedWrenchBuffer
from vfal.drivers.ft.mounting import SensorMounting
from vfal.drivers.realtime_clock import MonotonicClock
from vfal.interfaces import Clock
from vfal.spatial import Wrench

FloatArray = NDArray[np.float64]

RDT_PORT = 49152
HTTP_PORT = 80
CALIBRATION_PATH = "/netftapi2.xml"
SI_FORCE_UNITS = ("N",)
SI_TORQUE_UNITS = ("Nm", "N-m", "N m")
RDT_HEADER = 0x1234
CMD_STOP = 0x0000
CMD_START_REALTIME = 0x0002
CMD_START_BUFFERED = 0x0003
CMD_SET_SOFTWARE_BIAS = 0x0042

_REQUEST = struct.Struct(">HHI")
_RECORD = struct.Struct(">III6i")
RECORD_SIZE = _RECORD.size  # 36


class NetFTError(RuntimeError):
    """The sensor did not answer, or answered garbage."""


@dataclass(frozen=True)
class RDTRecord:
    """One RDT record, counts as sent.

    Attributes:
        rdt_sequence: Increments per record sent.
        ft_sequence: Increments per internal sample (gaps: samples not sent).
        status: Sensor status word; 0 when healthy.
        counts: (6,) int Fx Fy Fz Tx Ty Tz [counts].
    """

    rdt_sequence: int
    ft_sequence: int
    status: int
    counts: tuple[int, int, int, int, int, int]

    def to_bytes(self) -> bytes:
        return _RECORD.pack(self.rdt_sequence, self.ft_sequence, self.status, *self.counts)

    @staticmethod
    def from_bytes(data: bytes) -> RDTRecord:
        if len(data) != RECORD_SIZE:
            raise NetFTError(f"RDT record: expected {RECORD_SIZE} bytes, got {len(data)}")
        v = _RECORD.unpack(data)
        return RDTRecord(v[0], v[1], v[2], _six_ints(v[3:9]))

    def wrench(self, counts_per_force: float, counts_per_torque: float) -> FloatArray:
        """(6,) [N, N m] in the sensor frame."""
        c = np.asarray(self.counts, dtype=np.float64)
        return np.concatenate([c[:3] / counts_per_force, c[3:] / counts_per_torque])


def _six_ints(values: object) -> tuple[int, int, int, int, int, int]:
    a = [int(x) for x in np.asarray(values).reshape(6)]
    return (a[0], a[1], a[2], a[3], a[4], a[5])


def rdt_request(command: int, sample_count: int = 0) -> bytes:
    return _REQUEST.pack(RDT_HEADER, command, sample_count)


def parse_rdt_request(data: bytes) -> tuple[int, int]:
    """(command, sample_count) of a request; raises :class:`NetFTError` if malformed."""
    if len(data) != _REQUEST.size:
        raise NetFTError(f"RDT request: expected {_REQUEST.size} bytes, got {len(data)}")
    header, command, count = _REQUEST.unpack(data)
    if header != RDT_HEADER:
        raise NetFTError(f"RDT request: header {header:#06x} is not {RDT_HEADER:#06x}")
    return command, count


@dataclass(frozen=True)
class NetFTCalibration:
    """What a sensor's ``/netftapi2.xml`` says of its active calibration."""

    counts_per_force: float
    counts_per_torque: float
    force_unit: str
    torque_unit: str


def parse_calibration_xml(text: str | bytes) -> NetFTCalibration:
    """The calibration fields of a ``netftapi2.xml`` document (raises NetFTError)."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise NetFTError(f"netftapi2.xml is not XML: {e}") from None
    fields = {el.tag.rsplit("}", 1)[-1].lower(): (el.text or "").strip() for el in root.iter()}
    try:
        cpf, cpt = float(fields["cfgcpf"]), float(fields["cfgcpt"])
    except (KeyError, ValueError):
        raise NetFTError(
            "netftapi2.xml: no numeric cfgcpf / cfgcpt (counts per force, torque)"
        ) from None
    if not (cpf > 0 and cpt > 0):
        raise NetFTError(f"netftapi2.xml: counts per force {cpf} and torque {cpt} must be > 0")
    return NetFTCalibration(cpf, cpt, fields.get("scfgfu", ""), fields.get("scfgtu", ""))


def fetch_calibration(host: str, port: int = HTTP_PORT, timeout_s: float = 2.0) -> NetFTCalibration:
    """GET ``http://host:port/netftapi2.xml`` and parse it (raises NetFTError)."""
    where = f"[{host}]" if ":" in host else host  # an IPv6 literal is bracketed in a URL
    url = f"http://{where}:{port}{CALIBRATION_PATH}"
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as reply:
            text = reply.read()
    except (OSError, ValueError) as e:
        raise NetFTError(f"could not read the calibration at {url}: {e}") from None
    return parse_calibration_xml(text)


class NetFTConfig(StrictModel):
    """Net F/T settings.

    Attributes:
        host: Sensor IP address (a literal; no name lookup).
        port: RDT UDP port.
        counts_per_force: Calibration counts per N; None: the sensor's (``read_calibration``).
        counts_per_torque: Calibration counts per N m; None: the sensor's.
        read_calibration: Read the counts and units from the sensor's ``/netftapi2.xml`` at
            start; given counts must then agree with the sensor's (to 1 ppm).
        http_port: The sensor's web server port.
        sample_rate_hz: RDT output rate set on the sensor's web page [Hz].
        reply_timeout_s: Wait for the first record after the start request [s].
        start_attempts: Start requests sent within ``reply_timeout_s`` (a lost request is
            sent again) [-].
    """

    host: IPLiteral
    port: int = Field(default=RDT_PORT, ge=1, le=65535)
    counts_per_force: float | None = Field(default=None, gt=0.0)
    counts_per_torque: float | None = Field(default=None, gt=0.0)
    read_calibration: bool = True
    http_port: int = Field(default=HTTP_PORT, ge=1, le=65535)
    sample_rate_hz: float = Field(default=1000.0, gt=0.0, le=7000.0)
    reply_timeout_s: float = Field(default=0.5, gt=0.0, le=10.0)
    start_attempts: int = Field(default=5, ge=1, le=100)

    @model_validator(mode="after")
    def _counts_known(self) -> NetFTConfig:
        if not self.read_calibration and (
            self.counts_per_force is None or self.counts_per_torque is None
        ):
            raise ValueError(
                "read_calibration False needs counts_per_force and counts_per_torque "
                f"(got {self.counts_per_force}, {self.counts_per_torque})"
            )
        return self


class NetFTSensor:
    """Implements :class:`vfal.interfaces.WrenchSource` for an ATI Net F/T.

    ``start()`` reads the sensor's calibration (``read_calibration``), sends the start request,
    again up to ``start_attempts`` times, and waits for the first record (raising
    :class:`NetFTError` if none comes); a thread then receives records; ``close()`` sends the
    stop request. Only ``config.host`` is ever sent to: its RDT port and its web server.
    """

    def __init__(
        self,
        config: NetFTConfig,
        mounting: SensorMounting,
        clock: Clock | None = None,
        zero_window: int = 25,
    ) -> None:
        self.config = config
        self._clock: Clock = clock if clock is not None else MonotonicClock()
        self._buffer = BiasedWrenchBuffer(mounting, zero_window)
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.records = 0
        self.status_errors = 0
        self.malformed = 0
        self.lost_records = 0
        self.stale_records = 0
        self._last_rdt_seq: int | None = None
        self.calibration: NetFTCalibration | None = None
        self._cpf = config.counts_per_force or 0.0
        self._cpt = config.counts_per_torque or 0.0

    @property
    def sample_rate_hz(self) -> float:
        return self.config.sample_rate_hz

    def _check_calibration(self) -> None:
        cfg = self.config
        # An HTTP round trip to the sensor's small web server: at least 1 s, however short the
        # RDT reply timeout is.
        cal = fetch_calibration(cfg.host, cfg.http_port, timeout_s=max(1.0, cfg.reply_timeout_s))
        if cal.force_unit not in SI_FORCE_UNITS or cal.torque_unit not in SI_TORQUE_UNITS:
            raise NetFTError(
                f"the sensor's calibration reports force in {cal.force_unit!r} and torque in "
                f"{cal.torque_unit!r}: set N and N m on its configuration page"
            )
        for name, given, actual in (
            ("counts_per_force", cfg.counts_per_force, cal.counts_per_force),
            ("counts_per_torque", cfg.counts_per_torque, cal.counts_per_torque),
        ):
            if given is not None and abs(given - actual) > 1e-6 * actual:
                raise NetFTError(
                    f"ft.{name}: the cell file says {given:g}, the sensor's active calibration "
                    f"{actual:g}: remove the field (the sensor's is used) or fix it"
                )
        self.calibration = cal
        self._cpf, self._cpt = cal.counts_per_force, cal.counts_per_torque

    def start(self) -> None:
        cfg = self.config
        if cfg.read_calibration:
            self._check_calibration()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.connect((cfg.host, cfg.port))
        self._sock = sock
        # ATI's drivers repeat the start request: a UDP request can be lost like any datagram.
        sock.settimeout(cfg.reply_timeout_s / cfg.start_attempts)
        first = None
        for _ in range(cfg.start_attempts):
            try:
                sock.send(rdt_request(CMD_START_REALTIME, 0))
                first = sock.recv(64)
                break
            except (TimeoutError, ConnectionRefusedError):
                continue
        if first is None:
            sock.close()
            self._sock = None
            raise NetFTError(
                f"no RDT record from {cfg.host}:{cfg.port} within {cfg.reply_timeout_s} s "
                f"({cfg.start_attempts} start requests): wrong address, or RDT disabled on the "
                "sensor"
            )
        self._on_datagram(first)
        sock.settimeout(0.05)
        self._thread = threading.Thread(target=self._run, name="netft-rx", daemon=True)
        self._thread.start()

    def read(self) -> list[Wrench]:
        return self._buffer.drain()

    @property
    def bias_sensor(self) -> FloatArray:
        """The zeroing bias, (6,) raw sensor units in the sensor frame [N, N m]."""
        return self._buffer.bias_sensor

    def zero(self) -> None:
        self._buffer.zero()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._sock is not None:
            try:
                self._sock.send(rdt_request(CMD_STOP, 0))
            except OSError:
                pass
            self._sock.close()
            self._sock = None

    def __enter__(self) -> NetFTSensor:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        assert self._sock is not None
        while not self._stop.is_set():
            try:
                data = self._sock.recv(64)
            except (TimeoutError, ConnectionRefusedError):
                continue
            except OSError:
                return
            self._on_datagram(data)

    def _on_datagram(self, data: bytes) -> None:
        try:
            rec = RDTRecord.from_bytes(data)
        except NetFTError:
            self.malformed += 1
            return
        last = self._last_rdt_seq
        if last is not None:
            step = (rec.rdt_sequence - last) & 0xFFFFFFFF  # u32 wraps
            if step == 0 or step >= 0x80000000:
                self.stale_records += 1  # a duplicate, or older than one already delivered
                return
            self.lost_records += step - 1
        self._last_rdt_seq = rec.rdt_sequence
        self.records += 1
        if rec.status != 0:
            self.status_errors += 1
            return
        w = rec.wrench(self._cpf, self._cpt)
        self._buffer.push(self._clock.now_s(), w)
