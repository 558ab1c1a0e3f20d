"""F/T sources: the sensor-to-tool transform, RDT bytes, the Net F/T driver against a fake
sensor, the Stream Motion type-204 source, zeroing."""

from __future__ import annotations

import itertools
import struct
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vfal.drivers.fakes.fanuc import FakeController, FakeControllerConfig
from vfal.drivers.fakes.netft import FakeNetFT
from vfal.drivers.fanuc.stream_motion.client import StreamMotionClient, StreamMotionConfig
from vfal.drivers.ft import (
    NetFTConfig,
    NetFTError,
    NetFTSensor,
    NoSampleError,
    RDTRecord,
    SensorMounting,
    StreamMotionWrenchSource,
)
from vfal.drivers.ft.netft import CMD_START_REALTIME, CMD_STOP, parse_rdt_request, rdt_request
from vfal.interfaces import WrenchSource
from vfal.kinematics import Chain
from vfal.spatial import Pose

# The sensor 0.15 m behind the TCP (toward the flange), its axes turned 180 deg about x:
# z_sensor = -z_tool, y_sensor = -y_tool.
MOUNT = SensorMounting(Pose(np.array([0.0, 0.0, -0.15]), np.diag([1.0, -1.0, -1.0])))

# A contact at the TCP: the hole's floor pushes back (Fz < 0, the convention) and a wall on the
# tool's +x side pushes back (Fx < 0), with no torque about the TCP. Worked by hand, the sensor
# reads F_s = R^T F = (-5, 0, 10) and, about its own origin, T = r x F with r = TCP - sensor =
# (0, 0, 0.15): (0, -0.75, 0) in the tool frame, (0, 0.75, 0) in the sensor frame.
WRENCH_TOOL = np.array([-5.0, 0.0, -10.0, 0.0, 0.0, 0.0])
WRENCH_SENSOR = np.array([-5.0, 0.0, 10.0, 0.0, 0.75, 0.0])


def test_mounting_transform_worked_example() -> None:
    # 1e-12: float rounding of a rotation and a cross product on O(10) numbers.
    np.testing.assert_allclose(MOUNT.to_tool(WRENCH_SENSOR), WRENCH_TOOL, atol=1e-12)


def test_mounting_sign_flips_everything() -> None:
    flipped = SensorMounting(MOUNT.T_tool_sensor, sign=-1.0)
    np.testing.assert_allclose(flipped.to_tool(-WRENCH_SENSOR), WRENCH_TOOL, atol=1e-12)
    with pytest.raises(ValueError, match="sign"):
        SensorMounting(Pose.identity(), sign=0.5)


def test_mounting_to_sensor_inverts_to_tool() -> None:
    # The worked example backwards, and random mountings both ways round (1e-12: float
    # rounding of two rotations and two cross products on O(10) numbers).
    np.testing.assert_allclose(MOUNT.to_sensor(WRENCH_TOOL), WRENCH_SENSOR, atol=1e-12)
    rng = np.random.default_rng(1)
    for sign in (1.0, -1.0):
        T_ts = Pose(rng.normal(size=3) * 0.1, Rotation.random(random_state=rng).as_matrix())
        m = SensorMounting(T_ts, sign)
        w = rng.normal(size=6) * 10.0
        np.testing.assert_allclose(m.to_tool(m.to_sensor(w)), w, atol=1e-12)


