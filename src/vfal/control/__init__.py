"""The VFAL controller family (pure NumPy/SciPy; no MuJoCo, no drivers)."""

from vfal.control.lml import LinearForceModel

__all__ = ["LinearForceModel"]
