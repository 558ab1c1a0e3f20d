"""Vision-regularised control of the contact stage (paper eq. 1 and 2).

All vectors are in the task frame N and the LML units (:mod:`vfal.control.lml`): pose and
control in [mm | deg], wrench in [N | N m] (reaction convention, Fz < 0 when pushing in).

Eq. 1, expected force after the cycle: zero in x, y and all torques; along z
``max(F_prev_z - delta, F_max)``, one ``delta`` deeper than now until ``F_max`` (negative).

Eq. 2, with ``G = [G_p | G_F | G_u | g]``, ``s(u) = [p, F, u, 1]`` and ``p_expected = p + u``:

    u* = argmin_u ||F_exp - G s(u)||^2 + lambda ||p + u - p_target||^2
       = (G_u' G_u + lambda I)^-1 [G_u' (F_exp - c) + lambda (p_target - p)],
    c  = G_p p + G_F F + g.

After the solve (:func:`shape_step`): z-speed normalisation, then step clamps. The z component
is *normalised*, not solved: the solve only says whether to go deeper (its z step relative to
the hole's own z motion is positive) and the magnitude is the configured insertion speed; a
non-positive answer holds the depth relative to the hole. The prior alone asks for
``delta / k0`` = 1 mm per 8 ms cycle (125 mm/s), so the paper's capped z speed is what sets the
pace. Lateral and rotational parts are clamped by norm, which keeps their direction (never
flips a sign).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dposv as _dposv

from vfal.control.config import AdaptiveLambdaConfig

FloatArray = NDArray[np.float64]

_EYE6 = np.eye(6)
_ZERO_U_ONE = np.array([0.0] * 6 + [1.0])


def expected_force(F_prev: FloatArray, delta_n: float, f_max_n: float) -> FloatArray:
    """Eq. 1: the wrench (6,) [N | N m] the next cycle should reach."""
    out = np.zeros(6)
    out[2] = max(float(F_prev[2]) - delta_n, f_max_n)
    return out


def solve_control(
    G: FloatArray,
    p_prev: FloatArray,
    F_prev: FloatArray,
    F_expected: FloatArray,
    p_target: FloatArray,
    lambda_reg: float,
    ridge: float = 0.0,
) -> FloatArray:
    """Eq. 2 in closed form: the control u (6,) [mm | deg].

    Args:
        G: (6, 19) contact model.
        p_prev: (6,) current pose [mm | deg].
        F_prev: (6,) current wrench [N | N m].
        F_expected: (6,) eq. 1.
        p_target: (6,) predicted target pose at execution time [mm | deg].
        lambda_reg: lambda >= 0 [N^2/mm^2].
        ridge: Added to the diagonal [N^2/mm^2] (numerical, keeps lambda = 0 solvable).
    """
    Gu = G[:, 12:18]
    c = G.dot(np.concatenate((p_prev, F_prev, _ZERO_U_ONE)))  # G_p p + G_F F + g
    M = Gu.T.dot(Gu)
    M += (lambda_reg + ridge) * _EYE6
    rhs = Gu.T.dot(F_expected - c) + lambda_reg * (p_target - p_prev)
    # M is symmetric positive definite (lambda + ridge > 0): Cholesky through LAPACK directly,
    # ~5x cheaper than np.linalg.solve's wrapper at this size.
    _, u, info = _dposv(M, rhs)
    if info != 0:
        u = np.linalg.lstsq(M, rhs, rcond=None)[0]
    return np.asarray(u, dtype=np.float64)


def shape_step(
    u: FloatArray,
    target_dz_mm: float,
    insert_step_mm: float,
    max_lateral_mm: float,
    max_rotation_deg: float,
) -> FloatArray:
    """z-speed normalisation and step clamps of a solved control (returns a new (6,) array).

    Args:
        u: (6,) solved control [mm | deg].
        target_dz_mm: The hole's own z motion over the decision period [mm] (task frame).
        insert_step_mm: Insertion speed times the decision period [mm], > 0.
        max_lateral_mm: Norm bound of (u_x, u_y) [mm].
        max_rotation_deg: Norm bound of the rotation part [deg]; 0 freezes the orientation.
    """
    ux, uy, uz, rx, ry, rz = u.tolist()
    out = u.copy()
    out[2] = target_dz_mm + (insert_step_mm if uz - target_dz_mm > 0.0 else 0.0)
    lat = math.hypot(ux, uy)
    if lat > max_lateral_mm:
        out[0:2] *= max_lateral_mm / lat
    rot = math.sqrt(rx * rx + ry * ry + rz * rz)
    if rot > max_rotation_deg:
        out[3:6] *= max_rotation_deg / rot
    return out


def adaptive_lambda(
    config: AdaptiveLambdaConfig, speed_m_s: float, position_var_m2: float, nis_ema: float
) -> float:
    """lambda from the target filter's confidence (beyond the paper, docs/control.md).

    The paper: a large lambda suits fast but predictable motion, a small one quasi-static or
    unpredictable motion. So lambda grows with the motion factor ``mu = |v| / (|v| + v_half)``
    and with the predictability ``rho = min(1, sigma_ref^2 / sigma_eff^2)``, where
    ``sigma_eff^2`` is the predicted position variance at execution time (mean over axes)
    inflated by ``max(1, NIS / 3)`` when the innovations are larger than the filter claims.

    Args:
        speed_m_s: Predicted target speed [m/s].
        position_var_m2: Mean predicted position variance per axis [m^2].
        nis_ema: Smoothed position NIS (3 dof).
    """
    mu = speed_m_s / (speed_m_s + config.speed_half_m_s)
    var_eff = position_var_m2 * max(1.0, nis_ema / 3.0)
    rho = min(1.0, config.sigma_ref_m**2 / var_eff) if var_eff > 0.0 else 1.0
    return config.lambda_min + (config.lambda_max - config.lambda_min) * mu * rho
