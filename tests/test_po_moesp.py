"""PO-MOESP: exact recovery, consistency, SLICOT agreement, multi-experiment, jit, errors."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import locojax
from locojax import _hankel, markov_parameters, po_moesp, simulate
from locojax.metrics import vaf


def random_system(rng, n, m, p, radius=(0.5, 0.95)):
    """Random stable MIMO system: a random A rescaled to a random spectral radius."""
    A = rng.standard_normal((n, n))
    A *= rng.uniform(*radius) / np.max(np.abs(np.linalg.eigvals(A)))
    return locojax.StateSpace(
        A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m))
    )


def simulate_np(model, u, x0=None):
    """Independent numpy reference of the state recursion."""
    A, B, C, D = (np.asarray(a) for a in (model.A, model.B, model.C, model.D))
    x = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, float)
    y = np.empty((u.shape[0], C.shape[0]))
    for t in range(u.shape[0]):
        y[t] = C @ x + D @ u[t]
        x = A @ x + B @ u[t]
    return y


def sorted_eigs(A):
    ev = np.linalg.eigvals(np.asarray(A))
    return ev[np.lexsort((ev.imag, ev.real))]


def eig_distance(A1, A2):
    """Max distance of matched eigenvalues (greedy nearest matching)."""
    e1, e2 = list(np.linalg.eigvals(np.asarray(A1))), list(np.linalg.eigvals(np.asarray(A2)))
    worst = 0.0
    for z in e1:
        j = int(np.argmin([abs(z - w) for w in e2]))
        worst = max(worst, abs(z - e2.pop(j)))
    return worst


def validation_vaf(model, u, y):
    x0 = locojax.estimate_x0(model, u, y)
    return float(vaf(y, simulate(model, u, x0)))


# --------------------------------------------------------------------------- Gram


@pytest.mark.parametrize("T,q,s", [(13, 2, 3), (700, 5, 4)])
def test_gram_equals_explicit_hankel_gram(T, q, s):
    rng = np.random.default_rng(0)
    w = rng.standard_normal((T, q))
    cols = T - 2 * s + 1
    H = np.concatenate([w[i : i + cols].T for i in range(2 * s)], axis=0)
    G = np.asarray(_hankel.hankel_gram(jnp.asarray(w), s))
    np.testing.assert_allclose(G, H @ H.T, rtol=1e-12, atol=1e-12 * np.abs(H @ H.T).max())
    perm = tuple(int(i) for i in rng.permutation(2 * s * q))
    R = np.asarray(_hankel.hankel_r_factor(jnp.asarray(w), s, perm))
    Hp = H[list(perm)]
    np.testing.assert_allclose(R.T @ R, Hp @ Hp.T, atol=1e-11 * np.abs(H @ H.T).max())
    assert np.allclose(np.tril(R, -1), 0.0)


# --------------------------------------------------------------------------- exact recovery


@pytest.mark.parametrize(
    "n,m,p,s,T",
    [(2, 1, 1, 4, 600), (5, 2, 3, 8, 1500), (8, 3, 12, 10, 1500), (20, 4, 20, 21, 1400)],
)
def test_exact_recovery_noise_free(n, m, p, s, T):
    rng = np.random.default_rng(n * 100 + m * 10 + p)
    true = random_system(rng, n, m, p)
    u = rng.standard_normal((T, m))
    x0 = rng.standard_normal(n)
    y = simulate_np(true, u, x0)
    res = po_moesp(u, y, horizon=s)  # order picked from the singular values
    assert res.order == n
    assert res.horizon == s
    assert eig_distance(res.model.A, true.A) < 1e-8
    mk = np.asarray(markov_parameters(res.model, 3 * n))
    mk_true = np.asarray(markov_parameters(true, 3 * n))
    assert np.abs(mk - mk_true).max() / np.abs(mk_true).max() < 1e-8
    # x0 (eq. 16) reproduces the record: compare outputs, basis-free.
    yhat = simulate_np(res.model, u, np.asarray(res.x0[0]))
    assert np.abs(yhat - y).max() / np.abs(y).max() < 1e-8


def test_autonomous_oscillator_m0():
    """m = 0: a noise-free sum of sinusoids; eigenvalues on the unit circle are recovered."""
    T, omegas = 800, np.array([0.05, 0.21, 0.7])
    t = np.arange(T)
    y = np.stack(
        [np.sin(omegas[0] * t) + 0.5 * np.cos(omegas[2] * t), np.cos(omegas[1] * t + 0.3) - np.sin(omegas[0] * t)],
        axis=1,
    )
    u = np.zeros((T, 0))
    res = po_moesp(u, y, order=6, horizon=10)
    assert res.model.B.shape == (6, 0) and res.model.D.shape == (2, 0)
    ev = np.linalg.eigvals(np.asarray(res.model.A))
    np.testing.assert_allclose(np.abs(ev), 1.0, atol=1e-8)
    np.testing.assert_allclose(np.sort(np.abs(np.angle(ev))), np.repeat(np.sort(omegas), 2), atol=1e-8)
    yhat = simulate(res.model, jnp.zeros((T, 0)), res.x0[0])
    assert np.abs(np.asarray(yhat) - y).max() < 1e-7
    auto = po_moesp(u, y, horizon=10)
    assert auto.order == 6


# --------------------------------------------------------------------------- noisy data


def _noisy_data(rng, true, T, noise):
    u = rng.standard_normal((T, true.ninputs))
    y = simulate_np(true, u) + noise * rng.standard_normal((T, true.noutputs))
    return u, y


def test_consistency_error_shrinks_with_n():
    rng = np.random.default_rng(7)
    true = random_system(rng, 4, 2, 3, radius=(0.8, 0.9))
    errs = []
    for T in (1000, 10000, 100000):
        u, y = _noisy_data(rng, true, T, 0.3)
        res = po_moesp(u, y, order=4, horizon=8)
        mk = np.asarray(markov_parameters(res.model, 12))
        mk_true = np.asarray(markov_parameters(true, 12))
        errs.append(np.linalg.norm(mk - mk_true) / np.linalg.norm(mk_true))
    assert errs[2] < errs[1] < errs[0]
    assert errs[2] < 0.5 * errs[0]


# --------------------------------------------------------------------------- SLICOT


def _slicot_single(u, y, n, s):
    import ctrlsys  # SLICOT, a test dependency
    m, p = u.shape[1], y.shape[1]
    _, r, _, _, info = ctrlsys.ib01ad(
        "M", "C", "N", "O", "N", "N", s, m, p, np.asfortranarray(u), np.asfortranarray(y), 0.0, -1.0
    )
    assert info == 0
    out = ctrlsys.ib01bd("C", "A", "K", s, n, m, p, u.shape[0], r, 0.0)
    assert out[-1] == 0
    A, C, B, D = out[:4]
    return locojax.StateSpace(A, B, C, D)


def _slicot_multi(us, ys, n, s):
    import ctrlsys  # SLICOT, a test dependency
    m, p = us[0].shape[1], ys[0].shape[1]
    r = iwork = None
    for k, (u, y) in enumerate(zip(us, ys)):
        batch = "F" if k == 0 else ("L" if k == len(us) - 1 else "I")
        args = ("M", "C", batch, "N", s, m, p, np.asfortranarray(u), np.asfortranarray(y))
        if batch == "F":
            r, iwork, _, info = ctrlsys.ib01md(*args)
        elif batch == "I":
            r, iwork, _, info = ctrlsys.ib01md(*args, r=r, iwork=iwork)
        else:
            r, _, info = ctrlsys.ib01md(*args, r=r, iwork=iwork)
        assert info == 0
    r, *_, info = ctrlsys.ib01nd("M", "N", s, m, p, r, 0.0)
    assert info == 0
    out = ctrlsys.ib01bd("C", "A", "K", s, n, m, p, sum(u.shape[0] for u in us), r, 0.0)
    assert out[-1] == 0
    A, C, B, D = out[:4]
    return locojax.StateSpace(A, B, C, D)


def test_vaf_matches_slicot_single_experiment():
    rng = np.random.default_rng(11)
    true = random_system(rng, 6, 2, 4, radius=(0.85, 0.95))
    u, y = _noisy_data(rng, true, 4000, 0.5)
    uv, yv = _noisy_data(rng, true, 3000, 0.5)
    ours = po_moesp(u, y, order=6, horizon=10).model
    ref = _slicot_single(u, y, 6, 10)
    v_ours, v_ref = validation_vaf(ours, uv, yv), validation_vaf(ref, uv, yv)
    assert v_ref > 50.0  # the comparison is meaningful
    assert v_ours >= v_ref - 0.01


def test_vaf_matches_slicot_multi_experiment():
    rng = np.random.default_rng(12)
    true = random_system(rng, 6, 2, 4, radius=(0.85, 0.95))
    us, ys = [], []
    for T in (900, 1300, 1100):
        u = rng.standard_normal((T, 2))
        us.append(u)
        ys.append(simulate_np(true, u, 5 * rng.standard_normal(6)) + 0.5 * rng.standard_normal((T, 4)))
    uv, yv = _noisy_data(rng, true, 3000, 0.5)
    ours = po_moesp(us, ys, order=6, horizon=10)
    assert ours.x0.shape == (3, 6)
    ref = _slicot_multi(us, ys, 6, 10)
    v_ours, v_ref = validation_vaf(ours.model, uv, yv), validation_vaf(ref, uv, yv)
    assert v_ref > 50.0
    assert v_ours >= v_ref - 0.01


# --------------------------------------------------------------------------- multi-experiment


def test_multi_experiment_as_good_as_one_long_and_better_than_glued():
    rng = np.random.default_rng(5)
    n, m, p, s, K, T = 4, 2, 3, 8, 8, 500
    true = random_system(rng, n, m, p, radius=(0.9, 0.97))
    us, ys = [], []
    for _ in range(K):
        u = rng.standard_normal((T, m))
        us.append(u)
        ys.append(simulate_np(true, u, 30.0 * rng.standard_normal(n)) + 0.2 * rng.standard_normal((T, p)))
    u_long, y_long = _noisy_data(rng, true, K * T, 0.2)
    mk_true = np.asarray(markov_parameters(true, 20))

    def markov_error(model):
        mk = np.asarray(markov_parameters(model, 20))
        return np.linalg.norm(mk - mk_true) / np.linalg.norm(mk_true)

    e_multi = markov_error(po_moesp(us, ys, order=n, horizon=s).model)
    e_long = markov_error(po_moesp(u_long, y_long, order=n, horizon=s).model)
    e_glued = markov_error(po_moesp(np.concatenate(us), np.concatenate(ys), order=n, horizon=s).model)
    assert e_multi < 2.0 * e_long
    assert e_glued > 3.0 * e_multi


# --------------------------------------------------------------------------- JAX transforms


def test_no_retrace_on_repeated_calls():
    rng = np.random.default_rng(3)
    true = random_system(rng, 3, 1, 2)
    data = [_noisy_data(rng, true, 400, 0.1) for _ in range(3)]
    po_moesp(*data[0], order=3, horizon=5)
    before = dict(_hankel.TRACE_COUNT)
    po_moesp(*data[1], order=3, horizon=5)
    assert _hankel.TRACE_COUNT == before  # gram, factor+SVD, finish (A, C, B, D, x0) kernels
    assert before.get("finish", 0) >= 1 and before["gram"] >= 1

    @eqx.debug.assert_max_traces(max_traces=1)
    def identify(u, y):
        res = po_moesp(u, y, order=3, horizon=5)
        return res.model, res.x0

    jitted = eqx.filter_jit(identify)
    out = [jitted(jnp.asarray(u), jnp.asarray(y)) for u, y in data]
    host = po_moesp(*data[2], order=3, horizon=5)
    np.testing.assert_allclose(
        np.asarray(markov_parameters(out[2][0], 8)), np.asarray(markov_parameters(host.model, 8)), rtol=1e-9, atol=1e-12
    )


def test_lengths_in_one_bucket_share_one_trace():
    """Records of different lengths in one bucket reuse every kernel (no retrace) and stay exact."""
    assert _hankel.bucket_length(300) == _hankel.bucket_length(410) >= 410
    rng = np.random.default_rng(8)
    true = random_system(rng, 3, 1, 2)
    w = rng.standard_normal((410, 3))
    _hankel.hankel_gram(jnp.asarray(w[:300]), 4)
    before = dict(_hankel.TRACE_COUNT)
    for T in (300, 371, 410):  # the Gram read at the true end of each zero-padded record
        cols = T - 8 + 1
        H = np.concatenate([w[i : i + cols].T for i in range(8)], axis=0)
        G = np.asarray(_hankel.hankel_gram(jnp.asarray(w[:T]), 4))
        np.testing.assert_allclose(G, H @ H.T, rtol=1e-12, atol=1e-12 * np.abs(H @ H.T).max())
    assert _hankel.TRACE_COUNT == before

    # Noise-free multi-experiment data (the QR fallback runs), then other lengths in the
    # same bucket: nothing retraces, and the system is still recovered exactly.
    def data(lengths):
        us = [rng.standard_normal((T, 1)) for T in lengths]
        return us, [simulate_np(true, u, rng.standard_normal(3)) for u in us]

    po_moesp(*data([300, 350]), order=3, horizon=5, x0_samples=None)
    before = dict(_hankel.TRACE_COUNT)
    assert before["qr"] >= 1
    us, ys = data([333, 401])
    res = po_moesp(us, ys, order=3, horizon=5, x0_samples=None)
    assert _hankel.TRACE_COUNT == before
    assert eig_distance(res.model.A, true.A) < 1e-8
    for u, y, x0 in zip(us, ys, res.x0):
        assert np.abs(simulate_np(res.model, u, np.asarray(x0)) - y).max() / np.abs(y).max() < 1e-8


def test_nan_under_jit_raises_runtime_error():
    rng = np.random.default_rng(4)
    u, y = _noisy_data(rng, random_system(rng, 2, 1, 1), 200, 0.1)
    y[17, 0] = np.nan
    with pytest.raises(Exception, match="NaN or inf"):
        jax.block_until_ready(eqx.filter_jit(lambda u, y: po_moesp(u, y, order=2, horizon=4).model)(u, y))


# --------------------------------------------------------------------------- stability hook


def test_stable_hook_projects_unstable_a():
    rng = np.random.default_rng(9)
    # Glued records of an unstable-looking system: a near-unit-circle oscillator plus
    # noise, so the unconstrained estimate has rho(A) > 0.9.
    T = 1200
    t = np.arange(T)
    u = rng.standard_normal((T, 1))
    y = np.stack([np.sin(0.1 * t) * np.exp(0.0005 * t), np.cos(0.1 * t)], axis=1) + 0.01 * rng.standard_normal((T, 2))
    free = po_moesp(u, y, order=2, horizon=6)
    assert float(free.model.spectral_radius()) > 0.9
    same = po_moesp(u, y, order=2, horizon=6, stable=True, max_radius=1.5)
    np.testing.assert_allclose(np.asarray(same.model.A), np.asarray(free.model.A))
    bounded = po_moesp(u, y, order=2, horizon=6, stable=True, max_radius=0.9)
    assert float(bounded.model.spectral_radius()) <= 0.9 + 1e-9
    # B, D and x0 were re-estimated for the new A: x0 is the eq.-16 optimum for that model.
    x0 = locojax.estimate_x0(bounded.model, u[:1000], y[:1000])
    np.testing.assert_allclose(np.asarray(bounded.x0[0]), np.asarray(x0), rtol=1e-8, atol=1e-10)


# --------------------------------------------------------------------------- bad input


def _ok_data(T=100, m=1, p=2):
    rng = np.random.default_rng(0)
    return rng.standard_normal((T, m)), rng.standard_normal((T, p))


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda u, y: ([u, u[:50]], [y, y[:40]]), "u .*50 samples but y has 40"),
        (lambda u, y: ([u, u[:, :0]], [y, y]), "u \\(experiment 1\\) has 0 channels"),
        (lambda u, y: ([u, u], [y, y[:, :1]]), "y \\(experiment 1\\) has 1 channels"),
        (lambda u, y: (u[:90], y), "u has 90 samples but y has 100"),
        (lambda u, y: ([u], [y, y]), "u has 1 experiments but y has 2"),
        (lambda u, y: (u, [y]), "both be arrays"),
    ],
)
def test_bad_shapes(make, match):
    u, y = make(*_ok_data())
    with pytest.raises(ValueError, match=match):
        po_moesp(u, y, order=2, horizon=4)


def test_bad_horizon_order_and_lengths():
    u, y = _ok_data()
    with pytest.raises(ValueError, match="horizon must be >= 2"):
        po_moesp(u, y, order=1, horizon=1)
    with pytest.raises(ValueError, match="order \\(4\\) must be smaller than horizon \\(4\\)"):
        po_moesp(u, y, order=4, horizon=4)
    with pytest.raises(ValueError, match="at least 60 per experiment"):
        po_moesp([u, u[:50]], [y, y[:50]], order=2, horizon=30)
    with pytest.raises(ValueError, match="needs at least 2\\*horizon\\*\\(m\\+p\\) = 120"):
        po_moesp(u, y, order=2, horizon=20)


@pytest.mark.parametrize("which", ["u", "y"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_inf_rejected(which, bad):
    u, y = _ok_data()
    (u if which == "u" else y)[10, 0] = bad
    with pytest.raises(ValueError, match=f"{which} contains NaN or inf"):
        po_moesp(u, y, order=2, horizon=4)
