"""Block.run: the host path for concrete data equals the traced (jitted) one; no compiles."""

import jax
import jax.numpy as jnp
import numpy as np

from locojax.locomotion import Block

from helpers import CompileCounter, random_system

_COMPILES = CompileCounter()


def _block(rng, n=4, m=3, p=2):
    model = random_system(rng, n, m, p, radius=(0.9, 0.9))
    return Block(model, jnp.array(rng.standard_normal(m)), jnp.array(rng.uniform(1, 2, m)),
                 jnp.array(rng.standard_normal(p)), jnp.array(rng.standard_normal(n)))


def _reference(block, u, x0):
    """The state recursion written out (eq. 5), on the normalised input."""
    A, B, C, D = (np.asarray(M) for M in (block.model.A, block.model.B, block.model.C, block.model.D))
    un = (u - np.asarray(block.u_mean)) / np.asarray(block.u_scale)
    x, out = np.asarray(x0), []
    for ut in un:
        out.append(np.asarray(block.y_mean) + C @ x + D @ ut)
        x = A @ x + B @ ut
    return np.stack(out)


def test_run_host_equals_jitted_and_reference():
    rng = np.random.default_rng(0)
    b = _block(rng)
    u = rng.standard_normal((60, 3))
    x0 = rng.standard_normal(4)
    ref = _reference(b, u, x0)
    jitted = jax.jit(lambda b, u, x0: b.run(u, x0))(b, jnp.asarray(u), jnp.asarray(x0))
    np.testing.assert_allclose(b.run(u, x0), ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(jitted), ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b.run(u), _reference(b, u, np.asarray(b.x0)), rtol=1e-12, atol=1e-12)


def test_run_host_compiles_nothing_for_new_lengths():
    rng = np.random.default_rng(1)
    b = _block(rng)
    b.run(rng.standard_normal((10, 3)))
    with _COMPILES as compiled:
        for T in (17, 333, 1201):
            b.run(rng.standard_normal((T, 3)), rng.standard_normal(4))
    assert compiled.names == []
