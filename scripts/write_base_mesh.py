"""Writes the simulated base's CAD mesh (its box geoms, one closed shell per box) as a mesh file.

Every built-in scenario has the same base. The file shipped as ``src/vfal/data/base.stl`` (used
by ``examples/cell_replay.yaml``) is regenerated with::

    MUJOCO_GL=egl python scripts/write_base_mesh.py --out src/vfal/data/base.stl

Coordinates are the base body's frame in metres; the hole frame is not in the file (a cell
file gives it: ``vision.T_object_hole``; for the simulated base, the printed pose).
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial.transform import Rotation

from vfal.perception.cad_mesh import write_box_mesh
from vfal.runtime.sim_perception import sim_base_cad_model
from vfal.scenario import load_scenario
from vfal.sim.cell import SimCell


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="1d", help="Built-in scenario name or a YAML file.")
    ap.add_argument("--out", required=True, help="Mesh file to write (.stl, .obj or .ply).")
    args = ap.parse_args()
    cell = SimCell(load_scenario(args.scenario), seed=0)
    cad = sim_base_cad_model(cell.model)
    path = write_box_mesh(cad.boxes, args.out)
    T = cad.T_object_hole
    rpy = Rotation.from_matrix(T.rotation).as_euler("xyz", degrees=True)
    print(
        f"{path}: {len(cad.boxes)} boxes; T_object_hole xyz_m {T.position_m.tolist()}, "
        f"rpy_deg {np.round(rpy, 6).tolist()}"
    )


if __name__ == "__main__":
    main()
