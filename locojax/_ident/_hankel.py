r"""The Gram matrix of block Hankel data, built from lagged correlations (method.md section 3).

For one experiment with samples w_t = [u_t; y_t] in R^q (q = m + p), t = 0..T-1, and a
horizon of s block rows, the block Hankel matrix H has 2s block rows and N = T - 2s + 1
columns; column j is [w_j; w_{j+1}; ...; w_{j+2s-1}]. Its Gram matrix G = H H^T has the
(q, q) blocks

    G_ab = sum_{j=0}^{N-1} w_{j+a} w_{j+b}^T,      a, b = 0..2s-1.

For b = a + k this is a lag-k correlation over the window t = a..a+N-1, i.e. the
full-record lag-k correlation R_k = sum_{t=0}^{T-1-k} w_t w_{t+k}^T minus a head
(t < a, at most 2s-1 terms) and a tail (t >= a + N, at most 2s-1 terms). The 2s full
correlations cost O(T * 2s * q^2) and are accumulated over chunks of the record, so
memory is O(chunk * 2s * q), never O(T * 2s * q). Grams of chunks and of experiments add
(eq. 12-15: Hankel blocks of experiments are stacked column-wise).

Two implementations: numpy on the host for concrete data (:func:`hankel_gram_host`; no
compilation, so its cost never depends on the number or lengths of the records), and
JAX kernels for traced data (:func:`hankel_gram_padded`, under the caller's ``jax.jit``).

Compilation per length bucket (JAX kernels): they take a record zero-padded to
:func:`bucket_length` (T) samples and the true length T as a traced integer, so records
of different lengths in one bucket share one compiled kernel (XLA compiles per shape;
compiling is what dominates short records). Zero samples add nothing to the lagged
correlations; the tail correction is read at the true end by a dynamic slice.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

_HIGHEST = jax.lax.Precision.HIGHEST

# Padded lengths are multiples of max(_BUCKET_MIN, 2^(floor(log2 T) - 4)): 16 buckets per
# octave above 4096 samples, so padding costs at most 1/16 (~6%) of the O(T) work.
_BUCKET_MIN = 256


def bucket_length(T: int) -> int:
    """The padded record length for T samples (>= T); lengths in one bucket share a compile."""
    T = int(T)
    step = max(_BUCKET_MIN, 1 << max(T.bit_length() - 5, 0))
    return -(-T // step) * step


def pad_rows(x, rows: int):
    """x cut or zero-padded to ``rows`` samples (numpy on the host, jnp when traced)."""
    x = x[:rows]
    extra = rows - x.shape[0]
    if isinstance(x, jax.core.Tracer):
        return jnp.concatenate([x, jnp.zeros((extra, x.shape[1]), x.dtype)], axis=0)
    x = np.asarray(x)
    return np.concatenate([x, np.zeros((extra, x.shape[1]), x.dtype)], axis=0)


def _block_products(Z: Float[Array, "rows width"], lags: int = 3) -> Float[Array, "lags width width"]:
    """[Z^T Z, Z[:-1]^T Z[1:], ...] for lags 0 .. ``lags - 1``: the O(T) work of the Gram.

    XLA dots on every backend. (A ``jax.pure_callback`` to numpy's BLAS, faster for long
    records on the CPU, deadlocks there at random: the callback receives its operand
    ``device_put`` to the CPU device and waits for that buffer while the computation
    that would complete it waits for the callback. Concrete data take the host path,
    :func:`hankel_gram_host`, which uses numpy's BLAS directly.)
    """
    T = Z.shape[0]
    return jnp.stack([jnp.dot(Z[: T - k].T, Z[k:], precision=_HIGHEST) for k in range(lags)])


@eqx.filter_jit
def lagged_correlations(w: Float[Array, "time q"], s: int) -> Float[Array, "lags q q"]:
    r"""R_k = sum_{t=0}^{T-1-k} w_t w_{t+k}^T for k = 0..2s-1.

    The record, zero-padded to a multiple of s, is viewed as blocks z_j = [w_{js}; ...;
    w_{js+s-1}] (a reshape, no copy of the lagged data). A pair (t, t + k) with
    t = js + i lies in blocks j and j + d, d = floor((i + k) / s) in {0, 1, 2}, so
    R_k = sum_i (Z_d)_{i, (i+k) mod s} with Z_d = sum_j z_j z_{j+d}^T: three products of
    a (T/s, sq) matrix, O(T s q^2) flops, O(T q) memory.
    """
    T, q = w.shape
    nblocks = -(-(T + 2 * s) // s)  # zero padding >= 2s: lags never wrap into data
    wpad = jnp.concatenate([w, jnp.zeros((nblocks * s - T, q), w.dtype)], axis=0)
    Zd = _block_products(wpad.reshape(nblocks, s * q)).reshape(3, s, q, s, q)
    # Zcat[i, j] = sum over blocks of w_{js'+i} w_{...+j}^T with j = d s + i' in [0, 3s)
    Zcat = Zd.transpose(1, 0, 3, 2, 4).reshape(s, 3 * s, q, q)
    return jnp.sum(_skew_left(Zcat)[:, : 2 * s], axis=0)  # R_k = sum_i Zcat[i, i + k]


def _skew_left(M):
    """Y[i, k] = M[i, i + k] (zero past the end), by a pad-and-reshape (no gather)."""
    r, c = M.shape[:2]
    tail = M.shape[2:]
    Mp = jnp.concatenate([M, jnp.zeros((r, 1, *tail), M.dtype)], axis=1).reshape(r * (c + 1), *tail)
    Mp = jnp.concatenate([Mp, jnp.zeros((r, *tail), M.dtype)], axis=0)
    return Mp.reshape(r, c + 2, *tail)[:, :c]


def _skew_right(M):
    """X[a, b] = M[a, b - a] for b >= a (zero for b < a), n x n from an n x n M."""
    n = M.shape[0]
    tail = M.shape[2:]
    Mp = jnp.concatenate([M, jnp.zeros((n, n, *tail), M.dtype)], axis=1).reshape(2 * n * n, *tail)
    return Mp[: n * (2 * n - 1)].reshape(n, 2 * n - 1, *tail)[:, :n]


def _window_products(v: Float[Array, "rows q"], lags: int) -> Float[Array, "rows lags q q"]:
    """P[t, k] = v_t v_{t+k}^T, with v_{t+k} = 0 past the end of v."""
    rows, q = v.shape
    vpad = jnp.concatenate([v, jnp.zeros((lags, q), v.dtype)], axis=0)
    idx = np.arange(rows)[:, None] + np.arange(lags)[None, :]
    return jnp.einsum("tq,tkr->tkqr", v, vpad[idx], precision=_HIGHEST)


def _corrections(ph, pt):
    """head[a] + tail[a] = sum_{t<a} ph[t] + sum_{i>=a} pt[i], a = 0..2s-1, as one product.

    A triangular 0/1 matrix times the stacked window products: compiles in ~0.06 s where
    an unrolled running sum of 2s terms took ~0.6 s (measured), and runs as fast.
    """
    r = ph.shape[0] + 1  # 2s
    a, t = np.arange(r)[:, None], np.arange(r - 1)[None, :]
    tri = np.concatenate([(t < a), (t >= a)], axis=1).astype(np.float64)  # (2s, 4s-2)
    P = jnp.concatenate([ph, pt], axis=0)
    return jnp.tensordot(jnp.asarray(tri, P.dtype), P, axes=1, precision=_HIGHEST)


def hankel_gram_padded(
    w: Float[Array, "padded q"], length: Int[Array, ""], s: int
) -> Float[Array, "rows rows"]:
    r"""G = H H^T for the first ``length`` samples of ``w`` (traced; rows past it are zeroed).

    Rows ordered (block, channel): row ``i * q + c`` of H is channel c at time j + i.
    Needs 2s <= length <= padded. Traceable; one trace serves every length.
    """
    Tp, q = w.shape
    lags = 2 * s
    w = jnp.where((jnp.arange(Tp, dtype=length.dtype) < length)[:, None], w, 0.0)  # zero padding: adds nothing to R
    R = lagged_correlations(w, s)  # (2s, q, q)
    # head[a, k] = sum_{t<a} w_t w_{t+k}^T (t + k < 2s - 1 whenever it is used)
    ph = _window_products(w[: lags - 1], lags)
    # tail[a, k] = sum over the last 2s-1 samples tau >= a of v_tau v_{tau+k}^T, read at
    # the true end of the record (the zero padding beyond it plays v_{tau+k} = 0)
    end = jax.lax.dynamic_slice_in_dim(w, length - (lags - 1), lags - 1, axis=0)
    pt = _window_products(end, lags)
    upper = R[None] - _corrections(ph, pt)  # upper[a, k] = G_{a, a+k}, valid for a + k < 2s
    X = _skew_right(upper).transpose(0, 2, 1, 3).reshape(lags * q, lags * q)  # G's upper blocks
    blk = np.arange(lags * q) // q
    return jnp.where(blk[None, :] >= blk[:, None], X, X.T)


# --------------------------------------------------------------------------- host (numpy)
#
# The same Gram for concrete data, in numpy on the host. An identification builds it once
# per experiment; compiling a kernel for it (per length bucket, horizon and channel
# count) costs far more than running it, so concrete data never go through XLA here.


def hankel_columns_host(w: np.ndarray, s: int) -> np.ndarray:
    """H^T, (T - 2s + 1, 2sq): row j is [w_j; ...; w_{j+2s-1}], entries (block, channel)."""
    T, q = w.shape
    cols = np.lib.stride_tricks.sliding_window_view(w, 2 * s, axis=0)  # (N, q, 2s) view
    return cols.transpose(0, 2, 1).reshape(T - 2 * s + 1, 2 * s * q)


def hankel_gram_host(w: np.ndarray, s: int) -> np.ndarray:
    r"""G = H H^T of the 2s-block-row Hankel matrix of ``w`` (numpy), rows (block, channel).

    Long records: G_{a, a+k} = R_k - head[a, k] - tail[a, k] from the 2s lagged
    correlations R_k (module docstring), O(T s q^2). Short records (N = T - 2s + 1 < 4s
    columns): H H^T from the explicit columns, which is then cheaper.
    """
    w = np.asarray(w, np.float64)
    T, q = w.shape
    r = 2 * s
    N = T - r + 1
    if N < 2 * r:
        Ht = hankel_columns_host(w, s)
        return Ht.T @ Ht
    G = np.empty((r * q, r * q))
    for k in range(r):
        Rk = w[: T - k].T @ w[k:]
        # head[a] = sum_{t<a} w_t w_{t+k}^T, a = 0..r-1-k (t + k < r - 1 < T)
        ph = np.einsum("tq,tr->tqr", w[: r - 1 - k], w[k : r - 1])
        head = np.concatenate([np.zeros((1, q, q)), np.cumsum(ph, axis=0)], axis=0)
        # tail[a] = sum_{t = a+N}^{T-1-k} w_t w_{t+k}^T: the last r - 1 - k - a products
        lo = N
        pt = np.einsum("tq,tr->tqr", w[lo : T - k], w[lo + k :])  # t = N .. T-1-k
        tail = np.concatenate([np.cumsum(pt[::-1], axis=0)[::-1], np.zeros((1, q, q))], axis=0)
        for a in range(r - k):
            blk = Rk - head[a] - tail[a]
            G[a * q : (a + 1) * q, (a + k) * q : (a + k + 1) * q] = blk
            if k:
                G[(a + k) * q : (a + k + 1) * q, a * q : (a + 1) * q] = blk.T
    return G
