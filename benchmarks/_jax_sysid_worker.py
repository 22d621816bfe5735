"""jax-sysid side of benchmarks/refine.py; runs inside jax-sysid's own venv (it pins old jax).

Usage: python _jax_sysid_worker.py IN.npz OUT.npz
IN holds u (T, m), y (T, p), nx, lbfgs_epochs, seeds. OUT gets A, B, C, D (in the
data's units) of the best seed, and the wall time of each fit (the first includes
jax-sysid's jit compilation).
"""

import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

from importlib.metadata import version  # noqa: E402

import numpy as np  # noqa: E402
from jax_sysid.models import LinearModel  # noqa: E402


def main(inp, out):
    d = np.load(inp)
    u, y = d["u"], d["y"]
    nx, epochs = int(d["nx"]), int(d["lbfgs_epochs"])
    seeds = [int(s) for s in d["seeds"]]
    # Scale (no centring: the benchmark signals are zero-mean) as jax-sysid's examples do.
    su, sy = u.std(axis=0), y.std(axis=0)
    us, ys = u / su, y / sy
    times, fits = [], []
    for seed in seeds:
        t0 = time.perf_counter()
        model = LinearModel(nx, y.shape[1], u.shape[1], feedthrough=True, seed=seed)
        model.loss(rho_x0=1e-3, rho_th=1e-2)  # jax-sysid's documented defaults
        model.optimization(lbfgs_epochs=epochs, iprint=-1)
        model.fit(ys, us)
        A, B, C, D = (np.asarray(p) for p in model.params)
        times.append(time.perf_counter() - t0)
        yhat, _ = model.predict(model.x0, us)
        fits.append(float(np.sum((np.asarray(yhat) - ys) ** 2)))
        if seed == seeds[0]:
            best = (A, B, C, D)
        elif fits[-1] == min(fits):
            best = (A, B, C, D)
    A, B, C, D = best
    np.savez(
        out,
        A=A,
        B=B / su[None, :],
        C=C * sy[:, None],
        D=D * sy[:, None] / su[None, :],
        times=np.asarray(times),
        train_sse_scaled=np.asarray(fits),
        version=np.asarray(version("jax-sysid")),
        jax_version=np.asarray(jax.__version__),
    )


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
