"""Tests for locojax.refine (output-error refinement through the simulator).

References are independent of refine: the true systems that generated the data
(their eigenvalues and noise-free outputs), central finite differences, and
exact equality for the parts that must not move. Compilations are the slow
part, so calls that share shapes and options share one module-scoped fixture.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest

import locojax
from locojax._refine import _refine
from locojax._refine._problem import OutputErrorProblem, contraction, contraction_inverse

N_STATES, N_IN, N_OUT = 4, 2, 3
LENGTHS = (300, 200)  # two experiments of different lengths (padding + mask path)


def _system(poles, seed, d_scale=0.1):
    """A real (n, n) A with the given poles (complex ones as conjugate pairs), random basis."""
    rng = np.random.default_rng(seed)
    blocks = []
    for p in poles:
        if np.iscomplexobj(p) and abs(np.imag(p)) > 0:
            a, b = np.real(p), np.imag(p)
            blocks.append(np.array([[a, b], [-b, a]]))
        else:
            blocks.append(np.array([[float(np.real(p))]]))
    n = sum(b.shape[0] for b in blocks)
    A = np.zeros((n, n))
    i = 0
    for b in blocks:
        A[i : i + b.shape[0], i : i + b.shape[0]] = b
        i += b.shape[0]
    T = rng.standard_normal((n, n)) + 2 * np.eye(n)
    A = T @ A @ np.linalg.inv(T)
    B = rng.standard_normal((n, N_IN))
    C = rng.standard_normal((N_OUT, n))
    D = d_scale * rng.standard_normal((N_OUT, N_IN))
    return locojax.StateSpace(A, B, C, D)


def _data(model, lengths, seed, noise=0.05):
    rng = np.random.default_rng(seed)
    us, ys = [], []
    for T in lengths:
        u = rng.standard_normal((T, model.ninputs))
        x0 = rng.standard_normal(model.nstates)
        y = np.asarray(locojax.simulate(model, u, x0)) + noise * rng.standard_normal((T, model.noutputs))
        us.append(u)
        ys.append(y)
    return us, ys


def _perturb(model, seed, scale):
    rng = np.random.default_rng(seed)
    return locojax.StateSpace(
        model.A + 0.2 * scale * rng.standard_normal(model.A.shape),
        model.B + scale * rng.standard_normal(model.B.shape),
        model.C + scale * rng.standard_normal(model.C.shape),
        model.D + scale * rng.standard_normal(model.D.shape),
    )


def _val_error(model, true, seed=123, T=1000):
    """Relative simulation error on fresh noise-free data from the true system (zero x0)."""
    u = np.random.default_rng(seed).standard_normal((T, true.ninputs))
    y = np.asarray(locojax.simulate(true, u))
    yhat = np.asarray(locojax.simulate(model, u))
    return float(np.sum((yhat - y) ** 2) / np.sum(y**2))


def _rho(model):
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(model.A)))))


TRUE = _system([0.9, 0.6 + 0.3j, -0.5], seed=1)
# Near the bound: one pole just outside the unit circle, so an unconstrained fit goes past 0.99.
NEAR = _system([1.002, 0.5 + 0.2j, 0.3], seed=2)
NEAR_START = locojax.StateSpace(
    NEAR.A - 0.06 * np.eye(N_STATES), NEAR.B + 0.05, NEAR.C, NEAR.D
)  # shifted poles: rho about 0.94


@pytest.fixture(scope="module")
def counted():
    """Route refine through a trace-counting jit for this module (shared compile cache)."""
    counted = eqx.debug.assert_max_traces(_refine._refine_jit.__wrapped__, max_traces=None)
    original = _refine._refine_jit
    _refine._refine_jit = eqx.filter_jit(counted)
    yield counted
    _refine._refine_jit = original


@pytest.fixture(scope="module")
def fitted(counted):
    """Two refine calls with the default options and the same shapes, new values."""
    traces_before = eqx.debug.get_num_traces(counted)
    start = _perturb(TRUE, seed=3, scale=0.05)
    u, y = _data(TRUE, LENGTHS, seed=4)
    res = locojax.refine(start, u, y, throw=False)
    traces_first = eqx.debug.get_num_traces(counted)
    u2, y2 = _data(NEAR, LENGTHS, seed=5)
    # New values and a new bound, same shapes. The optimum lies on the bound, which
    # the stable parametrisation only approaches asymptotically (so throw=False).
    res2 = locojax.refine(NEAR_START, u2, y2, max_radius=0.99, throw=False)
    traces = (traces_before, traces_first, eqx.debug.get_num_traces(counted))
    return dict(start=start, u=u, y=y, res=res, u2=u2, y2=y2, res2=res2, traces=traces)


def test_contraction_map_round_trip():
    rng = np.random.default_rng(0)
    N = rng.standard_normal((5, 5))
    N = 0.97 * N / np.linalg.norm(N, 2)
    M = contraction_inverse(jnp.asarray(N))
    np.testing.assert_allclose(np.asarray(contraction(M)), N, atol=1e-10)
    big = contraction(jnp.asarray(1e3 * rng.standard_normal((5, 5))))
    assert np.linalg.norm(np.asarray(big), 2) < 1.0


def test_simulate_gradient_matches_finite_differences():
    model = _perturb(TRUE, seed=7, scale=0.02)
    u, y = _data(TRUE, (60,), seed=8)
    u, y = jnp.asarray(u[0]), jnp.asarray(y[0])
    x0 = jnp.asarray(np.random.default_rng(9).standard_normal(N_STATES))

    def loss(params):
        A, B, C, D, x = params
        return jnp.sum((locojax.simulate(locojax.StateSpace(A, B, C, D), u, x) - y) ** 2)

    params = (model.A, model.B, model.C, model.D, x0)
    grad = jax.jit(jax.grad(loss))(params)
    loss = jax.jit(loss)
    rng = np.random.default_rng(10)
    eps = 1e-6
    for _ in range(4):
        direction = tuple(jnp.asarray(rng.standard_normal(p.shape)) for p in params)
        plus = tuple(p + eps * d for p, d in zip(params, direction))
        minus = tuple(p - eps * d for p, d in zip(params, direction))
        fd = (float(loss(plus)) - float(loss(minus))) / (2 * eps)
        ad = sum(float(jnp.sum(g * d)) for g, d in zip(grad, direction))
        np.testing.assert_allclose(ad, fd, rtol=1e-6)


def test_refine_lowers_loss_and_validation_error(fitted):
    res, start = fitted["res"], fitted["start"]
    assert res.status == optx.RESULTS.successful
    assert float(res.loss) <= float(res.initial_loss)
    assert float(res.loss) < 0.1 * float(res.initial_loss)
    assert _val_error(res.model, TRUE) < 0.2 * _val_error(start, TRUE)
    # Poles recovered (the true system is the reference; basis-free comparison).
    true_poles = np.sort_complex(np.linalg.eigvals(np.asarray(TRUE.A)))
    got_poles = np.sort_complex(np.linalg.eigvals(np.asarray(res.model.A)))
    np.testing.assert_allclose(got_poles, true_poles, atol=0.03)
    assert res.x0.shape == (len(LENGTHS), N_STATES)
    assert _rho(res.model) <= 0.999


def test_loss_matches_its_definition(fitted):
    """The reported loss is the normalised mean squared simulation error, recomputed here."""
    res, u, y = fitted["res"], fitted["u"], fitted["y"]
    sy = np.std(np.concatenate(y), axis=0)
    err = [np.asarray(locojax.simulate(res.model, uk, xk)) - yk for uk, yk, xk in zip(u, y, np.asarray(res.x0))]
    expected = np.sum((np.concatenate(err) / sy) ** 2) / sum(LENGTHS)
    np.testing.assert_allclose(float(res.loss), expected, rtol=1e-8)


def test_no_retracing_on_repeated_same_shape_calls(fitted):
    before, first, second = fitted["traces"]
    assert first == before + 1
    assert second == first


def test_stability_kept_where_unconstrained_goes_unstable(fitted):
    res2 = fitted["res2"]
    assert _rho(NEAR_START) < 0.99
    assert _rho(res2.model) <= 0.99
    assert float(res2.loss) <= float(res2.initial_loss)
    assert float(res2.loss) < 0.5 * float(res2.initial_loss)
    # The data come from a system with a pole at 1.002, so the unconstrained optimum is
    # unstable; the refined model is pressed against the bound but stays inside it.
    assert _rho(res2.model) > 0.98


def test_fit_options_keep_fixed_matrices():
    start = _perturb(TRUE, seed=11, scale=0.05)
    start = locojax.StateSpace(start.A, start.B, start.C, jnp.zeros((N_OUT, N_IN)))
    u, y = _data(TRUE, LENGTHS, seed=12)
    res = locojax.refine(start, u, y, fit=("A", "B", "x0"), max_steps=50, throw=False)
    assert np.array_equal(np.asarray(res.model.D), np.zeros((N_OUT, N_IN)))
    assert np.array_equal(np.asarray(res.model.C), np.asarray(start.C))
    assert not np.allclose(np.asarray(res.model.A), np.asarray(start.A))
    assert float(res.loss) < float(res.initial_loss)


def test_vmap_over_a_batch_of_models(fitted):
    starts = [fitted["start"]] + [_perturb(TRUE, seed=s, scale=0.05) for s in (21, 22)]
    batch = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *starts)
    out = jax.vmap(lambda m: locojax.refine(m, fitted["u"], fitted["y"], throw=False))(batch)
    assert out.model.A.shape == (3, N_STATES, N_STATES)
    assert np.all(np.asarray(out.loss) <= np.asarray(out.initial_loss))
    assert np.all(np.asarray(out.loss) < 0.1 * np.asarray(out.initial_loss))
    assert np.all(np.max(np.abs(np.linalg.eigvals(np.asarray(out.model.A))), axis=-1) <= 0.999)
    # Element 0 is the fixture's unbatched problem: same optimum.
    np.testing.assert_allclose(float(out.loss[0]), float(fitted["res"].loss), rtol=1e-5)


def test_gauss_newton_reaches_the_same_optimum(fitted):
    res = locojax.refine(fitted["start"], fitted["u"], fitted["y"], solver="gauss_newton", throw=False)
    assert float(res.loss) < 0.1 * float(res.initial_loss)
    np.testing.assert_allclose(float(res.loss), float(fitted["res"].loss), rtol=0.05)
    assert _rho(res.model) <= 0.999


def test_ftol_stop_ends_no_later_at_the_same_loss(fitted):
    """MINPACK's ftol test only cuts the tail where the loss no longer moves: against the
    Cauchy test alone (ftol=0) it takes no more steps and ends within 1e-7 of its loss."""
    cauchy = locojax.refine(fitted["start"], fitted["u"], fitted["y"], ftol=0.0, throw=False)
    res = fitted["res"]
    assert res.status == optx.RESULTS.successful
    assert cauchy.status == optx.RESULTS.successful
    assert int(res.stats["num_steps"]) <= int(cauchy.stats["num_steps"])
    np.testing.assert_allclose(float(res.loss), float(cauchy.loss), rtol=1e-7)


@pytest.mark.user_input
def test_failed_solve_raises_unless_throw_false(fitted):
    # (BFGS here also exercises that solver path; 3 steps cannot converge.)
    with pytest.raises(Exception, match="did not converge"):
        out = locojax.refine(fitted["start"], fitted["u"], fitted["y"], solver="bfgs", max_steps=3)
        jax.block_until_ready(out)


@pytest.mark.user_input
def test_bad_inputs_raise_value_errors_naming_the_argument(fitted):
    start, u, y = fitted["start"], fitted["u"], fitted["y"]
    with pytest.raises(ValueError, match="u has 300 samples but y has 299"):
        locojax.refine(start, u[0], y[0][:-1])
    with pytest.raises(ValueError, match=r"y\[1\] must have shape"):
        locojax.refine(start, u, [y[0], y[1][:, :2]])
    with pytest.raises(ValueError, match="u has 2 experiments but y has 1"):
        locojax.refine(start, u, y[:1])
    bad = y[0].copy()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match="y contains NaN"):
        locojax.refine(start, u[0], bad)
    with pytest.raises(ValueError, match="x0 must be"):
        locojax.refine(start, u, y, x0=np.zeros((3, N_STATES)))
    with pytest.raises(ValueError, match="fit must be"):
        locojax.refine(start, u, y, fit=("A", "E"))
    with pytest.raises(ValueError, match="solver must be"):
        locojax.refine(start, u, y, solver="adam")
    with pytest.raises(ValueError, match="ftol must be"):
        locojax.refine(start, u, y, ftol=-1.0)
    unstable = locojax.StateSpace(1.1 * np.eye(N_STATES), start.B, start.C, start.D)
    with pytest.raises(ValueError, match="max_radius"):
        locojax.refine(unstable, u, y)


def test_refines_a_po_moesp_estimate_from_short_coloured_noise_data(counted):
    po_moesp = locojax.po_moesp
    rng = np.random.default_rng(31)
    us, ys = [], []
    for T in LENGTHS:  # same shapes and options as `fitted`: no new compilation
        u = rng.standard_normal((T, N_IN))
        clean = np.asarray(locojax.simulate(TRUE, u, rng.standard_normal(N_STATES)))
        # Coloured output noise (AR(1), pole 0.95), about 30 % of the output std.
        e = rng.standard_normal((T, N_OUT))
        v = np.zeros_like(e)
        for t in range(1, T):
            v[t] = 0.95 * v[t - 1] + e[t]
        v *= 0.3 * clean.std(axis=0) / v.std(axis=0)
        us.append(u)
        ys.append(clean + v)
    est = po_moesp(us, ys, N_STATES, 10, stable=True)
    res = locojax.refine(est.model, us, ys, throw=False)
    assert float(res.loss) <= float(res.initial_loss)
    assert _val_error(res.model, TRUE) < _val_error(est.model, TRUE)
    assert _rho(res.model) <= 0.999


def test_blocked_sensitivities_match_jacfwd_of_simulate_with_padding():
    """The structured Z^T Z, Z = [J r], used by the Levenberg-Marquardt loop against
    jax.jacfwd of the plain scan (locojax.simulate), per experiment, with a masked padded
    tail and a length that is not a multiple of the block."""
    from locojax._refine import _sensitivity

    model = _perturb(TRUE, seed=41, scale=0.05)
    A, B, C, D = (jnp.asarray(getattr(model, k)) for k in "ABCD")
    us, ys = _data(TRUE, (75, 40), seed=42)
    T = 75
    rng = np.random.default_rng(43)
    for uk, yk in zip(us, ys):
        L = uk.shape[0]
        u = jnp.asarray(np.pad(uk, ((0, T - L), (0, 0))))
        y = jnp.asarray(np.pad(yk, ((0, T - L), (0, 0))))
        wgt = jnp.asarray((np.arange(T) < L).astype(float))
        x0 = jnp.asarray(rng.standard_normal(N_STATES))

        def resid(A, B, C, D, x0):
            yhat = locojax.simulate(locojax.StateSpace(A, B, C, D), u, x0)
            return ((yhat - y) * wgt[:, None]).reshape(-1)

        jA, jB, jC, jD, jx = jax.jacfwd(resid, argnums=(0, 1, 2, 3, 4))(A, B, C, D, x0)
        jM = jnp.concatenate([jA, jB], axis=-1).reshape(T * N_OUT, -1)  # [A B] row-major
        expected = jnp.concatenate(
            [jM, jx, jC.reshape(T * N_OUT, -1), jD.reshape(T * N_OUT, -1), resid(A, B, C, D, x0)[:, None]], axis=1
        )
        got, r = jax.jit(_sensitivity.residual_gram, static_argnums=8)(A, B, C, D, x0, u, y, L, 16)
        ref = expected.T @ expected
        assert got.shape == ref.shape
        np.testing.assert_allclose(np.asarray(got), np.asarray(ref), rtol=1e-10, atol=1e-10 * float(jnp.max(jnp.abs(ref))))
        np.testing.assert_allclose(np.asarray(r).reshape(-1), np.asarray(expected[:, -1]), rtol=1e-10, atol=1e-12)
        assert np.all(np.asarray(r)[L:] == 0.0)  # padded rows carry nothing
        sim = _sensitivity.simulate_blocked(A, B, C, D, x0, u, 16)
        np.testing.assert_allclose(np.asarray(sim), np.asarray(locojax.simulate(model, u, x0)), rtol=1e-12, atol=1e-12)


def test_lm_normal_equations_match_jacfwd_of_the_residuals():
    """J^T J and J^T r at a generic point (constrained A, two padded experiments,
    regularisation) from the structured path equal those of jax.jacfwd through
    locojax.simulate and the contraction map."""
    start = _perturb(TRUE, seed=51, scale=0.05)
    u, y = _data(TRUE, (50, 35), seed=52)
    U, Y, mask, _ = _refine._prepare(start, u, y, None)
    n, K = N_STATES, 2
    rng = np.random.default_rng(53)
    fixed = dict(A=jnp.asarray(start.A), B=jnp.asarray(start.B), C=jnp.asarray(start.C), D=jnp.asarray(start.D), x0=jnp.asarray(rng.standard_normal((K, n))))
    fit = ("A", "B", "C", "D", "x0")
    radius, reg = jnp.asarray(0.999), jnp.asarray(0.3)
    N0 = contraction(jnp.asarray(0.3 * rng.standard_normal((n, n))))
    theta = {k: fixed[k] for k in fit}
    theta["A"] = jnp.asarray(0.3 * rng.standard_normal((n, n)))
    flat, unravel = jax.flatten_util.ravel_pytree(theta)
    phi0 = dict(fixed, A=radius * N0)
    w = mask[..., None]
    nvalid = jnp.sum(mask)
    problem = OutputErrorProblem(
        fixed=fixed,
        phi0=jnp.concatenate([phi0[k].reshape(-1) for k in sorted(fit)]),
        Us=U,
        Ys=Y,
        weight=w,
        lengths=jnp.sum(mask, axis=1).astype(jnp.int32),
        nvalid=nvalid,
        max_radius=radius,
        regularisation=reg,
        unravel=unravel,
        fit=fit,
        constrained=True,
    )
    r, G, g = eqx.filter_jit(lambda pr, th: pr.normal_equations(th))(problem, flat)

    def residuals(th):
        mats = dict(fixed)
        mats.update(unravel(th))
        mats["A"] = radius * contraction(mats["A"])
        ss = locojax.StateSpace(mats["A"], mats["B"], mats["C"], mats["D"])
        Yhat = jax.vmap(lambda uk, xk: locojax.simulate(ss, uk, xk))(U, mats["x0"])
        data = ((Yhat - Y) * w / jnp.sqrt(nvalid)).reshape(-1)
        regr = [jnp.sqrt(reg) * (mats[k] - phi0[k]).reshape(-1) for k in sorted(fit)]
        return jnp.concatenate([data, *regr])

    J = jax.jit(jax.jacfwd(residuals))(flat)
    r_ref = jax.jit(residuals)(flat)
    np.testing.assert_allclose(np.asarray(r), np.asarray(r_ref), rtol=1e-10, atol=1e-12)
    scale = float(jnp.max(jnp.abs(J.T @ J)))
    np.testing.assert_allclose(np.asarray(G), np.asarray(J.T @ J), rtol=1e-9, atol=1e-11 * scale)
    np.testing.assert_allclose(np.asarray(g), np.asarray(J.T @ r_ref), rtol=1e-9, atol=1e-11 * scale)


@pytest.mark.parametrize(
    "n,m,p,T,L,block",
    [
        (4, 2, 3, 45, 37, 8),  # few outputs, length cut inside a block
        (2, 1, 6, 45, 37, 8),  # many outputs (C, D columns dominate)
        (3, 2, 2, 48, 32, 16),  # length a multiple of the block: no cut block
        (3, 2, 2, 48, 48, 16),  # no padding
        (3, 1, 4, 40, 5, 16),  # shorter than one block
    ],
)
def test_residual_gram_matches_jacfwd(n, m, p, T, L, block):
    """residual_gram's block-kernel sums (J never formed) against Z^T Z of Z = [J r] from
    jax.jacfwd of locojax.simulate, for padded records cut anywhere relative to the block."""
    from locojax._refine import _sensitivity

    rng = np.random.default_rng(61 + p + L)
    A = jnp.asarray(0.9 * np.linalg.qr(rng.standard_normal((n, n)))[0])
    B, C, D = (jnp.asarray(rng.standard_normal(s)) for s in ((n, m), (p, n), (p, m)))
    x0 = jnp.asarray(rng.standard_normal(n))
    u = jnp.asarray(rng.standard_normal((T, m)))
    y = jnp.asarray(rng.standard_normal((T, p)))
    wgt = jnp.asarray((np.arange(T) < L).astype(float))

    def resid(A, B, C, D, x0):
        yhat = locojax.simulate(locojax.StateSpace(A, B, C, D), u, x0)
        return ((yhat - y) * wgt[:, None]).reshape(-1)

    jA, jB, jC, jD, jx = jax.jacfwd(resid, argnums=(0, 1, 2, 3, 4))(A, B, C, D, x0)
    jM = jnp.concatenate([jA, jB], axis=-1).reshape(T * p, -1)
    Z = jnp.concatenate([jM, jx, jC.reshape(T * p, -1), jD.reshape(T * p, -1), resid(A, B, C, D, x0)[:, None]], axis=1)
    got, r = jax.jit(_sensitivity.residual_gram, static_argnums=8)(A, B, C, D, x0, u, y, L, block)
    ref = Z.T @ Z
    np.testing.assert_allclose(np.asarray(got), np.asarray(ref), rtol=1e-10, atol=1e-10 * float(jnp.max(jnp.abs(ref))))
    np.testing.assert_allclose(np.asarray(r).reshape(-1), np.asarray(Z[:, -1]), rtol=1e-10, atol=1e-12)
