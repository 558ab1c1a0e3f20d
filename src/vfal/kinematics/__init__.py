"""Serial-chain kinematics of the CRX-10iA/L (pure NumPy)."""

from vfal.kinematics.chain import ArmSpec, Chain, IKResult, Kinematics, load_crx10ia_l, solve_ik

__all__ = ["ArmSpec", "Chain", "IKResult", "Kinematics", "load_crx10ia_l", "solve_ik"]
