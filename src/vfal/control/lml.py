"""The linear contact-force model and its LML online update (paper: Force-Based Adaptive
Contact Modeling; Tracy et al., arXiv 2312.09190).

Model: the wrench after a control cycle is ``F_i = G s_i`` with the 19-vector state

    s_i = [p_(i-1) (6), F_(i-1) (6), u_i (6), 1]

and ``G = [G_p | G_F | G_u | g]`` (6 x 19). Units of the state (scaled for conditioning: a
control step is ~0.05 mm, a force ~10 N, so SI metres would make the u columns 1e4 times smaller
than the force columns):

* pose entries ``p`` and ``u``: position in **mm**, orientation as the **rotation vector in
  deg** of the tool relative to the task frame N (the tool pose at contact, whose +z is the
  insertion direction), see :mod:`vfal.control.controller`;
* wrench entries ``F`` and the prediction: force in **N**, torque in **N m**, in the project's
  reaction convention (``vfal.spatial.wrench``) rotated into N.

Sign: with the reaction convention, stepping into a surface of stiffness k changes the reading by
``-k u``. The paper's prior ``G_u = +I`` would then step *into* a lateral wall and back out of the
hole (method notes, "Sign conventions"), so the prior here is

    G0 = [0 | I | -K0 | 0],   K0 = diag(k0, k0, k0, k_rot, k_rot, k_rot) > 0

(``k0`` in N/mm, ``k_rot`` in N m/deg, :class:`vfal.control.config.LMLConfig`), the
admittance-like prior of the paper with the sign that makes stepping away from a wall relieve the
force; tests/control/test_sign_convention.py checks it on a spring wall.

Update (LML): a Kalman filter over vec(G) with random-walk dynamics and the measurement noise
normalised to 1, so ONE covariance ``Sigma`` (19 x 19) is shared by the six rows:

    Sigma- = Sigma + Q;  z = y - G s;  c = s' Sigma- s + 1;  l = Sigma- s / c
    G <- G + z l';       Sigma <- (I - l s') Sigma- (I - l s')' + l l'   (Joseph form)

O(19^2) per step instead of the O(114^3) of the Kronecker-form filter it equals
(tests/control/test_lml.py). :func:`lml_update` is this update written as above, on arrays, the
readable reference; the model's own update below is the fast path, tested against it.

Evaluation (the 125 Hz hot path, where each NumPy call costs microseconds): with the gain
``l = Sigma- s / c`` the Joseph form equals ``Sigma- - k k'``, ``k = Sigma- s / sqrt(c)``, and the
mean update is ``G + (z / sqrt(c)) k'``. G and Sigma are kept stacked in one (25, 19) buffer
``[G; Sigma]``, so one product gives ``[G s; Sigma- s]`` and ONE rank-one update (BLAS ``dger``,
in place) applies both:

    [G; Sigma] <- [G; Sigma-] - r r_Sigma',   r = [G s - y; Sigma- s] / sqrt(c)

(``r_Sigma`` its last 19 entries). The Sigma part ``-r_i r_j`` is symmetric in exact
arithmetic, but BLAS does not promise to round entry (i, j) as it rounds (j, i): a vectorised
``dger`` fuses the multiply-add in some lanes and not in others, so the two can differ in the
last bit. Sigma is therefore symmetrised after each update, ``(Sigma + Sigma') / 2``, which is
exactly symmetric on any machine (IEEE addition commutes). The downdate is PSD-preserving up to
roundoff (``Sigma- - k k'`` is the posterior covariance itself, not a difference of two
estimates); tests/control/test_lml.py checks both over 10^5 near-degenerate updates.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.blas import dger as _dger

from vfal.control.config import LMLConfig

FloatArray = NDArray[np.float64]

N_WRENCH = 6
N_STATE = 19
POSE = slice(0, 6)
FORCE = slice(6, 12)
CONTROL = slice(12, 18)
BIAS = 18

_PSD_TOL = 1e-9
"""Relative tolerance on negative eigenvalues of a covariance given at construction (roundoff)."""


def prior_G(config: LMLConfig) -> FloatArray:
    """The admittance-like prior G0 = [0 | I | -K0 | 0] (6, 19), see the module docstring."""
    G0 = np.zeros((N_WRENCH, N_STATE))
    G0[:, FORCE] = np.eye(N_WRENCH)
    k = [config.prior_stiffness_n_per_mm] * 3 + [config.prior_rot_stiffness_nm_per_deg] * 3
    G0[:, CONTROL] = -np.diag(k)
    return G0


def prior_Sigma(config: LMLConfig) -> FloatArray:
    """Diagonal Sigma0 (19, 19) from the per-block variances of the config."""
    d = np.empty(N_STATE)
    d[POSE] = config.sigma0_pose
    d[FORCE] = config.sigma0_force
    d[CONTROL] = config.sigma0_control
    d[BIAS] = config.sigma0_bias
    return np.diag(d)


def lml_update(
    G: FloatArray, Sigma: FloatArray, Q: FloatArray, s: FloatArray, y: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """One LML update in the form of the method notes: the readable reference of
    :meth:`LinearForceModel.update_unchecked` (tests/control/test_lml.py holds the two equal).

    Args:
        G: (6, 19) model ``[G_p | G_F | G_u | g]`` before the update.
        Sigma: (19, 19) covariance shared by G's rows, symmetric PSD, in units of the
            measurement noise.
        Q: (19, 19) process noise per update, symmetric PSD.
        s: (19,) state ``[p (6) mm | deg, F (6) N | N m, u (6) mm | deg, 1]`` the wrench
            ``y`` followed.
        y: (6,) measured wrench [N | N m] (reaction convention, task frame N).

    Returns:
        ``(G_new, Sigma_new)``, new arrays (the inputs are not modified): ``G_new`` (6, 19),
        ``Sigma_new`` (19, 19), exactly symmetric by construction (the Joseph form's two
        triangles are rounded separately, so it is closed with ``(P + P') / 2``).
    """
    Sigma_minus = Sigma + Q
    z = y - G @ s  # innovation (6,)
    c = s @ Sigma_minus @ s + 1.0  # innovation scale: the "+1" is the normalised noise
    l = Sigma_minus @ s / c  # gain (19,)
    G_new = G + np.outer(z, l)
    A = np.eye(N_STATE) - np.outer(l, s)
    P = A @ Sigma_minus @ A.T + np.outer(l, l)  # Joseph form
    Sigma_new: FloatArray = 0.5 * (P + P.T)
    return G_new, Sigma_new


def _matrix(x: ArrayLike, shape: tuple[int, int], name: str) -> FloatArray:
    a = np.array(x, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: must be finite")
    return a


def _covariance(x: ArrayLike, name: str) -> FloatArray:
    a = _matrix(x, (N_STATE, N_STATE), name)
    if not np.allclose(a, a.T, rtol=0.0, atol=_PSD_TOL * max(1.0, float(np.abs(a).max()))):
        raise ValueError(f"{name}: must be symmetric")
    lo = float(np.linalg.eigvalsh(a).min())
    if lo < -_PSD_TOL * max(1.0, float(np.abs(a).max())):
        raise ValueError(f"{name}: must be positive semi-definite (smallest eigenvalue {lo:.3g})")
    out: FloatArray = 0.5 * (a + a.T)
    return out


class LinearForceModel:
    """``F = G s`` with the LML online update (see the module docstring for units and signs).

    Args:
        G0: Initial model (6, 19). Default: the prior of :func:`prior_G` from ``config``.
        Sigma0: Initial covariance (19, 19), symmetric PSD. Default: :func:`prior_Sigma`.
        Q: Process noise per update (19, 19), symmetric PSD. Default:
            ``config.q_fraction_per_cycle * Sigma0``.
        config: Source of the defaults (default :class:`LMLConfig()`).

    Attributes:
        G: Current model (6, 19), a read-only view that follows the model (``.copy()`` it to
            keep a snapshot); assigning a (6, 19) array sets it.
        Sigma: Current covariance shared by G's rows (19, 19), in units of the measurement noise;
            a read-only view like ``G``, assignable (symmetric PSD checked).
        Q: Process noise (19, 19); assignable (symmetric PSD checked).
        version: Changes whenever G does (update, reset, assignment), for caches keyed on G.

    Raises:
        ValueError: wrong shape, non-finite entries, or a non-symmetric / non-PSD covariance.
    """

    def __init__(
        self,
        G0: ArrayLike | None = None,
        Sigma0: ArrayLike | None = None,
        Q: ArrayLike | None = None,
        *,
        config: LMLConfig | None = None,
    ) -> None:
        cfg = config if config is not None else LMLConfig()
        self._G0 = prior_G(cfg) if G0 is None else _matrix(G0, (N_WRENCH, N_STATE), "G0")
        self._Sigma0 = prior_Sigma(cfg) if Sigma0 is None else _covariance(Sigma0, "Sigma0")
        # [G; Sigma] and [0; Q], column-major so that dger updates the buffer in place.
        self._GS = np.zeros((N_WRENCH + N_STATE, N_STATE), order="F")
        self._QS = np.zeros((N_WRENCH + N_STATE, N_STATE), order="F")
        self._G_view = self._GS[:N_WRENCH]
        self._Sigma_view = self._GS[N_WRENCH:]
        self._G_view.flags.writeable = False
        self._Sigma_view.flags.writeable = False
        # The update's work vector r = [G s - y; Sigma- s] and its two parts, allocated once
        # (every NumPy call on a 25-vector costs more than its arithmetic).
        self._r = np.empty(N_WRENCH + N_STATE)
        self._r_G = self._r[:N_WRENCH]
        self._r_Sigma = self._r[N_WRENCH:]
        self._Sigma_w = self._GS[N_WRENCH:]  # the writable view the symmetrisation writes
        self._Sigma_sym = np.empty((N_STATE, N_STATE))  # scratch for Sigma + Sigma'
        self.version = 0
        self.Q = cfg.q_fraction_per_cycle * self._Sigma0 if Q is None else Q
        self.reset()

    @property
    def G(self) -> FloatArray:
        return self._G_view

    @G.setter
    def G(self, value: ArrayLike) -> None:
        self._GS[:N_WRENCH] = _matrix(value, (N_WRENCH, N_STATE), "G")
        self.version += 1

    @property
    def Sigma(self) -> FloatArray:
        return self._Sigma_view

    @Sigma.setter
    def Sigma(self, value: ArrayLike) -> None:
        self._GS[N_WRENCH:] = _covariance(value, "Sigma")

    @property
    def Q(self) -> FloatArray:
        return self._Q

    @Q.setter
    def Q(self, value: ArrayLike) -> None:
        self._Q: FloatArray = _covariance(value, "Q")
        self._Q.flags.writeable = False
        self._QS[N_WRENCH:] = self._Q

    def reset(self) -> None:
        """Back to G0 and Sigma0 (a new insertion attempt)."""
        self._GS[:N_WRENCH] = self._G0
        self._GS[N_WRENCH:] = self._Sigma0
        self.version += 1

    def predict(self, s: ArrayLike) -> FloatArray:
        """Predicted wrench (6,) [N, N m] for the state s (19,)."""
        out: FloatArray = self._G_view @ _state(s)
        return out

    def update(self, s: ArrayLike, wrench: ArrayLike) -> None:
        """Folds in the wrench (6,) measured after the state s (19,) was applied.

        Raises:
            ValueError: on a mis-shaped or non-finite input (it would poison G for good).
        """
        w = _state(s)
        y = np.asarray(wrench, dtype=np.float64)
        if y.shape != (N_WRENCH,):
            raise ValueError(f"wrench: expected shape ({N_WRENCH},), got {y.shape}")
        if not (np.isfinite(w).all() and np.isfinite(y).all()):
            raise ValueError("LinearForceModel.update: state and wrench must be finite")
        self.update_unchecked(w, y)

    def update_unchecked(self, s: FloatArray, wrench: FloatArray) -> None:
        """:meth:`update` without the input checks, for the 125 Hz hot path: ``s`` (19,) and
        ``wrench`` (6,) must be finite float64 arrays (the controller guarantees it). The
        fast path: see the module docstring for the stacked evaluation; :func:`lml_update`
        is its readable twin, tested equal to it."""
        GS, r, r_Sigma = self._GS, self._r, self._r_Sigma
        np.add(GS, self._QS, out=GS)  # Sigma- = Sigma + Q; the G rows gain exact zeros
        GS.dot(s, r)  # [G s; Sigma- s] (out positional: cheaper to parse than the keyword)
        c = float(r_Sigma.dot(s)) + 1.0
        np.subtract(self._r_G, wrench, out=self._r_G)
        np.multiply(r, 1.0 / math.sqrt(c), out=r)
        # GS -= r r_Sigma': G += z l' and Sigma = Sigma- - k k', in place (overwrite_a on a
        # Fortran-ordered float64 buffer; tests/control/test_lml.py checks it is not a copy).
        # Arguments positional, (alpha, x, y, incx, incy, a, overwrite_x, overwrite_y,
        # overwrite_a): f2py's keyword parsing costs ~0.4 us a call.
        _dger(-1.0, r, r_Sigma, 1, 1, GS, 1, 1, 1)
        # Exact symmetry by construction, whatever the BLAS rounds (module docstring).
        S, S2 = self._Sigma_w, self._Sigma_sym
        np.add(S, S.T, out=S2)
        np.multiply(S2, 0.5, out=S)
        self.version += 1


def _state(s: ArrayLike) -> FloatArray:
    w = np.asarray(s, dtype=np.float64)
    if w.shape != (N_STATE,):
        raise ValueError(f"s: expected shape ({N_STATE},), got {w.shape}")
    return w
