"""The simulated base's geometry as a CAD file would give it: its box geoms and its hole frame,
read from the MuJoCo model as plain data (half extents and poses in the body frame).

Perception builds its CAD model from these (:func:`vfal.perception.cad_model.cad_model_of_boxes`)
without knowing the simulator; :func:`vfal.runtime.sim_perception.sim_base_cad_model` composes
the two.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from vfal.spatial import Pose

FloatArray = NDArray[np.float64]
MjModel = mujoco.MjModel  # the model type, for callers outside the simulator


@dataclass(frozen=True, eq=False)
class BodyBoxes:
    """One body's boxes and a site on it, in the body frame.

    Attributes:
        half_sizes_m: Each box's half extents along its own axes, (3,) [m].
        T_body_boxes: Each box's centre and axes in the body frame.
        T_body_site: The site's frame in the body frame (for the base: the hole, +z into it).
    """

    half_sizes_m: tuple[FloatArray, ...]
    T_body_boxes: tuple[Pose, ...]
    T_body_site: Pose


def body_boxes(model: mujoco.MjModel, body: str = "base", site: str = "hole") -> BodyBoxes:
    """The box geoms of ``body`` and the frame of ``site`` on it, in the body frame.

    Raises:
        ValueError: The body or the site is not in the model, the site is on another body, or
            one of the body's geoms is not a box.
    """
    bid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body))
    if bid < 0:
        raise ValueError(f"body '{body}' is not in the model")
    sizes, poses = [], []
    for g in np.flatnonzero(model.geom_bodyid == bid):
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX:
            raise ValueError(f"geom {g} of body '{body}' is not a box (type {model.geom_type[g]})")
        sizes.append(model.geom_size[g].copy())
        poses.append(Pose.from_position_quat_wxyz(model.geom_pos[g], model.geom_quat[g]))
    sid = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site))
    if sid < 0 or model.site_bodyid[sid] != bid:
        raise ValueError(f"site '{site}' is not on body '{body}'")
    T_site = Pose.from_position_quat_wxyz(model.site_pos[sid], model.site_quat[sid])
    return BodyBoxes(tuple(sizes), tuple(poses), T_site)
