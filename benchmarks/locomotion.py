"""Held-out accuracy and identification speed of the locomotion model (issue 5).

Protocol: leave-one-out over subject 07's six walks. For each held-out trial a model is
identified from the other five; the held-out trial's real pelvis path drives it through
PS exactly as in synthesis, initial states are fitted to its first 0.5 s and errors are
counted on the rest (``locojax.locomotion.evaluate``). Reported per preset: mean VAF,
per-chain VAF, foot skate (synthesised vs the recordings measured the same way), path
error, stability, and the warm time to identify a model from four trials.

    python benchmarks/locomotion.py [--data DIR] [--presets paper heading] [--refine] [--stability] [--ceiling]

``--stability`` also identifies every fold without the stability constraint and reports
which chain models came out with spectral radius above the bound, and the held-out VAF
with and without the constraint (issue 3's question on the locomotion chains).

``--ceiling`` asks how much of the recorded joint angles a stride phase can explain at
all: per chain, the joint angles are regressed (least squares, no dynamics) on
[1, cos k phi, sin k phi], k = 1..harmonics, with phi the path's stride phase
(``gait_phase``, as the heading preset uses), alone and with extra path features
(speed; the zig-zag about the main path and its rate; the vertical bob's phase), scored
like ``evaluate`` (VAF after the first 0.5 s). "in-sample" fits each trial's own
coefficients: the best any model driven by those features alone can do on the trial.
"leave-one-out" fits them on the other five trials: a static map from path to pose.

The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217.
"""

import argparse
import dataclasses
import platform
import statistics
import sys
import time

import jax
import numpy as np

import locojax
from locojax import io
from locojax._datasets import CMU_ACKNOWLEDGEMENT, cmu_data_dir, subject_07
from locojax import chains as _chains
from locojax.locomotion import PRESETS, evaluate, identify_locomotion
from locojax.locomotion._features import to_heading_frame as _to_heading_frame
from locojax.locomotion._identify import trial_signals as _trial
from locojax.locomotion import chain_vaf
from locojax.locomotion._paths import gait_phase, phase_features


def load_trials(data):
    asf, amcs = subject_07(data)
    return [io.read_amc(a, asf) for a in amcs], [a.stem for a in amcs]


def loo(motions, names, preset, refine):
    rows = []
    for k in range(len(motions)):
        train = [m for j, m in enumerate(motions) if j != k]
        model = identify_locomotion(train, preset=preset, refine=refine)
        r = evaluate(model, [motions[k]])
        rows.append((names[k], r))
    return rows


def _feature_sets(trials):
    """Named static regressors per trial: stride-phase harmonics, alone and with extras
    that a path also gives (speed, the zig-zag and its rate, the vertical bob's phase)."""
    fps = trials[0].fps
    sway = [np.asarray(_to_heading_frame(t.full - t.main, t.psi)) for t in trials]
    phases = [np.asarray(gait_phase(z[:, 1], fps)) for z in sway]
    speeds = [np.linalg.norm(np.gradient(t.main[:, [0, 2]], axis=0), axis=1) * fps for t in trials]
    mu, sd = np.mean(np.concatenate(speeds)), np.std(np.concatenate(speeds))

    def harmonics(i, h):
        return [np.ones((len(phases[i]), 1)), np.asarray(phase_features(phases[i], h))]

    def zigzag(i):
        z = sway[i] - sway[i].mean(axis=0)
        return [z, np.gradient(z, axis=0) * fps]

    def bob(i):  # the pelvis rises and falls twice per stride
        return [np.asarray(phase_features(gait_phase(sway[i][:, 2], fps, (1.0, 4.0)), 2))]

    sets = {f"{h} harmonics": lambda i, h=h: harmonics(i, h) for h in (3, 6, 10)}
    sets["3 harmonics + speed"] = lambda i: harmonics(i, 3) + [((speeds[i] - mu) / sd)[:, None]]
    sets["3 harmonics + zig-zag and its rate"] = lambda i: harmonics(i, 3) + zigzag(i)
    sets["3 harmonics + vertical-bob phase"] = lambda i: harmonics(i, 3) + bob(i)
    return {name: [np.concatenate(make(i), axis=1) for i in range(len(trials))] for name, make in sets.items()}


