"""StateSpace, simulate (jit, vmap, grad vs finite differences), markov_parameters, estimate_x0."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

import locojax
from locojax import StateSpace, estimate_x0, markov_parameters, simulate

from helpers import random_system, simulate_np


def _system(rng, n=3, m=2, p=2, scale=0.5):
    return random_system(rng, n, m, p, radius=(scale, scale))


@pytest.mark.user_input
def test_sizes_and_shape_checks():
    m = StateSpace(np.eye(3), np.ones((3, 2)), np.ones((4, 3)), np.zeros((4, 2)))
    assert (m.nstates, m.ninputs, m.noutputs) == (3, 2, 4)
    assert StateSpace(np.eye(2), np.zeros((2, 0)), np.ones((1, 2))).D.shape == (1, 0)
    with pytest.raises(ValueError, match="A must be square"):
        StateSpace(np.ones((2, 3)), np.ones((2, 1)), np.ones((1, 3)), np.ones((1, 1)))
    with pytest.raises(ValueError, match="B must have 2 rows"):
        StateSpace(np.eye(2), np.ones((3, 1)), np.ones((1, 2)), np.ones((1, 1)))
    with pytest.raises(ValueError, match="C must have 2 columns"):
        StateSpace(np.eye(2), np.ones((2, 1)), np.ones((1, 3)), np.ones((1, 1)))
    with pytest.raises(ValueError, match="D must have shape"):
        StateSpace(np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.ones((2, 1)))
    with pytest.raises(ValueError, match="u must have shape"):
        simulate(m, jnp.ones((5, 3)))


def test_simulate_matches_scipy_dlsim():
    rng = np.random.default_rng(0)
    model = _system(rng)
    u = rng.standard_normal((60, 2))
    x0 = rng.standard_normal(3)
    _, y_ref, _ = scipy.signal.dlsim(
        (np.asarray(model.A), np.asarray(model.B), np.asarray(model.C), np.asarray(model.D), 1.0), u, x0=x0
    )
    np.testing.assert_allclose(np.asarray(simulate(model, jnp.asarray(u), jnp.asarray(x0))), y_ref, rtol=1e-12, atol=1e-12)
    # spectral radius against numpy
    assert abs(float(model.spectral_radius()) - 0.5) < 1e-12


def test_markov_parameters_match_impulse_response():
    rng = np.random.default_rng(1)
    model = _system(rng)
    A, B, C, D = (np.asarray(a) for a in (model.A, model.B, model.C, model.D))
    ref = [D] + [C @ np.linalg.matrix_power(A, k) @ B for k in range(6)]
    np.testing.assert_allclose(np.asarray(markov_parameters(model, 7)), np.stack(ref), rtol=1e-12, atol=1e-14)


def test_simulate_vmap_over_models_inputs_and_x0():
    rng = np.random.default_rng(2)
    models = [_system(rng) for _ in range(3)]
    batch = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *models)
    us = jnp.asarray(rng.standard_normal((3, 40, 2)))
    x0s = jnp.asarray(rng.standard_normal((3, 3)))
    out = jax.vmap(simulate)(batch, us, x0s)
    for k in range(3):
        np.testing.assert_allclose(np.asarray(out[k]), np.asarray(simulate(models[k], us[k], x0s[k])), rtol=1e-12)
    over_models = jax.vmap(simulate, in_axes=(0, None, None))(batch, us[0], x0s[0])
    np.testing.assert_allclose(np.asarray(over_models[1]), np.asarray(simulate(models[1], us[0], x0s[0])), rtol=1e-12)
    over_x0 = jax.vmap(simulate, in_axes=(None, None, 0))(models[0], us[0], x0s)
    np.testing.assert_allclose(np.asarray(over_x0[2]), np.asarray(simulate(models[0], us[0], x0s[2])), rtol=1e-12)


def test_simulate_grad_matches_finite_differences():
    rng = np.random.default_rng(3)
    model = _system(rng)
    u = jnp.asarray(rng.standard_normal((30, 2)))
    x0 = jnp.asarray(rng.standard_normal(3))
    target = jnp.asarray(rng.standard_normal((30, 2)))

    def loss(model, u, x0):
        return jnp.sum((simulate(model, u, x0) - target) ** 2)

    g_model, g_u, g_x0 = jax.grad(loss, argnums=(0, 1, 2))(model, u, x0)
    h = 1e-6
    for name in ("A", "B", "C", "D"):
        M = np.asarray(getattr(model, name))
        idx = (0, 1) if M.shape[1] > 1 else (0, 0)
        E = np.zeros_like(M)
        E[idx] = h
        plus = eqx.tree_at(lambda m: getattr(m, name), model, jnp.asarray(M + E))
        minus = eqx.tree_at(lambda m: getattr(m, name), model, jnp.asarray(M - E))
        fd = (loss(plus, u, x0) - loss(minus, u, x0)) / (2 * h)
        np.testing.assert_allclose(float(getattr(g_model, name)[idx]), float(fd), rtol=1e-6)
    e = jnp.zeros_like(x0).at[1].set(h)
    np.testing.assert_allclose(float(g_x0[1]), float((loss(model, u, x0 + e) - loss(model, u, x0 - e)) / (2 * h)), rtol=1e-6)
    e = jnp.zeros_like(u).at[5, 1].set(h)
    np.testing.assert_allclose(float(g_u[5, 1]), float((loss(model, u + e, x0) - loss(model, u - e, x0)) / (2 * h)), rtol=1e-6)


@pytest.mark.parametrize("n, m, p, T", [(5, 2, 3, 37), (4, 0, 2, 9), (0, 2, 3, 10), (3, 2, 0, 5), (3, 1, 2, 3), (3, 1, 1, 0)])
def test_lifted_simulate_equals_the_recursion(n, m, p, T):
    rng = np.random.default_rng(n * 100 + m * 10 + p + T)
    if n:
        model = random_system(rng, n, m, p, radius=(0.9, 1.0))
    else:  # a static map y = D u
        model = StateSpace(np.zeros((0, 0)), np.zeros((0, m)), np.zeros((p, 0)), rng.standard_normal((p, m)))
    u = rng.standard_normal((T, m))
    x0 = rng.standard_normal(n)
    ref = simulate_np(model, u, x0)
    for block in (2, 3, 4, 8):  # T not a multiple of K, K above T
        y = simulate(model, jnp.asarray(u), jnp.asarray(x0), block=block)
        assert y.shape == (T, p)
        np.testing.assert_allclose(np.asarray(y), ref, rtol=1e-11, atol=1e-11)


def test_lifted_simulate_gradient_equals_the_recursions():
    rng = np.random.default_rng(6)
    model = _system(rng, n=4, m=2, p=3, scale=0.9)
    u = jnp.asarray(rng.standard_normal((29, 2)))
    x0 = jnp.asarray(rng.standard_normal(4))
    target = jnp.asarray(rng.standard_normal((29, 3)))

    def loss(model, u, x0, block):
        return jnp.sum((simulate(model, u, x0, block=block) - target) ** 2)

    ref = jax.grad(loss, argnums=(0, 1, 2))(model, u, x0, 1)
    got = jax.grad(loss, argnums=(0, 1, 2))(model, u, x0, 4)
    for a, b in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(ref)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-12)


@pytest.mark.user_input
@pytest.mark.parametrize("block", [0, -2, 1.5, True, "4"])
def test_simulate_bad_block(block):
    model = _system(np.random.default_rng(7))
    with pytest.raises(ValueError, match="block must be a positive int"):
        simulate(model, jnp.ones((5, 2)), block=block)


def test_simulate_no_retrace():
    rng = np.random.default_rng(4)
    model = _system(rng)

    @eqx.filter_jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def run(model, u):
        return simulate(model, u)

    for _ in range(3):
        run(model, jnp.asarray(rng.standard_normal((20, 2))))


@pytest.mark.user_input
def test_estimate_x0_matches_dense_least_squares():
    rng = np.random.default_rng(5)
    model = _system(rng, n=4, m=1, p=2, scale=0.9)
    u = rng.standard_normal((50, 1))
    x0 = rng.standard_normal(4)
    y = np.asarray(simulate(model, jnp.asarray(u), jnp.asarray(x0))) + 0.1 * rng.standard_normal((50, 2))
    A, C = np.asarray(model.A), np.asarray(model.C)
    gamma = np.concatenate([C @ np.linalg.matrix_power(A, t) for t in range(50)])
    free = y - np.asarray(simulate(model, jnp.asarray(u)))
    ref = np.linalg.lstsq(gamma, free.reshape(-1), rcond=None)[0]
    np.testing.assert_allclose(np.asarray(estimate_x0(model, u, y)), ref, rtol=1e-10)
    jitted = jax.jit(estimate_x0)(model, jnp.asarray(u), jnp.asarray(y))
    np.testing.assert_allclose(np.asarray(jitted), ref, rtol=1e-10)
    with pytest.raises(ValueError, match="same length as y"):
        estimate_x0(model, u[:10], y)


def test_autonomous_model_simulates():
    theta = 0.3
    A = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    model = StateSpace(A, np.zeros((2, 0)), np.array([[1.0, 0.0]]))
    y = simulate(model, jnp.zeros((10, 0)), jnp.array([1.0, 0.0]))
    np.testing.assert_allclose(np.asarray(y[:, 0]), np.cos(theta * np.arange(10)), atol=1e-14)
    assert locojax.StateSpace is StateSpace
