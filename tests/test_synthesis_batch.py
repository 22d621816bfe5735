"""synthesize_batch (many characters in one vmapped call) against per-path synthesize.

The reference is `synthesize`, which rolls out one path and writes a Motion of rotation
matrices; the batch returns Euler angles, so both are compared as rotation matrices
(robust to the +-180 degree branch of Euler angles).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from locojax import rotations as rot
from locojax.locomotion import euler_orders as _euler_orders
from locojax.locomotion import load_pretrained, path_from_spec, synthesize, synthesize_batch

T = 240  # 2 s at 120 Hz: short, but long enough for the stride-phase FFT


@pytest.fixture(scope="module")
def model():
    return load_pretrained()


@pytest.fixture(scope="module")
def paths(model):
    h, v = float(model.pelvis_height), float(model.walking_speed)
    out = [path_from_spec(f"line 1; arc 1.5 {a}; line 3", speed=v, fps=120, height=h)[:T] for a in (-60.0, 30.0, 90.0, 120.0)]
    assert all(p.shape == (T, 3) for p in out)
    return np.stack(out)


def _batch(model, paths, **kw):
    return jax.tree_util.tree_map(np.asarray, synthesize_batch(model, paths, **kw))


def _matrices(euler, order):
    return np.asarray(rot.euler_to_matrix(jnp.asarray(euler, jnp.float64), order, degrees=True))


@pytest.fixture(scope="module")
def batch64(model, paths):
    return _batch(model, paths, dtype=jnp.float64)


def test_batch_equals_separate_synthesize(model, paths, batch64):
    full, pelvis, chains = batch64
    orders = _euler_orders(model)
    sk = model.skeleton
    assert full.shape == (4, T, 3) and pelvis.shape == (4, T, 3)
    for b in range(paths.shape[0]):
        motion = synthesize(model, paths[b])
        assert motion.n_frames == T
        # the pelvis is the root's child with identity rotations between: local = world
        np.testing.assert_allclose(
            _matrices(pelvis[b], orders[0]), motion.rotations[:, sk.index(model.spec.pelvis)], atol=1e-9
        )
        for (_, joints), euler, chain_orders in zip(model.spec.chains, chains, orders[1:]):
            assert euler.shape == (4, T, len(joints), 3)
            for j, (name, order) in enumerate(zip(joints, chain_orders)):
                np.testing.assert_allclose(_matrices(euler[b, :, j], order), motion.rotations[:, sk.index(name)], atol=1e-9)
    # the paths differ, so must the roots and pelvis yaws (a broadcast bug would make them
    # equal; the limbs may coincide: the heading preset drives them by the stride phase only)
    assert np.abs(full[0] - full[2]).max() > 0.5 and np.abs(pelvis[0] - pelvis[2]).max() > 10.0


def test_chunked_equals_unchunked(model, paths, batch64):
    # two chunks of 2 (no remainder: a remainder would compile the graph twice, slowly)
    chunked = _batch(model, paths, dtype=jnp.float64, chunk=2)
    for a, b in zip(jax.tree_util.tree_leaves(chunked), jax.tree_util.tree_leaves(batch64)):
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)


def test_float32_matches_float64(model, paths, batch64):
    # x64 off inside: every intermediate (jnp.zeros defaults included) is then float32.
    with jax.enable_x64(False):
        b32 = _batch(model, paths, dtype=jnp.float32)
    assert all(a.dtype == np.float32 for a in jax.tree_util.tree_leaves(b32))
    np.testing.assert_allclose(b32[0], batch64[0], atol=1e-4)  # metres
    orders = _euler_orders(model)
    for e32, e64, chain_orders in zip(b32[2], batch64[2], orders[1:]):
        for j, order in enumerate(chain_orders):
            np.testing.assert_allclose(_matrices(e32[:, :, j], order), _matrices(e64[:, :, j], order), atol=1e-3)


@pytest.mark.user_input
def test_bad_chunk(model, paths):
    with pytest.raises(ValueError, match="chunk"):
        synthesize_batch(model, paths, chunk=0)
