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
  these, as in issue 3's own measurement.

Methods (references written here from the papers):

- eigenvalue clipping: A_ls = V diag(lam) V^-1, |lam| clipped to r.
- LMI, Lacy & Bernstein (2003): min ||X S - Y P||_F s.t. [[P, S], [S^T, P]] >= 0, P >= I,
  A = S P^-1 (cvxpy + Clarabel).
- constraint generation, Boots, Gordon & Siddiqi (2007): QP with the cuts
  u1^T A v1 <= 1 of the top singular pair, added until rho(A) <= 1, then a line search
  between the last unstable and the stable solution onto the boundary.
- SOC, Mamakoukas et al. (NeurIPS 2020): A = S^-1 O C S (O orthogonal, 0 <= C <= I),
  fast (Nesterov) projected gradient with backtracking and restart. Its final step toward
  A_ls is not taken (it would discard the certificate).

Bound r < 1 for the references by rescaling: rho(A) <= r iff A = r A2 with rho(A2) <= 1,
and ||X r A2 - Y|| = r ||X A2 - Y/r||.

Run: /work/venv/bin/python benchmarks/stability.py [--count 20] [--bound 1.0 --bound 0.999]
     [--family easy --family hard] [--no-lmi]
"""

import numpy as np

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
    B = rng.standard_normal((n, m)); C = rng.standard_normal((p, n)); D = rng.standard_normal((p, m))
    return A, B, C, D

def simulate(A, B, C, D, u):
    x = np.zeros(A.shape[0]); ys = []
    for t in range(u.shape[0]):
        ys.append(C @ x + D @ u[t]); x = A @ x + B @ u[t]
    return np.array(ys)

def hankel(w, s, j):
    # block Hankel, s block rows, j columns, time-major w (T, c)
    return np.concatenate([w[i:i + j].T for i in range(s)], axis=0)

def po_moesp_gamma(u, y, n, s):
    N, m = u.shape; p = y.shape[1]; j = N - 2 * s + 1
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


def lmi(X, Y, r=1.0):
    import cvxpy as cp

    Y = Y / r
    n = X.shape[1]
    P = cp.Variable((n, n), symmetric=True)
    S = cp.Variable((n, n))
    cons = [cp.bmat([[P, S], [S.T, P]]) >> 0, P >> np.eye(n)]
    prob = cp.Problem(cp.Minimize(cp.norm(X @ S - Y @ P, "fro")), cons)
    prob.solve(solver=cp.CLARABEL)
    return r * (S.value @ np.linalg.inv(P.value))


def constraint_generation(X, Y, r=1.0, maxcuts=200):
    from scipy.optimize import lsq_linear

    Y = Y / r
    A_ls = np.linalg.lstsq(X, Y, rcond=None)[0]
    Hinv = np.linalg.inv(X.T @ X)  # the QP's Hessian is (X^T X) (x) I acting on A
    G = []
    A, A_prev = A_ls, A_ls
    while rho(A) > 1 and len(G) < maxcuts:
        U, s, Vt = np.linalg.svd(A)
        G.append(np.outer(U[:, 0], Vt[0]))  # cut <u1 v1^T, A> <= 1
        # dual: A(mu) = A_ls - sum mu_i Hinv G_i, min 1/2 mu^T M mu - mu^T b, mu >= 0
        HG = [Hinv @ g for g in G]
        M = np.array([[np.sum(gi * hj) for hj in HG] for gi in G])
        b = np.array([np.sum(g * A_ls) - 1.0 for g in G])
        L = np.linalg.cholesky(M + 1e-12 * np.eye(len(G)))
        mu = lsq_linear(L.T, np.linalg.solve(L, b), bounds=(0, np.inf)).x
        A_prev, A = A, A_ls - sum(m * h for m, h in zip(mu, HG))
    lo, hi = 0.0, 1.0  # A_prev unstable, A stable: bisect onto the boundary
    for _ in range(50):
        t = 0.5 * (lo + hi)
        if rho((1 - t) * A_prev + t * A) > 1:
            lo = t
        else:
            hi = t
    return r * ((1 - hi) * A_prev + hi * A)


def soc(X, Y, r=1.0, maxiter=2000, tol=1e-9):
    Y = Y / r
    n = X.shape[1]
    XtX, XtY = X.T @ X, X.T @ Y

    def polar(M):
        U, _, Vt = np.linalg.svd(M)
        return U @ Vt

    def proj_c(C):
        w, V = np.linalg.eigh(0.5 * (C + C.T))
        return (V * np.clip(w, 0, 1)) @ V.T

    def parts(S, O, C):
        Si = np.linalg.inv(S)
        return Si, Si @ O @ C @ S

    def loss(S, O, C):
        A = parts(S, O, C)[1]
        return np.sum((X @ A - Y) ** 2)

    def grad(S, O, C):
        Si, A = parts(S, O, C)
        E = 2 * (XtX @ A - XtY)
        M = O @ C
        gS = -Si.T @ E @ A.T + (Si @ M).T @ E
        gO = Si.T @ E @ S.T @ C.T
        gC = O.T @ Si.T @ E @ S.T
        return gS, gO, 0.5 * (gC + gC.T)

    A_ls = np.linalg.lstsq(X, Y, rcond=None)[0]
    O0 = polar(A_ls)
    x = (np.eye(n), O0, proj_c(O0.T @ A_ls))
    y, f, step, t = x, loss(*x), 1.0, 1.0
    for _ in range(maxiter):
        g = grad(*y)
        fy = loss(*y)
        while True:  # backtracking on the projected step from the extrapolated point
            z = (y[0] - step * g[0], polar(y[1] - step * g[1]), proj_c(y[2] - step * g[2]))
            d = [a - b for a, b in zip(z, y)]
            lin = sum(np.sum(gi * di) for gi, di in zip(g, d))
            quad = sum(np.sum(di**2) for di in d) / (2 * step)
            fz = loss(*z)
            if fz <= fy + lin + quad or step < 1e-14:
                break
            step *= 0.5
        if fz > f:  # restart the momentum (O'Donoghue & Candes 2015)
            y, t = x, 1.0
            continue
        t_new = 0.5 * (1 + np.sqrt(1 + 4 * t * t))
        y = tuple(a + (t - 1) / t_new * (a - b) for a, b in zip(z, x))
        done = f - fz < tol * f
        x, f, t, step = z, fz, t_new, step * 1.5
        if done:
            break
    return r * parts(*x)[1]


def main():
    import argparse
    import os
    import platform
    import time

    import jax

    import locojax

    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--bound", type=float, action="append")
    ap.add_argument("--no-lmi", action="store_true")
    ap.add_argument("--family", choices=["easy", "hard"], action="append")
    a = ap.parse_args()
    bounds = a.bound or [1.0, 0.999]
    ap_fams = a.family or ["easy", "hard"]
    print(f"machine: {platform.processor() or platform.machine()}, {jax.devices()[0].device_kind}, "
          f"{os.cpu_count()} cpus, load {os.getloadavg()[0]:.1f}; python {platform.python_version()}, "
          f"jax {jax.__version__}, numpy {np.__version__}")

    def loco(solver):
        return lambda X, Y, r: np.asarray(locojax.stable_lstsq(X, Y, r, solver=solver).A)

    methods = {"locojax sqp (default)": loco("sqp"), "locojax fista": loco("fista"), "locojax jaxopt": loco("jaxopt"),
               "eigenvalue clipping": eig_clip, "constraint generation": constraint_generation,
               "SOC (Mamakoukas 2020)": soc}
    if not a.no_lmi:
        methods["LMI (Lacy-Bernstein)"] = lmi
    for family in ap_fams:
        t0 = time.perf_counter()
        probs = make_problems(a.count, family=family)
        print(f"\n== family '{family}': {len(probs)} problems (n=10, m=p=2, N=120, X {probs[0][0].shape}) "
              f"generated in {time.perf_counter() - t0:.1f} s")
        for solver in ("sqp", "fista", "jaxopt"):
            t = time.perf_counter()
            locojax.stable_lstsq(probs[0][0], probs[0][1], 1.0, solver=solver).A.block_until_ready()
            print(f"locojax {solver} compile (first call at this shape): {time.perf_counter() - t:.2f} s")
        for r in bounds:
            rows = []
            for name, fn in methods.items():
                incs, times, worst = [], [], 0.0
                for X, Y in probs:
                    if name.startswith("locojax"):
                        fn(X, Y, r)  # warm: timings exclude compilation
                    t = time.perf_counter()
                    A = fn(X, Y, r)
                    times.append(time.perf_counter() - t)
                    A_ls = np.linalg.lstsq(X, Y, rcond=None)[0]
                    r2, r2ls = np.sum((X @ A - Y) ** 2), np.sum((X @ A_ls - Y) ** 2)
                    incs.append((r2 - r2ls) / r2ls * 100)
                    worst = max(worst, rho(A))
                rows.append((name, np.median(incs), np.max(incs), np.median(times), worst))
            t_loco = rows[0][3]
            print(f"\n[{family}] bound r = {r}: relative increase of ||X A - Y||^2 over least squares, "
                  f"{len(probs)} problems")
            print(f"{'method':24s} {'median %':>9s} {'max %':>9s} {'time/problem':>13s} {'vs sqp':>8s} {'max rho':>9s}")
            for name, med, mx, tm, w in rows:
                print(f"{name:24s} {med:9.4f} {mx:9.4f} {tm * 1e3:10.2f} ms {tm / t_loco:7.1f}x {w:9.6f}")


if __name__ == "__main__":
    main()
