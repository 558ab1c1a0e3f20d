"""Finding the object in an RGB-D frame without a model pose: table-plane removal, colour and
connected components. Used for global (re)initialisation; tracking segments by the model.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def backproject(K: FloatArray, depth_m: NDArray[np.float32], mask: NDArray[np.bool_]) -> FloatArray:
    """Camera-frame points (N, 3) [m] of the masked pixels with valid depth (> 0)."""
    v, u = np.nonzero(mask & (depth_m > 0))
    z = depth_m[v, u].astype(np.float64)
    x = (u - K[0, 2]) / K[0, 0] * z
    y = (v - K[1, 2]) / K[1, 1] * z
    return np.column_stack([x, y, z])


@dataclass(frozen=True)
class SegmentationConfig:
    """Thresholds of the model-free segmentation.

    Attributes:
        plane_band_m: Points within this distance of the dominant plane (the table) are the
            table [m]; 10 mm clears the depth noise at 1 m (about 2 mm) with margin.
        ransac_iterations: Plane hypotheses tried.
        min_saturation: HSV saturation (0-255) a pixel needs to count as the coloured part;
            the table and the arm are grey (saturation < 20), the base's panel and carrier
            are painted (> 80).
        min_area_px: Smallest component kept [px].
        max_extent_factor: A component wider in 3D than this times the model's diameter is
            not the object.
        max_candidates: Components returned, largest first.
    """

    plane_band_m: float = 0.01
    ransac_iterations: int = 60
    min_saturation: int = 60
    min_area_px: int = 30
    max_extent_factor: float = 1.5
    max_candidates: int = 3

    def __post_init__(self) -> None:
        for name in ("plane_band_m", "max_extent_factor"):
            if not getattr(self, name) > 0:
                raise ValueError(
                    f"SegmentationConfig.{name} must be > 0, got {getattr(self, name)}"
                )
        if not 0 <= self.min_saturation <= 255:
            raise ValueError(f"min_saturation must be in [0, 255], got {self.min_saturation}")


def dominant_plane(points: FloatArray, band_m: float, iterations: int, seed: int = 0) -> FloatArray:
    """RANSAC plane ``n . p = d`` with the most points within ``band_m``; returns (n, d) (4,)
    with ``n`` pointing towards the camera (``d < 0``)."""
    rng = np.random.default_rng(seed)
    sub = points[rng.choice(len(points), size=min(len(points), 3000), replace=False)]
    best, best_count = np.array([0.0, 0.0, -1.0, 0.0]), -1
    for _ in range(iterations):
        a, b, c = sub[rng.choice(len(sub), size=3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-9:
            continue
        n /= norm
        d = float(n @ a)
        count = int(np.count_nonzero(np.abs(sub @ n - d) < band_m))
        if count > best_count:
            best, best_count = np.append(n, d), count
    if best[3] > 0:
        best = -best
    return best


def candidate_masks(
    K: FloatArray,
    rgb: NDArray[np.uint8],
    depth_m: NDArray[np.float32],
    model_diameter_m: float,
    cfg: SegmentationConfig,
) -> list[NDArray[np.bool_]]:
    """Masks of the coloured blobs off the table that could be the object, largest first."""
    valid = depth_m > 0
    if np.count_nonzero(valid) < 3:
        return []
    pts_all = backproject(K, depth_m, valid)
    n_d = dominant_plane(pts_all, cfg.plane_band_m, cfg.ransac_iterations)
    # Signed height above the table, positive towards the camera (which is at height -d).
    height = np.full(depth_m.shape, -np.inf)
    height[valid] = pts_all @ n_d[:3] - n_d[3]
    off_table = height > cfg.plane_band_m
    sat = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)[:, :, 1]
    mask = (off_table & (sat >= cfg.min_saturation)).astype(np.uint8)
    _n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    order = np.argsort(-stats[1:, cv2.CC_STAT_AREA]) + 1
    out: list[NDArray[np.bool_]] = []
    for lab in order:
        if stats[lab, cv2.CC_STAT_AREA] < cfg.min_area_px:
            break
        m = labels == lab
        pts = backproject(K, depth_m, m)
        extent = float(
            np.linalg.norm(np.percentile(pts, 98, axis=0) - np.percentile(pts, 2, axis=0))
        )
        if extent <= cfg.max_extent_factor * model_diameter_m:
            out.append(m)
        if len(out) >= cfg.max_candidates:
            break
    return out
