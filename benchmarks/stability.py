"""Stable least squares on PO-MOESP shift equations: locojax.stable_lstsq beside the known methods.

Problems, two families (n = 10, m = p = 2, N = 120 noisy samples, noise 0.3 x output std;
a small self-contained numpy PO-MOESP (method.md eq. 7-9) gives Gamma; shift equation
Gamma[:-p] A ~ Gamma[p:] (eq. 10); the first `count` whose least-squares A is unstable
are kept):

- easy: lightly damped modes (|lambda| in [0.9, 0.999]) in a random Gaussian basis,
  horizon s = 2n. Eigenvalue clipping is already near optimal here.
- hard: modes closer to the unit circle (|lambda| in [0.97, 0.9995]), a strongly
  non-normal eigenvector basis (condition number 30), horizon s = n + 1 (a short,
  20 x 10 shift equation). Clipping and constraint generation fail badly on some of
  these.

Methods (references written here from the papers and the authors' code):

- eigenvalue clipping: A_ls = V diag(lam) V^-1, |lam| clipped to r.
- LMI, Lacy & Bernstein (2003): min ||X S - Y P||_F s.t. [[P, S], [S^T, P]] >= 0, P >= I,
  A = S P^-1 (cvxpy + Clarabel); the problem is built once per shape with X and Y as
  Parameters, and Clarabel's own solve time is printed beside cvxpy's wall time.
- constraint generation, Siddiqi, Boots & Gordon (2007): QP with the cuts
  u1^T A v1 <= 1 of the top singular pair, added until rho(A) < 1 or 2,000 QPs (the cap
  of the authors' code; the table says on how many problems it is hit), then a
  bisection between the last unstable and the stable solution onto the boundary.
- SOC, Mamakoukas, Xherija & Murphey (NeurIPS 2020), as the authors' code runs it:
  A = S^-1 O C S, both initialisations (polar factors of A_ls; and one from a Lyapunov
  solve), the better kept; their fast gradient method with step 100, backtracking by 5
  up to 20 times, one restart, projections only where a candidate is unstable; their
  stopping rule (less than 1e-8 relative decrease over 99 iterations, or two failed
  steps in a row; no iteration cap); then their final step from A toward A_ls to the
  stability boundary. Once in numpy and once jit-compiled in JAX (the same iteration
  under lax.while_loop).

Timing: every method gets one untimed call on the first problem of a family (compilation
for the jitted ones, imports and caches for the others); then ``--repeats`` rounds, each
calling every method once per problem, and the per-problem median. "Time to a common
residual" takes per problem the worse of locojax sqp's and SOC's final residual (plus
0.1 % of its increase over least squares) and reports SOC's time to its first iterate
at or below it (numpy: the recorded time of that iterate; jitted: a run capped at that
iteration), its full run if no iterate reaches it; locojax's is its full call.

Threads: the process is pinned with ``os.sched_setaffinity`` to ``--cores`` (default CPU
0) before numpy and jax start; on one core ``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false``.

Bound r < 1 for the references by rescaling: rho(A) <= r iff A = r A2 with rho(A2) <= 1,
and ||X r A2 - Y|| = r ||X A2 - Y/r||.

Run: /work/venv/bin/python benchmarks/stability.py [--count 20] [--bound 1.0 --bound 0.999]
     [--family easy --family hard] [--no-lmi] [--repeats 3] [--cores 0]
"""

import os
import time

import _bench

CORES = _bench.pin(_bench.cores_arg())
if len(CORES) == 1:
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()

import numpy as np
import scipy.linalg

