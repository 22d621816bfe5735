r"""PO-MOESP subspace identification, one or several experiments (method.md section 3).

Model (eq. 5): x_{t+1} = A x_t + B u_t,  y_t = C x_t + D u_t + v_t.

Steps, for horizon s (block rows) and w_t = [u_t; y_t] (channels scaled to unit RMS):

1. Gram G = sum_k H^k H^k^T of the 2s-block-row Hankel matrices of the K experiments
   (eq. 12-15: Hankel blocks stacked column-wise, never the raw signals glued), built from
   lagged correlations without forming H (``_hankel.py``).
2. Rows reordered to [U_f; U_p; Y_p; Y_f] (eq. 7) and G = L L^T by Cholesky. When G is
   not numerically positive definite (noise-free data, inputs that are not persistently
   exciting, collinear channels) a semi-definite Cholesky gives rows that lie within
   ~3e-4 rad of the span of earlier rows a zero column of L, so that no direction fixed
   by rounding errors is projected out of the future outputs (``_semidefinite_cholesky``).
3. SVD of [L42 L43] (future outputs against the instrument [U_p; Y_p], future inputs
   projected out): Gamma_s = U_n S_n^{1/2} (eq. 8-9); C = Gamma(1:p, :), A solves the
   shift equation Gamma(1:(s-1)p, :) A = Gamma(p+1:sp, :) (eq. 10).
4. B, D from the same factor (eq. 11, no second pass over the data): with U_perp the
   left null space of Gamma_s, the data equation Y_f = Gamma_s X_f + H_s(B, D) U_f + V_f
   gives U_perp^T Y_f = U_perp^T H_s U_f + U_perp^T V_f, whose least-squares solution over
   all Hankel columns, in terms of L, is

       min_{B,D} || U_perp^T L41 - U_perp^T H_s(B, D) L11 ||_F,

   linear in (B, D) since H_s is block lower-triangular Toeplitz with blocks D, CB, CAB, ...
   (the state, whatever it is in each column and each experiment, drops out exactly).
5. x0 of each experiment by eq. 16 (``estimate_x0``) on a prefix of its record.

Concrete (numpy or JAX) data run every step in numpy/LAPACK on the host: the steps are
one-off small dense problems, and compiling them per horizon, channel count and record
length cost far more than running them. Under ``jax.jit`` (traced data) the same steps
are JAX kernels that trace into the caller's program.
"""


import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .. import _checks
from .._checks import warn_constant_outputs
from ._hankel import (
    bucket_length,
    hankel_gram_host,
    hankel_gram_padded,
    pad_rows,
)
from .._stability import StableLstsqResult, stable_lstsq
from .._statespace import StateSpace
from ._x0 import x0_host, x0_masked

_HIGHEST = jax.lax.Precision.HIGHEST

# A Cholesky pivot L_ii^2 below this fraction of G_ii means Hankel row i lies within an
# angle of sqrt(1e-7) ~ 3e-4 rad of the span of the earlier rows: it is taken as their
# combination, and the semi-definite factor gives it a zero column (a plain Cholesky
# would carry rounding noise there). Walking inputs (stride-phase harmonics, speed,
# turning) are nearly collinear over 2s lags, so the cut matters: on CMU subject 07
# (heading preset, trained on 07_01-03, 07_06 held out) 1e-13 gave 8.9 % held-out mean
# VAF, 1e-10 -480 % (one arm diverged), 1e-7 84.7 %. Persistently exciting inputs and
# noisy outputs have pivots near 1 and never reach it.
_CHOLESKY_RTOL = 1e-7

# The B, D least-squares matrix is formed explicitly up to this many entries; above it,
# its normal equations are accumulated in Kronecker form instead.
_BD_DENSE_MAX = 4_000_000

_DEFAULT_HORIZON = 20


