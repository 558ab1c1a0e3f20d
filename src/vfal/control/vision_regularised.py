"""Vision-regularised control of the contact stage (paper eq. 1 and 2).

All vectors are in the task frame N and the LML units (:mod:`vfal.control.lml`): pose and
control in [mm | deg], wrench in [N | N m] (reaction convention, Fz < 0 when pushing in).

Eq. 1, expected force after the cycle: zero in x, y and all torques; along z
``max(F_prev_z - delta, F_max)``, one ``delta`` deeper than now until ``F_max`` (negative).

Eq. 2, with ``G = [G_p | G_F | G_u | g]``, ``s(u) = [p, F, u, 1]`` and ``p_expected = p + u``:

    u* = argmin_u ||F_exp - G s(u)||^2 + lambda ||p + u - p_target||^2
       = (G_u' G_u + lambda I)^-1 [G_u' (F_exp - c) + lambda (p_target - p)],
    c  = G_p p + G_F F + g.

The solve may use the model with its axial gain floored (:func:`floored_model`: G_zz at most
``-floor``, so that a learned snap-through does not turn "push one delta more" into "back
off"). After the solve (:func:`shape_step`): z-speed normalisation, then step clamps. The z
component is *normalised*, not solved: the solve only says whether to go deeper (its z step
relative to the hole's own z motion is positive) and the magnitude is the configured insertion
speed; a non-positive answer holds the depth relative to the hole. The prior alone asks for
``delta / k0`` = 1 mm per 8 ms cycle (125 mm/s), so the paper's capped z speed is what sets the
pace. Lateral and rotational parts are clamped by norm, which keeps their direction (never
flips a sign).

Hot path (:class:`ControlSolver`, used by the controller): the same closed form on Python
floats. While G, lambda and the ridge stay the same (G fixed at the prior, or between learning
updates) the solve is linear in ``x = [p, F, 1, F_exp_z, p_target - p]``, so it is cached as one
(6, 20) matrix ``L`` with ``u = L x``:

    K = (G_u' G_u + (lambda + ridge) I)^-1 [G_u' | lambda I] = [K_F | K_p]
    L = [-K_F [G_p | G_F | g] | K_F[:, z] | K_p]

and recomputed whenever the model's ``version``, lambda or the ridge changes. A G that changes
every cycle (LML on) takes the direct solve above instead of building ``L`` for one use.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dposv as _dposv

from vfal.control.config import AdaptiveLambdaConfig
from vfal.control.lml import BIAS, CONTROL, LinearForceModel

FloatArray = NDArray[np.float64]

_EYE6 = np.eye(6)
_ZERO_U_ONE = np.array([0.0] * 6 + [1.0])
_P_F_BIAS = [*range(12), BIAS]


def expected_force_z(F_prev_z: float, delta_n: float, f_max_n: float) -> float:
    """Eq. 1 along z [N]: one ``delta`` deeper than now, until ``F_max`` (negative)."""
    return max(F_prev_z - delta_n, f_max_n)


def expected_force(F_prev: FloatArray, delta_n: float, f_max_n: float) -> FloatArray:
    """Eq. 1: the wrench (6,) [N | N m] the next cycle should reach."""
    out = np.zeros(6)
    out[2] = expected_force_z(float(F_prev[2]), delta_n, f_max_n)
    return out


def solve_control(
    G: FloatArray,
    p_prev: FloatArray,
    F_prev: FloatArray,
    F_expected: FloatArray,
    p_target: FloatArray,
    lambda_reg: float,
    ridge: float = 0.0,
    axial_floor: float | None = None,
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
        axial_floor: The axial stiffness floor [N/mm] (:func:`floored_model`), None: off.
    """
    if axial_floor is not None:
        G = floored_model(G, axial_floor)
    Gu = G[:, 12:18]
    c = G.dot(np.concatenate((p_prev, F_prev, _ZERO_U_ONE)))  # G_p p + G_F F + g
    M = Gu.T.dot(Gu)
    M += (lambda_reg + ridge) * _EYE6
    rhs = Gu.T.dot(F_expected - c) + lambda_reg * (p_target - p_prev)
    return _spd_solve(M, rhs)  # M is symmetric positive definite when lambda + ridge > 0


_G_ZZ = (2, CONTROL.start + 2)
"""(row, column) of G_u's z-z entry in G: the push against the z step."""


