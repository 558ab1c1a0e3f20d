"""The CAD model of a rigid object as oriented boxes, and the surface points registration uses.

The model is made from the object's geometry (for the simulated base: the boxes of its MuJoCo
body, :func:`cad_model_of_boxes` of :func:`vfal.sim.base_geometry.body_boxes`), never from
images. Surface points are sampled on a grid on every box face; faces that touch or lie inside
another box are dropped, so only the object's outer skin remains.
:meth:`CadModel.visible_points` keeps the points a camera at a given position can see (front-
facing and not hidden by another box), which is what a depth camera measures: registering
against hidden surfaces (the panel's underside 2 mm below its top) would pull the estimate.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from vfal.spatial import Pose

FloatArray = NDArray[np.float64]
# Points closer than this to another box's surface count as touching it [m]: well under the
# 0.5 mm tolerance of the simulator's geometry and far above float rounding.
_TOUCH_M = 1e-5


class SurfaceModel(Protocol):
    """What registration needs of an object's CAD model (:class:`CadModel` from boxes,
    :class:`vfal.perception.cad_mesh.CadMesh` from a mesh file).

    Attributes:
        T_object_hole: The hole frame in the object frame.
        spacing_m: Spacing of the surface samples [m].
        symmetries: Rotations (3, 3) mapping the model onto itself, identity first.
        points_m: (N, 3) outer-surface samples in the object frame [m].
        normals: (N, 3) their outward unit normals.
    """

    @property
    def T_object_hole(self) -> Pose: ...

    @property
    def spacing_m(self) -> float: ...

    @property
    def symmetries(self) -> tuple[FloatArray, ...]: ...

    @property
    def points_m(self) -> FloatArray: ...

    @property
    def normals(self) -> FloatArray: ...

    @property
    def radius_m(self) -> float:
        """Radius of the sphere about the object origin that holds every sample [m]."""
        ...

    def visible_mask(self, camera_in_object_m: FloatArray) -> NDArray[np.bool_]:
        """Front-facing samples a camera at ``camera_in_object_m`` (3,) sees, (N,) bool."""
        ...


@dataclass(frozen=True, eq=False)
class CadBox:
    """One box of the model.

    Attributes:
        half_size_m: Half extents along the box's own axes, (3,) [m].
        T_object_box: The box's centre and axes in the object frame.
    """

    half_size_m: FloatArray
    T_object_box: Pose


def _inside(points: FloatArray, boxes: list[CadBox], shrink_m: float) -> NDArray[np.bool_]:
    """Whether each point (N, 3) lies inside any box shrunk by ``shrink_m`` on every side."""
    out = np.zeros(len(points), dtype=bool)
    for b in boxes:
        local = (points - b.T_object_box.position_m) @ b.T_object_box.rotation
        out |= np.all(np.abs(local) < b.half_size_m - shrink_m, axis=1)
    return out


class SampledSurface(ABC):
    """What every surface model computes from its samples alone (a mixin of :class:`CadModel`
    and :class:`vfal.perception.cad_mesh.CadMesh`; each gives ``points_m`` and its own
    ``visible_mask``)."""

    points_m: FloatArray

    @abstractmethod
    def visible_mask(self, camera_in_object_m: FloatArray) -> NDArray[np.bool_]:
        """Front-facing samples a camera at ``camera_in_object_m`` (3,) sees, (N,) bool."""

    @property
    def radius_m(self) -> float:
        """Radius of the sphere about the object origin that holds every sample [m]."""
        return float(np.max(np.linalg.norm(self.points_m, axis=1)))

    def visible_points(self, camera_in_object_m: FloatArray) -> FloatArray:
        """The samples a camera centred at ``camera_in_object_m`` (3,) sees, (M, 3) [m]."""
        out: FloatArray = self.points_m[self.visible_mask(camera_in_object_m)]
        return out


@dataclass(frozen=True, eq=False)
class CadModel(SampledSurface):
    """A rigid object: its boxes, the hole frame on it, and its sampled outer surface.

    Attributes:
        boxes: The object's boxes, in the object frame.
        T_object_hole: The hole frame (origin at the hole's entry centre, +z into the hole) in
            the object frame; turns an object pose into the hole pose the controller needs.
        spacing_m: Grid spacing of the surface samples [m].
        symmetries: Rotations R (3, 3) of the object frame that map the model onto itself
            (identity first); a pose is only defined up to these.
        points_m: (N, 3) surface samples in the object frame [m].
        normals: (N, 3) outward unit normals of the samples.
    """

    boxes: tuple[CadBox, ...]
    T_object_hole: Pose
    spacing_m: float = 0.002
    symmetries: tuple[FloatArray, ...] = (np.eye(3),)
    points_m: FloatArray = field(init=False)
    normals: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        if not self.boxes:
            raise ValueError("boxes: a CAD model needs at least one box")
        if not self.spacing_m > 0:
            raise ValueError(f"spacing_m must be > 0, got {self.spacing_m}")
        pts, nrm = [], []
        for b in self.boxes:
            p, n = _sample_box(b, self.spacing_m)
            pts.append(p)
            nrm.append(n)
        P, N = np.concatenate(pts), np.concatenate(nrm)
        boxes = list(self.boxes)
        # Inner skin: a point whose outward step lands inside a box is covered by it, and a
        # point strictly inside another box is hidden in the material.
        covered = _inside(P + 2 * _TOUCH_M * N, boxes, 0.0) | _inside(P, boxes, _TOUCH_M)
        object.__setattr__(self, "points_m", np.ascontiguousarray(P[~covered]))
        object.__setattr__(self, "normals", np.ascontiguousarray(N[~covered]))

    def visible_mask(self, camera_in_object_m: FloatArray) -> NDArray[np.bool_]:
        """Front-facing samples whose line of sight to the camera no box blocks, (N,) bool.

        Each sample's segment to the camera is tested against the boxes by slabs, but only
        against the boxes it can meet (:class:`_SightLines`): the same mask as testing all.
        """
        c = np.asarray(camera_in_object_m, dtype=np.float64)
        P, N = self.points_m, self.normals
        front = np.einsum("ij,ij->i", N, c - P) > 0
        idx = np.flatnonzero(front)
        O = P[idx] + 2 * _TOUCH_M * N[idx]
        D = c - O
        blocked = np.zeros(len(idx), dtype=bool)
        sight = _SightLines(c, O) if len(idx) else None
        for b in self.boxes:
            R, t, h = b.T_object_box.rotation, b.T_object_box.position_m, b.half_size_m
            cand = sight.through(b) if sight is not None else None
            if cand is None:
                # Only segments passing within the box's circumradius can hit it.
                s = np.clip(np.einsum("ij,ij->i", t - O, D) / np.einsum("ij,ij->i", D, D), 0, 1)
                closest = O + s[:, None] * D - t
                cand = np.flatnonzero(np.einsum("ij,ij->i", closest, closest) <= h @ h)
            if cand.size == 0:
                continue
            o = (O[cand] - t) @ R
            d = D[cand] @ R
            # A segment parallel to a slab gets a tiny direction instead of 0: its entry and
            # exit parameters are then huge with opposite signs when it starts inside the slab
            # (no constraint) and huge with the same sign when outside (a miss), without NaNs.
            d[d == 0.0] = 1e-30
            t1 = (-h - o) / d
            t2 = (h - o) / d
            lo = np.minimum(t1, t2).max(axis=1)
            hi = np.maximum(t1, t2).min(axis=1)
            blocked[cand] |= (hi >= np.maximum(lo, 0.0)) & (lo <= 1.0)
        mask = np.zeros(len(P), dtype=bool)
        mask[idx[~blocked]] = True
        return mask


class _SightLines:
    """Lines of sight from sample points to a camera, indexed by their central projection.

    A segment from a sample to the camera can only meet a box if the sample's projection from
    the camera (onto a plane across the mean line of sight) falls inside the box's projection,
    hence inside the bounding rectangle of its corners' projections. With the samples sorted by
    one projected coordinate, a box's candidates are a contiguous run, filtered on the other:
    a few hundred of ~10^4 samples for a small box.
    """

    _CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)

    def __init__(self, camera: FloatArray, starts: FloatArray):
        self.c = camera
        w = np.mean(starts, axis=0) - camera
        w /= np.linalg.norm(w)
        u = np.cross(w, [1.0, 0.0, 0.0] if abs(w[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        self.basis = np.array([u, np.cross(w, u), w])
        self.ab = self._project(starts)
        if self.ab is not None:
            self.order = np.argsort(self.ab[:, 0])
            self.a_sorted = self.ab[self.order, 0]

    def _project(self, Q: FloatArray) -> FloatArray | None:
        q = (Q - self.c) @ self.basis.T
        if np.any(q[:, 2] <= _TOUCH_M):
            return None  # a point beside or behind the camera: no central projection
        out: FloatArray = q[:, :2] / q[:, 2:3]
        return out

    def through(self, b: CadBox) -> NDArray[np.intp] | None:
        """Indices of the samples whose segment may meet box ``b``; None when the projection
        does not apply (the camera is among the samples or the box)."""
        if self.ab is None:
            return None
        R, t = b.T_object_box.rotation, b.T_object_box.position_m
        box_ab = self._project((self._CORNERS * b.half_size_m) @ R.T + t)
        if box_ab is None:
            return None
        lo = box_ab.min(axis=0) - 1e-9  # rounding margin: a sample on the rectangle's edge
        hi = box_ab.max(axis=0) + 1e-9
        i0 = int(np.searchsorted(self.a_sorted, lo[0], side="left"))
        i1 = int(np.searchsorted(self.a_sorted, hi[0], side="right"))
        sel = self.order[i0:i1]
        b_sel = self.ab[sel, 1]
        out: NDArray[np.intp] = sel[(b_sel >= lo[1]) & (b_sel <= hi[1])]
        return out


def _sample_box(b: CadBox, spacing_m: float) -> tuple[FloatArray, FloatArray]:
    """Grid samples on the six faces of a box, (N, 3) points and normals in the object frame."""
    h = np.asarray(b.half_size_m, dtype=np.float64)
    pts, nrm = [], []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        nu = max(1, int(np.ceil(2 * h[u] / spacing_m)))
        nv = max(1, int(np.ceil(2 * h[v] / spacing_m)))
        # Cell centres: an even spread that never lands on an edge shared with a neighbour.
        gu = (np.arange(nu) + 0.5) / nu * 2 * h[u] - h[u]
        gv = (np.arange(nv) + 0.5) / nv * 2 * h[v] - h[v]
        U, V = np.meshgrid(gu, gv, indexing="ij")
        for sign in (-1.0, 1.0):
            p = np.zeros((U.size, 3))
            p[:, u], p[:, v], p[:, axis] = U.ravel(), V.ravel(), sign * h[axis]
            n = np.zeros_like(p)
            n[:, axis] = sign
            pts.append(p)
            nrm.append(n)
    P, N = np.concatenate(pts), np.concatenate(nrm)
    R, t = b.T_object_box.rotation, b.T_object_box.position_m
    return P @ R.T + t, N @ R.T


def symmetries_of(points_m: FloatArray, candidates: list[FloatArray], tol_m: float) -> list[int]:
    """Indices of the candidate rotations that map ``points_m`` (N, 3) onto itself within
    ``tol_m`` (each mapped point has a sample within ``tol_m``)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(points_m)
    keep = []
    for i, R in enumerate(candidates):
        d, _ = tree.query(points_m @ np.asarray(R).T, k=1)
        if float(np.max(d)) <= tol_m:
            keep.append(i)
    return keep


def quarter_turn_symmetries(points_m: FloatArray, spacing_m: float) -> tuple[FloatArray, ...]:
    """The quarter turns about the object's z (identity first) that map the samples (N, 3)
    onto themselves within one sample spacing: a square part is defined up to these."""
    from scipy.spatial.transform import Rotation

    candidates = [Rotation.from_euler("z", 90.0 * k, degrees=True).as_matrix() for k in range(4)]
    keep = symmetries_of(points_m, candidates, tol_m=spacing_m)
    return tuple(candidates[i] for i in keep)


def cad_model_of_boxes(
    half_sizes_m: tuple[FloatArray, ...] | list[FloatArray],
    T_object_boxes: tuple[Pose, ...] | list[Pose],
    T_object_hole: Pose,
    spacing_m: float = 0.002,
) -> CadModel:
    """The CAD model of an object made of boxes (half extents (3,) [m] and poses in the object
    frame), with its hole frame, and the quarter turns about its z that map it onto itself (a
    square base is only defined up to them)."""
    if len(half_sizes_m) != len(T_object_boxes):
        raise ValueError(
            f"{len(half_sizes_m)} box sizes for {len(T_object_boxes)} box poses: one of each "
            "per box"
        )
    boxes = tuple(
        CadBox(np.asarray(s, dtype=np.float64).copy(), T)
        for s, T in zip(half_sizes_m, T_object_boxes, strict=True)
    )
    cad = CadModel(boxes, T_object_hole, spacing_m)
    symmetries = quarter_turn_symmetries(cad.points_m, spacing_m)
    return CadModel(boxes, T_object_hole, spacing_m, symmetries)
