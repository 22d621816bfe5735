"""PO-MOESP: exact recovery, consistency, SLICOT agreement, multi-experiment, jit, errors."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import locojax
from locojax._ident import _hankel, _po_moesp
from locojax import markov_parameters, po_moesp, simulate
from locojax.metrics import vaf

from helpers import CompileCounter, random_system, simulate_np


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


@pytest.mark.parametrize("T,q,s", [(13, 2, 3), (40, 3, 4), (700, 5, 4)])
def test_gram_equals_explicit_hankel_gram(T, q, s):
    rng = np.random.default_rng(0)
    w = rng.standard_normal((T, q))
    cols = T - 2 * s + 1
    H = np.concatenate([w[i : i + cols].T for i in range(2 * s)], axis=0)
    scale = np.abs(H @ H.T).max()
    G = np.asarray(jax.jit(_hankel.hankel_gram_padded, static_argnums=2)(jnp.asarray(w), jnp.asarray(T, jnp.int32), s))  # JAX kernel (traced path)
    np.testing.assert_allclose(G, H @ H.T, rtol=1e-12, atol=1e-12 * scale)
    Gh = _hankel.hankel_gram_host(w, s)  # numpy (explicit columns when short, else lagged)
    np.testing.assert_allclose(Gh, H @ H.T, rtol=1e-12, atol=1e-12 * scale)


def _dependent_gram(rng):
    """A Gram whose rows 3, 5 and 6 are exact combinations of earlier rows."""
    X = rng.standard_normal((9, 400))
    X[3] = X[0] - 2.0 * X[1]
    X[5] = 0.5 * X[2] + X[4]
    X[6] = X[3]
    return X @ X.T


def test_semidefinite_cholesky_zeroes_dependent_rows():
    G = _dependent_gram(np.random.default_rng(1))
    for L in (_po_moesp._semidefinite_cholesky(G, 1e-10),
              np.asarray(jax.jit(_po_moesp._semidefinite_cholesky_traced, static_argnums=1)(jnp.asarray(G), 1e-10))):
        np.testing.assert_allclose(L @ L.T, G, atol=1e-12 * np.abs(G).max())
        assert np.allclose(np.triu(L, 1), 0.0)
        np.testing.assert_array_equal(L[:, [3, 5, 6]], 0.0)  # no direction of their own
        assert np.all(np.diagonal(L)[[0, 1, 2, 4, 7, 8]] > 1.0)
        # the independent rows' factor is the plain Cholesky of their own Gram
        keep = [0, 1, 2, 4, 7, 8]
        np.testing.assert_allclose(L[np.ix_(keep, keep)], np.linalg.cholesky(G[np.ix_(keep, keep)]), rtol=1e-10)


def _orth_rows(M, rtol=1e-10):
    """Orthonormal basis (columns) of the row space of M, by SVD, rank cut at rtol."""
    _, sv, vt = np.linalg.svd(M, full_matrices=False)
    return vt[sv > rtol * sv[0]].T


def test_inputs_not_persistently_exciting_give_a_well_posed_result():
    """A sinusoidal input spans 2 of the 2s input rows of the Hankel matrix. The singular
    values (eq. 8) then still equal those of the projections computed with explicit rank
    truncation (an independent reference on the explicit Hankel matrix), and the model
    does not depend on rounding: a 1e-15 relative change of the data leaves it unchanged
    to ~1e-9 (a factor that gives the dependent rows directions of their own changed it
    by up to 90 % on walking data)."""
    rng = np.random.default_rng(21)
    true = random_system(rng, 3, 2, 2, radius=(0.6, 0.9))
    T, s, omega = 3000, 6, 0.13
    t = np.arange(T)
    u = np.stack([np.cos(omega * t), np.sin(omega * t + 0.4)], axis=1)
    y = simulate_np(true, u, rng.standard_normal(3)) + 0.3 * rng.standard_normal((T, 2))
    res = po_moesp(u, y, order=2, horizon=s)

    w = np.concatenate([u / np.sqrt((u**2).mean(0)), y / np.sqrt((y**2).mean(0))], axis=1)
    cols = T - 2 * s + 1
    blocks = [w[i : i + cols].T for i in range(2 * s)]
    Uf = np.concatenate([b[:2] for b in blocks[s:]])
    Zi = np.concatenate([b[:2] for b in blocks[:s]] + [b[2:] for b in blocks[:s]])
    Yf = np.concatenate([b[2:] for b in blocks[s:]])
    Qf = _orth_rows(Uf)
    assert Qf.shape[1] == 2  # the input rows span two directions
    Zr, Yr = Zi - (Zi @ Qf) @ Qf.T, Yf - (Yf @ Qf) @ Qf.T  # future inputs projected out
    ref = np.linalg.svd(Yr @ _orth_rows(Zr), compute_uv=False)
    np.testing.assert_allclose(np.asarray(res.singular_values), ref, rtol=1e-8, atol=1e-10 * ref[0])

    jitter = lambda a: a * (1 + 1e-15 * rng.standard_normal(a.shape))
    again = po_moesp(jitter(u), jitter(y), order=2, horizon=s)
    mk, mk2 = (np.asarray(markov_parameters(r.model, 20)) for r in (res, again))
    assert np.abs(mk2 - mk).max() / np.abs(mk).max() < 1e-9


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


_COMPILES = CompileCounter()


def test_no_compilation_when_trials_are_added_or_change_length():
    """Concrete data: po_moesp compiles nothing, whatever the number and lengths of the
    experiments (the Gram, factor, SVD, B, D and x0 run on the host); only the stability
    projection compiles, once per model order. The results stay exact."""
    rng = np.random.default_rng(8)
    true = random_system(rng, 3, 1, 2, radius=(0.85, 0.9))  # max_radius 0.5: stable=True projects

    def data(lengths, noise=0.0):
        us = [rng.standard_normal((T, 1)) for T in lengths]
        return us, [simulate_np(true, u, rng.standard_normal(3)) + noise * rng.standard_normal((len(u), 2)) for u in us]

    po_moesp(*data([300, 350], 0.1), order=3, horizon=5, stable=True, max_radius=0.5)  # compiles the projection
    bounded = []
    with _COMPILES as c:
        for lengths in ([333, 401, 1800], [40] * 30 + [5000], [257]):
            for noise in (0.0, 0.1):  # noise-free: the semi-definite factor runs
                bounded.append(po_moesp(*data(lengths, noise), order=3, horizon=5, stable=True, max_radius=0.5))
        us, ys = data([333, 401, 2900])
        res = po_moesp(us, ys, order=3, horizon=5, x0_samples=None)
        po_moesp(*data([600, 35], 0.1), horizon=5)  # order chosen from the singular values
    assert c.names == []
    assert all(float(b.model.spectral_radius()) <= 0.5 + 1e-9 for b in bounded)
    assert eig_distance(res.model.A, true.A) < 1e-8
    for u, y, x0 in zip(us, ys, res.x0):
        assert np.abs(simulate_np(res.model, u, np.asarray(x0)) - y).max() / np.abs(y).max() < 1e-8


def test_jit_traces_once_and_matches_the_host_path():
    rng = np.random.default_rng(3)
    true = random_system(rng, 3, 1, 2)
    data = [_noisy_data(rng, true, 400, 0.1) for _ in range(3)]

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
    np.testing.assert_allclose(np.asarray(out[2][1]), np.asarray(host.x0), rtol=1e-8, atol=1e-10)


def test_jit_with_dependent_rows_matches_the_host_path():
    """Noise-free data (numerically singular Gram): the traced semi-definite factor and the
    host one give the same, exact model."""
    rng = np.random.default_rng(9)
    true = random_system(rng, 3, 1, 2)
    u = rng.standard_normal((500, 1))
    y = simulate_np(true, u, rng.standard_normal(3))
    jitted = eqx.filter_jit(lambda u, y: po_moesp(u, y, order=3, horizon=6).model)(jnp.asarray(u), jnp.asarray(y))
    host = po_moesp(u, y, order=3, horizon=6).model
    assert eig_distance(jitted.A, true.A) < 1e-8 and eig_distance(host.A, true.A) < 1e-8
    mk = [np.asarray(markov_parameters(m, 10)) for m in (jitted, host, true)]
    assert np.abs(mk[0] - mk[2]).max() / np.abs(mk[2]).max() < 1e-8
    assert np.abs(mk[1] - mk[2]).max() / np.abs(mk[2]).max() < 1e-8


def test_traced_gram_of_a_long_record_has_no_host_callback():
    """The traced Gram of a long record (20,000 samples, 15 channels, horizon 10: the
    size at which its products are largest) compiles without Python host callbacks: a
    callback that receives its operand device_put to the CPU can deadlock against the
    computation that waits for it."""
    w = jnp.zeros((_hankel.bucket_length(20_000), 15))
    f = jax.jit(_hankel.hankel_gram_padded, static_argnums=2)
    text = f.lower(w, jnp.asarray(20_000, jnp.int32), 10).as_text()
    assert "callback" not in text.lower()


def test_lengths_in_one_bucket_share_one_trace():
    """The JAX Gram kernel (traced path): records of different lengths in one bucket reuse
    one trace and stay exact."""
    assert _hankel.bucket_length(300) == _hankel.bucket_length(410) >= 410
    rng = np.random.default_rng(8)
    w = rng.standard_normal((410, 3))
    kernel = eqx.filter_jit(eqx.debug.assert_max_traces(_hankel.hankel_gram_padded, max_traces=1))
    for T in (300, 371, 410):  # the Gram read at the true end of each zero-padded record
        cols = T - 8 + 1
        H = np.concatenate([w[i : i + cols].T for i in range(8)], axis=0)
        G = np.asarray(kernel(_hankel.pad_rows(jnp.asarray(w[:T]), _hankel.bucket_length(T)), jnp.asarray(T, jnp.int32), 4))
        np.testing.assert_allclose(G, H @ H.T, rtol=1e-12, atol=1e-12 * np.abs(H @ H.T).max())


@pytest.mark.user_input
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


@pytest.mark.user_input
@pytest.mark.parametrize(
    "make,match",
    [
        (lambda u, y: ([u, u[:50]], [y, y[:40]]), "u\\[1\\] has 50 samples but y\\[1\\] has 40"),
        (lambda u, y: ([u, u[:, :0]], [y, y]), "u\\[1\\] has 0 channels"),
        (lambda u, y: ([u, u], [y, y[:, :1]]), "y\\[1\\] has 1 channels"),
        (lambda u, y: (u[:90], y), "u has 90 samples but y has 100"),
        (lambda u, y: ([u], [y, y]), "u has 1 experiments but y has 2"),
        (lambda u, y: (u, [y]), "both be arrays"),
    ],
)
def test_bad_shapes(make, match):
    u, y = make(*_ok_data())
    with pytest.raises(ValueError, match=match):
        po_moesp(u, y, order=2, horizon=4)


@pytest.mark.user_input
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


@pytest.mark.user_input
@pytest.mark.parametrize("which", ["u", "y"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_inf_rejected(which, bad):
    u, y = _ok_data()
    (u if which == "u" else y)[10, 0] = bad
    with pytest.raises(ValueError, match=f"{which} contains NaN or inf"):
        po_moesp(u, y, order=2, horizon=4)
