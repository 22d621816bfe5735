r"""SQP for least squares under eigenvalue-modulus bounds (the default of ``stable_lstsq``).

Solves min_A f(A) = <A, G A> - 2 <H, A> + c subject to |lambda_i(A)| <= r from a
feasible start, by sequential quadratic programming with a line search and a
restoration step (Nocedal & Wright 2006, "Numerical Optimization", ch. 18). Converges
in a few steps where the constrained optimum has simple eigenvalues on the bound; it
reports non-convergence otherwise (colliding eigenvalues make the moduli
non-differentiable), and the caller falls back to projected gradient
(``_stability.py``, module docstring, steps 3-4).
"""

import jax
import jax.numpy as jnp


_HIGHEST = jax.lax.Precision.HIGHEST
MAXITER = 30  # SQP steps before the caller falls back (converged problems take 2-25)


def finite_or_zero(M):
    """M, or zeros where M has a NaN or inf entry.

    Applied to every input of an eigensolver here and in ``_stability.py``: LAPACK's
    iterative eigen- and singular-value solvers can loop forever on non-finite input
    (jax-ml/jax#18226, JuliaLang/julia#21757), and under vmap a finished or failed lane
    keeps being evaluated. The caller treats the outcome as a failed candidate.
    """
    return jnp.where(jnp.all(jnp.isfinite(M)), M, jnp.zeros_like(M))


def modulus_gradients(A):
    """Eigenvalue moduli |lambda_i(A)| and their gradients C_i = d|lambda_i| / dA.

    First-order perturbation of a simple eigenvalue (Lancaster 1964): with right
    eigenvectors V and left ones W = V^-1 (row i, w_i A = lambda_i w_i, w_i v_i = 1),
    d lambda_i = w_i dA v_i, so d|lambda_i| = <C_i, dA> with
    C_i = Re(conj(lambda_i) / |lambda_i| w_i^T v_i^T). Of a conjugate pair only the
    member with Im >= 0 is flagged (the other has the same modulus and gradient).
    """
    lam, V = jnp.linalg.eig(finite_or_zero(A))
    W = jnp.linalg.inv(V)
    mod = jnp.abs(lam)
    phase = jnp.conj(lam) / jnp.where(mod > 0, mod, 1.0).astype(lam.dtype)
    C = jnp.real(phase[:, None, None] * W[:, :, None] * V.T[:, None, :])
    return mod, C, jnp.imag(lam) >= 0


def _masked_solve(M, b, mask):
    # solve M[mask][:, mask] x = b[mask], x = 0 off the mask, at a fixed shape
    Mm = jnp.where(mask[:, None] & mask[None, :], M, 0.0) + jnp.diag(jnp.where(mask, 0.0, 1.0))
    return jnp.where(mask, jnp.linalg.solve(Mm, jnp.where(mask, b, 0.0)), 0.0)


def restore(A, Ginv, r_t, reps=2):
    """Pull the eigenvalues outside radius r_t back onto it: Gauss-Newton steps on
    |lambda_i(A)| = r_t for the violators, each the smallest correction in the G metric,
    dA = -sum_i nu_i G^-1 C_i (a second-order correction, Nocedal & Wright 2006 sec. 18.3)."""

    def body(_, A):
        mod, C, one = modulus_gradients(A)
        out = one & (mod > r_t)
        GiC = jnp.einsum("jl,ilk->ijk", Ginv, C)
        M = jnp.einsum("ijk,ljk->il", C, GiC)
        nu = _masked_solve(M, mod - r_t, out)
        return A - jnp.einsum("i,ijk->jk", nu, GiC)

    return jax.lax.fori_loop(0, reps, body, A)


def sqp(G, Ginv, H, c, A_ls, A0, r_t, r_ok, maxiter=MAXITER, tol=1e-10, near=0.9, run=True):
    """Sequential quadratic programming on min f(A) s.t. |lambda_i(A)| <= r_t.

    f(A) = <A, G A> - 2 <H, A> + c is the exact quadratic (Hessian 2 G (x) I, Ginv = G^-1,
    A_ls = G^-1 H its unconstrained minimiser), so each
    step solves the QP with the eigenvalue-modulus constraints linearised at A
    (:func:`modulus_gradients`) for the moduli above ``near * r_t``:

        dA = (A_ls - A) - 1/2 sum_i mu_i G^-1 C_i,   mu >= 0 from the dual
        1/2 M mu >= b, mu . (1/2 M mu - b) = 0,  M_ij = <C_i, G^-1 C_j>,
        b_i = |lambda_i| + <C_i, A_ls - A> - r_t

    (a few primal-dual active-set passes; M is at most n x n). The step is followed by
    :func:`restore` and accepted along a backtracking line search only if f does not
    rise and rho <= r_ok: every iterate is feasible (A0 must be). Stops when the QP
    predicts a decrease below ``tol`` (converged: a first-order KKT point), when no
    step length is accepted, or after ``maxiter`` steps. Returns (A, steps, converged).
    """
    value = lambda A: jnp.sum(A * jnp.matmul(G, A, precision=_HIGHEST)) - 2.0 * jnp.sum(H * A) + c

    def qp_step(A):
        mod, C, one = modulus_gradients(A)
        cand = one & (mod > near * r_t)
        GiC = jnp.einsum("jl,ilk->ijk", Ginv, C)
        M = 0.5 * jnp.einsum("ijk,ljk->il", C, GiC)
        b = mod + jnp.einsum("ijk,jk->i", C, A_ls - A) - r_t

        def active_set(_, act):  # primal-dual active set (Hintermueller, Ito & Kunisch 2002)
            mu = _masked_solve(M, b, act)
            return cand & ((act & (mu > 0)) | (~act & (jnp.matmul(M, mu, precision=_HIGHEST) < b)))

        act = jax.lax.fori_loop(0, 8, active_set, cand & (b > 0))
        mu = jnp.maximum(_masked_solve(M, b, act), 0.0)
        return (A_ls - A) - 0.5 * jnp.einsum("i,ijk->jk", mu, GiC)

    def cond(carry):
        k, _, _, done, _ = carry
        return (k < maxiter) & ~done

    def body(carry):
        k, A, fA, _, _ = carry
        dA = qp_step(A)
        pred = fA - value(A + dA)
        converged = jnp.isfinite(pred) & (pred <= tol)

        def ls_cond(lc):
            t, _, _, ok = lc
            return ~ok & (t > 1e-3)

        def ls_body(lc):
            t = 0.5 * lc[0]
            An = restore(A + t * dA, Ginv, r_t)
            fn = value(An)
            rho = jnp.max(jnp.abs(jnp.linalg.eigvals(finite_or_zero(An))))
            ok = jnp.isfinite(fn) & (fn <= fA) & (rho <= r_ok)
            return t, An, fn, ok

        _, An, fn, ok = jax.lax.while_loop(ls_cond, ls_body, (2.0, A, fA, converged))
        ok = ok & ~converged
        return k + 1, jnp.where(ok, An, A), jnp.where(ok, fn, fA), ~ok, converged

    A0 = jnp.where(run, A0, A_ls * 0.0)
    k, A, _, _, converged = jax.lax.while_loop(
        cond, body, (0, A0, value(A0), ~jnp.asarray(run), jnp.zeros((), bool))
    )
    return A, k, converged
