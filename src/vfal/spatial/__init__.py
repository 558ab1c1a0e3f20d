"""Frames, poses and the project's one wrench convention."""

from vfal.spatial.pose import Pose, cross3, integrate_twist, pose_error
from vfal.spatial.wrench import WRENCH_CONVENTION, Wrench, average_wrench

__all__ = [
    "WRENCH_CONVENTION",
    "Pose",
    "Wrench",
    "average_wrench",
    "cross3",
    "integrate_twist",
    "pose_error",
]