def random_system(rng, n, m, p, rmin=0.9, rmax=0.999, cond=None):
    # lightly damped modes near the unit circle: short noisy data then often gives an unstable LS A
    k = n // 2
    rad = rng.uniform(rmin, rmax, k)
    ang = rng.uniform(0.05, np.pi - 0.05, k)
    blocks = [rad[i] * np.array([[np.cos(ang[i]), -np.sin(ang[i])], [np.sin(ang[i]), np.cos(ang[i])]]) for i in range(k)]
    A = np.zeros((n, n))
    for i, b in enumerate(blocks):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = b
    if n % 2:
        A[-1, -1] = rng.uniform(rmin, rmax)
    if cond is None:
        T = rng.standard_normal((n, n))
    else:  # non-normal A: eigenvector basis with singular values from 1 to cond
        U = np.linalg.qr(rng.standard_normal((n, n)))[0]
        V = np.linalg.qr(rng.standard_normal((n, n)))[0]
        T = U @ np.diag(np.geomspace(1.0, cond, n)) @ V
    A = T @ A @ np.linalg.inv(T)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m))
    return A, B, C, D

def simulate(A, B, C, D, u):
    x = np.zeros(A.shape[0])
    ys = []
    for t in range(u.shape[0]):
        ys.append(C @ x + D @ u[t])
        x = A @ x + B @ u[t]
    return np.array(ys)

def hankel(w, s, j):
    # block Hankel, s block rows, j columns, time-major w (T, c)
    return np.concatenate([w[i:i + j].T for i in range(s)], axis=0)

def po_moesp_gamma(u, y, n, s):
    N, m = u.shape
    p = y.shape[1]
    j = N - 2 * s + 1
    Up, Uf = hankel(u, s, j), hankel(u[s:], s, j)
    Yp, Yf = hankel(y, s, j), hankel(y[s:], s, j)
    H = np.concatenate([Uf, Up, Yp, Yf], axis=0)
    L = np.linalg.qr(H.T, mode="r").T  # H = L Q (eq. 7)
    a, b = s * m, 2 * s * m + s * p
    R_ = L[b:, a:b]  # future outputs against the instrument (R42 R43)
    U, S, _ = np.linalg.svd(R_)
    return U[:, :n] * np.sqrt(S[:n])  # eq. 8-9

FAMILIES = {
    "easy": dict(rmin=0.9, rmax=0.999, cond=None, horizon="2n"),
    "hard": dict(rmin=0.97, rmax=0.9995, cond=30.0, horizon="n+1"),
}


