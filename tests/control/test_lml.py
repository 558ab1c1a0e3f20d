"""LML against an independent 114-state Kalman filter over vec(G), and its learning behaviour."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vfal.control import LinearForceModel
from vfal.control.config import LMLConfig
from vfal.control.lml import lml_update, prior_G, prior_Sigma

N, M = 19, 6


class KroneckerKF:
    """Textbook Kalman filter over x = vec(G) (column-major, 114 states).

    y = G w = (w' kron I6) vec(G); random-walk dynamics with Cov = Q kron I6; measurement noise
    R = I6 (LML's normalisation). Written from the textbook, not from vfal.control.lml.
    """

    def __init__(self, G0: np.ndarray, Sigma0: np.ndarray, Q: np.ndarray) -> None:
        self.x = G0.reshape(-1, order="F").copy()
        self.P = np.kron(Sigma0, np.eye(M))
        self.Qf = np.kron(Q, np.eye(M))

    def update(self, w: np.ndarray, y: np.ndarray) -> None:
        P = self.P + self.Qf
        H = np.kron(w[None, :], np.eye(M))
        S = H @ P @ H.T + np.eye(M)
        K = np.linalg.solve(S, H @ P).T
        self.x = self.x + K @ (y - H @ self.x)
        A = np.eye(N * M) - K @ H
        self.P = A @ P @ A.T + K @ K.T

    @property
    def G(self) -> np.ndarray:
        return self.x.reshape(M, N, order="F")


def _random_psd(rng: np.random.Generator, scale: float) -> np.ndarray:
    A = rng.normal(size=(N, N))
    return scale * (A @ A.T) / N


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lml_equals_kronecker_kalman_filter(seed: int) -> None:
    rng = np.random.default_rng(seed)
    G0 = rng.normal(size=(M, N))
    Sigma0 = _random_psd(rng, 0.5)
    Q = _random_psd(rng, 1e-3)
    lml = LinearForceModel(G0=G0, Sigma0=Sigma0, Q=Q)
    ref = KroneckerKF(G0, Sigma0, Q)
    for _ in range(150):
        w = rng.normal(size=N) * rng.choice([0.01, 1.0, 10.0], size=N)
        w[-1] = 1.0
        y = rng.normal(size=M) * 5.0
        lml.update(w, y)
        ref.update(w, y)
    # Both are the same linear algebra in double precision on O(1..10) numbers; 1e-9 leaves
    # ~5 orders of magnitude above the roundoff of 150 steps, and far below any real mismatch
    # (a wrong Joseph term or a transposed gain shows up at 1e-2).
    np.testing.assert_allclose(lml.G, ref.G, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(np.kron(lml.Sigma, np.eye(M)), ref.P, rtol=0.0, atol=1e-9)


def test_lml_recovers_G_true_from_noiseless_exciting_data() -> None:
    rng = np.random.default_rng(3)
    G_true = rng.normal(size=(M, N))
    model = LinearForceModel(G0=np.zeros((M, N)), Sigma0=1e4 * np.eye(N), Q=np.zeros((N, N)))
    for _ in range(400):
        w = rng.normal(size=N)
        w[-1] = 1.0
        model.update(w, G_true @ w)
    # Noiseless data: the posterior mean is ridge regression with prior precision 1e-4 / N
    # samples, a relative bias ~1e-6; 1e-4 flags any learning failure (errors are O(1)).
    np.testing.assert_allclose(model.G, G_true, rtol=0.0, atol=1e-4)


def test_lml_error_falls_with_samples_under_noise() -> None:
    rng = np.random.default_rng(4)
    G_true = rng.normal(size=(M, N))
    errors = []
    for n in (100, 1000, 10000):
        model = LinearForceModel(G0=np.zeros((M, N)), Sigma0=1e2 * np.eye(N), Q=np.zeros((N, N)))
        for _ in range(n):
            w = rng.normal(size=N)
            w[-1] = 1.0
            model.update(w, G_true @ w + rng.normal(scale=0.5, size=M))
        errors.append(float(np.linalg.norm(model.G - G_true)))
    # Least squares error ~ sigma sqrt(n_params / n): a factor sqrt(10) ~ 3.2 per decade;
    # requiring 2x per decade leaves margin for the randomness of one draw.
    assert errors[1] < errors[0] / 2.0
    assert errors[2] < errors[1] / 2.0


def _near_degenerate_stream(seed: int, n: int, eps: float, scale: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    base = rng.normal(size=N) * scale
    W = base + eps * rng.normal(size=(n, N))
    W[rng.random(n) < 0.05] = 0.0  # all-zero feature rows (no excitation at all)
    W[:, -1] = 1.0
    return W


@given(
    seed=st.integers(0, 2**31 - 1),
    log_eps=st.floats(-12.0, 0.0),
    log_scale=st.floats(-3.0, 3.0),
)
@settings(max_examples=20, deadline=None)
def test_sigma_stays_symmetric_psd(seed: int, log_eps: float, log_scale: float) -> None:
    # 20 examples x 5000 updates = 10^5 updates, inputs from well-excited down to rank-one.
    model = LinearForceModel()
    rng = np.random.default_rng(seed)
    for w in _near_degenerate_stream(seed, 5000, 10.0**log_eps, 10.0**log_scale):
        model.update(w, rng.normal(size=M))
        # Symmetrised every update, so exact symmetry is the contract.
        assert np.array_equal(model.Sigma, model.Sigma.T)
    lo = np.linalg.eigvalsh(model.Sigma).min()
    # Joseph form is a congruence plus a PSD term: negative eigenvalues only from roundoff,
    # ~1e-16 relative to the largest one.
    assert lo >= -1e-12 * np.abs(model.Sigma).max()
    assert np.all(np.isfinite(model.G))


def test_prior_is_admittance_like_with_reaction_sign() -> None:
    cfg = LMLConfig(prior_stiffness_n_per_mm=2.0, prior_rot_stiffness_nm_per_deg=0.05)
    model = LinearForceModel(config=cfg)
    F_prev = np.array([1.0, -2.0, -5.0, 0.1, 0.0, -0.1])
    u = np.array([0.5, 0.0, 0.1, 0.0, 2.0, 0.0])
    s = np.concatenate([np.ones(6), F_prev, u, [1.0]])
    expected = F_prev - np.array([2.0, 2.0, 2.0, 0.05, 0.05, 0.05]) * u
    # Exact arithmetic on small numbers: equality to roundoff.
    np.testing.assert_allclose(model.predict(s), expected, atol=1e-12)
    assert np.array_equal(model.G, prior_G(cfg))
    np.testing.assert_array_equal(model.Sigma, prior_Sigma(cfg))


def test_reset_returns_to_prior() -> None:
    model = LinearForceModel()
    G0, S0 = model.G.copy(), model.Sigma.copy()
    model.update(np.ones(N), np.ones(M))
    assert not np.array_equal(model.G, G0)
    model.reset()
    assert np.array_equal(model.G, G0) and np.array_equal(model.Sigma, S0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"G0": np.zeros((6, 18))}, "G0: expected shape"),
        ({"Sigma0": np.eye(18)}, "Sigma0: expected shape"),
        ({"Sigma0": -np.eye(19)}, "positive semi-definite"),
        ({"Q": np.triu(np.ones((19, 19)))}, "symmetric"),
        ({"Q": np.full((19, 19), np.nan)}, "finite"),
    ],
)
def test_invalid_parameters_fail_at_construction(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        LinearForceModel(**kwargs)


def test_invalid_config_names_field_value_and_range() -> None:
    with pytest.raises(ValueError, match=r"prior_stiffness_n_per_mm[\s\S]*greater than 0"):
        LMLConfig(prior_stiffness_n_per_mm=-1.0)


def test_update_rejects_bad_input_without_touching_state() -> None:
    model = LinearForceModel()
    G0 = model.G.copy()
    with pytest.raises(ValueError, match="finite"):
        model.update(np.ones(N), np.array([np.nan, 0, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match="expected shape"):
        model.update(np.ones(18), np.zeros(M))
    assert np.array_equal(model.G, G0)


def test_update_is_in_place_and_the_views_follow_the_model() -> None:
    model = LinearForceModel()
    G, Sigma, v0 = model.G, model.Sigma, model.version
    G_before, Sigma_before = G.copy(), Sigma.copy()
    model.update(np.ones(N), np.ones(M))
    # dger with overwrite_a updates the stacked buffer itself (a silent copy would leave G and
    # Sigma at the prior): the views taken before the update show the new values.
    assert model.G is G and model.Sigma is Sigma
    assert not np.array_equal(G, G_before) and not np.array_equal(Sigma, Sigma_before)
    assert model.version > v0
    with pytest.raises(ValueError, match="read-only"):
        model.G[0, 0] = 1.0  # a cache keyed on version must see every change of G


def test_assignment_is_validated_and_counted() -> None:
    model = LinearForceModel()
    v0 = model.version
    G1 = np.full((M, N), 0.5)
    model.G = G1
    assert np.array_equal(model.G, G1) and model.version > v0
    with pytest.raises(ValueError, match="G: expected shape"):
        model.G = np.zeros((M, N - 1))
    with pytest.raises(ValueError, match="Sigma: must be positive semi-definite"):
        model.Sigma = -np.eye(N)
    with pytest.raises(ValueError, match="Q: must be symmetric"):
        model.Q = np.triu(np.ones((N, N)))
    # A new Q is what the next update adds (checked against the Kronecker-form filter).
    Q = 1e-2 * np.eye(N)
    model.Q = Q
    ref = KroneckerKF(model.G, model.Sigma, Q)
    w, y = np.linspace(-1.0, 1.0, N), np.arange(M, dtype=float)
    model.update(w, y)
    ref.update(w, y)
    # Same tolerance argument as test_lml_equals_kronecker_kalman_filter.
    np.testing.assert_allclose(model.G, ref.G, rtol=0.0, atol=1e-9)


_EPS = float(np.finfo(np.float64).eps)
_K_ROUNDINGS = 2 * N + 3
"""Roundings in the longest chain of one entry of either form (the Joseph form's triple product
sums 2 x 19 products per entry, plus the rank-one terms)."""


@given(
    seed=st.integers(0, 2**31 - 1),
    log_sigma=st.floats(-3.0, 3.0),
    log_q=st.floats(-8.0, 0.0),
    log_g=st.floats(-2.0, 2.0),
    log_scale=st.floats(-3.0, 3.0),
    log_eps=st.floats(-12.0, 0.0),
)
@settings(max_examples=60, deadline=None)
def test_fast_update_equals_the_readable_lml_update(
    seed: int, log_sigma: float, log_q: float, log_g: float, log_scale: float, log_eps: float
) -> None:
    rng = np.random.default_rng(seed)
    Q = _random_psd(rng, 10.0**log_q)
    model = LinearForceModel(
        G0=rng.normal(size=(M, N)) * 10.0**log_g, Sigma0=_random_psd(rng, 10.0**log_sigma), Q=Q
    )
    for s in _near_degenerate_stream(seed, 30, 10.0**log_eps, 10.0**log_scale):
        y = rng.normal(size=M) * 10.0
        G, Sigma = model.G.copy(), model.Sigma.copy()  # both sides from the same inputs
        G_ref, Sigma_ref = lml_update(G, Sigma, model.Q, s, y)
        model.update_unchecked(s, y)
        assert np.array_equal(Sigma_ref, Sigma_ref.T)  # symmetric by construction
        # The fast path evaluates Sigma- - k k' and G - r r_Sigma' (k = Sigma- s / sqrt(c)),
        # the reference the Joseph form and G + z l': the same quantities reassociated, so they
        # cannot agree bit for bit. Each entry of either is a sum of at most _K_ROUNDINGS
        # rounded terms, so the two differ by at most 2 * _K_ROUNDINGS ulps of the sum of the
        # terms' magnitudes (the forward error bound gamma_k sum|terms| of a sum, once per
        # side; the Joseph form is stationary in the gain, so the gain's own error enters at
        # second order only). Measured: below 10 ulps of that magnitude.
        Sm = Sigma + model.Q
        c = s @ Sm @ s + 1.0
        l_abs = np.abs(Sm) @ np.abs(s) / c
        A_abs = np.eye(N) + np.outer(l_abs, np.abs(s))
        mag_G = np.abs(G) + np.outer(np.abs(y) + np.abs(G) @ np.abs(s), l_abs)
        mag_Sigma = A_abs @ np.abs(Sm) @ A_abs.T + np.outer(l_abs, l_abs)
        tol = 2 * _K_ROUNDINGS * _EPS
        assert np.all(np.abs(model.G - G_ref) <= tol * mag_G)
        assert np.all(np.abs(model.Sigma - Sigma_ref) <= tol * mag_Sigma)
