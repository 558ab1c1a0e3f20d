"""The CAD model from a mesh file: the same surface, visibility and pose estimates as the box
model it was written from, and clear errors for files that cannot be used."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from vfal.perception.cad_estimator import CadPoseEstimator
from vfal.perception.cad_mesh import CadMeshError, box_triangles, load_cad_mesh, write_box_mesh
from vfal.perception.cad_model import CadBox, CadModel
from vfal.spatial import Pose

BASE_STL = Path(__file__).resolve().parents[2] / "src" / "vfal" / "data" / "base.stl"
SPACING_M = 0.002


def _boxes() -> tuple[CadBox, ...]:
    # As tests/perception/test_registration.py: a plate on an off-centre block.
    plate = CadBox(np.array([0.06, 0.06, 0.001]), Pose(np.array([0.0, 0.0, -0.001]), np.eye(3)))
    block = CadBox(np.array([0.02, 0.03, 0.03]), Pose(np.array([0.02, 0.0, -0.032]), np.eye(3)))
    return plate, block


def _nearest_m(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d, _ = cKDTree(b).query(a)
    return np.asarray(d)


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply"])
def test_a_mesh_of_boxes_samples_the_box_models_outer_surface(tmp_path: Path, suffix: str) -> None:
    boxes = _boxes()
    box = CadModel(boxes, Pose.identity(), SPACING_M)
    mesh = load_cad_mesh(write_box_mesh(boxes, tmp_path / f"m{suffix}"), Pose.identity())
    # Both sample the same faces on 2 mm grids (cell centres vs voxel-thinned points), so
    # every sample has one of the other model within a grid cell's half-diagonal (1.4 mm);
    # a sample on an inner face (the plate's underside over the block) would be >= 2 mm off.
    half_diagonal_m = SPACING_M * np.sqrt(2) / 2
    assert _nearest_m(mesh.points_m, box.points_m).max() < half_diagonal_m + 1e-6
    assert _nearest_m(box.points_m, mesh.points_m).max() < half_diagonal_m + 1e-6
    # The same density: one sample per 2 mm square, within the few per edge either keeps.
    assert len(mesh.points_m) == pytest.approx(len(box.points_m), rel=0.05)
    # Normals of nearest pairs agree (both are the faces' normals; at edges a pair may join
    # two faces, hence the median).
    _, j = cKDTree(box.points_m).query(mesh.points_m)
    cos = np.einsum("ij,ij->i", mesh.normals, box.normals[j])
    assert np.median(cos) == pytest.approx(1.0)
    assert mesh.radius_m == pytest.approx(box.radius_m, abs=half_diagonal_m)


def test_mesh_visibility_matches_the_box_models(tmp_path: Path) -> None:
    boxes = _boxes()
    box = CadModel(boxes, Pose.identity(), SPACING_M)
    mesh = load_cad_mesh(write_box_mesh(boxes, tmp_path / "m.stl"), Pose.identity())
    rng = np.random.default_rng(2)
    for _ in range(6):
        direction = rng.normal(size=3)
        direction[2] = -abs(direction[2]) - 0.2  # below the plate: the block hides some of it
        camera = 0.5 * direction / np.linalg.norm(direction)
        vb, vm = box.visible_points(camera), mesh.visible_points(camera)
        # The same visible surface: all but a few samples at silhouette edges (where the
        # grids differ by up to half a cell) lie within a half-diagonal of the other set.
        tol = SPACING_M * np.sqrt(2) / 2 + 1e-6
        assert np.mean(_nearest_m(vm, vb) < tol) > 0.98
        assert np.mean(_nearest_m(vb, vm) < tol) > 0.98
        assert len(vm) == pytest.approx(len(vb), rel=0.05)


def test_registration_on_a_mesh_gives_the_box_models_pose(tmp_path: Path) -> None:
    """The same measured cloud, from the same start: the two models' estimates agree."""
    boxes = _boxes()
    box = CadModel(boxes, Pose.identity(), SPACING_M)
    mesh = load_cad_mesh(write_box_mesh(boxes, tmp_path / "m.stl"), Pose.identity())
    T_true = Pose.from_position_rotvec([0.01, -0.05, 0.6], [2.3, 0.2, -0.1])
    pts_obj = box.visible_points(T_true.inverse().position_m)
    T0 = T_true @ Pose.from_position_rotvec([0.006, -0.005, 0.003], np.radians([3.0, -2.0, 1.5]))
    for seed in range(3, 6):
        rng = np.random.default_rng(seed)
        pts = T_true.apply(pts_obj) + rng.normal(0.0, 0.0005, pts_obj.shape)  # 0.5 mm noise
        fits = []
        for model in (box, mesh):
            est = CadPoseEstimator(model)
            fits.append(est._refine(pts, T0, est._visible_for(T0)))
        fb, fm = fits
        dp = np.linalg.norm(fb.T_camera_object.position_m - fm.T_camera_object.position_m)
        dR = fb.T_camera_object.rotation.T @ fm.T_camera_object.rotation
        ang = np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
        # Each model's estimate is within 0.3 mm of the truth on these draws
        # (test_registration.py); the two differ only by their sample grids' offsets,
        # averaged over thousands of points: 0.2 mm and 0.2 deg bound that with margin.
        assert dp < 2e-4 and ang < 0.2
        assert fm.score > 0.95
        assert np.linalg.norm(fm.T_camera_object.position_m - T_true.position_m) < 3e-4


