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
from jaxtyping import Array, Float, Int

_HIGHEST = jax.lax.Precision.HIGHEST
BLOCK = 32  # samples per block: in-block work O(T b), sequential steps T / b
GRAM_BLOCK = 16  # residual_gram: kernel work O(b^2), block sums O(T / b) (measured best)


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
    length: Int[Array, ""] | int,
    block: int = GRAM_BLOCK,
) -> tuple[Float[Array, "cols cols"], Float[Array, "time p"]]:
    r"""``(Z^T Z, r)`` for ``Z = [J r]`` of the residual ``r_t = yhat_t - y_t`` on the first
    ``length`` samples (rows past it are zero: padding): ``J^T J`` in the leading block of
    ``Z^T Z``, ``J^T r`` in its last column, ``r^T r`` in the corner.

    The columns of ``J = dr / dtheta`` are, in order, ``[A B]`` raveled row-major as one
    ``(n, n + m)`` matrix (column ``a (n + m) + c``), then ``x0`` (``n``), ``C`` (``p n``,
    row-major), ``D`` (``p m``, row-major).

    ``J`` itself (``time p`` rows) is never formed. In block ``j`` (rows ``t = j b + i``)
    the ``[A B], x0`` rows are ``J_{ji} = H_i Z_j + W_{ji}`` with the block-start
    sensitivity ``Z_j`` (``n x k``) and the in-block part
    ``W_{ji}[:, (a, c)] = sum_{l<i} (H_{i-1-l})_{:,a} v_{jl,c}`` (module docstring), and
    the C, D rows are ``e_q (x) v_t``. Summed over whole blocks, every product of these
    is a product of the data with kernels that do not depend on ``j``:

    .. math::

        \sum_j J_j^T J_j = \sum_j Z_j^T \hat H Z_j + \sum_j (Z_j^T F_j + F_j^T Z_j)
            + \sum_{l,l'} K_{ll'} \otimes R_{ll'},

    with ``\hat H = sum_i H_i^T H_i``, ``F_j = sum_l Q_l (x) v_{jl}^T`` (``Q_l = sum_{i>l}
    H_i^T H_{i-1-l}``), ``K_{ll'} = sum_{i > max(l,l')} H_{i-1-l}^T H_{i-1-l'}`` and
    ``R_{ll'} = sum_j v_{jl} v_{jl'}^T``; likewise for the C, D and ``r`` columns. That
    costs ``O(T n k^2 / b + b^2 (n (n+m))^2)`` instead of ``O(T p k^2)`` (the locomotion
    chains: 7x less time; n = 8, p = 3: 2x). The one block cut by ``length`` is formed
    directly (``b p`` rows).
    """
    T = u.shape[0]
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    v, dt = n + m, A.dtype
    nv, k = n * v, n * v + n
    b = min(block, T)
    length = jnp.asarray(length, dtype=int)  # the default integer type
    ub, P, Ab, X, Yhat = _blocked_run(A, B, C, D, x0, u, b)
    nb = ub.shape[0]
    valid = (jnp.arange(nb * b).reshape(nb, b) < length).astype(dt)  # (nb, b)
    whole = (jnp.arange(nb) < length // b).astype(dt)[:, None, None]  # blocks inside length
    r = (Yhat - _blocks(y, b)) * valid[..., None]  # (nb, b, p)
    V = jnp.concatenate([X, ub], axis=-1)  # v_t = [x_t; u_t], (nb, b, v)
    H = _einsum("qa,kab->kqb", C, P)  # C A^i, (b, p, n)
    Tp = _toeplitz(H, b)  # Tp[i, l] = H_{i-1-l} for l < i, (b, b, p, n)
    W = _einsum("lab,jlc->jabc", P[::-1], V)  # sum_l A^{b-1-l}[:, a'] v_{jl, c}
    W = jnp.concatenate([W.reshape(nb, n, nv), jnp.zeros((nb, n, n), dt)], axis=-1)

    def step(Z, Wj):
        return jnp.dot(Ab, Z, precision=_HIGHEST) + Wj, Z

    Z0 = jnp.concatenate([jnp.zeros((n, nv), dt), jnp.eye(n, dtype=dt)], axis=-1)
    _, Zs = jax.lax.scan(step, Z0, W)  # block-start sensitivities of x wrt [A B], x0: (nb, n, k)
    Zt = Zs.reshape(nb * n, k).T

    # Whole blocks, by the j-independent kernels (docstring).
    Vw, rw = V * whole, r * whole
    R = _dot(Vw.reshape(nb, b * v).T, V.reshape(nb, b * v)).reshape(b, v, b, v)
    Q = _einsum("iqx,ilqa->lxa", H, Tp)
    K = _einsum("ilqa,imqb->lmab", Tp, Tp)
    G_ZZ = _dot(Zt, _einsum("ab,jbk->jak", _einsum("iqa,iqb->ab", H, H), Zs * whole).reshape(nb * n, k))
    G_ZW = jnp.pad(_dot(Zt, _einsum("lxa,jlc->jxac", Q, Vw).reshape(nb * n, nv)), ((0, 0), (0, n)))
    G_WW = jnp.pad(_einsum("lmab,lcmd->acbd", K, R).reshape(nv, nv), ((0, n), (0, n)))
    G_JJ = G_ZZ + G_ZW + G_ZW.T + G_WW
    G_Jv = _dot(Zt, _einsum("iqx,jic->jxqc", H, Vw).reshape(nb * n, p * v)).reshape(k, p, v)
    G_Jv = G_Jv + jnp.pad(_einsum("ilqa,ldic->adqc", Tp, R).reshape(nv, p, v), ((0, n), (0, 0), (0, 0)))
    G_vv = _dot(Vw.reshape(-1, v).T, V.reshape(-1, v))
    g_J = _dot(Zt, _einsum("iqx,jiq->jx", H, rw).reshape(nb * n))
    g_J = g_J + jnp.pad(_einsum("jla,jlc->ac", _einsum("ilqa,jiq->jla", Tp, rw), V).reshape(nv), (0, n))
    g_v = _einsum("jiq,jic->qc", rw, V)
    rr = jnp.sum(rw**2)

    # The block cut by length (none when length is a multiple of b), formed directly.
    jc = jnp.minimum(length // b, nb - 1)
    cut = lambda x: jax.lax.dynamic_index_in_dim(x, jc, keepdims=False)
    wc = cut(valid) * (1 - cut(whole[:, 0, 0]))
    Vc, rc = cut(V), cut(r) * wc[:, None]
    Jc = _einsum("iqa,ak->iqk", H, cut(Zs)) + jnp.pad(_einsum("ilqa,lc->iqac", Tp, Vc).reshape(b, p, nv), ((0, 0), (0, 0), (0, n)))
    Jc, Vc = Jc * wc[:, None, None], Vc * wc[:, None]
    G_JJ = G_JJ + _einsum("iqk,iql->kl", Jc, Jc)
    G_Jv = G_Jv + _einsum("iqk,ic->kqc", Jc, Vc)
    G_vv = G_vv + _dot(Vc.T, Vc)
    g_J = g_J + _einsum("iqk,iq->k", Jc, rc)
    g_v = g_v + _dot(rc.T, Vc)
    rr = rr + jnp.sum(rc**2)

    # Assemble [[A B], x0 | C | D | r]: the C, D columns are e_q (x) v_t, so their Gram
    # blocks are I_p (x) (v v^T) blocks and their cross terms with J are G_Jv's.
    eye_p = jnp.eye(p, dtype=dt)
    G_J = jnp.concatenate([G_JJ, G_Jv[..., :n].reshape(k, p * n), G_Jv[..., n:].reshape(k, p * m)], axis=1)
    G_C = jnp.concatenate([jnp.kron(eye_p, G_vv[:n, :n]), jnp.kron(eye_p, G_vv[:n, n:])], axis=1)
    G_D = jnp.concatenate([jnp.kron(eye_p, G_vv[n:, :n]), jnp.kron(eye_p, G_vv[n:, n:])], axis=1)
    G = jnp.concatenate([G_J, jnp.concatenate([G_J[:, k:].T, jnp.concatenate([G_C, G_D], axis=0)], axis=1)], axis=0)
    g = jnp.concatenate([g_J, g_v[:, :n].reshape(-1), g_v[:, n:].reshape(-1)])
    ZtZ = jnp.concatenate([jnp.concatenate([G, g[:, None]], axis=1), jnp.concatenate([g, rr[None]])[None, :]], axis=0)
    return ZtZ, r.reshape(-1, p)[:T]


def _dot(a, b):
    return jnp.dot(a, b, precision=_HIGHEST)