class PoMoespResult(eqx.Module):
    """Result of :func:`po_moesp`.

    Attributes:
        model: the identified :class:`StateSpace` (in the caller's units).
        x0: (experiments, states) initial state of each experiment, in the model's basis.
        singular_values: singular values of [L42 L43] (eq. 8), largest first, computed
            on channels scaled to unit RMS; plot them to choose an order.
        order: the model order n.
        horizon: the number of block rows s.
        stability: with ``stable=True``, the `StableLstsqResult` of the constrained
            shift equation (its ``certified`` flag, Lyapunov certificate ``P`` and the
            residual price of the bound); ``None`` when ``stable=False`` or when the
            least-squares A already met ``max_radius`` (concrete data: nothing solved).
    """

    model: StateSpace
    x0: Float[Array, "experiments states"]
    singular_values: Float[Array, " values"]
    order: int = eqx.field(static=True)
    horizon: int = eqx.field(static=True)
    stability: StableLstsqResult | None = None


def _as_experiments(u, y) -> tuple[list, list]:
    """Normalise (u, y) to two equal-length lists of float64 (T_k, m) / (T_k, p) arrays."""
    us, ys, multi = _checks.experiment_lists("po_moesp", u, y)
    # Concrete data stay numpy (the host path never hands them to XLA); tracers stay jnp.
    us = [jnp.asarray(a, jnp.float64) if _checks.is_traced(a) else np.asarray(a, np.float64) for a in us]
    ys = [jnp.asarray(a, jnp.float64) if _checks.is_traced(a) else np.asarray(a, np.float64) for a in ys]
    for k, (uk, yk) in enumerate(zip(us, ys)):
        tag = f"[{k}]" if multi else ""
        _checks.signal("po_moesp", f"y{tag}", yk, what="outputs")
        _checks.signal("po_moesp", f"u{tag}", uk, what="inputs", hint="; use shape (time, 0) for an autonomous system")
        _checks.same_length("po_moesp", f"u{tag}", uk, f"y{tag}", yk)
        _checks.same_channels("po_moesp", "u", uk, us[0], k)
        _checks.same_channels("po_moesp", "y", yk, ys[0], k)
    if ys[0].shape[1] == 0:
        raise ValueError("po_moesp: y must have at least one output channel")
    return us, ys


@eqx.filter_jit
def _stats(u: Float[Array, "time m"], y: Float[Array, "time p"]):
    """Finiteness flags and per-channel sums of squares, one pass."""
    return jnp.all(jnp.isfinite(u)), jnp.all(jnp.isfinite(y)), jnp.sum(u * u, axis=0), jnp.sum(y * y, axis=0)


def _scaled_data(u, y, su, sy, check: bool):
    w = jnp.concatenate([u / su[None, :], y / sy[None, :]], axis=1)
    if check:
        w = eqx.error_if(w, ~jnp.all(jnp.isfinite(w)), "po_moesp: u or y contains NaN or inf")
    return w


@eqx.filter_jit
def _experiment_gram(G, u, y, length, su, sy, s: int, check: bool):
    # G + this experiment's Gram (eq. 12-15); u, y zero-padded to a length bucket,
    # ``length`` traced: one compile per bucket, not per record length.
    return G + hankel_gram_padded(_scaled_data(u, y, su, sy, check), length, s)


def _row_perm(s: int, m: int, p: int) -> tuple[int, ...]:
    """Hankel rows (block i, channel c) -> order [U_f; U_p; Y_p; Y_f] (eq. 7)."""
    q = m + p
    uf = [i * q + c for i in range(s, 2 * s) for c in range(m)]
    up = [i * q + c for i in range(s) for c in range(m)]
    yp = [i * q + m + c for i in range(s) for c in range(p)]
    yf = [i * q + m + c for i in range(s, 2 * s) for c in range(p)]
    return tuple(uf + up + yp + yf)


