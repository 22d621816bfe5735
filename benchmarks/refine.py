"""Output-error refinement: locojax (PO-MOESP start + refine) beside jax-sysid (L-BFGS).

Data: random stable systems (n states, m = 2 inputs, p outputs), white-noise input,
N = 2000 training and N = 2000 validation samples, coloured output noise (AR(1),
pole 0.9) at ``--noise`` times the output standard deviation.

- locojax: ``po_moesp(u, y, n, stable=True)`` then ``refine`` (Levenberg-Marquardt,
  stability bound 0.999). Compile time (first call minus warm median) reported apart;
  warm time is the median of ``--repeats`` calls of po_moesp + refine.
- jax-sysid (Bemporad): ``LinearModel(nx, ny, nu, feedthrough=True)``, its default
  regularisation (rho_x0=1e-3, rho_th=1e-2) and L-BFGS-B settings (memory 10, tol
  1e-16), ``--epochs`` function evaluations at most, on signals scaled by their standard
  deviation as in its examples; two rows: from its default start (A = 0.5 I, small
  random B, C, D = 0, x0 = 0) and from the same PO-MOESP estimate and least-squares
  x0 that locojax's refine starts from (``ss=``, ``x0=``); a third row starts there too
  with no regularisation (rho_x0 = rho_th = 0), i.e. locojax's objective (mean squared
  simulation error of the scaled outputs, x0 free). It pins an old jax, so it runs
  in its own venv (created on first use at ``$LOCOJAX_JAX_SYSID_VENV``, default
  /tmp/venv-jax-sysid, never inside the repo), in one long-lived subprocess
  (``_jax_sysid_worker.py``) so that its fits interleave with locojax's.
- Warm, both sides: jax-sysid's ``fit`` builds new jitted closures on every call, so
  every fit traces again; the worker keeps JAX's persistent compilation cache (a fresh
  directory per run), so that after the first fit no fit compiles again. Its warm time
  is the median of ``--repeats`` fits (a fresh model each, same data); the time to its
  first L-BFGS iteration (tracing, cache load, set-up) and the time per iteration are
  reported too. The PO-MOESP-start row adds locojax's po_moesp time to jax-sysid's.
- Repeats are interleaved: each round runs locojax once and each jax-sysid row once.
- Time to equal VAF: jax-sysid's iterates (recorded by a callback, one fit per start)
  are scored on the validation data; the first whose VAF reaches locojax's refined
  VAF minus ``--vaf-tol`` gives the iteration, and its median time since the start of
  the fit over the timed repeats is reported ("not reached" otherwise); likewise the
  time to jax-sysid's own final VAF (where it has converged for practical purposes).
- Threads: the process is pinned with ``os.sched_setaffinity`` to ``--cores`` (default CPU
  0); the jax-sysid subprocess inherits the affinity, BLAS thread counts and, on one core,
  ``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false``.

Both models are scored by the same code here: validation VAF (mean over outputs, %)
against the measured validation output, with the validation initial state estimated by
least squares (``locojax.estimate_x0``, method.md eq. 16) for both.

Run: /work/venv/bin/python benchmarks/refine.py [--cases 4x2,8x3] [--repeats 5]
"""

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import _bench

CORES = _bench.pin(_bench.cores_arg())
if len(CORES) == 1:
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

import locojax
from locojax.metrics import vaf

NOREG = {"rho_x0": 0.0, "rho_th": 0.0}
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


@jax.jit
def _val_vaf(A, B, C, D, u, y):
    model = locojax.StateSpace(A, B, C, D)
    x0 = locojax.estimate_x0(model, u, y)
    return vaf(y, locojax.simulate(model, u, x0))


def val_vaf(A, B, C, D, u, y):
    """VAF (%) mean over outputs, validation x0 by least squares (eq. 16)."""
    f = lambda a: jnp.asarray(a, jnp.float64)
    return float(_val_vaf(f(A), f(B), f(C), f(D), f(u), f(y)))


def locojax_once(u, y, n):
    est = locojax.po_moesp(u, y, n, stable=True)
    res = locojax.refine(est.model, u, y, throw=False)
    jax.block_until_ready((est, res))
    return est, res


