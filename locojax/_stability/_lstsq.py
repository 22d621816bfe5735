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
3. Otherwise (``solver="sqp"``, the default) sequential quadratic programming on the
   eigenvalue moduli: min f(A) s.t. |lambda_i(A)| <= r for the eigenvalues near the
   bound. f is quadratic with the known Hessian (X^T X) (x) I, and d|lambda_i| =
   <C_i, dA> with C_i from the right and left eigenvectors (first-order perturbation of
   a simple eigenvalue), so each step is a QP with a handful of linear constraints,
   solved through its small dual (``_stability_sqp.sqp``). It starts from A_ls
   with its outside eigenvalues pulled onto the bound; each step is followed by a
   restoration onto the bound (second-order correction) and accepted along a
   backtracking line search only if the residual does not rise and rho stays inside,
   so every iterate is feasible. It stops at a first-order KKT point, typically in
   2-10 steps (Nocedal & Wright 2006, ch. 18).
4. Where SQP does not converge (the constrained optimum has colliding eigenvalues on
   the bound, where the moduli are not differentiable; on benchmarks/stability.py's
   PO-MOESP shift equations this did not happen in 200 problems), the Lyapunov
   formulation takes over: A = S^{-1} B S with ||B||_2 <= r, SOC's start (Mamakoukas
   et al. 2020: S = I, B = A_ls with its singular values clipped), and accelerated
   projected gradient jointly on (S, B) (FISTA momentum, backtracking, function-value
   restart; hand-written gradients), B projected by singular-value clipping, until a
   step lowers the residual by less than 1e-7 (relative) or after 1000 steps. Every
   iterate is feasible and certified by P = S^-1 S^-T.
5. Certified polish of the projected-gradient point: move straight towards A_ls while
   rho < r (1 - 1e-6)^2 (bisection). The residual is convex in A, so it can only drop
   along the segment; the point reached is certified by its own Stein solution. This is
   the final step SOC takes unchecked (which forfeits the certificate);
   here it is taken only as far as a certificate exists, and that certificate is checked.
6. The result is the best *certified* candidate among the SQP point, the
   projected-gradient point and its polish, eigenvalue clipping of A_ls and A_ls scaled
   onto the bound (all but the projected-gradient point with Stein certificates): never
   worse than either cheap method.
The margin 1e-6 keeps r^2 P - A P A^T safely positive definite in float64; it costs
about 2e-6 relative residual, so rho(A) < r strictly even for r = 1.