def _semidefinite_cholesky_traced(G, rtol: float):
    """:func:`_semidefinite_cholesky` as a traceable loop (one column per step)."""
    n = G.shape[0]
    rows = jnp.arange(n)

    def column(k, L):
        lk = L[k]  # zero from column k on
        d = G[k, k] - jnp.dot(lk, lk, precision=_HIGHEST)
        keep = d > rtol * G[k, k]
        piv = jnp.sqrt(jnp.where(keep, d, 1.0))
        col = (G[:, k] - jnp.dot(L, lk, precision=_HIGHEST)) / piv
        col = jnp.where(rows > k, col, jnp.where(rows == k, piv, 0.0))
        return L.at[:, k].set(jnp.where(keep, col, 0.0))

    return jax.lax.fori_loop(0, n, column, jnp.zeros_like(G))


@eqx.filter_jit
def _factor_svd(G, s: int, m: int, p: int):
    # Steps 2-3: L L^T = G (rows in the order of eq. 7) by Cholesky, by the semi-definite
    # Cholesky where G is numerically singular; the SVD of [L42 L43].
    idx = np.asarray(_row_perm(s, m, p))
    Gp = G[idx][:, idx]
    L = jnp.linalg.cholesky(Gp)
    d = jnp.diagonal(Gp)
    ratio = jnp.diagonal(L) ** 2 / jnp.where(d > 0, d, 1.0)
    ok = jnp.all(jnp.isfinite(L)) & (jnp.min(ratio) > _CHOLESKY_RTOL)
    L = jax.lax.cond(ok, lambda: L, lambda: _semidefinite_cholesky_traced(Gp, _CHOLESKY_RTOL))
    Uo, S = _subspace(L, s, m, p)
    return L, Uo, S


@eqx.filter_jit
def _x0_kernel(model, u, y, length):
    # eq. 16 on the first ``length`` samples of bucket-padded u, y (one compile per bucket)
    return x0_masked(model, u, y, length)


def _x0_all(model, x0_data, traced: bool):
    x0 = [_x0_kernel(model, uk, yk, Tk) for uk, yk, Tk in x0_data]
    return jnp.stack(x0) if traced else jnp.asarray(np.stack([np.asarray(v) for v in x0]))


@eqx.filter_jit
def _finish(Uo, S, n: int, p: int):
    gamma, A, C = _shift_a(Uo, S, n, p)
    return (gamma[:-p], gamma[p:]), A, C  # the shift-equation pair (eq. 10)


@eqx.filter_jit
def _model(L, Uo, A, C, su, sy, s: int, m: int, p: int, feedthrough: bool):
    # B, D for a given A, C (eq. 11) and the caller's units; one compile serves both the
    # shift-equation A and the stable one (same shapes).
    B, D = _bd(L, Uo, A, C, s, m, p, feedthrough)
    return _unscale(A, B, C, D, su, sy)


@eqx.filter_jit
def _subspace(L, s: int, m: int, p: int):
    sm, sp = s * m, s * p
    M = L[2 * sm + sp :, sm : 2 * sm + sp]  # [L42 L43], (sp, sm + sp)
    Uo, S, _ = jnp.linalg.svd(M, full_matrices=False)
    return Uo, S


@eqx.filter_jit
def _shift_a(Uo, S, n: int, p: int):
    gamma = Uo[:, :n] * jnp.sqrt(S[:n])[None, :]  # eq. 9
    A, *_ = jnp.linalg.lstsq(gamma[:-p], gamma[p:])  # eq. 10
    return gamma, A, gamma[:p]


