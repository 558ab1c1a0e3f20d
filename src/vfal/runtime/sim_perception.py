"""Perception in the simulated cell: the CAD model of the simulated base, built by perception
from the geometry the simulator reads off its model (the one place the two meet)."""

from __future__ import annotations

from vfal.perception.cad_model import CadModel, cad_model_of_boxes
from vfal.sim.base_geometry import MjModel, body_boxes


def sim_base_cad_model(
    model: MjModel, body: str = "base", hole_site: str = "hole", spacing_m: float = 0.002
) -> CadModel:
    """The CAD model of ``body`` (every geom a box) with the hole frame of ``hole_site``."""
    b = body_boxes(model, body, hole_site)
    return cad_model_of_boxes(b.half_sizes_m, b.T_body_boxes, b.T_body_site, spacing_m)
