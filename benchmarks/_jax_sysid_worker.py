"""jax-sysid side of benchmarks/refine.py; runs inside jax-sysid's own venv (it pins old jax).

Usage: python _jax_sysid_worker.py CACHE_DIR

A long-lived server, so that its fits can be interleaved with locojax's: each line on
stdin names "IN.npz OUT.npz"; the worker fits, writes OUT and answers "ok" on stdout
(jax-sysid's own prints are captured). An empty line ends it.

IN holds u (T, m), y (T, p), nx, lbfgs_epochs, seed, record, optionally the start A, B,
C, D, x0 (data units) and the regularisation weights rho_x0, rho_th (default jax-sysid's). OUT gets A, B, C, D (data units), the fit's wall time, the
L-BFGS iteration count and the time of every L-BFGS iteration since the fit began; with
record=1 also every iterate (data units), so that the caller can score them.

jax-sysid's ``fit`` builds new jitted closures on every call, so each fit traces again
and, without a cache, compiles again. JAX's persistent compilation cache (CACHE_DIR,
every entry kept) turns the repeat compilations into cache loads; the tracing stays,
as it does for any user of ``fit``. The iteration times come from a callback wrapped
around the one jax-sysid installs (``lbfgs_callback``); it stores a timestamp (and, with
record=1, a host copy of the iterate) and then calls jax-sysid's.
"""

import contextlib
import io
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", sys.argv[1])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)

from importlib.metadata import version

import numpy as np
import jax_sysid._model as _jsm
from jax_sysid.models import LinearModel

_RECORD = {"t0": 0.0, "times": [], "iterates": [], "keep": False}
_orig_lbfgs_callback = _jsm.lbfgs_callback


def _recording_lbfgs_callback(iters, iprint, loss):
    cb, cb_final = _orig_lbfgs_callback(iters, iprint, loss)

    def recorded(z):
        _RECORD["times"].append(time.perf_counter() - _RECORD["t0"])
        if _RECORD["keep"]:
            _RECORD["iterates"].append([np.array(a) for a in z])
        if cb is not None:
            cb(z)

    return recorded, cb_final


_jsm.lbfgs_callback = _recording_lbfgs_callback


def fit(d):
    u, y = d["u"], d["y"]
    nx, epochs, seed = int(d["nx"]), int(d["lbfgs_epochs"]), int(d["seed"])
    # Scale (no centring: the benchmark signals are zero-mean) as jax-sysid's examples do.
    su, sy = u.std(axis=0), y.std(axis=0)
    us, ys = u / su, y / sy
    ss, x0 = None, None
    if "A" in d:  # the same start as locojax, in scaled units
        ss = [d["A"], d["B"] * su[None, :], d["C"] / sy[:, None], d["D"] * su[None, :] / sy[:, None]]
        x0 = d["x0"]
    _RECORD.update(times=[], iterates=[], keep=bool(d["record"]))
    log = io.StringIO()
    _RECORD["t0"] = t0 = time.perf_counter()
    with contextlib.redirect_stdout(log):
        model = LinearModel(nx, y.shape[1], u.shape[1], feedthrough=True, seed=seed, ss=ss, x0=x0)
        model.loss(rho_x0=float(d.get("rho_x0", 1e-3)), rho_th=float(d.get("rho_th", 1e-2)))  # defaults: jax-sysid's
        model.optimization(lbfgs_epochs=epochs, iprint=-1)
        model.fit(ys, us)
        A, B, C, D = (np.asarray(p) for p in model.params)
    wall = time.perf_counter() - t0
    iters = [int(w) for w in log.getvalue().split() if w.isdigit()]

    def unscale(B, C, D):
        return B / su[None, :], C * sy[:, None], D * sy[:, None] / su[None, :]

    out = dict(A=A, wall=wall, iterations=iters[-1] if iters else -1, iter_times=np.asarray(_RECORD["times"]))
    out["B"], out["C"], out["D"] = unscale(B, C, D)
    if _RECORD["iterates"]:
        its = _RECORD["iterates"]
        out["it_A"] = np.stack([z[0] for z in its])
        b, c, dd = zip(*(unscale(z[1], z[2], z[3]) for z in its))
        out["it_B"], out["it_C"], out["it_D"] = np.stack(b), np.stack(c), np.stack(dd)
    return out


def main():
    meta = dict(version=np.asarray(version("jax-sysid")), jax_version=np.asarray(jax.__version__))
    for line in sys.stdin:
        line = line.strip()
        if not line:
            break
        inp, outp = line.split()
        np.savez(outp, **fit(dict(np.load(inp))), **meta)
        sys.stdout.write("ok\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
