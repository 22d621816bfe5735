"""locojax.metrics against direct numpy formulas."""

import jax.numpy as jnp
import numpy as np
import pytest

from locojax import metrics


@pytest.fixture
def data():
    rng = np.random.default_rng(0)
    y = rng.standard_normal((200, 3)) * np.array([1.0, 5.0, 0.2]) + np.array([0.0, 3.0, -1.0])
    yhat = y + 0.3 * rng.standard_normal((200, 3)) + 0.1
    return y, yhat


def test_vaf_per_channel_mean_and_pooled(data):
    y, yhat = data
    e = y - yhat
    ref = 100 * (1 - e.var(axis=0) / y.var(axis=0))
    np.testing.assert_allclose(np.asarray(metrics.vaf(y, yhat, aggregate="none")), ref, rtol=1e-12)
    np.testing.assert_allclose(float(metrics.vaf(y, yhat)), ref.mean(), rtol=1e-12)
    pooled = 100 * (1 - e.var(axis=0).sum() / y.var(axis=0).sum())
    np.testing.assert_allclose(float(metrics.vaf(y, yhat, aggregate="pooled")), pooled, rtol=1e-12)


def test_nrmse_and_fit(data):
    y, yhat = data
    ref = np.linalg.norm(y - yhat, axis=0) / np.linalg.norm(y - y.mean(axis=0), axis=0)
    np.testing.assert_allclose(np.asarray(metrics.nrmse(y, yhat, aggregate="none")), ref, rtol=1e-12)
    np.testing.assert_allclose(float(metrics.fit(y, yhat)), np.mean(100 * (1 - ref)), rtol=1e-12)
    # The offset 0.1 counts in NRMSE but not in VAF.
    shifted = metrics.nrmse(y, y + 0.1, aggregate="none")
    assert np.all(np.asarray(shifted) > 0)
    np.testing.assert_allclose(np.asarray(metrics.vaf(y, y + 0.1, aggregate="none")), 100.0, atol=1e-10)


def test_perfect_and_one_dimensional(data):
    y, _ = data
    assert float(metrics.vaf(y[:, 0], y[:, 0])) == pytest.approx(100.0)
    assert float(metrics.fit(y, y)) == pytest.approx(100.0)
    assert float(metrics.nrmse(y[:, 1], y[:, 1], aggregate="none")) == pytest.approx(0.0)
    assert metrics.vaf(y[:, 0], y[:, 0] * 0.9, aggregate="none").shape == ()


@pytest.mark.user_input
def test_float32_inputs_and_errors(data):
    y, yhat = data
    v = metrics.vaf(jnp.asarray(y, jnp.float32), jnp.asarray(yhat, jnp.float32))
    assert v.dtype == jnp.float32
    with pytest.raises(ValueError, match="yhat must have the shape of y"):
        metrics.vaf(y, yhat[:10])
    with pytest.raises(ValueError, match="aggregate must be one of"):
        metrics.fit(y, yhat, aggregate="median")