def make_problems(count, n=10, m=2, p=2, N=120, noise=0.3, seed=0, nmin=None, family="easy"):
    """Shift equations Gamma_down A ~ Gamma_up (eq. 10) whose LS A is unstable."""
    fam = dict(FAMILIES[family])
    horizon = fam.pop("horizon")
    rng = np.random.default_rng(seed)
    probs = []
    while len(probs) < count:
        nn = n if nmin is None else int(rng.integers(nmin, n + 1))
        ss = nn + 1 if horizon == "n+1" else max(nn + 1, min(2 * nn, (N - 1) // 2 - 1))
        ss = min(ss, (N + 1) // 2 - 1)
        A, B, C, D = random_system(rng, nn, m, p, **fam)
        u = rng.standard_normal((N, m))
        y0 = simulate(A, B, C, D, u)
        y = y0 + noise * y0.std(0) * rng.standard_normal(y0.shape)
        G = po_moesp_gamma(u, y, nn, ss)
        X, Y = G[:-p], G[p:]
        Als = np.linalg.lstsq(X, Y, rcond=None)[0]
        if np.max(np.abs(np.linalg.eigvals(Als))) > 1.0:
            probs.append((X, Y))
    return probs


# ---------------------------------------------------------------- reference methods
def rho(A):
    return np.max(np.abs(np.linalg.eigvals(A)))


def eig_clip(X, Y, r=1.0):
    A = np.linalg.lstsq(X, Y, rcond=None)[0]
    lam, V = np.linalg.eig(A)
    lam = np.where(np.abs(lam) > r, lam / np.abs(lam) * r, lam)
    return np.real(V @ np.diag(lam) @ np.linalg.inv(V))


class LMI:
    """Lacy & Bernstein's LMI as one parametrised cvxpy problem per shape (built once).

    min ||X S - Y P||_F s.t. [[P, S], [S^T, P]] >= 0, P >= I, A = S P^-1; X and Y/r are
    cvxpy Parameters, so a repeat solve skips cvxpy's canonicalisation. Reports cvxpy's
    wall time and Clarabel's own solve time.
    """

    def __init__(self):
        self.problems = {}

    def _problem(self, shape):
        import cvxpy as cp

        if shape not in self.problems:
            N, n = shape
            Xp, Yp = cp.Parameter((N, n)), cp.Parameter((N, n))
            P = cp.Variable((n, n), symmetric=True)
            S = cp.Variable((n, n))
            cons = [cp.bmat([[P, S], [S.T, P]]) >> 0, P >> np.eye(n)]
            prob = cp.Problem(cp.Minimize(cp.norm(Xp @ S - Yp @ P, "fro")), cons)
            self.problems[shape] = (prob, Xp, Yp, P, S)
        return self.problems[shape]

    def __call__(self, X, Y, r=1.0):
        import cvxpy as cp

        prob, Xp, Yp, P, S = self._problem(X.shape)
        Xp.value, Yp.value = X, Y / r
        prob.solve(solver=cp.CLARABEL)
        return r * (S.value @ np.linalg.inv(P.value)), {"solver_s": prob.solver_stats.solve_time}


CG_MAX_CUTS = 2000  # Siddiqi, Boots & Gordon's learnCGModel.m: at most 2,000 QPs


def constraint_generation(X, Y, r=1.0, maxcuts=CG_MAX_CUTS):
    """Constraint generation (Siddiqi, Boots & Gordon 2007): cuts <u1 v1^T, A> <= 1 of the top
    singular pair, added until rho(A) < 1 or ``maxcuts`` QPs were solved, then a bisection
    between the last unstable and the last solution onto the boundary."""
    from scipy.optimize import lsq_linear

    Y = Y / r
    A_ls = np.linalg.lstsq(X, Y, rcond=None)[0]
    Hinv = np.linalg.inv(X.T @ X)  # the QP's Hessian is (X^T X) (x) I acting on A
    G, HG = np.zeros((0,) + A_ls.shape), np.zeros((0,) + A_ls.shape)
    M = np.zeros((0, 0))
    A, A_prev = A_ls, A_ls
    while rho(A) >= 1 and len(G) < maxcuts:
        U, s, Vt = np.linalg.svd(A)
        g = np.outer(U[:, 0], Vt[0])  # cut <u1 v1^T, A> <= 1
        hg = Hinv @ g
        # dual: A(mu) = A_ls - sum mu_i Hinv G_i, min 1/2 mu^T M mu - mu^T b, mu >= 0;
        # M_ij = <G_i, Hinv G_j> grows by one row and column per cut
        col = np.einsum("kij,ij->k", G, hg)
        M = np.block([[M, col[:, None]], [col[None, :], np.sum(g * hg)]])
        G, HG = np.concatenate([G, g[None]]), np.concatenate([HG, hg[None]])
        b = np.einsum("kij,ij->k", G, A_ls) - 1.0
        L = np.linalg.cholesky(M + 1e-12 * np.eye(len(G)))
        mu = lsq_linear(L.T, np.linalg.solve(L, b), bounds=(0, np.inf)).x
        A_prev, A = A, A_ls - np.einsum("k,kij->ij", mu, HG)
    capped = rho(A) >= 1
    lo, hi = 0.0, 1.0  # A_prev unstable, A stable: bisect onto the boundary
    if not capped:
        for _ in range(50):
            t = 0.5 * (lo + hi)
            if rho((1 - t) * A_prev + t * A) > 1:
                lo = t
            else:
                hi = t
    else:  # cap hit: no stable iterate to bisect toward; the last one is returned as it is
        hi = 1.0
    return r * ((1 - hi) * A_prev + hi * A), {"iterations": len(G), "capped": bool(capped)}


# SOC (Mamakoukas, Xherija & Murphey, NeurIPS 2020), as the authors' MATLAB code
# learnSOCmodel.m (and their Python port) runs it. Their convention is Y ~ A X with
# samples in columns; here X A ~ Y with samples in rows, so their (X, Y, A) are our
# (X^T, Y^T, A^T): the iteration below runs in theirs and returns A^T.
SOC_ALPHA0, SOC_STEP, SOC_LS_FACTOR, SOC_LS_MAX = 0.5, 100.0, 5.0, 20
SOC_POSDEF, SOC_STALL = 1e-9, 1e-8


def _soc_polar(M):
    U, s, Vt = np.linalg.svd(M)
    return U @ Vt, (Vt.T * s) @ Vt  # M = O C, C = V diag(s) V^T


def _soc_psd01(C):
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    return (V * np.clip(w, 0.0, 1.0)) @ V.T


def _soc_invertible(S):
    U, s, Vt = np.linalg.svd(S)
    return (U * np.maximum(s, SOC_POSDEF)) @ Vt if s.min() < SOC_POSDEF else S


def soc(X, Y, r=1.0, maxiter=np.inf, final_step=True, record=False):
    """SOC as published: both initialisations, fast gradient with the authors' line search,
    restart and stopping rule, then their final step toward least squares. ``record``
    keeps (seconds since the start, residual 1/2 ||X A - Y||^2 in the caller's units) after
    every iteration."""
    t_start = time.perf_counter()
    Xt, Yt = X.T, (Y / r).T
    n = Xt.shape[0]
    XYt, XXt = Xt @ Yt.T, Xt @ Xt.T

    def err(S, O, C):
        return 0.5 * np.sum((Yt - np.linalg.solve(S, O @ C @ S) @ Xt) ** 2)

    A_ls = Yt @ np.linalg.pinv(Xt)
    nA2 = 0.5 * np.sum((Yt - A_ls @ Xt) ** 2)
    # initialisation 1: S = I, polar factors of A_ls, C projected onto [0, I] if unstable
    S = np.eye(n)
    O, C = _soc_polar(A_ls)
    eA = rho(O @ C)
    if eA > 1:
        C = _soc_psd01(C)
        e_old = err(S, O, C)
    else:
        e_old = nA2
    # initialisation 2 (from a Lyapunov solve), kept if its error is lower
    Astab = 0.9999 * A_ls / max(1.0, eA)
    P = scipy.linalg.solve_discrete_lyapunov(Astab.T, np.eye(n))
    w, V = np.linalg.eigh(P)
    S2 = (V * np.sqrt(w)) @ V.T  # sqrtm of the SPD P
    O2, C2 = _soc_polar(S2 @ Astab @ np.linalg.inv(S2))
    C2 = _soc_psd01(C2)
    e2 = err(S2, O2, C2)
    if e2 < e_old:
        S, O, C, e_old = S2, O2, C2, e2
    alpha, Ys, Yo, Yc, restart = SOC_ALPHA0, S, O, C, True
    e100 = np.full(100, np.nan)
    trace = []
    i = 1

    def candidate(step, gS, gO, gC):
        Sn = _soc_invertible(Ys - gS * step)
        On, Cn = Yo - gO * step, Yc - gC * step
        if rho(On @ Cn) > 1:  # projected only where the candidate is unstable
            On, _ = _soc_polar(On)
            Cn = _soc_psd01(Cn)
        return Sn, On, Cn, err(Sn, On, Cn)

    while i < maxiter:
        alpha_prev = alpha
        Atemp = np.linalg.solve(S, O @ C @ S)
        Z = -np.linalg.solve(S.T, (XYt - XXt @ Atemp.T).T).T  # -(XY^T - XX^T A^T) S^-1
        gS, gO, gC = (Z @ O @ C - Atemp @ Z).T, (C @ S @ Z).T, (S @ Z @ O).T
        step = SOC_STEP
        Sn, On, Cn, e_new = candidate(step, gS, gO, gC)
        inner = 1
        # backtracking; its first pass evaluates the initial step again, as the authors'
        # loop does (their early exit inside the loop is equivalent to the loop test)
        while e_new > e_old and inner <= SOC_LS_MAX:
            Sn, On, Cn, e_new = candidate(step, gS, gO, gC)
            step /= SOC_LS_FACTOR
            inner += 1
        alpha = 0.5 * (np.sqrt(alpha_prev**4 + 4 * alpha_prev**2) - alpha_prev**2)
        beta = alpha_prev * (1 - alpha_prev) / (alpha_prev**2 + alpha)
        if e_new > e_old:  # no descent: restart once, stop on the second failure in a row
            if not restart:
                break
            restart, alpha = False, SOC_ALPHA0
            Ys, Yo, Yc, e_new = S, O, C, e_old
        else:
            restart = True
            Ys, Yo, Yc = Sn + beta * (Sn - S), On + beta * (On - O), Cn + beta * (Cn - C)
            S, O, C = Sn, On, Cn
        i += 1
        e100[i % 100] = e_old
        if record:
            trace.append((time.perf_counter() - t_start, r * r * e_new))
        # stop when the error fell by less than 1e-8 relative over the last 99 iterations
        if e_old < 1e-6 * nA2 or (i > 100 and e100[(i + 1) % 100] - e100[i % 100] < SOC_STALL * e100[(i + 1) % 100]):
            break
        e_old = e_new
    A = np.linalg.solve(S, O @ C @ S)
    if final_step:
        # toward A_ls in steps of 1e-5 of (A_ls - A) while stable (the authors' first trial
        # point is A + 1e-4 A_ls, kept as they have it)
        e0, de = 1e-4, 1e-5
        e, Anew, grad = e0, A + e0 * A_ls, A_ls - A
        while rho(Anew) <= 1 and np.linalg.norm(Anew - A_ls) > 0.01:
            e += de
            Anew = A + e * grad
        if e != e0:
            A = A + (e - de) * grad
    info = {"iterations": i - 1}
    if record:
        info["trace"] = trace
    return r * A.T, info


def _make_soc_jax():
    """The same SOC iteration in JAX, jit-compiled (lax.while_loop throughout)."""
    import jax
    import jax.numpy as jnp
    from jax import lax

    def rho_j(M):
        return jnp.max(jnp.abs(jnp.linalg.eigvals(M)))

    def polar(M):
        U, s, Vt = jnp.linalg.svd(M)
        return U @ Vt, (Vt.T * s) @ Vt

    def psd01(C):
        w, V = jnp.linalg.eigh(0.5 * (C + C.T))
        return (V * jnp.clip(w, 0.0, 1.0)) @ V.T

    def invertible(S):
        U, s, Vt = jnp.linalg.svd(S)
        return jnp.where(s.min() < SOC_POSDEF, (U * jnp.maximum(s, SOC_POSDEF)) @ Vt, S)

    def dlyap(A):  # A^T P A - P + I = 0 by a Kronecker solve (n^2 unknowns)
        n = A.shape[0]
        K = jnp.kron(A.T, A.T) - jnp.eye(n * n)
        return jnp.linalg.solve(K, -jnp.eye(n).reshape(-1)).reshape(n, n)

    @jax.jit
    def run(X, Y, r, maxiter, final_step):
        Xt, Yt = X.T, (Y / r).T
        n = Xt.shape[0]
        XYt, XXt = Xt @ Yt.T, Xt @ Xt.T

        def err(S, O, C):
            return 0.5 * jnp.sum((Yt - jnp.linalg.solve(S, O @ C @ S) @ Xt) ** 2)

        A_ls = Yt @ jnp.linalg.pinv(Xt)
        nA2 = 0.5 * jnp.sum((Yt - A_ls @ Xt) ** 2)
        S = jnp.eye(n)
        O, C = polar(A_ls)
        eA = rho_j(O @ C)
        C = jnp.where(eA > 1, psd01(C), C)
        e_old = jnp.where(eA > 1, err(S, O, C), nA2)
        Astab = 0.9999 * A_ls / jnp.maximum(1.0, eA)
        w, V = jnp.linalg.eigh(dlyap(Astab))
        S2 = (V * jnp.sqrt(w)) @ V.T
        O2, C2 = polar(S2 @ Astab @ jnp.linalg.inv(S2))
        C2 = psd01(C2)
        e2 = err(S2, O2, C2)
        take = e2 < e_old
        S, O, C = (jnp.where(take, b, a) for a, b in ((S, S2), (O, O2), (C, C2)))
        e_old = jnp.minimum(e_old, e2)

        def candidate(Yv, g, step):
            Sn = invertible(Yv[0] - g[0] * step)
            On, Cn = Yv[1] - g[1] * step, Yv[2] - g[2] * step
            unstable = rho_j(On @ Cn) > 1
            On = jnp.where(unstable, polar(On)[0], On)
            Cn = jnp.where(unstable, psd01(Cn), Cn)
            return (Sn, On, Cn), err(Sn, On, Cn)

        def cond(st):
            return (st["i"] < maxiter) & ~st["done"]

        def body(st):
            S, O, C = st["x"]
            alpha_prev = st["alpha"]
            Atemp = jnp.linalg.solve(S, O @ C @ S)
            Z = -jnp.linalg.solve(S.T, (XYt - XXt @ Atemp.T).T).T
            g = ((Z @ O @ C - Atemp @ Z).T, (C @ S @ Z).T, (S @ Z @ O).T)
            xn, e_new = candidate(st["y"], g, SOC_STEP)

            def ls_cond(c):
                return (c[2] > st["e_old"]) & (c[3] <= SOC_LS_MAX)

            def ls_body(c):
                step, _, _, inner = c
                xn, e_new = candidate(st["y"], g, step)
                return step / SOC_LS_FACTOR, xn, e_new, inner + 1

            _, xn, e_new, _ = lax.while_loop(ls_cond, ls_body, (SOC_STEP, xn, e_new, 1))
            alpha = 0.5 * (jnp.sqrt(alpha_prev**4 + 4 * alpha_prev**2) - alpha_prev**2)
            beta = alpha_prev * (1 - alpha_prev) / (alpha_prev**2 + alpha)
            fail = e_new > st["e_old"]
            stop = fail & ~st["restart"]
            accept = ~fail
            x_next = tuple(jnp.where(accept, a, b) for a, b in zip(xn, st["x"]))
            y_acc = tuple(a + beta * (a - b) for a, b in zip(xn, st["x"]))
            y_next = tuple(jnp.where(accept, a, b) for a, b in zip(y_acc, st["x"]))
            e_new = jnp.where(accept, e_new, st["e_old"])
            i = st["i"] + 1
            e100 = st["e100"].at[i % 100].set(st["e_old"])
            stall = (st["e_old"] < 1e-6 * nA2) | (
                (i > 100) & (e100[(i + 1) % 100] - e100[i % 100] < SOC_STALL * e100[(i + 1) % 100])
            )
            new = dict(
                x=x_next,
                y=y_next,
                alpha=jnp.where(accept, alpha, SOC_ALPHA0),
                restart=accept,
                e_old=jnp.where(stall, st["e_old"], e_new),
                e100=e100,
                i=i,
                done=stall,
            )
            # a second failure in a row stops before anything is updated
            return jax.tree_util.tree_map(lambda a, b: jnp.where(stop, a, b), dict(st, done=True), new)

        st = dict(
            x=(S, O, C), y=(S, O, C), alpha=jnp.asarray(SOC_ALPHA0), restart=jnp.asarray(True),
            e_old=e_old, e100=jnp.full(100, jnp.nan), i=jnp.asarray(1), done=jnp.asarray(False),
        )
        st = lax.while_loop(cond, body, st)
        S, O, C = st["x"]
        A = jnp.linalg.solve(S, O @ C @ S)
        e0, de = 1e-4, 1e-5
        grad = A_ls - A

        def fs_cond(c):
            e, Anew = c
            return final_step & (rho_j(Anew) <= 1) & (jnp.linalg.norm(Anew - A_ls) > 0.01)

        def fs_body(c):
            e = c[0] + de
            return e, A + e * grad

        e, _ = lax.while_loop(fs_cond, fs_body, (jnp.asarray(e0), A + e0 * A_ls))
        A = jnp.where(e != e0, A + (e - de) * grad, A)
        return r * A.T, st["i"] - 1

    def soc_jax(X, Y, r=1.0, maxiter=2**30, final_step=True):
        A, iters = run(X, Y, r, maxiter, final_step)
        return np.asarray(A), {"iterations": int(iters)}

    return soc_jax


def eig_clip_info(X, Y, r=1.0):
    return eig_clip(X, Y, r), {}


def main():
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--bound", type=float, action="append")
    ap.add_argument("--no-lmi", action="store_true")
    ap.add_argument("--family", choices=["easy", "hard"], action="append")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved timed calls per problem and method")
    ap.add_argument("--cores", default="0", help="CPU ids to pin to, comma list, or 'all' (default 0)")
    a = ap.parse_args()
    import jax

    jax.config.update("jax_enable_x64", True)
    import locojax

    bounds = a.bound or [1.0, 0.999]
    fams = a.family or ["easy", "hard"]
    print(
        _bench.header(
            "Stable least squares on PO-MOESP shift equations",
            ["jax", "jaxlib", "numpy", "scipy", "cvxpy", "clarabel"],
            [
                f"locojax {locojax.__version__}, jax backend {jax.default_backend()}, x64 on",
                "SOC: the authors' algorithm (both initialisations, FGM with step 100, backtracking /5 up to 20 times, "
                "restart, stop at <1e-8 relative decrease over 99 iterations or two failed steps, no iteration cap, "
                "final step toward A_ls), numpy and jitted JAX",
                f"constraint generation: at most {CG_MAX_CUTS} QPs (the authors' cap); LMI: cvxpy problem built once per "
                "shape with Parameters, Clarabel defaults",
                f"every method: one untimed call on the first problem of a family, then {a.repeats} interleaved timed "
                "calls per problem (median per problem)",
            ],
        )
    )

    def loco(solver):
        def f(X, Y, r):
            res = locojax.stable_lstsq(X, Y, r, solver=solver)
            return np.asarray(res.A), {"iterations": int(res.stats["num_steps"])}

        return f

    soc_jax = _make_soc_jax()
    methods = {
        "locojax sqp (default)": loco("sqp"),
        "locojax fista": loco("fista"),
        "locojax jaxopt": loco("jaxopt"),
        "eigenvalue clipping": eig_clip_info,
        "constraint generation": constraint_generation,
        "SOC numpy (as published)": soc,
        "SOC jitted (as published)": soc_jax,
    }
    if not a.no_lmi:
        methods["LMI (Lacy-Bernstein)"] = LMI()
    for family in fams:
        t0 = time.perf_counter()
        probs = make_problems(a.count, family=family)
        print(f"\n== family '{family}': {len(probs)} problems (n=10, m=p=2, N=120, X {probs[0][0].shape}) "
              f"generated in {time.perf_counter() - t0:.1f} s")
        X0, Y0 = probs[0]
        for name, fn in methods.items():  # the same untimed first call for every method
            t = time.perf_counter()
            fn(X0, Y0, bounds[0])
            print(f"first call of {name} at this shape: {time.perf_counter() - t:.2f} s")
        for r in bounds:
            times = {name: [[] for _ in probs] for name in methods}
            solver_s = {name: [[] for _ in probs] for name in methods}
            out = {name: [None] * len(probs) for name in methods}
            for _ in range(a.repeats):
                for k, (X, Y) in enumerate(probs):
                    for name, fn in methods.items():
                        t = time.perf_counter()
                        out[name][k] = fn(X, Y, r)
                        times[name][k].append(time.perf_counter() - t)
                        solver_s[name][k].append(out[name][k][1].get("solver_s", np.nan))

            def increase(A, X, Y):
                A_ls = np.linalg.lstsq(X, Y, rcond=None)[0]
                r2, r2ls = np.sum((X @ A - Y) ** 2), np.sum((X @ A_ls - Y) ** 2)
                return (r2 - r2ls) / r2ls * 100

            rows = []
            for name in methods:
                incs = [increase(out[name][k][0], X, Y) for k, (X, Y) in enumerate(probs)]
                tm = [np.median(t) for t in times[name]]
                info = [o[1] for o in out[name]]
                its = [i["iterations"] for i in info if "iterations" in i]
                note = ""
                if "capped" in info[0]:
                    note = f"cap hit on {sum(i['capped'] for i in info)}/{len(info)}"
                if "solver_s" in info[0]:
                    own = np.median([np.median(v) for v in solver_s[name]])
                    note = f"Clarabel's own solve time, median {1e3 * own:.1f} ms"
                rows.append((name, np.median(incs), np.max(incs), np.median(tm), np.min(tm), np.max(tm),
                             max(rho(o[0]) for o in out[name]), its, note))
            t_loco = rows[0][3]
            print(f"\n[{family}] bound r = {r}: relative increase of ||X A - Y||^2 over least squares, "
                  f"{len(probs)} problems; time per problem: median over problems of the per-problem median")
            print("| method | median % | max % | time median ms | (min-max) | vs sqp | max rho | iterations median (max) | note |")
            print("|---|---|---|---|---|---|---|---|---|")
            for name, med, mx, tm, tmin, tmax, w, its, note in rows:
                it = f"{int(np.median(its))} ({max(its)})" if its else "-"
                print(f"| {name} | {med:.4f} | {mx:.4f} | {tm * 1e3:.2f} | {tmin * 1e3:.2f}-{tmax * 1e3:.2f} | "
                      f"{tm / t_loco:.1f}x | {w:.6f} | {it} | {note} |")

            # Time to a common residual: per problem the larger of the two final increases
            # (locojax sqp, SOC), plus 0.1 % of it; SOC's time is that of its first iterate
            # at or below it (without the final step), its full run if none is.
            ttt = {"locojax sqp (default)": [], "SOC numpy (as published)": [], "SOC jitted (as published)": []}
            iters_to = []
            for k, (X, Y) in enumerate(probs):
                A_ls = np.linalg.lstsq(X, Y, rcond=None)[0]
                r2ls = np.sum((X @ A_ls - Y) ** 2)
                inc = max(increase(out[n][k][0], X, Y) for n in ("locojax sqp (default)", "SOC numpy (as published)"))
                target = 0.5 * r2ls * (1 + 1.001 * inc / 100)
                _, info = soc(X, Y, r, record=True)
                hit = next((j for j, (_, e) in enumerate(info["trace"]) if e <= target), None)
                ttt["locojax sqp (default)"].append(np.median(times["locojax sqp (default)"][k]))
                if hit is None:
                    ttt["SOC numpy (as published)"].append(np.median(times["SOC numpy (as published)"][k]))
                    ttt["SOC jitted (as published)"].append(np.median(times["SOC jitted (as published)"][k]))
                    iters_to.append(out["SOC numpy (as published)"][k][1]["iterations"])
                else:
                    ttt["SOC numpy (as published)"].append(info["trace"][hit][0])
                    tj = []
                    for _ in range(a.repeats):
                        t = time.perf_counter()
                        soc_jax(X, Y, r, maxiter=hit + 2, final_step=False)
                        tj.append(time.perf_counter() - t)
                    ttt["SOC jitted (as published)"].append(np.median(tj))
                    iters_to.append(hit + 1)
            base = np.median(ttt["locojax sqp (default)"])
            print(f"\n[{family}] r = {r}: time to a common residual (the worse of locojax sqp's and SOC's final "
                  "residual + 0.1 % of its increase; locojax: its full call)")
            print("| method | time median ms | vs sqp |")
            print("|---|---|---|")
            for name, ts in ttt.items():
                print(f"| {name} | {1e3 * np.median(ts):.2f} | {np.median(ts) / base:.1f}x |")
            print(f"SOC iterations to the common residual: median {int(np.median(iters_to))}, max {max(iters_to)}")
    print(f"\n# load avg at end {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
