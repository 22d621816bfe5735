"""The zig-zag's stride-to-stride variation: seeded stationary AR processes.

Independent references: ``scipy.signal.lfilter`` of the same innovations (and the AR
recursion written out) against both rollouts, the stationary covariance from
``scipy.linalg.solve_discrete_lyapunov``,
AR processes generated here with NumPy's own normal generator for the fit, and the
gait generator's exact stride period for the unvaried walk.
"""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

import locojax.locomotion as loco
from locojax.locomotion import _variation as V

FPS = 120.0
# two resonances per axis (|root| 0.95 at 2 Hz, 0.9 at 4 Hz), three scales
_ROOTS = [0.95 * np.exp(2j * np.pi * 2.0 / FPS), 0.9 * np.exp(2j * np.pi * 4.0 / FPS)]
_AR = tuple(-np.poly(np.r_[_ROOTS, np.conj(_ROOTS)]).real[1:])
VAR = V.Variation(ar=(_AR, _AR, _AR), std=(1e-3, 2e-3, 5e-4), high_pass=0.7 / FPS)


def test_uniform_draws_are_the_same_bits_in_numpy_and_jax():
    bits = jax.jit(lambda s: V.random_bits(s, 5000, jnp))(jnp.uint32(12345))
    np.testing.assert_array_equal(V.random_bits(12345, 5000, np), np.asarray(bits))
    for dtype, tol in ((np.float64, 1e-15), (np.float32, 2e-7)):
        a = V.uniforms(12345, 5000, np, dtype)
        b = jax.jit(lambda s: V.uniforms(s, 5000, jnp, dtype))(jnp.uint32(12345))
        assert a.dtype == np.asarray(b).dtype == dtype
        np.testing.assert_allclose(np.asarray(b), a, rtol=0, atol=tol)
    u = V.uniforms(7, 400_000, np, np.float64)
    assert abs(u.mean()) < 0.01 and abs(u.var() - 1.0) < 0.01
    assert -math.sqrt(3) < u.min() and u.max() < math.sqrt(3)
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 0.01  # neighbours independent
    np.testing.assert_array_equal(V.uniforms(7, 100, np, np.float64), u[:100])  # a prefix of the stream
    assert np.mean(V.uniforms(8, 1000, np, np.float64) == u[:1000]) < 0.01


def test_numpy_and_jax_rollouts_agree():
    h = V.sample(VAR, 3, 3000, np, np.float64)
    j = jax.jit(lambda s: V.sample(VAR, s, 3000, jnp, jnp.float64))(jnp.uint32(3))
    np.testing.assert_allclose(np.asarray(j), h, rtol=0, atol=1e-10 * np.abs(h).max())


def test_the_system_is_the_ar_process_through_the_high_pass():
    """From rest, each axis is scipy's AR filter of its innovations, then scipy's
    second-order Butterworth high-pass, times one scale (the same at every frame)."""
    from locojax.locomotion._block import simulate_host
    from locojax._statespace import StateSpace

    A, B, C, D, _ = VAR.system()
    e = np.random.default_rng(1).standard_normal((4000, 3))
    got = simulate_host(StateSpace(A, B, C, D), e, np.zeros(A.shape[0]))
    hb, ha = scipy.signal.butter(2, VAR.high_pass, "high", fs=1)
    for c in range(3):
        ref = scipy.signal.lfilter(hb, ha, scipy.signal.lfilter([VAR.std[c]], np.r_[1.0, -np.asarray(VAR.ar[c])], e[:, c]))
        k = got[:, c] @ ref / (ref @ ref)
        np.testing.assert_allclose(got[:, c], k * ref, rtol=0, atol=1e-10 * np.abs(ref).max())
        assert 1.0 < k < 2.0  # the high-pass removed some variance, which the scale restores


def test_stationary_covariance_equals_scipy():
    A, B = VAR.system()[:2]
    P = V._stationary_covariance(A, B @ B.T)
    np.testing.assert_allclose(P, scipy.linalg.solve_discrete_lyapunov(A, B @ B.T), rtol=1e-9, atol=1e-12 * np.abs(P).max())
    L = VAR.system()[4]
    np.testing.assert_allclose(L @ L.T, P, rtol=1e-9, atol=1e-12 * np.abs(P).max())


