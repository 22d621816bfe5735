r"""Blocked simulation and output sensitivities of a state-space model (for refine).

For ``x_{t+1} = A x_t + B u_t``, ``y_t = C x_t + D u_t`` from ``x_0``, the output
derivatives are (with ``v_t = [x_t; u_t]`` and ``H_k = C A^k``)

.. math::

    \frac{\partial y_t}{\partial [A\ B]_{ac}} = \sum_{k<t} (H_{t-1-k})_{:,a}\, v_{k,c},
    \qquad \frac{\partial y_t}{\partial x_0} = H_t,
    \qquad \frac{\partial y_{t,q}}{\partial C_{q'a}} = \delta_{qq'} x_{t,a},
    \qquad \frac{\partial y_{t,q}}{\partial D_{q'c}} = \delta_{qq'} u_{t,c}.

A ``lax.scan`` over ``T`` samples costs a few microseconds per step in loop overhead
on the CPU, whatever the state size, so both the states and the sensitivities are
computed in blocks of ``b`` samples: with ``t = j b + i``,

.. math::

    x_{jb+i} = A^i s_j + \sum_{l<i} A^{i-1-l} B u_{jb+l}, \qquad
    s_{j+1} = A^b s_j + \sum_{l<b} A^{b-1-l} B u_{jb+l},

and likewise for the sensitivity state ``Z_t = dx_t / d[A B, x0]``: the in-block
sums are one matrix product with a block-Toeplitz matrix of ``A^k B`` (states) or
``C A^k`` (sensitivities), and only the ``T / b`` block starts are carried by a scan.
The result equals the sample-by-sample recursion up to rounding (float64).
"""

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

_HIGHEST = jax.lax.Precision.HIGHEST
BLOCK = 32  # samples per block: in-block work O(T b), sequential steps T / b


def _einsum(spec, *ops):
    return jnp.einsum(spec, *ops, precision=_HIGHEST)


def _powers(A, b: int):
    """(A^0, ..., A^{b-1}) as (b, n, n) and A^b."""

    def step(Ak, _):
        return jnp.dot(A, Ak, precision=_HIGHEST), Ak

    Ab, P = jax.lax.scan(step, jnp.eye(A.shape[0], dtype=A.dtype), None, length=b)
    return P, Ab


def _toeplitz(G, b: int):
    """out[i, l] = G[i - 1 - l] for l < i, else 0 (strictly causal in-block kernel)."""
    idx = jnp.arange(b)[:, None] - 1 - jnp.arange(b)[None, :]
    Gi = G[jnp.clip(idx, 0, b - 1)]
    keep = (idx >= 0).reshape(b, b, *([1] * (G.ndim - 1)))
    return jnp.where(keep, Gi, jnp.zeros_like(Gi))


def _blocks(u, b: int):
    T, m = u.shape
    nb = -(-T // b)
    return jnp.concatenate([u, jnp.zeros((nb * b - T, m), u.dtype)], axis=0).reshape(nb, b, m)


def _states(P, Ab, B, x0, ub):
    """States x_t (nb, b, n) of the blocked recursion (module docstring)."""
    G = _einsum("kab,bm->kam", P, B)  # A^k B
    Xf = _einsum("ilam,jlm->jia", _toeplitz(G, P.shape[0]), ub)  # forced, from the block start
    ends = _einsum("lam,jlm->ja", G[::-1], ub)  # sum_l A^{b-1-l} B u_{jb+l}

    def step(s, e):
        return jnp.dot(Ab, s, precision=_HIGHEST) + e, s

    _, S = jax.lax.scan(step, x0, ends)  # block-start states s_j
    return _einsum("iab,jb->jia", P, S) + Xf


def simulate_blocked(
    A: Float[Array, "n n"],
    B: Float[Array, "n m"],
    C: Float[Array, "p n"],
    D: Float[Array, "p m"],
    x0: Float[Array, " n"],
    u: Float[Array, "time m"],
    block: int = BLOCK,
) -> Float[Array, "time p"]:
    """Same output as ``locojax.simulate`` (up to rounding), computed in blocks."""
    T = u.shape[0]
    b = min(block, T)
    ub = _blocks(u, b)
    P, Ab = _powers(A, b)
    X = _states(P, Ab, B, x0, ub)
    Y = _einsum("qa,jia->jiq", C, X) + _einsum("qc,jic->jiq", D, ub)
    return Y.reshape(-1, C.shape[0])[:T]


def residual_jacobian(
    A: Float[Array, "n n"],
    B: Float[Array, "n m"],
    C: Float[Array, "p n"],
    D: Float[Array, "p m"],
    x0: Float[Array, " n"],
    u: Float[Array, "time m"],
    y: Float[Array, "time p"],
    weight: Float[Array, " time"],
    block: int = BLOCK,
) -> Float[Array, "time*p cols"]:
    """``Z = [J r]`` for the weighted residual ``r_t = weight_t (yhat_t - y_t)``.

    Rows are ``(t, q)`` (time-major); the columns of ``J = dr / dtheta`` are, in order,
    ``[A B]`` raveled row-major as one ``(n, n + m)`` matrix (column ``a (n + m) + c``),
    then ``x0`` (``n``), ``C`` (``p n``, row-major), ``D`` (``p m``, row-major); the last
    column is ``r``. ``Z^T Z`` holds both ``J^T J`` and ``J^T r``.
    """
    T = u.shape[0]
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    b = min(block, T)
    ub = _blocks(u, b)
    nb = ub.shape[0]
    wb = _blocks(weight[:, None], b)  # (nb, b, 1), zero past the end
    P, Ab = _powers(A, b)
    X = _states(P, Ab, B, x0, ub)
    Yhat = _einsum("qa,jia->jiq", C, X) + _einsum("qc,jic->jiq", D, ub)
    r = (Yhat - _blocks(y, b)) * wb
    V = jnp.concatenate([X, ub], axis=-1)  # v_t = [x_t; u_t]
    H = _einsum("qa,kab->kqb", C, P)  # C A^k, k < b
    within = _einsum("ilqa,jlc->jiqac", _toeplitz(H, b), V).reshape(nb, b, p, n * (n + m))
    W = _einsum("lab,jlc->jabc", P[::-1], V)  # sum_l A^{b-1-l}[:, a'] v_{jb+l, c}
    W = jnp.concatenate([W.reshape(nb, n, n * (n + m)), jnp.zeros((nb, n, n), A.dtype)], axis=-1)

    def step(Z, Wj):
        return jnp.dot(Ab, Z, precision=_HIGHEST) + Wj, Z

    Z0 = jnp.concatenate([jnp.zeros((n, n * (n + m)), A.dtype), jnp.eye(n, dtype=A.dtype)], axis=-1)
    _, Zs = jax.lax.scan(step, Z0, W)  # block-start sensitivities of x wrt [A B] and x0
    cross = _einsum("iqa,jak->jiqk", H, Zs)  # (nb, b, p, n (n+m) + n)
    JMx = cross + jnp.concatenate([within, jnp.zeros((nb, b, p, n), A.dtype)], axis=-1)
    eye_p = jnp.eye(p, dtype=A.dtype)
    JC = _einsum("qr,jia->jiqra", eye_p, X).reshape(nb, b, p, p * n)
    JD = _einsum("qr,jic->jiqrc", eye_p, ub).reshape(nb, b, p, p * m)
    Z = jnp.concatenate([JMx * wb[..., None], JC * wb[..., None], JD * wb[..., None], r[..., None]], axis=-1)
    return Z.reshape(nb * b * p, -1)[: T * p]