def test_the_shipped_base_mesh_is_the_simulated_bases_boxes() -> None:
    """src/vfal/data/base.stl is scripts/write_base_mesh.py's output for the simulator's base."""
    from vfal.runtime.sim_perception import sim_base_cad_model
    from vfal.scenario import load_scenario
    from vfal.sim.cell import SimCell

    cad = sim_base_cad_model(SimCell(load_scenario("1d"), seed=0).model)
    V, F = box_triangles(cad.boxes)
    mesh = load_cad_mesh(BASE_STL, cad.T_object_hole)
    # STL stores float32 corners: 1e-7 m is float32 rounding at 0.1 m.
    assert np.allclose(mesh.vertices_m, V[F].reshape(-1, 3), atol=1e-7)
    assert len(mesh.symmetries) == len(cad.symmetries)
    # Over 99 % of the mesh's samples lie within a half-diagonal of the box model's; the few
    # others sit where the chamfer's inclined boxes meet the bore (the voxel thinning keeps a
    # point of each face direction there, the box grid a cell centre).
    d = _nearest_m(mesh.points_m, cad.points_m)
    assert np.mean(d < SPACING_M * np.sqrt(2) / 2 + 1e-6) > 0.99


@pytest.mark.render
def test_tracking_the_rendered_base_with_its_mesh_matches_the_box_model() -> None:
    """Frames of the moving 1D base: both models track it, with the same poses."""
    from vfal.runtime.sim_perception import sim_base_cad_model
    from vfal.scenario import load_scenario
    from vfal.sim.cell import SimCell

    cell = SimCell(load_scenario("1d"), seed=1)
    cam = cell.camera()
    box = sim_base_cad_model(cell.model)
    mesh = load_cad_mesh(BASE_STL, box.T_object_hole)
    est_box, est_mesh = CadPoseEstimator(box), CadPoseEstimator(mesh)
    dps, angs = [], []
    for _ in range(12):
        cell.sleep_until(cell.now_s() + 0.05)
        f = cam.capture()  # type: ignore[attr-defined]
        rb = est_box.track(f.intrinsics.K, f.rgb, f.depth_m, f.capture_time_s)
        rm = est_mesh.track(f.intrinsics.K, f.rgb, f.depth_m, f.capture_time_s)
        assert not rb.lost and not rm.lost, (rb.reason, rm.reason)
        dps.append(np.linalg.norm(rb.T_camera_object.position_m - rm.T_camera_object.position_m))
        dR = rb.T_camera_object.rotation.T @ rm.T_camera_object.rotation
        angs.append(np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1))))
    # The models differ only by their sample grids, averaged over thousands of points:
    # measured 0.016 mm median, 0.045 mm worst, 0.025 / 0.055 deg; the bounds leave about
    # five times that, ten times under the tracking goals (1 mm, 0.5 deg median).
    assert np.median(dps) < 1e-4 and max(dps) < 3e-4
    assert np.median(angs) < 0.1 and max(angs) < 0.25


def test_missing_unsupported_empty_and_unreadable_files_are_named(tmp_path: Path) -> None:
    with pytest.raises(CadMeshError, match=r"nope\.stl: no such mesh file"):
        load_cad_mesh(tmp_path / "nope.stl", Pose.identity())
    step = tmp_path / "part.step"
    step.write_text("ISO-10303-21;")
    with pytest.raises(CadMeshError, match=r"part\.step: unsupported mesh type '\.step'.*\.stl"):
        load_cad_mesh(step, Pose.identity())
    empty = tmp_path / "empty.ply"
    empty.write_bytes(b"")
    with pytest.raises(CadMeshError, match=r"empty\.ply: the file is empty"):
        load_cad_mesh(empty, Pose.identity())
    points_only = tmp_path / "points.obj"
    points_only.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(CadMeshError, match=r"points\.obj: the file holds no triangles"):
        load_cad_mesh(points_only, Pose.identity())
    flat = tmp_path / "flat.obj"
    flat.write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    with pytest.raises(CadMeshError, match=r"flat\.obj: every triangle has zero area"):
        load_cad_mesh(flat, Pose.identity())
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"\x00\x01 not a ply at all")
    with pytest.raises(CadMeshError, match=r"garbage\.ply: cannot read as PLY"):
        load_cad_mesh(garbage, Pose.identity())
    with pytest.raises(CadMeshError, match="unit_m must be > 0"):
        load_cad_mesh(BASE_STL, Pose.identity(), unit_m=0.0)


def test_a_millimetre_file_is_scaled_by_unit_m(tmp_path: Path) -> None:
    boxes = _boxes()
    V, F = box_triangles(boxes)
    import trimesh

    p = tmp_path / "mm.stl"
    trimesh.Trimesh(V * 1000.0, F, process=False).export(str(p))
    m = load_cad_mesh(p, Pose.identity(), unit_m=0.001)
    assert np.allclose(m.vertices_m.max(axis=0), V.max(axis=0), atol=1e-7)
