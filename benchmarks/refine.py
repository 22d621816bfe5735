"""Output-error refinement: locojax (PO-MOESP start + refine) beside jax-sysid (L-BFGS).

Data: random stable systems (n states, m = 2 inputs, p outputs), white-noise input,
N = 2000 training and N = 2000 validation samples, coloured output noise (AR(1),
pole 0.9) at ``--noise`` times the output standard deviation.

- locojax: ``po_moesp(u, y, n, stable=True)`` then ``refine`` (Levenberg-Marquardt,
  stability bound 0.999). Compile time (first call minus warm median) reported apart;
  warm time is the median of ``--repeats`` calls of po_moesp + refine.
- jax-sysid (Bemporad): ``LinearModel(nx, ny, nu, feedthrough=True)`` from its random
  start, its default regularisation (rho_x0=1e-3, rho_th=1e-2), ``--epochs`` L-BFGS
  function evaluations, on signals scaled by their standard deviation as in its
  examples. It pins an old jax, so it runs in its own venv (created on first use at
  ``$LOCOJAX_JAX_SYSID_VENV``, default /tmp/venv-jax-sysid, never inside the repo) in a
  subprocess, exchanging .npz files. Its first fit includes its jit compilation; the
  second fit (a fresh model, same data) is reported as its warm time.

Both models are scored by the same code here: validation VAF (mean over outputs, %)
against the measured validation output, with the validation initial state estimated by
least squares (method.md eq. 16) for both.

Run: /work/venv/bin/python benchmarks/refine.py [--cases 4x2,8x3] [--repeats 3]
"""

import argparse
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import jax
import numpy as np

import locojax

HERE = pathlib.Path(__file__).resolve().parent
VENV = pathlib.Path(os.environ.get("LOCOJAX_JAX_SYSID_VENV", "/tmp/venv-jax-sysid"))


def ensure_venv():
    py = VENV / "bin" / "python"
    if not py.exists():
        print(f"creating jax-sysid venv at {VENV} ...", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
        subprocess.run([str(py), "-m", "pip", "install", "-q", "jax-sysid"], check=True)
    return py


def random_system(rng, n, m, p):
    k = n // 2
    rad = rng.uniform(0.7, 0.97, k)
    ang = rng.uniform(0.1, np.pi - 0.1, k)
    A = np.zeros((n, n))
    for i in range(k):
        c, s = np.cos(ang[i]), np.sin(ang[i])
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = rad[i] * np.array([[c, -s], [s, c]])
    if n % 2:
        A[-1, -1] = rng.uniform(0.5, 0.95)
    T = rng.standard_normal((n, n)) + 2 * np.eye(n)
    A = T @ A @ np.linalg.inv(T)
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), 0.3 * rng.standard_normal((p, m))


def simulate_np(A, B, C, D, u, x0=None):
    x = np.zeros(A.shape[0]) if x0 is None else x0
    out = np.empty((u.shape[0], C.shape[0]))
    for t in range(u.shape[0]):
        out[t] = C @ x + D @ u[t]
        x = A @ x + B @ u[t]
    return out


def coloured(rng, T, p, pole=0.9):
    e = rng.standard_normal((T, p))
    v = np.zeros_like(e)
    for t in range(1, T):
        v[t] = pole * v[t - 1] + e[t]
    return v / v.std(axis=0)


def make_case(seed, n, p, m=2, N=2000, noise=0.3):
    rng = np.random.default_rng(seed)
    A, B, C, D = random_system(rng, n, m, p)
    data = {}
    for part in ("train", "val"):
        u = rng.standard_normal((N, m))
        y0 = simulate_np(A, B, C, D, u, rng.standard_normal(n))
        data[part] = (u, y0 + noise * y0.std(axis=0) * coloured(rng, N, p))
    return data


def val_vaf(A, B, C, D, u, y):
    """VAF (%) mean over outputs, validation x0 by least squares (eq. 16)."""
    n = A.shape[0]
    forced = simulate_np(A, B, C, D, u)
    free = np.stack([simulate_np(A, B, C, D, np.zeros_like(u), e) for e in np.eye(n)], axis=-1)
    x0 = np.linalg.lstsq(free.reshape(-1, n), (y - forced).reshape(-1), rcond=None)[0]
    yhat = forced + free @ x0
    return float(np.mean(100.0 * (1.0 - np.var(y - yhat, axis=0) / np.var(y, axis=0))))


