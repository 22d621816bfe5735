"""Held-out accuracy and identification speed of the locomotion model.

Protocol: leave-one-out over subject 07's six walks. For each held-out trial a model is
identified from the other five; the held-out trial's real pelvis path drives it through
PS exactly as in synthesis, initial states are fitted to its first 0.5 s and errors are
counted on the rest (``locojax.locomotion.evaluate``). Reported per preset: mean VAF,
per-chain VAF, foot skate (synthesised vs the recordings measured the same way), path
error, stability, and the time to identify a model from four trials, cold (the first
call in a fresh process: tracing and compilation included, no persistent compilation
cache) and warm (median of 5 later calls, each waited on with ``block_until_ready`` over
every leaf of the model).

The presets' model orders were chosen on these same six walks, so the leave-one-out
figure is optimistic. ``--subject16`` (on by default) also scores a model identified from
all six subject-07 walks on another person, subject 16: straight walks (16_15, 16_16,
16_31, 16_47) and, apart, faster walks and walks that veer or turn, which no training
walk shows. Nothing about subject 16 was used to choose anything.

Threads: pinned with ``os.sched_setaffinity`` to ``--cores`` (default CPU 0); on one core
``XLA_FLAGS=--xla_cpu_multi_thread_eigen=false``.

    python benchmarks/locomotion.py [--data DIR] [--presets paper heading] [--refine] [--stability] [--ceiling]
        [--no-subject16] [--no-loo] [--cores 0]

``--stability`` also identifies every fold without the stability constraint and reports
which chain models came out with spectral radius above the bound, and the held-out VAF
with and without the constraint (does the stability bound cost held-out accuracy?).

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

import os

import _bench

CORES = _bench.pin(_bench.cores_arg())
if len(CORES) == 1:
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()

import argparse
import dataclasses
import pathlib
import statistics
import subprocess
import sys
import time

import jax
import numpy as np

import locojax
from locojax.locomotion import chains as _chains
from locojax import io
from locojax.datasets import CMU_ACKNOWLEDGEMENT, cmu_data_dir, subject_07
from locojax.locomotion import (
    PRESETS,
    chain_vaf,
    evaluate,
    gait_phase,
    heading_from_path,
    identify_locomotion,
    phase_features,
    split_path,
)

SUBJECT_16 = {
    "straight walks": ["16_15", "16_16", "16_31", "16_47"],
    "fast, slow-stop, veer and turn walks": ["16_21", "16_33", "16_11", "16_32", "16_13", "16_23", "16_26",
                                             "16_17", "16_19", "16_27", "16_30"],
}


@dataclasses.dataclass
class Trial:
    main: np.ndarray  # (T, 3) low-pass pelvis path, m
    full: np.ndarray  # (T, 3) recorded pelvis path, m
    psi: np.ndarray  # (T,) heading of the main path
    chains: tuple  # five (T, 3k) exp-map arrays
    fps: float


def trial(motion, spec) -> Trial:
    data = _chains.motion_to_chains(motion, spec)
    fps = 1.0 / data.frame_time
    full = np.asarray(data.pelvis_position, np.float64)
    main, _ = split_path(full, fps)
    return Trial(np.asarray(main), full, np.asarray(heading_from_path(main)), tuple(np.asarray(c) for c in data.chains), fps)


def to_heading_frame(vectors, psi):
    """World vectors (T, 3) -> (forward, left, up) components for heading psi."""
    s, c = np.sin(psi), np.cos(psi)
    return np.stack([vectors[:, 0] * s + vectors[:, 2] * c, vectors[:, 0] * c - vectors[:, 2] * s, vectors[:, 1]], axis=1)


def load_trials(data):
    asf, amcs = subject_07(data)
    return [io.read_amc(a, asf) for a in amcs], [a.stem for a in amcs]


def loo(motions, names, preset, refine):
    rows = []
    for k in range(len(motions)):
        train = [m for j, m in enumerate(motions) if j != k]
        model = identify_locomotion(train, preset=preset, refine=refine)
        r = evaluate(model, [motions[k]]).to_dict()
        rows.append((names[k], r))
    return rows


def _feature_sets(trials):
    """Named static regressors per trial: stride-phase harmonics, alone and with extras
    that a path also gives (speed, the zig-zag and its rate, the vertical bob's phase)."""
    fps = trials[0].fps
    sway = [to_heading_frame(t.full - t.main, t.psi) for t in trials]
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
    trials = [trial(m, spec) for m in motions]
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


def identify_time(motions, preset, refine):
    """Seconds of identify_locomotion, waited on over every leaf of the model."""
    t0 = time.perf_counter()
    model = identify_locomotion(motions, preset=preset, refine=refine)
    jax.block_until_ready(model)
    return time.perf_counter() - t0


def cold_time(data, preset_name, refine):
    """identify_time of the first call in a fresh process (same pinning and flags)."""
    cmd = [sys.executable, str(pathlib.Path(__file__).resolve()), "--data", str(data), "--time-cold", preset_name,
           "--cores", ",".join(map(str, CORES))] + (["--refine"] if refine else [])
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return float(out.strip().splitlines()[-1])


def table_row(label, refine, results):
    ch = {c: np.mean([r["chains"][c] for r in results]) for c in ("S1", "S2", "S3", "S4", "S5")}
    mean = np.mean([r["mean_vaf"] for r in results])
    fs = np.mean([r["foot_skate"] for r in results])
    fr = np.mean([r["foot_skate_recorded"] for r in results])
    pe = np.mean([r["path_error"] for r in results])
    st = all(r["stable"] for r in results)
    return (
        f"| {label} | {'yes' if refine else 'no'} | {mean:.1f} | "
        + " | ".join(f"{ch[c]:.1f}" for c in ch)
        + f" | {100 * fs:.1f} % ({100 * fr:.1f} %) | {pe:.3f} | {st} |"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=None, help="CMU data directory (default: ../shared/data/cmu)")
    ap.add_argument("--presets", nargs="+", default=["paper", "heading"])
    ap.add_argument("--refine", action="store_true", help="also report refined models")
    ap.add_argument("--stability", action="store_true", help="also identify without the stability constraint")
    ap.add_argument("--ceiling", action="store_true", help="also report the static stride-phase regression ceiling")
    ap.add_argument("--no-subject16", action="store_true", help="skip the scores on subject 16")
    ap.add_argument("--no-loo", action="store_true", help="skip the leave-one-out table")
    ap.add_argument("--cores", default="0", help="CPU ids to pin to, comma list, or 'all' (default 0)")
    ap.add_argument("--time-cold", default=None, help=argparse.SUPPRESS)  # internal: one cold identification
    args = ap.parse_args(argv)
    data = cmu_data_dir(args.data)
    if data is None:
        sys.exit("CMU data not found: pass --data or set LOCOJAX_CMU_DATA")
    motions, names = load_trials(data)
    if args.time_cold:
        print(identify_time(motions[:4], PRESETS[args.time_cold], args.refine))
        return
    print(_bench.header("Locomotion model: held-out accuracy and identification time", ["jax", "jaxlib", "equinox", "numpy"],
                        [f"locojax {locojax.__version__}, jax backend {jax.default_backend()}", CMU_ACKNOWLEDGEMENT]))
    presets = [PRESETS[p] for p in args.presets]
    if args.stability:
        presets += [dataclasses.replace(PRESETS[p], name=f"{p} (unconstrained)", stable=False) for p in args.presets]
    variants = [(p, False) for p in presets] + ([(p, True) for p in presets[: len(args.presets)]] if args.refine else [])
    print("\n## Leave-one-out over subject 07 (VAF %, total-variance form; x0 from the first 0.5 s)\n")
    print("| preset | refine | mean VAF | S1 | S2 | S3 | S4 | S5 | foot skate (rec.) | path error m | stable |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for preset, refine in [] if args.no_loo else variants:
        rows = loo(motions, names, preset, refine)
        results = [r for _, r in rows]
        print(table_row(preset.name, refine, results))
        unstable = sorted({k for r in results for k, v in r["spectral_radius"].items() if k != "oscillation" and v >= 0.999})
        if not preset.stable:
            print(f"|  | models with spectral radius >= 0.999 in some fold: {', '.join(unstable) or 'none'} |||||||||")
        per_trial = ", ".join(f"{n} {r['mean_vaf']:.1f}" for n, r in rows)
        print(f"|  | per held-out trial: {per_trial} |||||||||")

    if not args.no_subject16:
        asf16 = pathlib.Path(data) / "16" / "16.asf"
        print("\n## Another subject: identified on all six subject-07 walks, scored on subject 16 "
              "(VAF %, x0 from the first 0.5 s)\n")
        print("| preset / subject-16 trials | refine | mean VAF | S1 | S2 | S3 | S4 | S5 | foot skate (rec.) | path error m | stable |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for preset, refine in variants:
            if not preset.stable:
                continue
            model = identify_locomotion(motions, preset=preset, refine=refine)
            for group, trials16 in SUBJECT_16.items():
                res = []
                for t16 in trials16:
                    r = evaluate(model, [io.read_amc(pathlib.Path(data) / "16" / f"{t16}.amc", asf16)]).to_dict()
                    r["stable"] = model.is_stable()
                    res.append((t16, r))
                print(table_row(f"{preset.name}: {group}", refine, [r for _, r in res]))
                per_trial = ", ".join(f"{n} {r['mean_vaf']:.1f}" for n, r in res)
                print(f"|  | per trial: {per_trial} |||||||||")

    if args.ceiling:
        print("\n## What path features explain without dynamics (static least squares, VAF %)\n")
        print("| features | fit | mean VAF | S1 | S2 | S3 | S4 | S5 |")
        print("|---|---|---|---|---|---|---|---|")
        for name, kind, per_chain, mean in phase_ceiling(motions):
            print(f"| {name} | {kind} | {mean:.1f} | " + " | ".join(f"{v:.1f}" for v in per_chain) + " |")

    print("\n## Identification time, four trials: cold (first call in a fresh process) and warm (median of 5)\n")
    print("| preset | refine | cold s | warm median s | warm min-max s |")
    print("|---|---|---|---|---|")
    for preset, refine in variants[: len(args.presets)] + [v for v in variants if v[1]][:1]:
        cold = cold_time(data, preset.name, refine) if preset.name in PRESETS else float("nan")
        identify_time(motions[:4], preset, refine)  # compile in this process
        times = [identify_time(motions[:4], preset, refine) for _ in range(5)]
        print(f"| {preset.name} | {'yes' if refine else 'no'} | {cold:.1f} | {statistics.median(times):.3f} | "
              f"{min(times):.3f}-{max(times):.3f} |")
    print(f"# load avg at end {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
