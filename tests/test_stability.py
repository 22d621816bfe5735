"""stable_lstsq: the spectral-radius guarantee, its float64 certificate, the unchanged
path, jit without retracing and bad input. References are numpy/scipy (eigenvalues,
least squares), never locojax output."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import locojax
from locojax._stability import _lstsq as _stability

from helpers import simulate_np


def _problem(rng, n, N, noise):
    """Short noisy least squares X A ~ Y around a lightly damped stable A_true."""
    rad = rng.uniform(0.95, 0.999, n)
    ang = rng.uniform(0.0, np.pi, n)
    # real block-diagonal with the given moduli, in a random basis
    A = np.zeros((n, n))
    for i in range(0, n - 1, 2):
        c, s = np.cos(ang[i]), np.sin(ang[i])
        A[i : i + 2, i : i + 2] = rad[i] * np.array([[c, -s], [s, c]])
    if n % 2:
        A[-1, -1] = rad[-1]
    T = rng.standard_normal((n, n)) + 2 * np.eye(n)
    A = T @ A @ np.linalg.inv(T)
    X = rng.standard_normal((N, n)) * rng.uniform(0.3, 3.0, n)
    Y = X @ A + noise * rng.standard_normal((N, n))
    return X, Y


def _unstable_batch(seed, n, count, r=1.0):
    rng = np.random.default_rng(seed)
    Xs, Ys = [], []
    while len(Xs) < count:
        X, Y = _problem(rng, n, N=n + 8, noise=0.3)
        A_ls = np.linalg.lstsq(X, Y, rcond=None)[0]
        if np.max(np.abs(np.linalg.eigvals(A_ls))) > r:
            Xs.append(X)
            Ys.append(Y)
    return np.stack(Xs), np.stack(Ys)


def _check_certificate(A, P, r):
    """Float64 check, independent of locojax: P > 0 and r^2 P - A P A^T > 0."""
    A, P = np.asarray(A, np.float64), np.asarray(P, np.float64)
    assert np.allclose(P, P.T, rtol=0, atol=1e-12 * np.abs(P).max())
    assert np.linalg.eigvalsh(P).min() > 0
    M = r**2 * P - A @ P @ A.T
    assert np.linalg.eigvalsh(0.5 * (M + M.T)).min() > 0


# 204 problems in all, n = 4 to 30; the large sizes get fewer problems (each costs ~n^3).
@pytest.mark.parametrize("n,count", [(4, 80), (7, 64), (12, 32), (20, 16), (30, 12)])
def test_guarantee_on_unstable_problems(n, count):
    X, Y = _unstable_batch(n, n, count)
    r = 1.0
    # one vmapped call per size: one trace, and the batched small matmuls amortise the
    # per-op dispatch cost that dominates a loop of n x n calls on CPU
    res = jax.vmap(lambda x, y: locojax.stable_lstsq(x, y, r))(X, Y)
    for k in range(count):
        A = np.asarray(res.A[k])
        assert np.max(np.abs(np.linalg.eigvals(A))) <= r
        _check_certificate(A, res.P[k], r)
        assert bool(res.certified[k]) and not bool(res.was_stable[k])
        # no worse than the obvious feasible point: the LS solution scaled onto the bound
        A_ls = np.linalg.lstsq(X[k], Y[k], rcond=None)[0]
        A_sc = A_ls * (r / np.max(np.abs(np.linalg.eigvals(A_ls))))
        res_sc = np.linalg.norm(X[k] @ A_sc - Y[k])
        res_k = np.linalg.norm(X[k] @ A - Y[k])
        assert res_k <= res_sc
        # ... and no worse than eigenvalue clipping (numpy reference) to the same strict
        # bound r (1 - 1e-6)^2 that the certified candidates keep (module docstring)
        lam, V = np.linalg.eig(A_ls)
        r_strict = r * (1 - 1e-6) ** 2
        lam = np.where(np.abs(lam) > r_strict, lam / np.abs(lam) * r_strict, lam)
        A_cl = np.real(V @ np.diag(lam) @ np.linalg.inv(V))
        assert res_k <= np.linalg.norm(X[k] @ A_cl - Y[k]) * (1 + 1e-9)
        assert res_k >= np.linalg.norm(X[k] @ A_ls - Y[k]) * (1 - 1e-12)
        assert np.isclose(float(res.residual[k]), res_k, rtol=1e-9)


def _kkt_residual(X, Y, A, r):
    """First-order optimality of min ||X A - Y||^2 s.t. rho(A) <= r, checked with numpy and
    scipy: grad f = -sum_i mu_i grad |lambda_i| with mu >= 0 over the eigenvalues on the
    bound, grad |lambda_i| = Re(conj(lambda_i)/|lambda_i| w_i v_i^T) (left/right
    eigenvectors). Returns the relative residual of the best such mu."""
    from scipy.optimize import lsq_linear

    grad = 2 * X.T @ (X @ A - Y)
    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    on_bound = [i for i, l in enumerate(lam) if abs(l) >= r * (1 - 1e-5) and l.imag >= 0]
    if not on_bound:
        return 1.0
    g = np.array([np.real(np.conj(lam[i]) / abs(lam[i]) * np.outer(W[i], V[:, i])).ravel() for i in on_bound])
    mu = lsq_linear(g.T, -grad.ravel(), bounds=(0, np.inf), tol=1e-12).x
    return np.linalg.norm(g.T @ mu + grad.ravel()) / np.linalg.norm(grad)


def test_sqp_reaches_a_kkt_point():
    # the default solver stops at a first-order KKT point wherever its SQP converged (it
    # falls back to projected gradient after _stability_sqp.MAXITER steps otherwise)
    from locojax._stability import _sqp as _stability_sqp

    rng = np.random.default_rng(0)
    converged = 0
    for n in (5, 8):
        found = 0
        while found < 8:
            X, Y = _problem(rng, n, N=6 * n, noise=0.1)
            if np.max(np.abs(np.linalg.eigvals(np.linalg.lstsq(X, Y, rcond=None)[0]))) <= 1:
                continue
            found += 1
            res = locojax.stable_lstsq(X, Y, 1.0)
            assert bool(res.certified)
            if int(res.stats["num_steps"]) <= _stability_sqp.MAXITER:
                converged += 1
                assert _kkt_residual(X, Y, np.asarray(res.A), 1.0) < 1e-3
    assert converged >= 12


@pytest.mark.parametrize("solver", ["fista", "jaxopt"])
def test_projected_gradient_solvers_certified(solver):
    # the alternative solvers (our FISTA, and jaxopt.ProjectedGradient behind
    # locojax/_jaxopt.py) must give the same guarantee as the default
    X, Y = _unstable_batch(2, 7, 6)
    res = jax.vmap(lambda x, y: locojax.stable_lstsq(x, y, 0.99, solver=solver))(X, Y)
    for k in range(6):
        A = np.asarray(res.A[k])
        assert np.max(np.abs(np.linalg.eigvals(A))) <= 0.99
        _check_certificate(A, res.P[k], 0.99)
        assert bool(res.certified[k])
        A_ls = np.linalg.lstsq(X[k], Y[k], rcond=None)[0]
        A_sc = A_ls * (0.99 / np.max(np.abs(np.linalg.eigvals(A_ls))))
        assert np.linalg.norm(X[k] @ A - Y[k]) <= np.linalg.norm(X[k] @ A_sc - Y[k])


def test_scalar_is_clipping():
    # n = 1: min (x a - y)^2 s.t. |a| <= r is solved by clipping a_ls at r (analytic)
    rng = np.random.default_rng(4)
    x = rng.standard_normal((30, 1))
    for a_true, r in ((1.3, 1.0), (-1.6, 0.9)):
        y = a_true * x + 0.01 * rng.standard_normal((30, 1))
        res = locojax.stable_lstsq(x, y, max_radius=r)
        assert abs(float(res.A[0, 0]) - np.sign(a_true) * r) < 1e-5
        assert bool(res.certified)


@pytest.mark.parametrize("r", [0.9, 0.999])
def test_max_radius_below_one(r):
    X, Y = _unstable_batch(1, 7, 3, r=r)
    for x, y in zip(X, Y):
        res = locojax.stable_lstsq(x, y, max_radius=r)
        A = np.asarray(res.A)
        assert np.max(np.abs(np.linalg.eigvals(A))) <= r
        _check_certificate(A, res.P, r)
        assert res.A.dtype == jnp.float64


def test_unchanged_when_already_stable():
    rng = np.random.default_rng(3)
    n = 6
    A_true = np.diag(np.linspace(0.2, 0.8, n))
    X = rng.standard_normal((200, n))
    Y = X @ A_true + 0.01 * rng.standard_normal((200, n))
    A_ls = np.linalg.lstsq(X, Y, rcond=None)[0]
    assert np.max(np.abs(np.linalg.eigvals(A_ls))) < 0.9
    res = locojax.stable_lstsq(X, Y, max_radius=0.999)
    assert bool(res.was_stable)
    assert int(res.stats["num_steps"]) == 0
    np.testing.assert_allclose(np.asarray(res.A), A_ls, rtol=1e-10, atol=1e-12)
    _check_certificate(res.A, res.P, 0.999)
    assert abs(float(res.relative_increase)) < 1e-12


def test_jit_no_retracing():
    X, Y = _unstable_batch(5, 4, 3)
    before = eqx.debug.get_num_traces(_stability._stable_lstsq_jit)
    for x, y in zip(X, Y):
        locojax.stable_lstsq(x, y, 1.0)
        locojax.stable_lstsq(x, y, 0.99)  # max_radius is traced, not static
    after = eqx.debug.get_num_traces(_stability._stable_lstsq_jit)
    assert after - before <= 1
    # and inside a user's jit
    f = eqx.filter_jit(lambda x, y: locojax.stable_lstsq(x, y, 0.95).A)
    A = np.asarray(f(X[0], Y[0]))
    assert np.max(np.abs(np.linalg.eigvals(A))) <= 0.95


@pytest.mark.user_input
def test_not_reverse_differentiable_is_documented():
    # stable_lstsq is a projection step, not a differentiable layer (module docstring):
    # differentiating it must fail loudly rather than return a wrong derivative
    X, Y = _unstable_batch(9, 4, 1)
    # JAX refuses the derivative of the non-symmetric eigendecomposition (or of the
    # solver's while_loop), whichever it meets first
    with pytest.raises((NotImplementedError, ValueError), match="eigenvectors|while_loop"):
        jax.grad(lambda y: locojax.stable_lstsq(X[0], y, 1.0).residual)(jnp.asarray(Y[0]))


def test_vmap():
    X, Y = _unstable_batch(9, 4, 4)
    res = jax.vmap(lambda x, y: locojax.stable_lstsq(x, y, 0.99))(X, Y)
    for k in range(4):
        assert np.max(np.abs(np.linalg.eigvals(np.asarray(res.A[k])))) <= 0.99
        _check_certificate(res.A[k], res.P[k], 0.99)


@pytest.mark.user_input
def test_bad_input():
    X = np.random.default_rng(0).standard_normal((20, 4))
    with pytest.raises(ValueError, match="Y"):
        locojax.stable_lstsq(X, X[:, :3])
    with pytest.raises(ValueError, match="Y"):
        locojax.stable_lstsq(X, X[:10])
    with pytest.raises(ValueError, match="X"):
        locojax.stable_lstsq(X[0], X[0])
    with pytest.raises(ValueError, match="solver"):
        locojax.stable_lstsq(X, X, solver="cvxpy")
    for r in (0.0, -0.5, 1.5, float("nan")):
        with pytest.raises(ValueError, match="max_radius"):
            locojax.stable_lstsq(X, X, max_radius=r)
    Xn = X.copy()
    Xn[3, 1] = np.nan
    with pytest.raises(ValueError, match="X"):
        locojax.stable_lstsq(Xn, X)
    with pytest.raises(ValueError, match="Y"):
        locojax.stable_lstsq(X, np.where(Xn == Xn, X, np.inf))
    # under jit the value checks are eqx.error_if
    f = jax.jit(lambda x, y: locojax.stable_lstsq(x, y).A)
    with pytest.raises(Exception, match="NaN"):
        f(Xn, X).block_until_ready()


def _simulate(A, B, C, u):
    return simulate_np(locojax.StateSpace(A, B, C, np.zeros((C.shape[0], B.shape[1]))), u)


def _oscillators(rng, radii):
    n = 2 * len(radii)
    A = np.zeros((n, n))
    for i, rad in enumerate(radii):
        th = rng.uniform(0.2, 2.5)
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = rad * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    return A, rng.standard_normal((n, 2)), rng.standard_normal((2, n))


def test_po_moesp_stable():
    po_moesp = locojax.po_moesp
    r = 0.999
    rng = np.random.default_rng(11)
    for _ in range(40):  # short noisy data of a lightly damped system: LS A often unstable
        A, B, C = _oscillators(rng, rng.uniform(0.97, 0.999, 3))
        u = rng.standard_normal((120, 2))
        y0 = _simulate(A, B, C, u)
        y = y0 + 0.3 * y0.std(0) * rng.standard_normal(y0.shape)
        free = po_moesp(u, y, order=6, horizon=12)
        if float(np.max(np.abs(np.linalg.eigvals(np.asarray(free.model.A))))) > r:
            break
    else:
        pytest.fail("no unstable unconstrained estimate found")
    fixed = po_moesp(u, y, order=6, horizon=12, stable=True, max_radius=r)
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(fixed.model.A)))) <= r
    # the certificate travels with the result: r^2 P - A P A^T > 0 for the shift-equation A
    cert = fixed.stability
    assert free.stability is None and bool(cert.certified) and not bool(cert.was_stable)
    Ab, P = np.asarray(cert.A), np.asarray(cert.P)
    assert np.linalg.eigvalsh(r**2 * P - Ab @ P @ Ab.T).min() > 0 and np.linalg.eigvalsh(P).min() > 0

    # already stable: stable=True changes nothing
    A, B, C = _oscillators(rng, [0.5, 0.6, 0.7])
    u = rng.standard_normal((400, 2))
    y = _simulate(A, B, C, u) + 0.01 * rng.standard_normal((400, 2))
    a = po_moesp(u, y, order=6, horizon=12)
    b = po_moesp(u, y, order=6, horizon=12, stable=True, max_radius=r)
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(a.model.A)))) < r
    assert b.stability is None  # nothing was solved
    for name in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(np.asarray(getattr(a.model, name)), np.asarray(getattr(b.model, name)))


def test_hand_gradient_matches_autodiff():
    # the projected-gradient loop uses hand-written derivatives of f(S, B) = ||R S^-1 B S - Z||^2
    # (reduced form); check them against jax.grad of the plain composition
    rng = np.random.default_rng(12)
    n = 6
    R = jnp.asarray(rng.standard_normal((n, n)))
    Z = jnp.asarray(rng.standard_normal((n, n)))
    G, H, c = R.T @ R, R.T @ Z, jnp.sum(Z**2)
    S = jnp.asarray(np.eye(n) + 0.3 * rng.standard_normal((n, n)))
    B = jnp.asarray(0.5 * rng.standard_normal((n, n)))

    def plain(S, B):
        return jnp.sum((R @ jnp.linalg.inv(S) @ B @ S - Z) ** 2)

    f, (gS, gB) = _stability._soc_value_and_grad(G, H, c, S, B)
    rS, rB = jax.grad(plain, argnums=(0, 1))(S, B)
    np.testing.assert_allclose(float(f), float(plain(S, B)), rtol=1e-12)
    np.testing.assert_allclose(float(_stability._soc_value(G, H, c, S, B)), float(plain(S, B)), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(gS), np.asarray(rS), rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(np.asarray(gB), np.asarray(rB), rtol=1e-9, atol=1e-10)


def test_projection_is_singular_value_clipping():
    # the eigensolver-based projection against numpy's SVD (independent reference)
    rng = np.random.default_rng(13)
    B = 2.0 * rng.standard_normal((7, 7))
    U, s, Vt = np.linalg.svd(B)
    ref = (U * np.minimum(s, 1.5)) @ Vt
    got = np.asarray(_stability._clip_singular_values(jnp.asarray(B), 1.5))
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10)
    assert np.linalg.norm(got, 2) <= 1.5 * (1 + 1e-12)
