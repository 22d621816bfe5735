r"""Least squares under a spectral-radius bound, with a Lyapunov certificate (method.md section 4).

Problem. Given X (N, n) and Y (N, n), e.g. the PO-MOESP shift equation
Gamma_down A ~ Gamma_up (method.md eq. 10, A acts on the right), find

    min_A ||X A - Y||_F   subject to   rho(A) <= r,

and return a certificate: P > 0 with r^2 P - A P A^T > 0, i.e. A/r is Schur stable
(Lyapunov / Stein inequality P - (A/r) P (A/r)^T > 0, Lacy & Bernstein 2003).

Parametrisation. rho(A) < r iff A = S^{-1} B S for some invertible S and some B with
||B||_2 < r (take S = P^{-1/2}, B = P^{-1/2} A P^{1/2}; then
r^2 P - A P A^T = S^{-1} (r^2 I - B B^T) S^{-T}). The set {B : ||B||_2 <= r} has an
exact Euclidean projection (clip the singular values at r), so the problem is a smooth
objective over (S, B) with an exactly projectable constraint: projected gradient.
This is the parametrisation of Gillis, Karow & Sharma (2019) and Mamakoukas et al. (SOC,
NeurIPS 2020), who write B = O C (orthogonal times contraction). Every iterate is
feasible, so every iterate carries its certificate P = S^{-1} S^{-T}.

Algorithm.
1. X = Q R; all work is on n x n matrices (||X A - Y||^2 = ||R A - Z||^2 + const).
2. A_ls by least squares; if rho(A_ls) < r (1 - 1e-6) it is returned unchanged, with the
   Stein certificate P = sum_k (A_ls/r)^k (A_ls^T/r)^k.
3. Otherwise a feasible start: the better of A_ls with eigenvalues clipped radially and
   A_ls scaled, both to radius 0.999 r; S from the Stein solution of that start.
4. Spectral projected gradient (Birgin, Martinez & Raydan 2000: Barzilai-Borwein steps,
   nonmonotone Armijo line search) jointly on (S, B), B projected by singular-value
   clipping at r (1 - 1e-6), stopped when the relative residual stalls (1e-6 over 10
   steps) or after 300 steps; the best iterate is returned.
The margin 1e-6 keeps r^2 P - A P A^T safely positive definite in float64; it costs
about 2e-6 relative residual, so rho(A) < r strictly even for r = 1.

Solvers (``solver=``). "spg" (default): the loop above, written here. "jaxopt":
the same problem, objective, start and projection handed to jaxopt.ProjectedGradient
(FISTA with backtracking; wrapped in ``_jaxopt.py``, the only module importing
jaxopt). FISTA is not monotone on this nonconvex problem and S can drift towards
singular, so its result is kept only if it is finite, certified in float64 and no
worse than the start; otherwise the feasible start is returned. Measured by
``benchmarks/stability.py`` (20 shift equations, n = 10, bound 1, 2-core CPU): on the
"hard" family jaxopt reaches a slightly lower residual (+0.12 % median, +14 % max, vs
+0.13 % / +15 % for spg; SOC +0.10 % / +13 %) but is about 6 times slower, so spg is
the default.

Differentiability: not differentiable. The result is the output of a nonconvex
iterative solve behind a data-dependent branch (unchanged least squares vs projected
gradient) with eigen-decompositions of non-symmetric matrices; a derivative through
the iterations would be that of the solver, not of the argmin, and jax.grad raises.
Treat it as a projection step (po_moesp re-estimates B and D for the returned A).

Related methods (compared in ``benchmarks/stability.py``): Lacy & Bernstein (2003),
"Subspace identification with guaranteed stability using constrained optimization",
IEEE TAC 48(7) -- the LMI relaxation min ||X S - Y P|| s.t. [[P, S], [S^T, P]] >= 0,
convex but biased; Boots, Gordon & Siddiqi (2007), "A constraint generation approach
to learning stable linear dynamical systems", NIPS -- cuts on the top singular pair
until rho(A) <= 1, ends on the boundary without a certificate; Mamakoukas, Xherija &
Murphey (2020), "Memory-efficient learning of stable linear dynamical systems for
prediction and control", NeurIPS (SOC) -- A = S^{-1} O C S by fast projected gradient,
the parametrisation used here; Birgin, Martinez & Raydan (2000), "Nonmonotone spectral
projected gradient methods on convex sets", SIAM J. Optim. 10(4) -- the SPG iteration.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int


_HIGHEST = jax.lax.Precision.HIGHEST

# The solution is kept strictly inside the bound, ||B||_2 <= (1 - _MARGIN) r, so the
# certificate inequality is strict with room for float64 round-off (its smallest
# eigenvalue is at least ~2 * _MARGIN * r^2 * lambda_min(P)).
_MARGIN = 1e-6


class StableLstsqResult(eqx.Module):
    r"""Result of :func:`stable_lstsq`.

    Attributes:
        A: (n, n), the constrained least-squares solution of X A ~ Y, rho(A) <= max_radius.
        P: (n, n), symmetric positive definite Lyapunov certificate with
            ``max_radius**2 * P - A @ P @ A.T`` positive definite (equivalently
            P - (A/r) P (A/r)^T > 0 with r = max_radius), normalised to trace n.
        residual: ||X A - Y||_F.
        residual_ls: ||X A_ls - Y||_F of the unconstrained least-squares solution.
        was_stable: True when A_ls already satisfied the bound and was returned unchanged.
        certified: True when the certificate inequalities were verified in float64
            (smallest eigenvalues of P and of r^2 P - A P A^T both positive).
        iterations: projected-gradient iterations used (0 on the unchanged path).
    """

    A: Float[Array, "states states"]
    P: Float[Array, "states states"]
    residual: Float[Array, ""]
    residual_ls: Float[Array, ""]
    was_stable: Bool[Array, ""]
    certified: Bool[Array, ""]
    iterations: Int[Array, ""]

    @property
    def relative_increase(self) -> Float[Array, ""]:
        """(residual^2 - residual_ls^2) / residual_ls^2: the price of the bound."""
        return (self.residual**2 - self.residual_ls**2) / self.residual_ls**2


def _mm(a, b):
    return jnp.matmul(a, b, precision=_HIGHEST)


def _stein(A: Float[Array, "n n"]) -> Float[Array, "n n"]:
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


def _clip_singular_values(B, radius):
    # Exact Euclidean (Frobenius) projection onto {B : ||B||_2 <= radius}.
    U, s, Vt = jnp.linalg.svd(B, full_matrices=False)
    return _mm(U * jnp.minimum(s, radius)[None, :], Vt)


def _spectral_radius(A):
    return jnp.max(jnp.abs(jnp.linalg.eigvals(A)))


def _certify(A, P, r):
    lam_p = jnp.linalg.eigvalsh(P)[0]
    M = r**2 * P - _mm(_mm(A, P), A.T)
    lam_m = jnp.linalg.eigvalsh(0.5 * (M + M.T))[0]
    return (lam_p > 0) & (lam_m > 0)


def _spg(loss, x0, radius, scale, maxiter=300, memory=10, ftol=1e-6):
    """Spectral projected gradient (Birgin, Martinez & Raydan 2000) over (S, B).

    Barzilai-Borwein step, projection of B onto the spectral-norm ball, and the
    nonmonotone (Grippo-Lampariello-Lucidi) Armijo line search along the feasible
    direction d = proj(x - alpha g) - x. x + lam d is a convex combination of feasible
    points, so every iterate is feasible; the best iterate seen is returned.
    """
    f = lambda x: loss(x) / scale  # relative units, so tolerances are scale-free
    vg = jax.value_and_grad(f)

    def proj(x):
        return x[0], _clip_singular_values(x[1], radius)

    def dot(a, b):
        return sum(jnp.vdot(u, v) for u, v in zip(a, b))

    def axpy(a, x, y):
        return tuple(a * u + v for u, v in zip(x, y))

    f0, g0 = vg(x0)
    hist0 = jnp.full((memory,), f0)

    def cond(c):
        k, _, _, _, _, _, _, done, _ = c
        return (k < maxiter) & ~done

    def body(c):
        k, x, fx, g, alpha, hist, best, done, fbest = c
        d = axpy(-1.0, x, proj(axpy(-alpha, g, x)))
        gd = dot(g, d)
        fref = jnp.max(hist)

        def ls_cond(lc):
            lam, fn, j = lc
            return (j < 40) & ~(fn <= fref + 1e-4 * lam * gd)

        def ls_body(lc):
            lam, _, j = lc
            lam = 0.5 * lam
            fn = f(axpy(lam, d, x))
            return lam, jnp.where(jnp.isfinite(fn), fn, jnp.inf), j + 1

        fn1 = f(axpy(1.0, d, x))
        lam, fn, _ = jax.lax.while_loop(ls_cond, ls_body, (1.0, jnp.where(jnp.isfinite(fn1), fn1, jnp.inf), 0))
        ok = fn <= fref + 1e-4 * lam * gd
        xn = axpy(lam, d, x)
        fn, gn = vg(xn)
        s = axpy(-1.0, x, xn)
        y = axpy(-1.0, g, gn)
        sy = dot(s, y)
        alpha_n = jnp.where(sy > 0, dot(s, s) / jnp.where(sy > 0, sy, 1.0), 1e6)
        alpha_n = jnp.clip(alpha_n, 1e-12, 1e12)
        # stalled: the best value improved by less than ftol (relative) in `memory` steps
        small = (k >= memory) & (hist[-1] - fbest < ftol)
        improved = ok & (fn < fbest)
        best = jax.tree.map(lambda a, b: jnp.where(improved, a, b), xn, best)
        fbest = jnp.where(improved, fn, fbest)
        hist = jnp.roll(hist, 1).at[0].set(jnp.where(ok, fn, fx))
        x, fx, g = jax.tree.map(lambda a, b: jnp.where(ok, a, b), (xn, fn, gn), (x, fx, g))
        return k + 1, x, fx, g, alpha_n, hist, best, done | small | ~ok, fbest

    # first step of length ~1e-2 in the largest entry (Birgin et al. use 1/||P(x - g) - x||_inf)
    gmax = jnp.maximum(jnp.maximum(jnp.max(jnp.abs(g0[0])), jnp.max(jnp.abs(g0[1]))), 1e-300)
    alpha0 = jnp.clip(1e-2 / gmax, 1e-12, 1e12)
    c = (0, x0, f0, g0, alpha0, hist0, x0, jnp.asarray(False), f0)
    k, _, _, _, _, _, best, _, _ = jax.lax.while_loop(cond, body, c)
    return best, k


@eqx.filter_jit
@eqx.debug.assert_max_traces(max_traces=None)  # counts traces (tests check no retracing)
def _stable_lstsq_jit(X, Y, max_radius, solver="spg"):
    X = eqx.error_if(X, ~jnp.all(jnp.isfinite(X)), "stable_lstsq: X contains NaN or inf")
    Y = eqx.error_if(Y, ~jnp.all(jnp.isfinite(Y)), "stable_lstsq: Y contains NaN or inf")
    r = eqx.error_if(
        max_radius, ~((max_radius > 0) & (max_radius <= 1)), "stable_lstsq: max_radius must be in (0, 1]"
    )
    n = X.shape[1]
    dtype = X.dtype
    eye = jnp.eye(n, dtype=dtype)

    # ||X A - Y||^2 = ||R A - Z||^2 + c0 with X = Q R (reduced QR), Z = Q^T Y: all later
    # work is on n x n matrices, independent of N.
    Q, R = jnp.linalg.qr(X, mode="reduced")
    Z = _mm(Q.T, Y)
    c0 = jnp.maximum(jnp.sum(Y**2) - jnp.sum(Z**2), 0.0)
    A_ls = jnp.linalg.lstsq(X, Y)[0]

    def sqres(A):
        return jnp.sum((_mm(R, A) - Z) ** 2) + c0

    res_ls2 = sqres(A_ls)
    rho_ls = _spectral_radius(A_ls)
    r_in = r * (1.0 - _MARGIN)
    was_stable = rho_ls < r_in

    # Feasible start: the better of (i) A_ls with its eigenvalues outside the bound
    # clipped radially to 0.999 r_in (cheap, often near-optimal, but can be poor for
    # non-normal A_ls) and (ii) A_ls scaled to spectral radius 0.999 r_in. The Stein
    # solution for A0/r_in gives ||P^{-1/2} A0 P^{1/2}||_2 < r_in (strict as P >= I).
    lam, V = jnp.linalg.eig(A_ls)
    r_start = 0.999 * r_in
    lam_c = jnp.where(jnp.abs(lam) > r_start, lam * (r_start / jnp.abs(lam)).astype(lam.dtype), lam)
    A_clip = jnp.real(jnp.linalg.solve(V.T, (V * lam_c[None, :]).T).T)  # V diag(lam_c) V^-1
    A_scale = A_ls * jnp.where(was_stable, 1.0, r_start / rho_ls)
    clip_ok = jnp.all(jnp.isfinite(A_clip)) & (_spectral_radius(A_clip) < r_in)
    use_clip = clip_ok & (sqres(jnp.where(clip_ok, A_clip, A_scale)) < sqres(A_scale))
    A0 = jnp.where(was_stable, A_ls, jnp.where(use_clip, A_clip, A_scale))
    P0 = _stein(A0 / r_in)
    L0 = jnp.linalg.cholesky(P0)
    S0 = jax.scipy.linalg.solve_triangular(L0, eye, lower=True)  # S = L^{-1}, P = S^{-1} S^{-T}
    B0 = _mm(_mm(S0, A0), L0)

    def compose(S, B):
        return jnp.linalg.solve(S, _mm(B, S))  # A = S^{-1} B S

    def loss(params):
        S, B = params
        return sqres(compose(S, B))

    def project(params, radius):
        S, B = params
        return S, _clip_singular_values(B, radius)

    x_start = (S0, _clip_singular_values(B0, r_in))

    def solve_unstable(_):
        if solver == "spg":
            (S, B), it = _spg(loss, x_start, r_in, res_ls2)
        else:
            from ._jaxopt import projected_gradient  # the only module importing jaxopt

            (S, B), it = projected_gradient(
                lambda x: loss(x) / res_ls2, project, x_start, r_in, maxiter=300, tol=1e-8
            )
            # FISTA on this nonconvex problem may diverge (S drifting to singular): keep
            # the feasible start unless the result is finite, certified and better.
            A_j = compose(S, B)
            Sinv_j = jnp.linalg.inv(S)
            ok = (
                jnp.all(jnp.isfinite(A_j))
                & jnp.all(jnp.isfinite(Sinv_j))
                & _certify(A_j, _mm(Sinv_j, Sinv_j.T), r)
                & (sqres(A_j) <= sqres(compose(*x_start)))
            )
            S, B = jax.tree.map(lambda a, b: jnp.where(ok, a, b), (S, B), x_start)
        A = compose(S, B)
        Sinv = jnp.linalg.inv(S)
        P = _mm(Sinv, Sinv.T)
        return A, P, jnp.asarray(it, jnp.int32)

    def keep_ls(_):
        return A_ls, P0, jnp.zeros((), jnp.int32)

    A, P, it = jax.lax.cond(was_stable, keep_ls, solve_unstable, None)
    P = 0.5 * (P + P.T)
    P = P * (n / jnp.trace(P))
    return StableLstsqResult(
        A=A,
        P=P,
        residual=jnp.sqrt(sqres(A)),
        residual_ls=jnp.sqrt(res_ls2),
        was_stable=was_stable,
        certified=_certify(A, P, r),
        iterations=jnp.asarray(it, jnp.int32),
    )


def stable_lstsq(
    X: Float[Array, "rows states"],
    Y: Float[Array, "rows states"],
    max_radius: float = 0.999,
    solver: str = "spg",
) -> StableLstsqResult:
    r"""min_A ||X A - Y||_F subject to rho(A) <= max_radius, with a Lyapunov certificate.

    See the module docstring for the method. If the unconstrained least-squares A
    already has spectral radius below ``max_radius`` it is returned unchanged, with
    the Stein-equation certificate. Jit-compiled (``max_radius`` is traced, ``solver``
    static) and vmappable; not differentiable (see the module docstring).

    Arguments:
        X: (N, n), e.g. Gamma_down = Gamma[:-p] (method.md eq. 10).
        Y: (N, n), e.g. Gamma_up = Gamma[p:].
        max_radius: bound r on the spectral radius, in (0, 1].
        solver: "spg" (default, spectral projected gradient written here) or "jaxopt"
            (jaxopt.ProjectedGradient on the same problem, falling back to the
            feasible start when it fails); both always return a certified A.

    Returns:
        :class:`StableLstsqResult`; ``P`` certifies ``r**2 P - A P A^T > 0``.
    """
    X = jnp.asarray(X, dtype=jnp.float64)
    Y = jnp.asarray(Y, dtype=jnp.float64)
    if X.ndim != 2:
        raise ValueError(f"stable_lstsq: X must be a 2-D matrix (rows, states), got shape {X.shape}")
    if Y.shape != X.shape:
        raise ValueError(
            f"stable_lstsq: Y must have the shape of X {X.shape} (A is square, X @ A ~ Y), got {Y.shape}"
        )
    if X.shape[1] == 0:
        raise ValueError("stable_lstsq: X must have at least one column (state)")
    if isinstance(max_radius, (int, float, np.floating, np.integer)):
        if not (0.0 < float(max_radius) <= 1.0):
            raise ValueError(f"stable_lstsq: max_radius must be in (0, 1], got {max_radius}")
    if not isinstance(X, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(X))):
        raise ValueError("stable_lstsq: X contains NaN or inf; clean the data first")
    if not isinstance(Y, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(Y))):
        raise ValueError("stable_lstsq: Y contains NaN or inf; clean the data first")
    if solver not in ("spg", "jaxopt"):
        raise ValueError(f"stable_lstsq: solver must be 'spg' or 'jaxopt', got {solver!r}")
    return _stable_lstsq_jit(X, Y, jnp.asarray(max_radius, dtype=jnp.float64), solver)