def test_mounting_is_a_rigid_change_of_frame() -> None:
    """Power is frame-invariant: F.v + T.w is the same in both frames for a rigid motion."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        T_ts = Pose(rng.normal(size=3) * 0.1, Rotation.random(random_state=rng).as_matrix())
        m = SensorMounting(T_ts)
        w_s = rng.normal(size=6)
        tw_tool = rng.normal(size=6)  # [v at TCP, w] in the tool frame
        w = tw_tool[3:]
        v_sensor_origin = tw_tool[:3] + np.cross(w, T_ts.position_m)
        R = T_ts.rotation
        tw_s = np.concatenate([R.T @ v_sensor_origin, R.T @ w])
        # 1e-12: float rounding of a handful of products.
        assert abs(m.to_tool(w_s) @ tw_tool - w_s @ tw_s) < 1e-12


def test_rdt_bytes_against_hand_built_layout() -> None:
    assert rdt_request(CMD_START_REALTIME, 0) == b"\x12\x34\x00\x02\x00\x00\x00\x00"
    assert parse_rdt_request(struct.pack(">HHI", 0x1234, 0, 5)) == (CMD_STOP, 5)
    raw = struct.pack(">III6i", 7, 9, 0, 1_500_000, -2_000_000, 0, 250_000, 0, -1)
    rec = RDTRecord.from_bytes(raw)
    assert (rec.rdt_sequence, rec.ft_sequence, rec.status) == (7, 9, 0)
    np.testing.assert_allclose(  # 1e-12 relative: one float division
        rec.wrench(1_000_000, 500_000), [1.5, -2.0, 0.0, 0.5, 0.0, -2e-6], rtol=1e-12
    )
    assert rec.to_bytes() == raw
    with pytest.raises(NetFTError):
        RDTRecord.from_bytes(raw[:-1])
    with pytest.raises(NetFTError, match="header"):
        parse_rdt_request(struct.pack(">HHI", 0x4321, 2, 0))


def wait_for(source: WrenchSource, n: int, timeout_s: float = 2.0) -> list:
    out: list = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        out += source.read()
        time.sleep(0.005)
    return out


def test_netft_session_scales_transforms_and_zeroes() -> None:
    bias = np.array([0.3, -0.2, 1.0, 0.01, 0.0, -0.02])  # sensor offset before zeroing
    load = {"on": False}

    def model(t: float) -> np.ndarray:
        return bias + (WRENCH_SENSOR if load["on"] else 0.0)

    with FakeNetFT(model, rate_hz=500.0, counts_per_force=1e6, counts_per_torque=1e6) as fake:
        cfg = fake.config(sample_rate_hz=500.0)
        with NetFTSensor(cfg, MOUNT) as sensor:
            assert isinstance(sensor, WrenchSource)
            samples = wait_for(sensor, 50)
            assert len(samples) >= 50
            # Before zeroing the bias shows, transformed; 1e-6: counts are integers at 1e6/N.
            np.testing.assert_allclose(samples[-1].wrench_tool, MOUNT.to_tool(bias), atol=1e-6)
            sensor.zero()
            load["on"] = True
            time.sleep(0.05)
            sensor.read()
            samples = wait_for(sensor, 10)
            # 1e-5: integer counts at 1e6 per unit, and the bias mean over 25 such samples.
            np.testing.assert_allclose(samples[-1].wrench_tool, WRENCH_TOOL, atol=1e-5)
            assert all(b.time_s >= a.time_s for a, b in itertools.pairwise(samples))
            assert sensor.status_errors == 0 and sensor.malformed == 0
    assert fake.requests[0] == (CMD_START_REALTIME, 0) and fake.requests[-1][0] == CMD_STOP


def test_netft_status_fault_drops_samples() -> None:
    with FakeNetFT(lambda t: np.zeros(6), rate_hz=500.0, status_fault_at_s=0.1) as fake:
        cfg = fake.config()
        with NetFTSensor(cfg, MOUNT) as sensor:
            time.sleep(0.3)
            got = sensor.read()
            assert sensor.status_errors > 0
            # Only the healthy 0.1 s worth came through (500 Hz): 60 allows for timing slack.
            assert 0 < len(got) <= 60


def test_netft_unreachable_is_a_clear_error() -> None:
    with FakeNetFT(lambda t: np.zeros(6)) as fake:
        port = fake.port
    cfg = NetFTConfig(
        host="127.0.0.1", port=port, reply_timeout_s=0.1, read_calibration=False,
        counts_per_force=1e6, counts_per_torque=1e6,
    )  # fmt: skip
    sensor = NetFTSensor(cfg, MOUNT)
    with pytest.raises(NetFTError, match=f"127.0.0.1:{port}"):
        sensor.start()


def test_zero_without_samples_raises() -> None:
    sensor = NetFTSensor(NetFTConfig(host="127.0.0.1"), MOUNT)
    with pytest.raises(NoSampleError):
        sensor.zero()


def test_stream_motion_force_source(chain: Chain) -> None:
    offset = np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
    cfg = FakeControllerConfig(
        protocol_version=4, force_in_status=True, wrench_model=lambda T: WRENCH_SENSOR + offset
    )
    with FakeController(cfg) as fake:
        client = StreamMotionClient(
            # The protocol's deepest buffer (9 commands, 72 ms), as the session tests use: this
            # test is about force data, and must not fail on a 2-core machine's scheduling.
            StreamMotionConfig(host="127.0.0.1", port=fake.port, request_force=True, start_move=9),
            chain,
        )
        client.connect()
        client.start()
        source = StreamMotionWrenchSource(client, MOUNT)
        assert isinstance(source, WrenchSource) and source.sample_rate_hz == pytest.approx(125.0)
        got = wait_for(source, 10)
        # 1e-5: the status carries f32 (7 significant digits on ~10 N).
        np.testing.assert_allclose(
            got[-1].wrench_tool, MOUNT.to_tool(WRENCH_SENSOR + offset), atol=1e-5
        )
        source.zero()  # the constant reading becomes the bias
        got = wait_for(source, 5)
        np.testing.assert_allclose(got[-1].wrench_tool, np.zeros(6), atol=1e-5)  # f32, as above
        client.stop()
        client.close()
        assert fake.alarms == []


def test_netft_counts_come_from_the_sensors_calibration() -> None:
    """The sensor serves counts of 2e5 / 4e6: the driver scales by them, not by the 1e6
    default, and a cell value that disagrees is refused before streaming starts."""
    load = np.array([2.0, -1.0, 5.0, 0.2, 0.1, -0.3])
    with FakeNetFT(
        lambda t: load, rate_hz=500.0, counts_per_force=2e5, counts_per_torque=4e6
    ) as fake:
        with NetFTSensor(fake.config(), MOUNT) as sensor:
            got = wait_for(sensor, 5)
            assert sensor.calibration is not None
            assert sensor.calibration.counts_per_force == 2e5
            # Integer counts at 2e5 per N: 5e-6 N of rounding.
            np.testing.assert_allclose(got[-1].wrench_tool, MOUNT.to_tool(load), atol=1e-5)
        with pytest.raises(NetFTError, match=r"ft.counts_per_force: the cell file says 1e\+06"):
            NetFTSensor(fake.config(counts_per_force=1e6), MOUNT).start()
        time.sleep(0.05)
    # Refused before any RDT request: the one start is the first sensor's.
    assert [r for r in fake.requests if r[0] == CMD_START_REALTIME] == [(CMD_START_REALTIME, 0)]


def test_netft_refuses_non_si_units() -> None:
    with FakeNetFT(lambda t: np.zeros(6), force_unit="lbf", torque_unit="lbf-in") as fake:
        with pytest.raises(NetFTError, match=r"'lbf'.*N and N m"):
            NetFTSensor(fake.config(), MOUNT).start()


def test_netft_start_request_is_sent_again_when_lost() -> None:
    with FakeNetFT(lambda t: np.zeros(6), rate_hz=500.0, ignore_starts=2) as fake:
        with NetFTSensor(fake.config(reply_timeout_s=1.0, start_attempts=5), MOUNT) as sensor:
            assert wait_for(sensor, 5)
        starts = [r for r in fake.requests if r[0] == CMD_START_REALTIME]
        assert len(starts) >= 3  # two ignored, the third answered


def test_netft_counts_lost_records_on_rdt_sequence_not_ft_sequence() -> None:
    """The fake advances ft_sequence by 7000 / 500 = 14 per record, as a real sensor's internal
    counter does, and drops every 10th record: only the dropped ones count as lost."""
    with FakeNetFT(lambda t: np.zeros(6), rate_hz=500.0, drop_every=10) as fake:
        with NetFTSensor(fake.config(), MOUNT) as sensor:
            time.sleep(0.4)
            received, lost, last = sensor.records, sensor.lost_records, sensor._last_rdt_seq
        dropped = fake.dropped
    # Every record from the first (sequence 0) to the last received was received or lost, and
    # the lost ones are the fake's drops (the last drop may come after the last record read).
    assert last is not None and received + lost == last + 1
    assert lost > 0 and dropped - 1 <= lost <= dropped
    assert sensor.stale_records == 0


def test_netft_drops_late_and_duplicated_records() -> None:
    sensor = NetFTSensor(
        NetFTConfig(host="127.0.0.1", read_calibration=False, counts_per_force=1e6,
                    counts_per_torque=1e6),
        MOUNT,
    )  # fmt: skip
    for seq in (0, 1, 3, 2, 3, 4):
        sensor._on_datagram(RDTRecord(seq, 14 * seq, 0, (0, 0, 0, 0, 0, 0)).to_bytes())
    # 0, 1, 3 (2 lost), then 2 (late) and 3 (duplicate) dropped, then 4.
    assert sensor.records == 4 and sensor.lost_records == 1 and sensor.stale_records == 2
    assert len(sensor.read()) == 4
