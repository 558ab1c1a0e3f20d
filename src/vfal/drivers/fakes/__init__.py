"""Protocol-faithful fakes of the hardware, on loopback only: the FANUC controller (Stream
Motion) and its RMI server, and the ATI Net F/T. Tests, benchmarks and `vfal fake-controller`
use them; no production module imports them."""

from vfal.drivers.fakes.fanuc import FakeController, FakeControllerConfig, FaultInjection
from vfal.drivers.fakes.netft import FakeNetFT, calibration_xml
from vfal.drivers.fakes.rmi import FakeRMIServer

__all__ = [
    "FakeController",
    "FakeControllerConfig",
    "FakeNetFT",
    "FakeRMIServer",
    "FaultInjection",
    "calibration_xml",
]
