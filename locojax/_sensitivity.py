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

from ._hankel import _block_products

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
    Y = _blocked_run(A, B, C, D, x0, u, min(block, u.shape[0]))[-1]
    return Y.reshape(-1, C.shape[0])[: u.shape[0]]


def _blocked_run(A, B, C, D, x0, u, b: int):
    """Blocked inputs (nb, b, m), powers A^0..A^{b-1} and A^b, states and outputs (nb, b, .)."""
    ub = _blocks(u, b)
    P, Ab = _powers(A, b)
    X = _states(P, Ab, B, x0, ub)
    return ub, P, Ab, X, _einsum("qa,jia->jiq", C, X) + _einsum("qc,jic->jiq", D, ub)


def residual_gram(
    A: Float[Array, "n n"],
    B: Float[Array, "n m"],
    C: Float[Array, "p n"],
    D: Float[Array, "p m"],
    x0: Float[Array, " n"],
    u: Float[Array, "time m"],
    y: Float[Array, "time p"],
    weight: Float[Array, " time"],
    block: int = BLOCK,
) -> tuple[Float[Array, "cols cols"], Float[Array, "time p"]]:
    """``(Z^T Z, r)`` for ``Z = [J r]`` of the weighted residual ``r_t = weight_t (yhat_t - y_t)``:
    ``J^T J`` in the leading block of ``Z^T Z``, ``J^T r`` in its last column, ``r^T r`` in
    the corner.

    The columns of ``J = dr / dtheta`` are, in order, ``[A B]`` raveled row-major as one
    ``(n, n + m)`` matrix (column ``a (n + m) + c``), then ``x0`` (``n``), ``C`` (``p n``,
    row-major), ``D`` (``p m``, row-major). Only the ``[A B], x0`` columns are formed,
    ``(time p, n (n + m) + n)``: the ``C, D`` columns are Kronecker products
    ``e_q (x) weight_t v_t`` (module docstring), so their Gram blocks are
    ``I_p (x) V^T V`` and their cross terms with the rest one product with ``V``. For
    the locomotion chains (p = 12-18 outputs) that is most of the columns; when they are
    fewer than the formed ones (small p) the whole ``Z`` is formed and multiplied instead.
    """
    T = u.shape[0]
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    b = min(block, T)
    ub, P, Ab, X, Yhat = _blocked_run(A, B, C, D, x0, u, b)
    nb = ub.shape[0]
    wb = _blocks(weight[:, None], b)  # (nb, b, 1), zero past the end
    r = ((Yhat - _blocks(y, b)) * wb).reshape(-1, p)  # (nb b, p)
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
    JM = (cross + jnp.concatenate([within, jnp.zeros((nb, b, p, n), A.dtype)], axis=-1)) * wb[..., None]
    k = JM.shape[-1]
    JM = JM.reshape(nb * b, p, k)  # rows past T carry weight 0
    Vw = (V * wb).reshape(nb * b, n + m)
    eye_p = jnp.eye(p, dtype=A.dtype)
    if p * (n + m) <= k:
        # Few C, D columns (small p): one product of the whole Z = [J r] is cheaper than
        # the handful of small products below (per-operation overhead dominates).
        JC = _einsum("qr,ta->tqra", eye_p, Vw[:, :n]).reshape(nb * b, p, p * n)
        JD = _einsum("qr,tc->tqrc", eye_p, Vw[:, n:]).reshape(nb * b, p, p * m)
        Z = jnp.concatenate([JM, JC, JD, r[..., None]], axis=-1)
        return _gram(Z.reshape(nb * b * p, -1)), r[:T]
    G_MM = _gram(JM.reshape(nb * b * p, k))
    G_MV = _einsum("tqk,tc->kqc", JM, Vw)  # against the [C D] columns, (k, p, n + m)
    G_VV = jnp.dot(Vw.T, Vw, precision=_HIGHEST)
    G_M = jnp.concatenate([G_MM, G_MV[..., :n].reshape(k, p * n), G_MV[..., n:].reshape(k, p * m)], axis=1)
    G_C = jnp.concatenate([jnp.kron(eye_p, G_VV[:n, :n]), jnp.kron(eye_p, G_VV[:n, n:])], axis=1)
    G_D = jnp.concatenate([jnp.kron(eye_p, G_VV[n:, :n]), jnp.kron(eye_p, G_VV[n:, n:])], axis=1)
    g_V = jnp.dot(r.T, Vw, precision=_HIGHEST)  # (p, n + m): sum_t r_tq weight_t v_t
    g = jnp.concatenate([_einsum("tqk,tq->k", JM, r), g_V[:, :n].reshape(-1), g_V[:, n:].reshape(-1)])
    # rows [A B], x0 (G_M), then C and D (their cross terms with [A B], x0: G_M's transpose)
    G = jnp.concatenate([G_M, jnp.concatenate([G_M[:, k:].T, jnp.concatenate([G_C, G_D], axis=0)], axis=1)], axis=0)
    rr = jnp.sum(r**2)
    ZtZ = jnp.concatenate([jnp.concatenate([G, g[:, None]], axis=1), jnp.concatenate([g, rr[None]])[None, :]], axis=0)
    return ZtZ, r[:T]


def _gram(Z: Float[Array, "rows cols"]) -> Float[Array, "cols cols"]:
    """Z^T Z, by numpy's BLAS on the CPU (``_hankel._block_products``: XLA's CPU float64
    product is 2-4x slower there). Not differentiable; the normal equations need not be."""
    return _block_products(Z, 1)[0]
