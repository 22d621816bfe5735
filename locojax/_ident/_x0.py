"""Initial state of one experiment for a known model (method.md eq. 16)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from .. import _checks
from .._statespace import StateSpace

_HIGHEST = jax.lax.Precision.HIGHEST


def _check(model, u, y):
    _checks.signal("estimate_x0", "y", y, model.noutputs)
    _checks.signal("estimate_x0", "u", u, model.ninputs, hint=" (same length as y)")
    if u.shape[0] != y.shape[0]:
        raise ValueError(f"estimate_x0: u must have the same length as y: u has {u.shape[0]} samples, y has {y.shape[0]}")


def x0_masked(
    model: StateSpace,
    u: Float[Array, "padded inputs"],
    y: Float[Array, "padded outputs"],
    length: Int[Array, ""] | None = None,
) -> Float[Array, " states"]:
    """eq. 16 on the first ``length`` samples (traced) of zero-padded u, y; traceable.

    Rows t >= length of Gamma_T and of the free response are zeroed, so they add nothing
    to the least squares, and the SVD cut-off is that of the true (length * p, n) problem:
    the same x0 as :func:`estimate_x0` on ``u[:length], y[:length]``, one compile for all
    lengths of one padded size.
    """
    A, B, C, D = (jnp.asarray(M, jnp.float64) for M in (model.A, model.B, model.C, model.D))
    n = A.shape[0]
    Tp, p = y.shape
    if n == 0:
        return jnp.zeros((0,), jnp.float64)

    # One scan for both the zero-state response and the rows C A^t of Gamma_T.
    def step(carry, u_t):
        x, CAk = carry
        y_t = jnp.dot(C, x, precision=_HIGHEST) + jnp.dot(D, u_t, precision=_HIGHEST)
        x_next = jnp.dot(A, x, precision=_HIGHEST) + jnp.dot(B, u_t, precision=_HIGHEST)
        return (x_next, jnp.dot(CAk, A, precision=_HIGHEST)), (y_t, CAk)

    _, (forced, gamma) = jax.lax.scan(step, (jnp.zeros(n, jnp.float64), C), u)  # gamma[t] = C A^t
    free = y - forced
    if length is None:
        x0, *_ = jnp.linalg.lstsq(gamma.reshape(-1, n), free.reshape(-1))
        return x0
    keep = jnp.arange(Tp, dtype=length.dtype) < length
    gamma = jnp.where(keep[:, None, None], gamma, 0.0)
    free = jnp.where(keep[:, None], free, 0.0)
    # jnp.linalg.lstsq's default cut-off, eps * max(rows, n), for the true row count
    rcond = jnp.finfo(jnp.float64).eps * jnp.maximum(length * p, n).astype(jnp.float64)
    x0, *_ = jnp.linalg.lstsq(gamma.reshape(-1, n), free.reshape(-1), rcond=rcond)
    return x0


@eqx.filter_jit
def estimate_x0(
    model: StateSpace,
    u: Float[ArrayLike, "time inputs"],
    y: Float[ArrayLike, "time outputs"],
) -> Float[Array, " states"]:
    r"""Least-squares initial state x0 of one experiment, with A, B, C, D known (eq. 16).

    The output is y_t = C A^t x0 + (y_t with x0 = 0), so with the free response
    e_t = y_t - simulate(model, u, 0)_t, x0 solves

        min_x0  sum_t || e_t - C A^t x0 ||^2,

    i.e. [e_0; e_1; ...] = Gamma_T x0 with Gamma_T = [C; C A; ...; C A^{T-1}], solved
    by an SVD least squares (minimum-norm x0 where the pair (A, C) is unobservable).
    Computes in float64. Memory is O(T p n) (Gamma_T is formed); pass a prefix of a
    long record: for a stable model C A^t decays and late samples carry no information
    on x0.

    Arguments:
        model: the state-space model.
        u: (time, inputs) input; (time, 0) for an autonomous model.
        y: (time, outputs) measured output, same length as ``u``.

    Returns:
        x0 of shape (states,).
    """
    u = jnp.asarray(u, jnp.float64)
    y = jnp.asarray(y, jnp.float64)
    _check(model, u, y)
    return x0_masked(model, u, y)


def x0_host(A, B, C, D, us, ys) -> np.ndarray:
    """eq. 16 for every experiment of concrete (numpy) data at once, on the host.

    One recursion over time serves all experiments: the zero-state responses are run for
    the experiments stacked (inputs zero-padded past each record's end, which leaves the
    samples before it unchanged) together with the rows C A^t of Gamma_T; each x0 is then
    the minimum-norm least-squares solution on its own T_k rows, with the cut-off of
    :func:`estimate_x0` (eps * max(T_k p, n)). Returns (experiments, n).
    """
    A, B, C, D = (np.asarray(M, np.float64) for M in (A, B, C, D))
    n, p, K = A.shape[0], C.shape[0], len(us)
    if n == 0:
        return np.zeros((K, 0))
    lengths = [u.shape[0] for u in us]
    Tmax = max(lengths)
    U = np.zeros((Tmax, K, B.shape[1]))
    for k, u in enumerate(us):
        U[: lengths[k], k] = u
    BU = U @ B.T  # (T, K, n)
    DU = U @ D.T  # (T, K, p)
    X = np.empty((Tmax, K, n))
    gamma = np.empty((Tmax, p, n))
    x, CAt = np.zeros((K, n)), C
    At = A.T
    for t in range(Tmax):
        X[t], gamma[t] = x, CAt
        x = x @ At + BU[t]
        CAt = CAt @ A
    forced = X @ C.T + DU  # (T, K, p)
    x0 = np.empty((K, n))
    eps = np.finfo(np.float64).eps
    for k, (y, T) in enumerate(zip(ys, lengths)):
        free = (np.asarray(y, np.float64) - forced[:T, k]).reshape(-1)
        x0[k] = np.linalg.lstsq(gamma[:T].reshape(-1, n), free, rcond=eps * max(T * p, n))[0]
    return x0
