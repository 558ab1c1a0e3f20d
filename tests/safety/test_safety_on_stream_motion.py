"""The safety layer is backend-agnostic: the same layer around the Stream Motion client."""

from __future__ import annotations

import numpy as np

from vfal.drivers.fakes.fanuc import FakeController
from vfal.drivers.fanuc.stream_motion.client import StreamMotionClient, StreamMotionConfig
from vfal.drivers.realtime_clock import MonotonicClock
from vfal.kinematics import Chain, load_crx10ia_l
from vfal.safety import SafetyConfig, SafetyLayer, SafetyState
from vfal.spatial import Pose

# 72 ms of command buffering (the protocol's most) instead of the default 24: the suite shares two
# CPU cores (pytest -n 2); see tests/drivers/test_stream_session.py.
TEST_START_MOVE = 9


def test_runtime_through_the_layer_on_the_fake_arm() -> None:
    chain = Chain(load_crx10ia_l(), Pose.identity())
    with FakeController() as fake:
        client = StreamMotionClient(
            StreamMotionConfig(host="127.0.0.1", port=fake.port, start_move=TEST_START_MOVE), chain
        )
        client.connect()
        client.start()
        layer = SafetyLayer(
            client, SafetyConfig(), chain=chain, q_seed_rad=client.joint_positions_rad()
        )
        T0 = layer.tool_state().T_base_tool
        far = Pose(T0.position_m + np.array([0.3, 0.0, 0.0]), T0.rotation)  # a greedy target
        clock = MonotonicClock()
        t0 = clock.now_s()
        for k in range(125):
            layer.command(far, np.zeros(6))
            clock.sleep_until(t0 + (k + 1) * 0.008)
        client.stop()
        client.close()
        assert layer.state is SafetyState.OK
        assert fake.alarms == []
        moved = np.linalg.norm(chain.fk(fake.joint_positions_rad()).position_m - T0.position_m)
        # At most 0.25 m/s for 1 s, and clearly moving toward the target (0.05 m: the layer's
        # acceleration ramp, the client's tracker lag and start_move buffering).
        assert 0.05 < moved < 0.25
