"""Perception: CAD-based RGB-D pose estimation and tracking, occlusion, and calibration.

Pure modules (NumPy, OpenCV, small_gicp): none imports MuJoCo or the simulator. The simulated
cell's side (the base's CAD model from its MuJoCo body, calibration in the simulated cell) is
:mod:`vfal.runtime.sim_perception` and :mod:`vfal.runtime.sim_calibration`.
"""

from vfal.perception.cad_estimator import CadEstimatorConfig, CadPoseEstimator
from vfal.perception.cad_mesh import CadMesh, CadMeshError, load_cad_mesh
from vfal.perception.cad_model import CadBox, CadModel, SurfaceModel
from vfal.perception.estimator import PoseEstimate, PoseEstimator, to_observation

__all__ = [
    "CadBox",
    "CadEstimatorConfig",
    "CadMesh",
    "CadMeshError",
    "CadModel",
    "CadPoseEstimator",
    "PoseEstimate",
    "PoseEstimator",
    "SurfaceModel",
    "load_cad_mesh",
    "to_observation",
]