Solvers (``solver=``). "sqp" (default): steps 3-6. "fista": steps 4-6 alone, the
projected gradient on the Lyapunov parametrisation. "jaxopt": the same problem,
objective, start and projection as "fista" handed to jaxopt.ProjectedGradient (FISTA
with backtracking, no restart; wrapped in ``_jaxopt.py``, the only module importing
jaxopt), followed by the same steps 5-6, which also guard against its failures (a
non-finite or uncertified result is simply not picked). Measured by
``benchmarks/stability.py`` (20 shift equations, n = 10, bound 1, 2-core CPU): all three
reach SOC's residuals (+0.019 % / +0.096 % median, +0.345 % / +12.9 % max on the "easy"
and "hard" families); over four runs "sqp" took 2.0-3.5 ms per problem, "fista" 7-16 ms,
"jaxopt" 52-84 ms and a numpy SOC 43-96 ms: "sqp" is 13-38x faster than SOC.
Cost of large problems: each step is O(n^3). At n = 60 with 9 eigenvalues of A_ls
outside the bound SQP converges (0.5 s warm); with 33 outside (X 200 x 60,
rho(A_ls) = 1.5) SQP stalls on colliding eigenvalues and the fallback runs its 1000
steps, 3.0-4.7 s warm (13 s with compilation), on a 2-core CPU.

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
the parametrisation and start of step 4; Nocedal & Wright (2006), "Numerical
Optimization", 2nd ed., Springer, ch. 18 -- SQP, line search and second-order
correction (step 3); Lancaster (1964), "On eigenvalues of matrices dependent on a
parameter", Numer. Math. 6 -- the eigenvalue derivative; Hintermueller, Ito & Kunisch
(2002), "The primal-dual active set strategy as a semismooth Newton method", SIAM J.
Optim. 13(3) -- the QP's dual; Beck & Teboulle (2009), "A fast iterative
shrinkage-thresholding algorithm for linear inverse problems", SIAM J. Imaging Sci. 2(1)
-- the momentum; O'Donoghue & Candes (2015), "Adaptive restart for accelerated gradient
schemes", Found. Comput. Math. 15 -- the restart.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from .._lyapunov import stein
from .._sequential import lapack_map
from ._sqp import finite_or_zero, restore, sqp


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
        stats: ``{"num_steps": solver steps used}``: SQP steps plus, where it fell back,
            the projected-gradient steps (0 on the unchanged path).
    """

    A: Float[Array, "states states"]
    P: Float[Array, "states states"]
    residual: Float[Array, ""]
    residual_ls: Float[Array, ""]
    was_stable: Bool[Array, ""]
    certified: Bool[Array, ""]
    stats: dict

    @property
    def relative_increase(self) -> Float[Array, ""]:
        """(residual^2 - residual_ls^2) / residual_ls^2: the price of the bound."""
        # as a ratio first: the squares overflow for data of scale above ~1e154
        return (self.residual / self.residual_ls) ** 2 - 1.0


def _mm(a, b):
    return jnp.matmul(a, b, precision=_HIGHEST)


def _certified_shrink(A, r_in, r):
    """(s A, P) for the largest s in {1, 1 - 1e-5, 1 - 1e-4, 1 - 1e-3, 1 - 1e-2} whose
    Stein certificate P (of s A / r_in) passes :func:`_certify` in float64.

    An A with a (nearly) defective eigenvalue on the bound, as SQP reaches where
    eigenvalues collide there, has a Stein solution too ill-conditioned to verify; a
    slightly shrunken A is certifiable at a residual cost of order 1 - s.
    """
    A = jnp.where(jnp.isfinite(A), A, 0.0)

    def attempt(j):
        s = jnp.where(j == 0, 1.0, 1.0 - 10.0 ** (j - 6.0))
        P = stein(s * A / r_in)
        return s * A, P, _certify(s * A, P, r) & jnp.all(jnp.isfinite(P))

    def cond(c):
        return ~c[3] & (c[0] < 4)

    def body(c):
        return (c[0] + 1, *attempt(c[0] + 1))

    _, A_s, P, _ = jax.lax.while_loop(cond, body, (0, *attempt(0)))
    return A_s, P


def _clip_singular_values(B, radius):
    # Exact Euclidean (Frobenius) projection onto {B : ||B||_2 <= radius}: singular values
    # clipped, B V diag(min(1, radius / sigma)) V^T with B^T B = V diag(sigma^2) V^T. The
    # symmetric eigensolver is about 1.5x cheaper than an SVD at these sizes (measured:
    # 72 -> 48 us per projected-gradient step for n = 10).
    w, V = jnp.linalg.eigh(finite_or_zero(_mm(B.T, B)))
    sigma = jnp.sqrt(jnp.maximum(w, 0.0))
    shrink = jnp.where(sigma > radius, radius / jnp.where(sigma > radius, sigma, 1.0), 1.0)
    return _mm(B, _mm(V * shrink[None, :], V.T))


def _spectral_radius(A):
    rho = jnp.max(jnp.abs(jnp.linalg.eigvals(finite_or_zero(A))))
    return jnp.where(jnp.all(jnp.isfinite(A)), rho, jnp.inf)


def _certify(A, P, r):
    # the float64 check the result reports: smallest eigenvalues of P and r^2 P - A P A^T
    lam_p = jnp.linalg.eigvalsh(finite_or_zero(0.5 * (P + P.T)))[0]
    M = r**2 * P - _mm(_mm(A, P), A.T)
    lam_m = jnp.linalg.eigvalsh(finite_or_zero(0.5 * (M + M.T)))[0]
    return (lam_p > 0) & (lam_m > 0)


def _soc_value(G, H, c, S, B):
    """f(S, B) = <A, G A> - 2 <H, A> + c with A = S^{-1} B S."""
    A = jnp.linalg.solve(S, _mm(B, S))
    return jnp.sum(A * _mm(G, A)) - 2.0 * jnp.sum(H * A) + c


def _soc_value_and_grad(G, H, c, S, B):
    """f and (df/dS, df/dB) by hand: with E = df/dA = 2 (G A - H),
    df/dB = S^{-T} E S^T and df/dS = (S^{-1} B)^T E - S^{-T} E A^T."""
    Si = jnp.linalg.inv(S)
    SiB = _mm(Si, B)
    A = _mm(SiB, S)
    GA = _mm(G, A)
    f = jnp.sum(A * GA) - 2.0 * jnp.sum(H * A) + c
    E = 2.0 * (GA - H)
    SiTE = _mm(Si.T, E)
    return f, (_mm(SiB.T, E) - _mm(SiTE, A.T), _mm(SiTE, S.T))


def _fista(G, H, c, x0, radius, maxiter=1000, tol=1e-7, run=True):
    """Accelerated projected gradient with restart over (S, B), ||B||_2 <= radius.

    Objective f(S, B) = <A, G A> - 2 <H, A> + c with A = S^{-1} B S (the reduced
    least squares ||R A - Z||^2 + c0 in units of the unconstrained residual, so
    f(A_ls) = 1), gradients by hand (:func:`_soc_value_and_grad`). Nesterov / FISTA momentum (Beck & Teboulle 2009) with a backtracking step that
    grows by 1.5 after each accepted step, and a function-value restart (O'Donoghue &
    Candes 2015) whenever a step would raise f: the scheme SOC uses (Mamakoukas et
    al. 2020). Iterates stay feasible (B is projected, S is free). Stops when a step
    lowers f by less than ``tol`` (relative), after ``maxiter`` steps otherwise; with
    ``run`` False (traced) it takes no step and returns ``x0``.
    Returns the last accepted point (the best seen: accepted steps never raise f).
    """

    value = lambda S, B: _soc_value(G, H, c, S, B)
    value_and_grad = lambda S, B: _soc_value_and_grad(G, H, c, S, B)

    def cond(carry):
        k, *_, done = carry
        return (k < maxiter) & ~done

    def body(carry):
        k, x, fx, y, t, step, done = carry
        fy, (gS, gB) = value_and_grad(*y)

        def trial(step):
            z = (y[0] - step * gS, _clip_singular_values(y[1] - step * gB, radius))
            fz = value(*z)
            dS, dB = z[0] - y[0], z[1] - y[1]
            # sufficient decrease: f(z) <= f(y) + <g, z - y> + ||z - y||^2 / (2 step)
            model = fy + jnp.sum(gS * dS) + jnp.sum(gB * dB) + (jnp.sum(dS**2) + jnp.sum(dB**2)) / (2.0 * step)
            return z, jnp.where(jnp.isfinite(fz), fz, jnp.inf), fz <= model

        def ls_cond(lc):
            _, _, _, ok, j = lc
            return ~ok & (j < 50)

        def ls_body(lc):
            step, *_, j = lc
            step = 0.5 * step
            return (step, *trial(step), j + 1)

        step, z, fz, _, _ = jax.lax.while_loop(ls_cond, ls_body, (step, *trial(step), 0))
        restart = ~(fz <= fx)
        t_next = 0.5 * (1.0 + jnp.sqrt(1.0 + 4.0 * t * t))
        momentum = (t - 1.0) / t_next
        y_next = tuple(b + momentum * (b - a) for a, b in zip(x, z))
        pick = lambda a, b: jax.tree.map(lambda u, v: jnp.where(restart, u, v), a, b)
        done = ~restart & (fx - fz < tol * fx)
        return (
            k + 1,
            pick(x, z),
            jnp.where(restart, fx, fz),
            pick(x, y_next),
            jnp.where(restart, 1.0, t_next),
            jnp.where(restart, step, 1.5 * step),
            done,
        )

    f0, (gS0, gB0) = value_and_grad(*x0)
    gmax = jnp.maximum(jnp.maximum(jnp.max(jnp.abs(gS0)), jnp.max(jnp.abs(gB0))), 1e-300)
    carry = (0, x0, f0, x0, jnp.asarray(1.0, f0.dtype), jnp.clip(1e-2 / gmax, 1e-12, 1e12), ~jnp.asarray(run))
    k, x, *_ = jax.lax.while_loop(cond, body, carry)
    return x, k


def _towards(A, A_target, radius, steps=30, run=True):
    """Largest t in [0, 1] (bisection, 2^-steps) with rho(A + t (A_target - A)) < radius.

    A must satisfy rho(A) < radius (t = 0 is feasible). ``run`` False (traced): t = 0.
    """
    D = A_target - A

    def body(_, lohi):
        lo, hi = lohi
        t = 0.5 * (lo + hi)
        ok = _spectral_radius(A + t * D) < radius
        return jnp.where(ok, t, lo), jnp.where(ok, hi, t)

    lo, _ = jax.lax.fori_loop(0, jnp.where(run, steps, 0), body, (jnp.zeros((), A.dtype), jnp.ones((), A.dtype)))
    return A + lo * D


@eqx.filter_jit
@eqx.debug.assert_max_traces(max_traces=None)  # counts traces (tests check no retracing)
def _stable_lstsq_jit(X, Y, max_radius, solver="sqp", checked=False):
    # ``checked``: the values were checked on the host. The in-program checks are host
    # callbacks, and JAX's persistent cache keeps no program with one.
    r = max_radius
    if not checked:
        X = eqx.error_if(X, ~jnp.all(jnp.isfinite(X)), "stable_lstsq: X contains NaN or inf")
        Y = eqx.error_if(Y, ~jnp.all(jnp.isfinite(Y)), "stable_lstsq: Y contains NaN or inf")
        r = eqx.error_if(
            max_radius, ~((max_radius > 0) & (max_radius <= 1)), "stable_lstsq: max_radius must be in (0, 1]"
        )
    n = X.shape[1]
    dtype = X.dtype
    eye = jnp.eye(n, dtype=dtype)
    # Work on X / s, Y / s with s a power of two near the data's largest entry: A is
    # unchanged (X A ~ Y is homogeneous), the division is exact, and the squared residuals
    # below neither overflow (data of scale 1e200) nor underflow (1e-200).
    s = jnp.maximum(jnp.max(jnp.abs(X)), jnp.max(jnp.abs(Y)))
    s = jnp.where(s > 0, jnp.ldexp(jnp.ones((), dtype), jnp.frexp(s)[1]), 1.0)
    X, Y = X / s, Y / s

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
    r_edge = r_in * (1.0 - _MARGIN)  # candidates certified by a Stein solution stay below this
    was_stable = rho_ls < r_in

    def solve_unstable(run):
        # f(A) = sqres(A) / sqres(A_ls) as a quadratic <A, G A> - 2 <H, A> + c (reduced form).
        scale = jnp.maximum(res_ls2, 1e-300 + 1e-12 * jnp.sum(Y**2))
        G = _mm(R.T, R) / scale
        H = _mm(R.T, Z) / scale
        c = (jnp.sum(Z**2) + c0) / scale
        A_scale = A_ls * (r_edge / rho_ls)
        run_pg = run
        if solver == "sqp":
            # start: A_ls with its outside eigenvalues pulled onto the bound, or A_ls
            # scaled onto it where that fails (the start must be feasible)
            r_t = r_edge * (1.0 - 1e-9)
            Ginv = jnp.linalg.inv(G)
            A_rest = restore(A_ls, Ginv, r_t, reps=jnp.where(run, 4, 0))
            A_rest = jnp.where(jnp.all(jnp.isfinite(A_rest)), A_rest, A_scale)
            A_start = jnp.where(_spectral_radius(A_rest) <= r_edge, A_rest, A_scale)
            A_sqp, it_sqp, converged = sqp(G, Ginv, H, c, A_ls, A_start, r_t, r_edge, run=run)
            run_pg = run & ~converged  # the projected gradient is the fallback
        # SOC's start (Mamakoukas et al. 2020): S = I and B the Euclidean projection of
        # A_ls onto the ball, i.e. A_ls with its singular values clipped.
        x_start = (eye, _clip_singular_values(A_ls, r_in))
        if solver in ("sqp", "fista"):
            (S, B), it = _fista(G, H, c, x_start, r_in, run=run_pg)
        else:
            from ._jaxopt import projected_gradient  # the only module importing jaxopt

            def loss(x):
                A = jnp.linalg.solve(x[0], _mm(x[1], x[0]))
                return jnp.sum(A * _mm(G, A)) - 2.0 * jnp.sum(H * A) + c

            project = lambda x, radius: (x[0], _clip_singular_values(x[1], radius))
            (S, B), it = projected_gradient(loss, project, x_start, r_in, maxiter=1000, tol=1e-8)
        A_opt = jnp.linalg.solve(S, _mm(B, S))
        Sinv = jnp.linalg.inv(S)
        P_opt = _mm(Sinv, Sinv.T)  # r^2 P - A P A^T = S^-1 (r^2 I - B B^T) S^-T > 0

        # Certified polish (the step SOC takes unchecked): move from A_opt straight
        # towards A_ls while rho < r_edge. The residual is convex in A, so it drops
        # along the segment; the new point is certified by its own Stein solution.
        safe_opt = jnp.where(jnp.all(jnp.isfinite(A_opt)), A_opt, 0.0)
        A_pol = _towards(safe_opt, A_ls, r_edge, run=run_pg)
        # Cheap fallbacks, so the result is never worse than either: A_ls with the
        # eigenvalues outside the bound clipped radially, and A_ls scaled onto the bound.
        lam, V = jnp.linalg.eig(finite_or_zero(A_ls))
        lam_c = jnp.where(jnp.abs(lam) > r_edge, lam * (r_edge / jnp.abs(lam)).astype(lam.dtype), lam)
        A_clip = jnp.real(jnp.linalg.solve(V.T, (V * lam_c[None, :]).T).T)  # V diag(lam_c) V^-1
        stein_cands = [A_pol, A_clip, A_scale]
        cands = [A_opt] + stein_cands
        Ps = [P_opt] + [stein(jnp.where(jnp.isfinite(a), a, 0.0) / r_in) for a in stein_cands]
        if solver == "sqp":
            A_sqp, P_sqp = _certified_shrink(A_sqp, r_in, r)
            cands, Ps = cands + [A_sqp], Ps + [P_sqp]
        cands, Ps = jnp.stack(cands), jnp.stack(Ps)
        if solver == "sqp":
            it = it + it_sqp

        def score(A, P):
            ok = jnp.all(jnp.isfinite(A)) & jnp.all(jnp.isfinite(P)) & _certify(A, P, r)
            return jnp.where(ok, sqres(jnp.where(jnp.isfinite(A), A, 0.0)), jnp.inf)

        best = jnp.argmin(lapack_map(score, cands, Ps))
        return cands[best], Ps[best], jnp.asarray(it, jnp.int32)

    def keep_ls(_):
        return A_ls, stein(A_ls / r_in), jnp.zeros((), jnp.int32)

    if solver in ("sqp", "fista"):
        # No lax.cond here: XLA on the CPU runs a while loop nested in a conditional about
        # 2x slower per step (measured 77 vs 41 us); the loops take no step when stable.
        A, P, it = solve_unstable(~was_stable)
        A, P, it = jax.tree.map(lambda a, b: jnp.where(was_stable, a, b), keep_ls(None), (A, P, it))
    else:
        A, P, it = jax.lax.cond(was_stable, keep_ls, lambda _: solve_unstable(True), None)
    P = 0.5 * (P + P.T)
    P = P * (n / jnp.trace(P))
    return StableLstsqResult(
        A=A,
        P=P,
        residual=s * jnp.sqrt(sqres(A)),
        residual_ls=s * jnp.sqrt(res_ls2),
        was_stable=was_stable,
        certified=_certify(A, P, r),
        stats={"num_steps": jnp.asarray(it, jnp.int32)},
    )


def stable_lstsq(
    X: Float[ArrayLike, "rows states"],
    Y: Float[ArrayLike, "rows states"],
    max_radius: float = 0.999,
    solver: str = "sqp",
) -> StableLstsqResult:
    r"""min_A ||X A - Y||_F subject to rho(A) <= max_radius, with a Lyapunov certificate.

    See the module docstring for the method. If the unconstrained least-squares A
    already has spectral radius below ``max_radius`` it is returned unchanged, with
    the Stein-equation certificate. Jit-compiled (``max_radius`` is traced, ``solver``
    static) and vmappable; not differentiable (see the module docstring). Under
    ``jax.vmap`` on the CPU the problems are solved one after another (``lax.map``):
    batched LAPACK kernels can deadlock XLA's CPU thread pool in jaxlib 0.10.2, so none
    are batched here. Data of any scale (1e-200 .. 1e200) are solved at unit scale.

    Arguments:
        X: (N, n), e.g. Gamma_down = Gamma[:-p] (method.md eq. 10).
        Y: (N, n), e.g. Gamma_up = Gamma[p:].
        max_radius: bound r on the spectral radius, in (0, 1].
        solver: "sqp" (default: SQP on the eigenvalue moduli, falling back to
            "fista" where it does not converge), "fista" (accelerated projected
            gradient with restart on the Lyapunov parametrisation A = S^-1 B S) or
            "jaxopt" (jaxopt.ProjectedGradient on the same problem and start as
            "fista"); each is followed by the same certified polish and fallbacks, so
            all return a certified A no worse than eigenvalue clipping.

    Returns:
        :class:`StableLstsqResult`; ``P`` certifies ``r**2 P - A P A^T > 0``.
    """
    # Host (numpy) input stays numpy until the jitted call: jnp.asarray of two small
    # matrices cost ~0.5 ms here, a fifth of a whole solve (measured).
    X, Y = (_float64(M) for M in (X, Y))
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
        max_radius = np.asarray(max_radius, dtype=np.float64)
    else:
        max_radius = jnp.asarray(max_radius, dtype=jnp.float64)
    for name, M in (("X", X), ("Y", Y)):
        if not isinstance(M, jax.core.Tracer) and not bool(np.all(np.isfinite(M))):
            raise ValueError(f"stable_lstsq: {name} contains NaN or inf; clean the data first")
    if solver not in ("sqp", "fista", "jaxopt"):
        raise ValueError(f"stable_lstsq: solver must be 'sqp', 'fista' or 'jaxopt', got {solver!r}")
    if any(isinstance(M, jax.core.Tracer) for M in (X, Y, max_radius)):
        return _SEQUENTIAL_UNDER_VMAP[solver](X, Y, max_radius)  # perhaps under vmap
    r = np.asarray(max_radius)
    if r.shape == () and not (0.0 < float(r) <= 1.0):
        raise ValueError(f"stable_lstsq: max_radius must be in (0, 1], got {float(r)}")
    return _stable_lstsq_jit(X, Y, max_radius, solver, checked=r.shape == ())


def _sequential_under_vmap(solver: str):
    """`_stable_lstsq_jit` whose batching rule is a sequential ``lax.map`` (on the CPU).

    Vmapping the solver itself would batch its eigen-, QR and singular-value
    decompositions, and XLA's CPU runtime can deadlock on two batched LAPACK kernels
    (``_sequential.py``). Under ``jax.vmap`` this runs the problems one after another
    instead, each with unbatched kernels, so a vmapped ``stable_lstsq`` needs no XLA flag.
    """

    @jax.custom_batching.custom_vmap
    def solve(X, Y, max_radius):
        return _stable_lstsq_jit(X, Y, max_radius, solver)

    @solve.def_vmap
    def _batched(axis_size, in_batched, X, Y, max_radius):
        args = [a if b else jnp.broadcast_to(a, (axis_size,) + jnp.shape(a)) for a, b in zip((X, Y, max_radius), in_batched)]
        out = lapack_map(solve, *args)
        return out, jax.tree.map(lambda _: True, out)

    return solve


_SEQUENTIAL_UNDER_VMAP = {name: _sequential_under_vmap(name) for name in ("sqp", "fista", "jaxopt")}


def _float64(M):
    # a float64 numpy array for host input; a float64 jax array (or tracer) otherwise
    if isinstance(M, (jax.Array, jax.core.Tracer)):
        return M if M.dtype == jnp.float64 else M.astype(jnp.float64)
    return np.asarray(M, dtype=np.float64)