def run_locojax(u, y, n, repeats):
    def once():
        est = locojax.po_moesp(u, y, n, stable=True)
        res = locojax.refine(est.model, u, y, throw=False)
        jax.block_until_ready(res)
        return est, res

    t0 = time.perf_counter()
    est, res = once()
    first = time.perf_counter() - t0
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        once()
        warm.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    for _ in range(repeats):
        jax.block_until_ready(locojax.po_moesp(u, y, n, stable=True))
    po_only = (time.perf_counter() - t0) / repeats
    return est, res, first, statistics.median(warm), po_only


def run_jax_sysid(py, u, y, n, epochs, seeds):
    with tempfile.TemporaryDirectory() as tmp:
        inp, out = pathlib.Path(tmp) / "in.npz", pathlib.Path(tmp) / "out.npz"
        np.savez(inp, u=u, y=y, nx=n, lbfgs_epochs=epochs, seeds=np.asarray(seeds))
        t0 = time.perf_counter()
        subprocess.run([str(py), str(HERE / "_jax_sysid_worker.py"), str(inp), str(out)], check=True)
        total = time.perf_counter() - t0
        r = dict(np.load(out))
    return r, total


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default="4x2,8x3", help="comma list of n x p (m = 2)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=1000, help="jax-sysid L-BFGS evaluations")
    ap.add_argument("--noise", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    py = ensure_venv()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, {platform.platform()}")
    print(f"locojax {locojax.__version__}, jax {jax.__version__} ({jax.default_backend()})")
    rows = []
    for i, case in enumerate(args.cases.split(",")):
        n, p = (int(v) for v in case.split("x"))
        data = make_case(args.seed + i, n, p, noise=args.noise)
        (u, y), (uv, yv) = data["train"], data["val"]
        est, res, first, warm, po_only = run_locojax(u, y, n, args.repeats)
        m0, m1 = est.model, res.model
        vaf_po = val_vaf(*(np.asarray(getattr(m0, k)) for k in "ABCD"), uv, yv)
        vaf_lj = val_vaf(*(np.asarray(getattr(m1, k)) for k in "ABCD"), uv, yv)
        js, js_total = run_jax_sysid(py, u, y, n, args.epochs, seeds=[0, 0])
        vaf_js = val_vaf(js["A"], js["B"], js["C"], js["D"], uv, yv)
        rows.append(
            dict(
                case=f"n={n} m=2 p={p}",
                vaf_po=vaf_po,
                vaf_lj=vaf_lj,
                vaf_js=vaf_js,
                lj_warm=warm,
                lj_compile=first - warm,
                po_only=po_only,
                steps=int(res.steps),
                js_cold=float(js["times"][0]),
                js_warm=float(js["times"][1]),
                rho_lj=float(np.max(np.abs(np.linalg.eigvals(np.asarray(m1.A))))),
                rho_js=float(np.max(np.abs(np.linalg.eigvals(js["A"])))),
            )
        )
        print(f"jax-sysid {js['version']} (jax {js['jax_version']}), subprocess total {js_total:.1f} s", flush=True)
    hdr = (
        f"{'case':<14} {'VAF po_moesp':>12} {'VAF locojax':>11} {'VAF jax-sysid':>13} "
        f"{'locojax warm s':>14} {'(po_moesp s)':>12} {'LM steps':>8} {'compile s':>9} "
        f"{'jax-sysid warm s':>16} {'(cold s)':>8} {'time ratio':>10} {'rho lj/js':>12}"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(
            f"{r['case']:<14} {r['vaf_po']:>12.3f} {r['vaf_lj']:>11.3f} {r['vaf_js']:>13.3f} "
            f"{r['lj_warm']:>14.3f} {r['po_only']:>12.3f} {r['steps']:>8d} {r['lj_compile']:>9.1f} "
            f"{r['js_warm']:>16.2f} {r['js_cold']:>8.2f} {r['js_warm'] / r['lj_warm']:>9.1f}x "
            f"{r['rho_lj']:>6.3f}/{r['rho_js']:.3f}"
        )
    print("time ratio = jax-sysid warm fit / locojax warm (po_moesp + refine); VAF on validation data, %.")


if __name__ == "__main__":
    main()
