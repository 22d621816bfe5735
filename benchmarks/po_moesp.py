"""PO-MOESP: locojax beside SLICOT (ctrlsys), SIPPY, nfoursid, PSID and python-control.

Same data, order and horizon for every method: a random stable system with n = 8,
m = 3, p = 12, white-noise inputs, white output noise (10% of the output RMS), horizon
(block rows) 10. Time = warm median of the identification call (compile time of
locojax reported separately, = first call minus the warm median). VAF = mean
per-channel VAF (%) of the simulated output on a separate validation record (5,000
samples), with x0 fitted by locojax.estimate_x0 for every method alike.

Threads: the process is pinned with ``os.sched_setaffinity`` to ``--cores`` (default CPU
0) before numpy and jax start their thread pools, so every method, SLICOT's OpenBLAS
calls and locojax's XLA client alike, runs on the same core(s); BLAS thread counts are
set to the number of pinned cores, and on one core XLA's Eigen pool is switched off
(``--xla_cpu_multi_thread_eigen=false``). Repeats are interleaved: each round calls
every method once, so a burst of load on a shared machine hits all of them.

locojax runs twice: ``po_moesp`` on the numpy arrays (concrete data: numpy/LAPACK on the
host) and ``jax.jit(po_moesp)`` (traced data: the JAX kernels, XLA dots for the Gram).

SLICOT is called through ctrlsys (a C port of SLICOT): IB01AD (MOESP, Cholesky of the
correlation matrix, one batch) then IB01BD with JOB='A', JOBCK='N': A, C by MOESP and
B, D by the combined method, no noise covariances and no Kalman gain (no Riccati
solve), which is what locojax.po_moesp computes.

    python benchmarks/po_moesp.py            # N = 2e3, 2e4, 2e5, 1e6
    python benchmarks/po_moesp.py --quick    # N = 2e3, 2e4 only, fewer repeats
"""

import argparse
import os
import sys

import _bench

_parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
_parser.add_argument("--quick", action="store_true", help="N = 2,000 and 20,000 only, fewer repeats")
_parser.add_argument("--cores", default="0", help="CPU ids to pin to, comma list, or 'all' (default 0)")
_parser.add_argument("--sizes", type=str, default=None, help="comma-separated N list (overrides)")
ARGS = _parser.parse_args()

CORES = _bench.pin(ARGS.cores)
if len(CORES) == 1:
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()

import time
import warnings

import numpy as np

import jax
import jax.numpy as jnp

import locojax
from locojax.metrics import vaf

N_STATES, N_IN, N_OUT, HORIZON = 8, 3, 12, 10
N_VALID = 5000
NOISE = 0.1


def make_system(seed=0):
    rng = np.random.default_rng(seed)
    # Real and complex poles with moduli in [0.5, 0.95]: a well-conditioned but
    # non-trivial MIMO system.
    A = rng.standard_normal((N_STATES, N_STATES))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.standard_normal((N_STATES, N_IN))
    C = rng.standard_normal((N_OUT, N_STATES))
    D = 0.5 * rng.standard_normal((N_OUT, N_IN))
    return locojax.StateSpace(A, B, C, D)


def make_data(true, T, seed):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((T, N_IN))
    y = np.asarray(locojax.simulate(true, jnp.asarray(u)))
    y = y + NOISE * y.std(axis=0) * rng.standard_normal(y.shape)
    return u, y


def validation_vaf(abcd, u, y):
    A, B, C, D = (np.asarray(a, dtype=np.float64) for a in abcd)
    model = locojax.StateSpace(A, B, C, D)
    x0 = locojax.estimate_x0(model, u[:2000], y[:2000])
    return float(vaf(jnp.asarray(y), locojax.simulate(model, jnp.asarray(u), x0)))


# ---------------------------------------------------------------------- methods


def run_locojax(u, y):
    res = locojax.po_moesp(u, y, order=N_STATES, horizon=HORIZON)
    jax.block_until_ready(res)
    m = res.model
    return m.A, m.B, m.C, m.D


