"""The discrete Lyapunov (Stein) equation, shared by stability and refinement."""

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

_HIGHEST = jax.lax.Precision.HIGHEST


def _mm(a, b):
    return jnp.matmul(a, b, precision=_HIGHEST)


def stein(A: Float[Array, "n n"]) -> Float[Array, "n n"]:
    """P = sum_k A^k (A^T)^k, the solution of P - A P A^T = I (rho(A) < 1).

    Smith's doubling iteration, P <- P + A_j P A_j^T, A_j <- A_j^2: after j steps it
    has summed 2^j terms, so ~50 steps reach rho^(2^50) ~ 0 even for rho = 1 - 1e-12.
    """
    n = A.shape[0]

    def cond(c):
        k, Ak, _ = c
        return (k < 64) & (jnp.max(jnp.abs(Ak)) > 1e-30)

    def body(c):
        k, Ak, P = c
        return k + 1, _mm(Ak, Ak), P + _mm(_mm(Ak, P), Ak.T)

    _, _, P = jax.lax.while_loop(cond, body, (0, A, jnp.eye(n, dtype=A.dtype)))
    return 0.5 * (P + P.T)