@eqx.filter_jit
def _bd(L, Uo, A, C, s: int, m: int, p: int, feedthrough: bool):
    """B, D minimising ||U_perp^T L41 - U_perp^T H_s(B, D) L11||_F (module docstring, step 4)."""
    n = A.shape[0]
    sm, sp = s * m, s * p
    if m == 0:
        return jnp.zeros((n, 0), A.dtype), jnp.zeros((p, 0), A.dtype)
    uperp = Uo[:, n:]  # (sp, r)
    r = uperp.shape[1]
    L11 = L[:sm, :sm]
    L41 = L[2 * sm + sp :, :sm]
    Lb = uperp.T.reshape(r, s, p).transpose(1, 0, 2)  # Lb[j] = U_perp^T block j, (r, p)

    # U_perp^T H_s = [E_0 Theta, ..., E_{s-1} Theta], Theta = [D; B],
    # E_j = [Lb_j, N_j], N_j = sum_{i>j} Lb_i C A^{i-j-1} = Lb_{j+1} C + N_{j+1} A.
    def step(N_next, Lb_next):
        N = jnp.dot(Lb_next, C, precision=_HIGHEST) + jnp.dot(N_next, A, precision=_HIGHEST)
        return N, N

    _, Ns = jax.lax.scan(step, jnp.zeros((r, n), A.dtype), Lb[1:][::-1])
    N = jnp.concatenate([Ns[::-1], jnp.zeros((1, r, n), A.dtype)], axis=0)  # (s, r, n)
    E = jnp.concatenate([Lb, N], axis=2) if feedthrough else N
    k = E.shape[2]
    L11b = L11.reshape(s, m, sm)  # block row j of L11
    Z = jnp.dot(uperp.T, L41, precision=_HIGHEST)  # (r, sm)
    if r * sm * k * m <= _BD_DENSE_MAX:
        M = jnp.einsum("jra,jmc->rcam", E, L11b, precision=_HIGHEST).reshape(r * sm, k * m)
        # QR of [M z] first: a small SVD least squares on its (km + 1)-row factor.
        Rz = jnp.linalg.qr(jnp.concatenate([M, Z.reshape(-1, 1)], axis=1), mode="r")
        theta, *_ = jnp.linalg.lstsq(Rz[: k * m, : k * m], Rz[: k * m, k * m])
    else:
        EE = jnp.einsum("jra,krb->jkab", E, E, precision=_HIGHEST)
        LL = jnp.einsum("jmc,knc->jkmn", L11b, L11b, precision=_HIGHEST)
        normal = jnp.einsum("jkab,jkmn->ambn", EE, LL, precision=_HIGHEST).reshape(k * m, k * m)
        rhs = jnp.einsum("jra,rc,jmc->am", E, Z, L11b, precision=_HIGHEST).reshape(-1)
        theta = jnp.linalg.solve(normal, rhs)
    theta = theta.reshape(k, m)
    if feedthrough:
        return theta[p:], theta[:p]
    return theta, jnp.zeros((p, m), A.dtype)


@eqx.filter_jit
def _unscale(A, B, C, D, su, sy):
    # Scaled model: u_s = u / su, y_s = y / sy.
    return StateSpace(A, B / su[None, :], C * sy[:, None], D * sy[:, None] / su[None, :])


def _bd_host(L, Uo, A, C, s: int, m: int, p: int, feedthrough: bool):
    """:func:`_bd` in numpy (same equations, same least-squares route)."""
    n = A.shape[0]
    sm, sp = s * m, s * p
    if m == 0:
        return np.zeros((n, 0)), np.zeros((p, 0))
    uperp = Uo[:, n:]
    r = uperp.shape[1]
    L11 = L[:sm, :sm]
    L41 = L[2 * sm + sp :, :sm]
    Lb = uperp.T.reshape(r, s, p).transpose(1, 0, 2)
    N = np.zeros((s, r, n))
    for j in range(s - 2, -1, -1):  # N_j = Lb_{j+1} C + N_{j+1} A
        N[j] = Lb[j + 1] @ C + N[j + 1] @ A
    E = np.concatenate([Lb, N], axis=2) if feedthrough else N
    k = E.shape[2]
    L11b = L11.reshape(s, m, sm)
    Z = uperp.T @ L41
    if r * sm * k * m <= _BD_DENSE_MAX:
        M = np.einsum("jra,jmc->rcam", E, L11b, optimize=True).reshape(r * sm, k * m)
        Rz = np.linalg.qr(np.concatenate([M, Z.reshape(-1, 1)], axis=1), mode="r")
        km = k * m
        top = np.zeros((km, km + 1))
        top[: Rz.shape[0]] = Rz[:km]
        theta = np.linalg.lstsq(top[:, :km], top[:, km], rcond=np.finfo(np.float64).eps * km)[0]
    else:
        EE = np.einsum("jra,krb->jkab", E, E, optimize=True)
        LL = np.einsum("jmc,knc->jkmn", L11b, L11b, optimize=True)
        normal = np.einsum("jkab,jkmn->ambn", EE, LL, optimize=True).reshape(k * m, k * m)
        rhs = np.einsum("jra,rc,jmc->am", E, Z, L11b, optimize=True).reshape(-1)
        theta = np.linalg.solve(normal, rhs)
    theta = theta.reshape(k, m)
    if feedthrough:
        return theta[p:], theta[:p]
    return theta, np.zeros((p, m))