def phase_ceiling(motions, fit_seconds=0.5):
    """Rows (features, fit, per-chain VAF, mean) of static least-squares regressions of
    each chain's joint angles on path-derived features (no dynamics)."""
    spec = _chains.detect_chain_spec(motions[0].skeleton)
    trials = [_trial(m, spec) for m in motions]
    n_fit = int(round(fit_seconds * trials[0].fps))
    rows = []
    for name, F in _feature_sets(trials).items():
        vaf = {"in-sample": np.zeros((len(trials), 5)), "leave-one-out": np.zeros((len(trials), 5))}
        for k in range(5):
            for i, t in enumerate(trials):
                y = t.chains[k]
                own = np.linalg.lstsq(F[i], y, rcond=None)[0]
                vaf["in-sample"][i, k] = chain_vaf(y[n_fit:], (F[i] @ own)[n_fit:])
                others = [j for j in range(len(trials)) if j != i]
                coef = np.linalg.lstsq(
                    np.concatenate([F[j] for j in others]), np.concatenate([trials[j].chains[k] for j in others]), rcond=None
                )[0]
                vaf["leave-one-out"][i, k] = chain_vaf(y[n_fit:], (F[i] @ coef)[n_fit:])
        rows += [(name, kind, v.mean(axis=0), float(v.mean())) for kind, v in vaf.items()]
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=None, help="CMU data directory (default: ../shared/data/cmu)")
    ap.add_argument("--presets", nargs="+", default=["paper", "heading"])
    ap.add_argument("--refine", action="store_true", help="also report refined models")
    ap.add_argument("--stability", action="store_true", help="also identify without the stability constraint")
    ap.add_argument("--ceiling", action="store_true", help="also report the static stride-phase regression ceiling")
    args = ap.parse_args(argv)
    data = cmu_data_dir(args.data)
    if data is None:
        sys.exit("CMU data not found: pass --data or set LOCOJAX_CMU_DATA")
    motions, names = load_trials(data)
    print(f"# locojax {locojax.__version__}, jax {jax.__version__}, {platform.machine()}, {platform.python_version()}")
    print(f"# {CMU_ACKNOWLEDGEMENT}")
    presets = [PRESETS[p] for p in args.presets]
    if args.stability:
        presets += [dataclasses.replace(PRESETS[p], name=f"{p} (unconstrained)", stable=False) for p in args.presets]
    variants = [(p, False) for p in presets] + ([(p, True) for p in presets[: len(args.presets)]] if args.refine else [])
    print("\n## Leave-one-out over subject 07 (VAF %, total-variance form; x0 from the first 0.5 s)\n")
    print("| preset | refine | mean VAF | S1 | S2 | S3 | S4 | S5 | foot skate (rec.) | path error m | stable |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for preset, refine in variants:
        rows = loo(motions, names, preset, refine)
        ch = {c: np.mean([r["chains"][c] for _, r in rows]) for c in ("S1", "S2", "S3", "S4", "S5")}
        mean = np.mean([r["mean_vaf"] for _, r in rows])
        fs = np.mean([r["foot_skate"] for _, r in rows])
        fr = np.mean([r["foot_skate_recorded"] for _, r in rows])
        pe = np.mean([r["path_error"] for _, r in rows])
        st = all(r["stable"] for _, r in rows)
        unstable = sorted({k for _, r in rows for k, v in r["spectral_radius"].items() if k != "oscillation" and v >= 0.999})
        print(
            f"| {preset.name} | {'yes' if refine else 'no'} | {mean:.1f} | "
            + " | ".join(f"{ch[c]:.1f}" for c in ch)
            + f" | {100 * fs:.1f} % ({100 * fr:.1f} %) | {pe:.3f} | {st} |"
        )
        if not preset.stable:
            print(f"|  | models with spectral radius >= 0.999 in some fold: {', '.join(unstable) or 'none'} |||||||||")
        per_trial = ", ".join(f"{n} {r['mean_vaf']:.1f}" for n, r in rows)
        print(f"|  | per held-out trial: {per_trial} |||||||||")

    if args.ceiling:
        print("\n## What path features explain without dynamics (static least squares, VAF %)\n")
        print("| features | fit | mean VAF | S1 | S2 | S3 | S4 | S5 |")
        print("|---|---|---|---|---|---|---|---|")
        for name, kind, per_chain, mean in phase_ceiling(motions):
            print(f"| {name} | {kind} | {mean:.1f} | " + " | ".join(f"{v:.1f}" for v in per_chain) + " |")

    print("\n## Identification time, four trials, warm (median of 5)\n")
    print("| preset | refine | compile+first s | warm median s |")
    print("|---|---|---|---|")
    for preset, refine in variants[: len(args.presets)] + [v for v in variants if v[1]][:1]:
        t0 = time.perf_counter()
        identify_locomotion(motions[:4], preset=preset, refine=refine)
        first = time.perf_counter() - t0
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            model = identify_locomotion(motions[:4], preset=preset, refine=refine)
            jax.block_until_ready(model.chains[0].model.A)
            times.append(time.perf_counter() - t0)
        print(f"| {preset.name} | {'yes' if refine else 'no'} | {first:.2f} | {statistics.median(times):.3f} |")


if __name__ == "__main__":
    main()
