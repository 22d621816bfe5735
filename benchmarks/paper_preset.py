"""Why the ``paper`` preset's held-out score swings: the stability projection of its PS.

Leave-one-out over CMU subject 07's six walks, as ``benchmarks/locomotion.py`` does, with
the ``paper`` preset three ways: as shipped (``stable_lstsq``'s default solver, SQP),
with the FISTA solver (the default before SQP), and with the bound tightened to
rho <= 0.99. Per fold it prints the held-out mean VAF, the VAF of PS alone (driven by
the held-out trial's absolute pelvis position, initial state fitted to its first 0.5 s,
as ``evaluate`` does) and, for every block whose shift-equation A was projected, the
unconstrained spectral radius, the residual increase of both solvers' projections and
how far apart their A matrices are.

    python benchmarks/paper_preset.py [--data DIR] [--cores 1] [--unbounded] [--folds 07_01 07_02]

``--unbounded`` runs the preset without the stability bound instead; ``--folds`` holds out
only the named trials.

The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217.
"""

import os

import _bench

CORES = _bench.pin(_bench.cores_arg())
if len(CORES) == 1:
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()

import argparse
import dataclasses

import numpy as np

import locojax._ident._po_moesp as _stability  # po_moesp's own reference to stable_lstsq, swapped below
from locojax import io
from locojax.datasets import cmu_data_dir, subject_07
from locojax.locomotion import PRESETS, evaluate, identify_locomotion
from locojax.locomotion import chain_vaf, path_features, ps_input, ps_target, trial_signals

_STABLE_LSTSQ = _stability.stable_lstsq  # po_moesp looks it up here at call time
PROJECTIONS = []


def _recording(solver):
    """stable_lstsq with ``solver``, recording both solvers' residual increase per call."""

    def wrapped(X, Y, max_radius=0.999, solver_=None):
        Xn, Yn = np.asarray(X), np.asarray(Y)
        A_ls = np.linalg.lstsq(Xn, Yn, rcond=None)[0]
        r_ls = np.linalg.norm(Xn @ A_ls - Yn) ** 2
        A = {s: np.asarray(_STABLE_LSTSQ(Xn, Yn, max_radius, solver=s).A) for s in ("sqp", "fista")}
        inc = {s: (np.linalg.norm(Xn @ a - Yn) ** 2 - r_ls) / r_ls for s, a in A.items()}
        PROJECTIONS.append((Xn.shape[1], float(np.abs(np.linalg.eigvals(A_ls)).max()), inc,
                            float(np.linalg.norm(A["sqp"] - A["fista"]) / np.linalg.norm(A["fista"]))))
        return _STABLE_LSTSQ(X, Y, max_radius, solver=solver)

    return wrapped


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=None, help="CMU data directory (default: ../shared/data/cmu)")
    ap.add_argument("--cores", default="0", help="CPU ids to pin to, comma list, or 'all' (default 0)")
    ap.add_argument("--unbounded", action="store_true", help="only the preset without the stability bound")
    ap.add_argument("--folds", nargs="+", default=None, help="held-out trials (default: all six)")
    args = ap.parse_args(argv)
    print(_bench.header("paper preset, leave-one-out over subject 07: the stability projection", ["jax", "numpy"]))
    asf, amcs = subject_07(cmu_data_dir(args.data))
    motions, names = [io.read_amc(a, asf) for a in amcs], [a.stem for a in amcs]
    base = PRESETS["paper"]
    variants = [("sqp (default)", base, "sqp"), ("fista", base, "fista"),
                ("sqp, rho <= 0.99", dataclasses.replace(base, max_radius=0.99), "sqp")]
    if args.unbounded:
        variants = [("no stability bound", dataclasses.replace(base, stable=False), "sqp")]
    print("\n| variant | held out | mean VAF % | S1..S5 VAF % | PS alone VAF % | PS rho | projected blocks: n, rho_ls, increase sqp / fista %, |A_sqp - A_fista| / |A| |")
    print("|---|---|---|---|---|---|---|")
    for label, preset, solver in variants:
        _stability.stable_lstsq = _recording(solver)
        means = []
        for k in range(len(motions)):
            if args.folds and names[k] not in args.folds:
                continue
            PROJECTIONS.clear()
            model = identify_locomotion([m for j, m in enumerate(motions) if j != k], preset=preset)
            r = evaluate(model, [motions[k]]).to_dict()
            t = trial_signals(motions[k], model.spec)
            n_fit = int(round(0.5 * t.fps))
            u = np.asarray(ps_input(preset, t.full, path_features(preset, t.phase, t.speed, t.turn)))
            y = np.asarray(ps_target(preset, t.pelvis_R, t.psi))
            ps_vaf = chain_vaf(y[n_fit:], np.asarray(model.ps.run(u, model.ps.initial_state(u[:n_fit], y[:n_fit])))[n_fit:])
            rho = float(np.abs(np.linalg.eigvals(np.asarray(model.ps.model.A))).max())
            proj = "; ".join(f"{n}, {rl:.4f}, {100 * i['sqp']:.4f} / {100 * i['fista']:.4f}, {d:.1e}" for n, rl, i, d in PROJECTIONS)
            means.append(r["mean_vaf"])
            print(f"| {label} | {names[k]} | {r['mean_vaf']:.1f} | " + " / ".join(f"{v:.0f}" for v in r["chains"].values())
                  + f" | {ps_vaf:.0f} | {rho:.4f} | {proj} |", flush=True)
        print(f"| {label} | **mean** | **{np.mean(means):.1f}** | | | | |", flush=True)
    _stability.stable_lstsq = _STABLE_LSTSQ
    print(f"\n# load avg at end {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