def _semidefinite_cholesky(G: np.ndarray, rtol: float) -> np.ndarray:
    r"""Lower L with L L^T = G for a positive semi-definite G, dependent rows zeroed.

    Column k's pivot d_k = G_kk - sum_{j<k} L_kj^2 is the squared distance of Hankel row
    k from the span of rows 0..k-1 (in the row order of eq. 7). Where d_k <= rtol * G_kk,
    row k is taken as a combination of the earlier rows: column k of L is set to zero, so
    it spans no direction of its own. (A plain Cholesky or QR would give that column a
    direction fixed by rounding errors, and every later row, the future outputs
    included, would have its component along it projected out: the model would then
    depend on the rounding.) Left-looking, O(n^3 / 3).
    """
    n = G.shape[0]
    L = np.zeros_like(G)
    for k in range(n):
        lk = L[k, :k]
        d = G[k, k] - lk @ lk
        if not d > rtol * G[k, k]:
            continue
        L[k, k] = np.sqrt(d)
        L[k + 1 :, k] = (G[k + 1 :, k] - L[k + 1 :, :k] @ lk) / L[k, k]
    return L


def _host_factor(ws, s: int, m: int, p: int, devices=None):
    """Steps 1-2 on the host: the lower factor L of the permuted Gram (eq. 7, eq. 12-15);
    with ``devices``, the Gram is summed over them (`sharded_hankel_gram`)."""
    perm = np.asarray(_row_perm(s, m, p))
    if devices is None:
        G = sum(hankel_gram_host(w, s) for w in ws)
    else:
        from ._sharded import sharded_hankel_gram

        G = sharded_hankel_gram(ws, s, devices)
    Gp = G[perm][:, perm]
    try:
        L = np.linalg.cholesky(Gp)
        d = np.diagonal(Gp)
        ratio = np.diagonal(L) ** 2 / np.where(d > 0, d, 1.0)
        if np.all(np.isfinite(L)) and ratio.min() > _CHOLESKY_RTOL:
            return L
    except np.linalg.LinAlgError:
        pass
    return _semidefinite_cholesky(Gp, _CHOLESKY_RTOL)