def test_the_process_starts_stationary():
    """The first frame varies over seeds as much as any later one: the stationary std."""
    want = VAR.stationary_std()
    # the fitted AR variance, kept through the high-pass (scipy's Lyapunov solver on the AR alone)
    for c in range(3):
        Ac = np.diag(np.ones(VAR.order - 1), -1)
        Ac[0] = VAR.ar[c]
        P = scipy.linalg.solve_discrete_lyapunov(Ac, np.outer(np.eye(VAR.order)[0], np.eye(VAR.order)[0]) * VAR.std[c] ** 2)
        assert want[c] == pytest.approx(math.sqrt(np.asarray(VAR.ar[c]) @ P @ np.asarray(VAR.ar[c]) + VAR.std[c] ** 2), rel=1e-9)
    first = jax.vmap(lambda s: V.sample(VAR, s, 1, jnp, jnp.float64)[0])(jnp.arange(20000, dtype=jnp.uint32))
    np.testing.assert_allclose(np.asarray(first).std(0), want, rtol=0.03)
    long = V.sample(VAR, 0, 200_000, np, np.float64)
    np.testing.assert_allclose(long.std(0), want, rtol=0.05)


def test_fit_recovers_the_process():
    rng = np.random.default_rng(0)
    a = np.r_[1.0, -np.asarray(_AR)]
    stds = (3e-3, 2e-3, 4e-3)
    trials = [np.stack([scipy.signal.lfilter([s], a, rng.standard_normal(6000)) for s in stds], 1) for _ in range(3)]
    turns = [np.zeros(6000) for _ in trials]
    got = V.fit_variation(trials, turns, FPS, straight_rate=0.1)
    # the fit is to the process above the high-pass cut-off: that part's std comes back
    sos = scipy.signal.butter(4, V.HIGH_PASS_HZ, btype="high", fs=FPS, output="sos")
    above = np.concatenate([scipy.signal.sosfiltfilt(sos, t, axis=0) for t in trials]).std(0)
    np.testing.assert_allclose(got.stationary_std(), above, rtol=0.05)
    # and its spectrum's peak where the process has it (2 Hz)
    f = np.linspace(0.2, 10, 500)
    z = np.exp(-2j * np.pi * f / FPS)
    peak = f[np.argmax(1 / np.abs(1 - sum(c * z ** (k + 1) for k, c in enumerate(got.ar[0]))))]
    assert abs(peak - 2.0) < 0.15

    # turning frames are left out: wild values there change nothing
    wild = [t.copy() for t in trials]
    turning = [np.zeros(6000) for _ in trials]
    for t, r in zip(wild, turning):
        t[2000:2600] += 0.5 * rng.standard_normal((600, 3))
        r[2000:2600] = 1.0
    again = V.fit_variation(wild, turning, FPS, straight_rate=0.1)
    np.testing.assert_allclose(again.stationary_std(), got.stationary_std(), rtol=0.05)
    # too few straight frames: no variation
    assert V.fit_variation([trials[0][:200]], [turns[0][:200]], FPS, straight_rate=0.1) is None


@pytest.mark.user_input
def test_variation_checks_its_processes():
    with pytest.raises(ValueError, match="stationary"):
        V.Variation(ar=((1.0,),) * 3, std=(1.0, 1.0, 1.0), high_pass=0.01)
    with pytest.raises(ValueError, match="stds must be finite"):
        V.Variation(ar=((0.5,),) * 3, std=(1.0, -1.0, 1.0), high_pass=0.01)
    with pytest.raises(ValueError, match="three axes"):
        V.Variation(ar=((0.5,),) * 2, std=(1.0, 1.0), high_pass=0.01)
    with pytest.raises(ValueError, match="high_pass must lie"):
        V.Variation(ar=((0.5,),) * 3, std=(1.0, 1.0, 1.0), high_pass=0.5)
    assert V.Variation.from_dict(VAR.to_dict()) == VAR