_JITTED = jax.jit(lambda u, y: locojax.po_moesp(u, y, order=N_STATES, horizon=HORIZON).model)


def run_locojax_jit(u, y):
    # The traced path (JAX kernels inside the caller's program); the host-to-device copy
    # of u, y is part of the timed call, as the host path's reading of them is.
    m = jax.block_until_ready(_JITTED(u, y))
    return m.A, m.B, m.C, m.D


def run_slicot(u, y):
    import ctrlsys

    T = u.shape[0]
    uf, yf = np.asfortranarray(u), np.asfortranarray(y)
    _, r, _, _, info = ctrlsys.ib01ad("M", "C", "N", "O", "N", "N", HORIZON, N_IN, N_OUT, uf, yf, 0.0, -1.0)
    if info != 0:
        raise RuntimeError(f"ib01ad info={info}")
    out = ctrlsys.ib01bd("C", "A", "N", HORIZON, N_STATES, N_IN, N_OUT, T, r, 0.0)
    if out[-1] != 0:
        raise RuntimeError(f"ib01bd info={out[-1]}")
    A, C, B, D = out[:4]
    return A, B, C, D


def run_sippy(u, y):
    from sippy_unipi import system_identification

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sys_id = system_identification(
            y.T, u.T, "MOESP", SS_f=HORIZON, SS_fixed_order=N_STATES, SS_D_required=True
        )
    return sys_id.A, sys_id.B, sys_id.C, sys_id.D


def run_nfoursid(u, y):
    import pandas as pd
    from nfoursid.nfoursid import NFourSID

    cols_u = [f"u{i}" for i in range(N_IN)]
    cols_y = [f"y{i}" for i in range(N_OUT)]
    df = pd.DataFrame(np.concatenate([u, y], axis=1), columns=cols_u + cols_y)
    nf = NFourSID(df, output_columns=cols_y, input_columns=cols_u, num_block_rows=HORIZON)
    nf.subspace_identification()
    ss, _ = nf.system_identification(rank=N_STATES)
    return ss.a, ss.b, ss.c, ss.d


def run_psid(u, y):
    from PSID import IPSID

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = IPSID(y, Z=None, U=u, nx=N_STATES, n1=0, i=HORIZON, remove_mean_Y=False, remove_mean_U=False)
    D = getattr(model, "D", None)
    if D is None or np.size(D) == 0:
        D = np.zeros((N_OUT, N_IN))
    return model.A, model.B, model.C, D


def run_control_era(u, y):
    # python-control has no subspace method: estimate 2*HORIZON+1 Markov parameters by
    # least squares (control.markov), then realise them by ERA
    # (control.eigensys_realization). A different (FIR + Hankel SVD) route to the same order.
    import control

    count = 2 * HORIZON + 1
    H = control.markov(y.T, u.T, count)  # (p, m, count): D, CB, CAB, ...
    sys_era, _ = control.eigensys_realization(H, N_STATES, HORIZON, HORIZON, dt=True)
    return sys_era.A, sys_era.B, sys_era.C, sys_era.D


# Largest N at which each peer is run (slower ones are skipped above it, with a note).
PEERS = [
    ("locojax", run_locojax, None),
    ("locojax, under jax.jit", run_locojax_jit, None),
    ("SLICOT (ctrlsys)", run_slicot, None),
    ("nfoursid", run_nfoursid, 2_000),  # forms N x N projections: >4 GB, minutes at N=20,000
    ("SIPPY MOESP", run_sippy, 20_000),
    ("PSID (IPSID)", run_psid, 20_000),
    ("python-control markov+ERA", run_control_era, 200_000),
]


PACKAGES = ["jax", "jaxlib", "equinox", "numpy", "scipy", "ctrlsys", "sippy-unipi", "nfoursid", "psid", "control"]
SLOW = ("nfoursid", "SIPPY", "PSID")  # 3 rounds at most