def floored_model(G: FloatArray, axial_floor: float) -> FloatArray:
    """A copy of ``G`` (6, 19) whose z-z control gain is at most ``-axial_floor`` [N/mm].

    In the reaction convention a nut pushed into its hole is pushed back harder the deeper it
    goes: G_zz <= 0. Only a fin's snap-through breaks that (past its peak the push falls as the
    nut goes deeper), and LML, fitting those cycles, can learn G_zz > 0; eq. 2 then answers
    "one delta more push" with "back off". The solve uses this copy; the learned model keeps its
    own values. The lateral gains are left as learned: along a base that yields (the 1D
    carriage on its track) the stiffness the tool meets can be near zero.
    """
    if not axial_floor >= 0.0:  # NaN fails too
        raise ValueError(f"axial_floor must be >= 0 [N/mm], got {axial_floor}")
    out = np.array(G, dtype=np.float64)
    out[_G_ZZ] = min(out[_G_ZZ], -axial_floor)
    return out


def _spd_solve(M: FloatArray, rhs: FloatArray) -> FloatArray:
    """M x = rhs for a symmetric positive definite M (Cholesky through LAPACK directly, ~5x
    cheaper than np.linalg.solve's wrapper at this size); lstsq if M is not numerically PD."""
    _, x, info = _dposv(M, rhs)
    if info != 0:
        x = np.linalg.lstsq(M, rhs, rcond=None)[0]
    out: FloatArray = x
    return out