def _single_threaded_blas():
    """BLAS/LAPACK on one thread (threadpoolctl, when installed) for the host path.

    Its products and factorisations are small (a few hundred rows); with OpenBLAS's
    threads on, they cost 5-12x more CPU time on a loaded 2-core machine (measured, the
    threads spin waiting on each other), and gain nothing on an idle one.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _po_moesp_host(us, ys, su, sy, order, s, stable, max_radius, feedthrough, x0_samples, devices=None):
    """Steps 1-5 for concrete data in numpy/LAPACK: no XLA program is compiled, so the
    cost does not depend on how many experiments there are or how long each is (except
    the Gram with ``devices``, one compile per bucket)."""
    with _single_threaded_blas():
        return _po_moesp_host_steps(us, ys, su, sy, order, s, stable, max_radius, feedthrough, x0_samples, devices)


def _po_moesp_host_steps(us, ys, su, sy, order, s, stable, max_radius, feedthrough, x0_samples, devices=None):
    m, p = us[0].shape[1], ys[0].shape[1]
    su, sy = np.asarray(su, np.float64), np.asarray(sy, np.float64)
    ws = [np.concatenate([u / su[None, :], y / sy[None, :]], axis=1) for u, y in zip(us, ys)]
    L = _host_factor(ws, s, m, p, devices)
    sm, sp = s * m, s * p
    Uo, S, _ = np.linalg.svd(L[2 * sm + sp :, sm : 2 * sm + sp], full_matrices=False)  # eq. 8
    n = _select_order(S, s) if order is None else order
    gamma = Uo[:, :n] * np.sqrt(S[:n])[None, :]  # eq. 9
    C = gamma[:p]
    A = np.linalg.lstsq(gamma[:-p], gamma[p:], rcond=np.finfo(np.float64).eps * gamma[:-p].shape[0])[0]  # eq. 10
    rows = [u.shape[0] if x0_samples is None else min(u.shape[0], int(x0_samples)) for u in us]
    u0 = [u[:T] for u, T in zip(us, rows)]
    y0 = [y[:T] for y, T in zip(ys, rows)]

    def finish(A):
        B, D = _bd_host(L, Uo, A, C, s, m, p, feedthrough)
        # scaled model (u_s = u / su, y_s = y / sy) back to the caller's units
        A_, B_, C_, D_ = A, B / su[None, :], C * sy[:, None], D * sy[:, None] / su[None, :]
        return (A_, B_, C_, D_), x0_host(A_, B_, C_, D_, u0, y0)

    mats, x0 = finish(A)
    certificate = None
    if stable and n:
        radius = np.abs(np.linalg.eigvals(A)).max()
        if radius > max_radius:
            certificate = stable_lstsq(gamma[:-p], gamma[p:], max_radius)
            A = np.asarray(certificate.A, np.float64)
            mats, x0 = finish(A)
    # device_put, not jnp.asarray: the latter compiles a small program per new shape.
    model = StateSpace(*jax.device_put(mats))
    x0, S = jax.device_put((x0, S))
    return PoMoespResult(model=model, x0=x0, singular_values=S, order=n, horizon=s, stability=certificate)


def _select_order(sv: np.ndarray, s: int) -> int:
    """Largest gap in log singular values among orders 1..s-1."""
    sv = np.asarray(sv, dtype=np.float64)
    nmax = min(s - 1, sv.size - 1)
    floor = max(sv[0], np.finfo(np.float64).tiny) * 1e-15
    logs = np.log(np.maximum(sv[: nmax + 1], floor))
    return int(np.argmax(logs[:-1] - logs[1:]) + 1)


def _default_horizon(order, columns_for) -> int:
    if order is not None:
        return max(2, order + 1, 2 * order)
    s = _DEFAULT_HORIZON
    while s > 2 and not columns_for(s):
        s -= 1
    return s


def po_moesp(
    u,
    y,
    order: int | None = None,
    horizon: int | None = None,
    *,
    stable: bool = False,
    max_radius: float = 0.999,
    feedthrough: bool = True,
    normalise: bool = True,
    x0_samples: int | None = 1000,
    devices=None,
) -> PoMoespResult:
    r"""Identify x_{t+1} = A x_t + B u_t, y_t = C x_t + D u_t by PO-MOESP (method.md eq. 5-16).

    Computes in float64 whatever the caller's dtypes or JAX defaults (inputs are cast).

    Arguments:
        u: inputs, (time, m) array, or a sequence of such arrays, one per experiment
            (lengths may differ). m = 0, i.e. shape (time, 0), identifies an autonomous
            system x_{t+1} = A x_t, y_t = C x_t (B and D are then empty).
        y: outputs, (time, p) array or a sequence matching ``u``.
        order: model order n (1 <= n < horizon). ``None`` picks the largest gap in the
            log singular values: n = argmax_{1 <= i < s} log(sigma_i / sigma_{i+1}).
            Needs concrete (non-traced) data; pass ``order`` to call under ``jax.jit``.
        horizon: block rows s (>= 2). Default: max(2, order + 1, 2 * order) when
            ``order`` is given, else 20, lowered until the data have the 2s(m + p)
            Hankel columns the method needs (a ValueError says so if even s = 2 fails).
            Each experiment needs at least 2s samples, and all experiments together at
            least 2s(m + p) Hankel columns (T_k - 2s + 1 each).
        stable: if True and the spectral radius of the shift-equation A exceeds
            ``max_radius``, A is replaced by ``locojax.stable_lstsq`` of the
            shift equation (eq. 10, method.md section 4) and B, D, x0 are re-estimated
            for it. A within the bound is left unchanged.
        max_radius: the spectral-radius bound used with ``stable=True``.
        feedthrough: estimate D (default). False forces D = 0.
        normalise: scale every channel to unit RMS over all experiments before identifying
            (better conditioning; undone in the returned model). The singular values are
            those of the scaled data.
        x0_samples: x0 of each experiment is estimated (eq. 16) from its first
            ``x0_samples`` samples (all of them if None or if the record is shorter).
        devices: None (default) builds the Gram on the host. A sequence of devices or a
            one-axis ``Mesh`` named ``"batch"`` spreads the experiments over them, each
            device adding its experiments' Grams, and sums the devices' with ``psum``
            (`sharded_hankel_gram`): for data sets that do not fit one device. The rest
            is the host factorisation. Needs concrete data and a single process.

    Returns:
        :class:`PoMoespResult` with ``model``, ``x0`` (K, n), ``singular_values``,
        ``order``, ``horizon`` and ``stability``.

    Raises:
        ValueError: mismatched lengths or channel counts, too few samples for the
            horizon, order >= horizon, horizon < 2, NaN or inf in the data (under
            ``jax.jit`` the NaN/inf check is an ``eqx.error_if`` runtime error).
    """
    us, ys = _as_experiments(u, y)
    traced = _checks.is_traced(*us, *ys)
    m, p = us[0].shape[1], ys[0].shape[1]
    q = m + p
    lengths = [uk.shape[0] for uk in us]
    K = len(us)

    if order is not None:
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
            raise ValueError(f"po_moesp: order must be a positive integer or None, got {order!r}")
        order = int(order)
    if horizon is not None:
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)):
            raise ValueError(f"po_moesp: horizon must be an integer >= 2 or None, got {horizon!r}")
        horizon = int(horizon)
        if horizon < 2:
            raise ValueError(f"po_moesp: horizon must be >= 2 (block rows), got {horizon}")

    def columns_for(s):
        return all(T >= 2 * s for T in lengths) and sum(T - 2 * s + 1 for T in lengths) >= 2 * s * q

    s = horizon if horizon is not None else _default_horizon(order, columns_for)
    if order is not None and order >= s:
        raise ValueError(
            f"po_moesp: order ({order}) must be smaller than horizon ({s}); raise horizon to at least {order + 1}"
        )
    short = [k for k, T in enumerate(lengths) if T < 2 * s]
    if short:
        k = short[0]
        raise ValueError(
            f"po_moesp: u, y of experiment {k} have {lengths[k]} samples; horizon {s} needs at least "
            f"{2 * s} per experiment (2 * horizon); lower horizon or drop the experiment"
        )
    cols = sum(T - 2 * s + 1 for T in lengths)
    if cols < 2 * s * q:
        need = 2 * s * q - cols
        raise ValueError(
            f"po_moesp: u, y are too short for horizon {s}: the Hankel matrix has {cols} columns "
            f"(sum of T_k - 2*horizon + 1) but needs at least 2*horizon*(m+p) = {2 * s * q}; "
            f"supply {need} more samples or lower horizon"
        )

    # Channel scaling (one RMS per channel over all experiments) and the host NaN check.
    if traced:
        stats = [_stats(uk, yk) for uk, yk in zip(us, ys)]
    else:  # host numpy: no per-length compile for these one-pass reductions
        us, ys = [np.asarray(uk) for uk in us], [np.asarray(yk) for yk in ys]
        stats = [(np.isfinite(uk).all(), np.isfinite(yk).all(), (uk * uk).sum(0), (yk * yk).sum(0)) for uk, yk in zip(us, ys)]
        for k, (fu, fy, _, _) in enumerate(stats):
            where = f" (experiment {k})" if K > 1 else ""
            if not bool(fu):
                raise ValueError(f"po_moesp: u{where} contains NaN or inf; clean or interpolate the input")
            if not bool(fy):
                raise ValueError(f"po_moesp: y{where} contains NaN or inf; clean or interpolate the output")
        warn_constant_outputs(ys)
    xp = jnp if traced else np  # tiny arrays: host numpy avoids dispatching eager kernels
    if normalise:
        total = float(sum(lengths))
        rms_u = xp.sqrt(sum(xp.asarray(st[2]) for st in stats) / total)
        rms_y = xp.sqrt(sum(xp.asarray(st[3]) for st in stats) / total)
        su = xp.where(rms_u > 0, rms_u, 1.0)
        sy = xp.where(rms_y > 0, rms_y, 1.0)
    else:
        su, sy = xp.ones(m), xp.ones(p)
    if x0_samples is not None and (isinstance(x0_samples, bool) or int(x0_samples) < 1):
        raise ValueError(f"po_moesp: x0_samples must be a positive integer or None, got {x0_samples!r}")
    if devices is not None and traced:
        raise ValueError("po_moesp: devices= needs concrete data (it shards them itself); drop it under jax.jit")
    if devices is not None and jax.process_count() > 1:
        raise ValueError(
            "po_moesp: devices= works within one process (its channel scaling sees every experiment); "
            "across jax.distributed processes sum the Gram with sharded_hankel_gram"
        )
    if not traced:
        return _po_moesp_host(us, ys, su, sy, order, s, stable, max_radius, bool(feedthrough), x0_samples, devices)
    su, sy = jnp.asarray(su, jnp.float64), jnp.asarray(sy, jnp.float64)

    # Every kernel that sees the samples takes them zero-padded to a length bucket with
    # the true length traced, so experiments (and calls) of similar lengths share compiles.
    def padded(rows):
        return [
            (pad_rows(uk, b), pad_rows(yk, b), jnp.asarray(T, jnp.int32))
            for uk, yk, T, b in zip(us, ys, rows, (bucket_length(T) for T in rows))
        ]

    data = padded(lengths)

    # Steps 1-2: Gram of all experiments (they add), its triangular factor.
    width = 2 * s * q
    G = np.zeros((width, width))  # a host constant: no eager kernel to compile
    for uk, yk, Tk in data:
        G = _experiment_gram(G, uk, yk, Tk, su, sy, s, traced)
    L, Uo, S = _factor_svd(G, s, m, p)

    # Step 3: extended observability matrix, order, A and C.
    if order is None:
        if traced:
            raise ValueError("po_moesp: order=None needs concrete data; pass order= when calling under jax.jit")
        order = _select_order(np.asarray(S), s)
    n = order
    x0_len = [T if x0_samples is None else min(T, int(x0_samples)) for T in lengths]
    x0_data = padded(x0_len)
    # Steps 3-5: A, C by the shift equation, B, D from the factor, in the caller's
    # units; x0 per experiment (eq. 16) on its first x0_len[k] samples.
    shift, A, C = _finish(Uo, S, n, p)
    model = _model(L, Uo, A, C, su, sy, s, m, p, bool(feedthrough))
    x0 = _x0_all(model, x0_data, traced)

    certificate = None
    if stable:
        radius = model.spectral_radius()
        if traced or float(radius) > max_radius:
            certificate = stable_lstsq(*shift, max_radius)
            A = certificate.A
            if traced:
                A = jnp.where(radius > max_radius, A, model.A)
            model = _model(L, Uo, A, C, su, sy, s, m, p, bool(feedthrough))
            x0 = _x0_all(model, x0_data, traced)

    return PoMoespResult(model=model, x0=x0, singular_values=S, order=n, horizon=s, stability=certificate)