@pytest.fixture(scope="module")
def model():
    return loco.load_pretrained()


def _line(model, seconds=20.0, v=1.2):
    return loco.path_from_spec(f"line {v * seconds:g}", speed=v, fps=model.fps, height=float(model.pelvis_height))


def test_shipped_variation_has_no_slow_wander(model):
    """Little power below the cut-off, where the fitted (high-passed) data had none: an
    all-pole model alone put 15-37 % there, the sideways one peaking at 0 Hz."""
    x = V.sample(model.variation, 0, 2**18, np, np.float64)
    f = np.fft.rfftfreq(x.shape[0], 1 / model.fps)
    power = np.abs(np.fft.rfft(x - x.mean(0), axis=0)) ** 2
    low = power[(f > 0) & (f < 0.3)].sum(0) / power[f > 0].sum(0)
    assert np.all(low < 0.03), low


def test_shipped_model_varies_each_stride(model):
    """Seeded: no two strides alike, the same seed the same walk, other seeds other
    walks; only the root moves (PS and the chains see the path, not the zig-zag), by
    about the process's own std; ``seed=None`` repeats one stride exactly."""
    var = model.variation
    assert var is not None and np.all((var.stationary_std() > 2e-3) & (var.stationary_std() < 8e-3))
    path = _line(model)
    runs = {s: loco.synthesize(model, path, cleanup=False, seed=s) for s in (None, 0, 1)}
    again = loco.synthesize(model, path, cleanup=False, seed=0)
    np.testing.assert_array_equal(again.root_positions, runs[0].root_positions)
    for s in (0, 1):
        np.testing.assert_allclose(runs[s].rotations, runs[None].rotations, atol=1e-12)
    units = model.skeleton.metres_per_unit
    d = (runs[0].root_positions - runs[None].root_positions) * units  # heading +z: (left, up, forward)
    np.testing.assert_allclose(d[:, [2, 0, 1]].std(0), var.stationary_std(), rtol=0.35)
    assert np.abs((runs[1].root_positions - runs[0].root_positions) * units).max() > 5e-3
    # stride to stride (to the nearest frame): the unvaried root height repeats to the
    # rounding of the period, the varied one moves by millimetres
    stride = int(round(model.fps / float(model.gait.stride_frequency(jnp.asarray(1.2)))))
    rep = lambda m: np.abs(m.root_positions[stride:, 1] - m.root_positions[:-stride, 1]).max() * units
    assert rep(runs[None]) < 1e-3 and rep(runs[0]) > 5 * rep(runs[None])


def test_model_files_keep_the_variation(model, tmp_path):
    model.save(tmp_path / "m.model")
    assert loco.LocomotionModel.load(tmp_path / "m.model").variation == model.variation
    plain = dataclasses.replace(model, variation=None)  # as files written before it existed
    plain.save(tmp_path / "plain.model")
    back = loco.LocomotionModel.load(tmp_path / "plain.model")
    assert back.variation is None
    path = _line(model, 3.0)
    np.testing.assert_array_equal(
        loco.synthesize(back, path, cleanup=False).root_positions,
        loco.synthesize(model, path, cleanup=False, seed=None).root_positions,
    )


@pytest.mark.user_input
@pytest.mark.parametrize("seed", [-1, 2**32, 1.5, "3", True, np.int64(-2)])
def test_synthesize_bad_seed(model, seed):
    with pytest.raises(ValueError, match="seed must be None or an int"):
        loco.synthesize(model, _line(model, 2.0), seed=seed)


@pytest.mark.user_input
@pytest.mark.parametrize("seed", [-1, 2**32 - 1, 1.5, "3", True, [0, 2**32], [0, -1], [0.0, 1.0], [[0], [1]], [0, 1, 2]])
def test_batch_bad_seed(model, seed):
    path = _line(model, 2.0)
    with pytest.raises(ValueError, match="seed must be None, an int or 2 ints"):
        loco.synthesize_batch(model, np.stack([path, path]), seed=seed)  # 2^32 - 1: the second path's is 2^32