class ControlSolver:
    """Eq. 2 for the controller's hot path: Python floats in and out, the solve cached as one
    matrix while the model, lambda and the ridge are unchanged (module docstring).

    Args:
        model: The contact model whose ``G`` (and ``version``) the solve reads.
        axial_floor: The axial stiffness floor [N/mm] (:func:`floored_model`), None: off.
    """

    def __init__(self, model: LinearForceModel, axial_floor: float | None = None) -> None:
        if axial_floor is not None and not axial_floor >= 0.0:
            raise ValueError(f"axial_floor must be >= 0 [N/mm] or None, got {axial_floor}")
        self.model = model
        self._floor = axial_floor
        self._key: tuple[int, float, float] | None = None
        self._L: FloatArray | None = None
        self._mu, self._mu_eye = 0.0, 0.0 * _EYE6  # (lambda + ridge) I of the direct solve
        # A view of the model's G, which lives in one buffer for the model's lifetime, and
        # [G | e_z] for the direct solve (e_z: the z unit vector of the wrench).
        self._G = model.G
        self._W = np.zeros((6, 20))
        self._W[2, 19] = 1.0
        self._W_G = self._W[:, :19]
        self._W_u_T = self._W[:, CONTROL].T
        # The direct solve's intermediates, allocated once with their views (each NumPy call
        # here costs more than its arithmetic): T = G_u' [G | e_z] (C order, as the product
        # returns it), the state x, the right-hand side and the system matrix, Fortran-ordered
        # so that LAPACK factors it in place instead of copying it (the same matrix either way).
        self._T = np.empty((6, 20))
        self._T_u = self._T[:, CONTROL]
        self._x = np.empty(20)
        self._rhs = np.empty(6)
        self._M = np.empty((6, 6), order="F")

    def solve(
        self,
        p_prev: Sequence[float],
        F_prev: Sequence[float],
        F_expected_z: float,
        p_target: Sequence[float],
        lambda_reg: float,
        ridge: float = 0.0,
    ) -> list[float]:
        """The control u (6) [mm | deg] of eq. 2 with eq. 1's expected force (zero but in z).

        Args:
            p_prev: (6) current pose [mm | deg].
            F_prev: (6) current wrench [N | N m].
            F_expected_z: z entry of eq. 1 [N] (the others are zero).
            p_target: (6) predicted target pose at execution time [mm | deg].
            lambda_reg: lambda >= 0 [N^2/mm^2].
            ridge: Added to the diagonal [N^2/mm^2] (numerical, keeps lambda = 0 solvable).
        """
        key = (self.model.version, lambda_reg, ridge)
        if key != self._key:
            # A new G: solve directly; the cached form pays off only from its second use.
            self._key, self._L = key, None
            return self._direct(p_prev, F_prev, F_expected_z, p_target, lambda_reg, ridge)
        L = self._L if self._L is not None else self._factor(lambda_reg, ridge)
        p0, p1, p2, p3, p4, p5 = p_prev
        t0, t1, t2, t3, t4, t5 = p_target
        x = [p0, p1, p2, p3, p4, p5, *F_prev, 1.0, F_expected_z]
        x += (t0 - p0, t1 - p1, t2 - p2, t3 - p3, t4 - p4, t5 - p5)
        u: list[float] = L.dot(np.array(x)).tolist()
        return u

    def _direct(
        self,
        p_prev: Sequence[float],
        F_prev: Sequence[float],
        F_expected_z: float,
        p_target: Sequence[float],
        lambda_reg: float,
        ridge: float,
    ) -> list[float]:
        # With mu = lambda + ridge and u = v + (lambda / mu) d, d = p_target - p, the normal
        # equations M u = G_u'(F_exp - c) + lambda d become M v = G_u'(F_exp - G s') with
        # s' = [p, F, (lambda / mu) d, 1]: both sides from T = G_u' [G | e_z], one product,
        # and the right-hand side is T [-s', F_exp_z], one more.
        mu = lambda_reg + ridge
        if mu != self._mu:
            self._mu, self._mu_eye = mu, mu * _EYE6
        k = lambda_reg / mu if mu > 0.0 else 0.0
        p0, p1, p2, p3, p4, p5 = p_prev
        t0, t1, t2, t3, t4, t5 = p_target
        d0, d1, d2 = k * (t0 - p0), k * (t1 - p1), k * (t2 - p2)
        d3, d4, d5 = k * (t3 - p3), k * (t4 - p4), k * (t5 - p5)
        T, M, rhs = self._T, self._M, self._rhs
        W = self._W
        self._W_G[...] = self._G  # np.copyto's copy, without its argument parsing (~0.25 us)
        floor = self._floor
        if floor is not None and W[_G_ZZ] > -floor:  # floored_model's clamp, on W's copy of G
            W[_G_ZZ] = -floor
        self._W_u_T.dot(W, T)  # out positional: cheaper to parse than the keyword
        self._x[:] = [p0, p1, p2, p3, p4, p5, *F_prev, d0, d1, d2, d3, d4, d5, 1.0, -F_expected_z]
        T.dot(self._x, rhs)
        np.add(self._T_u, self._mu_eye, out=M)
        # Cholesky in place (M and rhs are scratch); lstsq on a fresh M if not numerically PD.
        # Positional (a, b, lower, overwrite_a, overwrite_b): f2py's keyword parsing costs
        # ~0.3 us a call.
        _, v, info = _dposv(M, rhs, 0, 1, 1)
        if info != 0:
            v = np.linalg.lstsq(self._T_u + self._mu_eye, T.dot(self._x), rcond=None)[0]
        v0, v1, v2, v3, v4, v5 = v.tolist()
        # The sign: T x = G_u'(G s' - F_exp) = -(right-hand side), so u = d - v.
        return [d0 - v0, d1 - v1, d2 - v2, d3 - v3, d4 - v4, d5 - v5]

    def _factor(self, lambda_reg: float, ridge: float) -> FloatArray:
        G = self.model.G if self._floor is None else floored_model(self.model.G, self._floor)
        Gu = G[:, CONTROL]
        M = Gu.T.dot(Gu) + (lambda_reg + ridge) * _EYE6
        K = _spd_solve(M, np.hstack((Gu.T, lambda_reg * _EYE6)))
        L = np.empty((6, 20))
        L[:, :13] = -K[:, :6].dot(G[:, _P_F_BIAS])
        L[:, 13] = K[:, 2]
        L[:, 14:] = K[:, 6:]
        self._L = L
        return L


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
    return np.array(
        shape_step_floats(
            u.tolist(), target_dz_mm, insert_step_mm, max_lateral_mm, max_rotation_deg
        )
    )


def shape_step_floats(
    u: Sequence[float],
    target_dz_mm: float,
    insert_step_mm: float,
    max_lateral_mm: float,
    max_rotation_deg: float,
) -> list[float]:
    """:func:`shape_step` on Python floats (the controller's hot path)."""
    ux, uy, uz, rx, ry, rz = u
    out_z = target_dz_mm + (insert_step_mm if uz - target_dz_mm > 0.0 else 0.0)
    lat = math.hypot(ux, uy)
    if lat > max_lateral_mm:
        ux, uy = ux * (max_lateral_mm / lat), uy * (max_lateral_mm / lat)
    rot = math.sqrt(rx * rx + ry * ry + rz * rz)
    if rot > max_rotation_deg:
        k = max_rotation_deg / rot
        rx, ry, rz = rx * k, ry * k, rz * k
    return [ux, uy, out_z, rx, ry, rz]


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