class JaxSysid:
    """The jax-sysid worker subprocess: one fit per call."""

    def __init__(self, py, tmp):
        self.tmp = pathlib.Path(tmp)
        self.k = 0
        self.proc = subprocess.Popen(
            [str(py), str(HERE / "_jax_sysid_worker.py"), str(self.tmp / "jax-cache")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )

    def fit(self, u, y, n, epochs, start=None, record=False, seed=0, **weights):
        self.k += 1
        inp, out = self.tmp / f"in{self.k}.npz", self.tmp / f"out{self.k}.npz"
        np.savez(inp, u=u, y=y, nx=n, lbfgs_epochs=epochs, seed=seed, record=int(record), **(start or {}), **weights)
        self.proc.stdin.write(f"{inp} {out}\n")
        self.proc.stdin.flush()
        if self.proc.stdout.readline().strip() != "ok":
            raise RuntimeError("jax-sysid worker failed (its stderr is above)")
        return dict(np.load(out))

    def close(self):
        self.proc.stdin.write("\n")
        self.proc.stdin.flush()
        self.proc.wait()


def first_reaching(fit, uv, yv, target):
    """Index of the first recorded iterate with validation VAF >= target, or None."""
    for k in range(fit["it_A"].shape[0]):
        if val_vaf(fit["it_A"][k], fit["it_B"][k], fit["it_C"][k], fit["it_D"][k], uv, yv) >= target:
            return k
    return None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", default="4x2,8x3", help="comma list of n x p (m = 2)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=1000, help="jax-sysid L-BFGS evaluations")
    ap.add_argument("--noise", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--vaf-tol", type=float, default=0.01, help="time to equal VAF: within this many points")
    ap.add_argument("--cores", default="0", help="CPU ids to pin to, comma list, or 'all' (default 0)")
    args = ap.parse_args()
    py = ensure_venv()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        js = JaxSysid(py, tmp)
        meta = None
        for i, case in enumerate(args.cases.split(",")):
            n, p = (int(v) for v in case.split("x"))
            data = make_case(args.seed + i, n, p, noise=args.noise)
            (u, y), (uv, yv) = data["train"], data["val"]
            t0 = time.perf_counter()
            est, res = locojax_once(u, y, n)
            lj_first = time.perf_counter() - t0
            m0, m1 = est.model, res.model
            x0_po = np.asarray(locojax.estimate_x0(m0, jnp.asarray(u), jnp.asarray(y)))
            start = {k: np.asarray(getattr(m0, k)) for k in "ABCD"} | {"x0": x0_po}
            # Cold and recorded fits, one per start; they also fill the compilation cache.
            t0 = time.perf_counter()
            cold = js.fit(u, y, n, args.epochs, record=True)
            js_cold = time.perf_counter() - t0
            rows_js = {"default": {}, "po_moesp": {"start": start}, "po_moesp_noreg": {"start": start, **NOREG}}
            rec = {"default": cold} | {k: js.fit(u, y, n, args.epochs, record=True, **kw) for k, kw in rows_js.items() if k != "default"}
            meta = (str(cold["version"]), str(cold["jax_version"]))
            lj_t, po_t, js_t = [], [], {k: [] for k in rows_js}
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                jax.block_until_ready(locojax.po_moesp(u, y, n, stable=True))
                po_t.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                locojax_once(u, y, n)
                lj_t.append(time.perf_counter() - t0)
                for name in js_t:
                    js_t[name].append(js.fit(u, y, n, args.epochs, **rows_js[name]))
            vaf_po = val_vaf(*(np.asarray(getattr(m0, k)) for k in "ABCD"), uv, yv)
            vaf_lj = val_vaf(*(np.asarray(getattr(m1, k)) for k in "ABCD"), uv, yv)
            row = dict(
                case=f"n={n} m=2 p={p}",
                vaf_po=vaf_po,
                vaf_lj=vaf_lj,
                lj_warm=_bench.median(lj_t),
                lj_compile=lj_first - _bench.median(lj_t),
                po_only=_bench.median(po_t),
                steps=int(res.stats["num_steps"]),
                lj_result="converged" if res.status == optx.RESULTS.successful else "stopped",
                rho_lj=float(np.max(np.abs(np.linalg.eigvals(np.asarray(m1.A))))),
                js_cold=js_cold,
                js={},
            )
            for name, fits in js_t.items():
                f = fits[-1]
                vaf_js = val_vaf(f["A"], f["B"], f["C"], f["D"], uv, yv)
                k = first_reaching(rec[name], uv, yv, vaf_lj - args.vaf_tol)
                k_own = first_reaching(rec[name], uv, yv, vaf_js - args.vaf_tol)
                extra = row["po_only"] if name != "default" else 0.0
                row["js"][name] = dict(
                    vaf=vaf_js,
                    warm=_bench.median([g["wall"] for g in fits]) + extra,
                    runs=len(fits),
                    iterations=int(f["iterations"]),
                    setup=_bench.median([g["iter_times"][0] for g in fits if len(g["iter_times"])]),
                    per_iter=_bench.median(
                        [(g["iter_times"][-1] - g["iter_times"][0]) / (len(g["iter_times"]) - 1) for g in fits if len(g["iter_times"]) > 1]
                    ),
                    to_vaf=None if k is None else _bench.median([g["iter_times"][k] for g in fits]) + extra,
                    to_vaf_iter=k,
                    to_own=None if k_own is None else _bench.median([g["iter_times"][k_own] for g in fits]) + extra,
                    to_own_iter=k_own,
                    rho=float(np.max(np.abs(np.linalg.eigvals(f["A"])))),
                )
            rows.append(row)
            print(f"# case {row['case']} done", flush=True)
        js.close()
    print(
        _bench.header(
            "Output-error refinement: locojax po_moesp + refine beside jax-sysid L-BFGS-B",
            ["jax", "jaxlib", "equinox", "optimistix", "numpy"],
            [
                f"locojax {locojax.__version__}, jax {jax.__version__} ({jax.default_backend()}), x64 {jax.config.jax_enable_x64}",
                f"jax-sysid {meta[0]} (jax {meta[1]}) in {VENV}, one subprocess, persistent compilation cache on; "
                f"LinearModel(feedthrough=True), loss(rho_x0=1e-3, rho_th=1e-2), optimization(lbfgs_epochs={args.epochs}, "
                "memory=10, lbfgs_tol=1e-16 (its defaults))",
                f"N = 2000 train / 2000 validation, noise {args.noise} x output std (AR(1) 0.9); "
                f"{args.repeats} interleaved rounds; time to equal VAF within {args.vaf_tol} points",
            ],
        )
    )
    print()
    print("| case | method | VAF val. % | warm s (median) | runs | ratio vs locojax | time to locojax's VAF s | "
          "time to own final VAF s | iterations | first iteration at s | s / iteration | cold s | rho(A) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | PO-MOESP (locojax, stable) | {r['vaf_po']:.2f} | {r['po_only']:.3f} | {args.repeats} | | | | | | | | |")
        print(
            f"| {r['case']} | locojax po_moesp + refine | {r['vaf_lj']:.2f} | {r['lj_warm']:.3f} | {args.repeats} | 1 | "
            f"{r['lj_warm']:.3f} | {r['lj_warm']:.3f} | {r['steps']} LM steps ({r['lj_result']}) | | | {r['lj_compile'] + r['lj_warm']:.1f} "
            f"(compile ~{r['lj_compile']:.1f}) | {r['rho_lj']:.4f} |"
        )
        labels = {
            "default": "jax-sysid, default start",
            "po_moesp": "jax-sysid, PO-MOESP start (+ po_moesp)",
            "po_moesp_noreg": "jax-sysid, PO-MOESP start, rho_x0 = rho_th = 0 (+ po_moesp)",
        }
        for name, label in labels.items():
            j = r["js"][name]
            tv = "not reached" if j["to_vaf"] is None else f"{j['to_vaf']:.3f} (iteration {j['to_vaf_iter'] + 1}; {j['to_vaf'] / r['lj_warm']:.1f}x)"
            to = "-" if j["to_own"] is None else f"{j['to_own']:.3f} (iteration {j['to_own_iter'] + 1})"
            cold = f"{r['js_cold']:.2f}" if name == "default" else ""
            print(
                f"| {r['case']} | {label} | {j['vaf']:.2f} | {j['warm']:.3f} | {j['runs']} | {j['warm'] / r['lj_warm']:.1f}x | "
                f"{tv} | {to} | {j['iterations']} | {j['setup']:.3f} | {1e3 * j['per_iter']:.2f} ms | {cold} | {j['rho']:.4f} |"
            )
    print("\nratio = jax-sysid warm fit / locojax warm (po_moesp + refine); VAF on validation data, %.")
    print(f"# load avg at end {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