def main():
    sizes = [2_000, 20_000] if ARGS.quick else [2_000, 20_000, 200_000, 1_000_000]
    if ARGS.sizes:
        sizes = [int(s) for s in ARGS.sizes.split(",")]
    true = make_system()
    uv, yv = make_data(true, N_VALID, seed=99)
    print(
        _bench.header(
            f"PO-MOESP benchmark: n={N_STATES}, m={N_IN}, p={N_OUT}, horizon={HORIZON}, noise {NOISE:.0%} of output RMS",
            PACKAGES,
            [
                f"jax backend {jax.default_backend()}, x64 {jax.config.jax_enable_x64}",
                "locojax: po_moesp(u, y, order=8, horizon=10) on numpy arrays (host numpy/LAPACK path) "
                "and jax.jit of the same call (traced path, XLA kernels)",
                "SLICOT (ctrlsys, a C port of SLICOT): ib01ad('M','C','N','O','N','N', nobr=10, tol=-1) "
                "then ib01bd('C','A','N', ...): A, B, C, D only (no covariances, no Kalman gain)",
                "SIPPY: system_identification(..., 'MOESP', SS_f=10, SS_fixed_order=8, SS_D_required=True); "
                "nfoursid: NFourSID(num_block_rows=10).system_identification(rank=8); "
                "PSID: IPSID(nx=8, n1=0, i=10); python-control: markov(21) + eigensys_realization(8, 10, 10)",
            ],
        )
    )
    print()
    print(f"| {'N':>9} | {'method':<26} | {'time (s)':>9} | {'runs':>4} | {'vs SLICOT':>9} | {'VAF (%)':>8} | note |")
    print(f"|{'-' * 11}|{'-' * 28}|{'-' * 11}|{'-' * 6}|{'-' * 11}|{'-' * 10}|------|")
    for T in sizes:
        u, y = make_data(true, T, seed=T)
        repeats = 3 if T >= 200_000 else (5 if ARGS.quick else 9)
        fns, notes, outs = {}, {}, {}
        for name, fn, limit in PEERS:
            if limit is not None and T > limit:
                notes[name] = f"skipped above N={limit:,} (slow)"
                continue
            try:
                # Warm-up, for every method alike: locojax compiles, the peers import and fill caches.
                t0 = time.perf_counter()
                outs[name] = fn(u, y)
                first = time.perf_counter() - t0
            except Exception as exc:  # report, do not hide
                notes[name] = f"failed: {type(exc).__name__}: {str(exc)[:60]}"
                continue
            notes[name] = f"first call {first:.2f} s"
            fns[name] = lambda fn=fn, name=name: outs.__setitem__(name, fn(u, y))
        times = _bench.interleaved(fns, repeats, {n: min(3, repeats) for n in fns if n.startswith(SLOW)})
        med = {n: _bench.median(t) for n, t in times.items()}
        slicot_time = med.get("SLICOT (ctrlsys)")
        for name in [n for n in med if n.startswith("locojax")]:
            first = float(notes[name].split()[2])
            notes[name] = f"compile ~{max(first - med[name], 0.0):.2f} s (first call {first:.2f} s)"
        for name, _, _ in PEERS:
            t = med.get(name)
            v = validation_vaf(outs[name], uv, yv) if name in outs else None
            ratio = f"{t / slicot_time:.2f}x" if (t is not None and slicot_time) else "-"
            ts = f"{t:.4f}" if t is not None else "-"
            vs = f"{v:.3f}" if v is not None else "-"
            runs = len(times.get(name, []))
            print(f"| {T:>9,} | {name:<26} | {ts:>9} | {runs:>4} | {ratio:>9} | {vs:>8} | {notes[name]} |")
        sys.stdout.flush()
    print()
    print("time = median of interleaved warm runs; vs SLICOT = time / SLICOT time at the same N (below 1 = faster).")
    print(f"# load avg at end {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
