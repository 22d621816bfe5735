"""The zig-zag's stride-to-stride variation: why the model has it, and what it changes.

The gait generator's zig-zag (``GaitModel.generate_zigzag``) is periodic in the stride
phase; recorded walks are not, and the model adds a seeded stationary process per axis
(``model.variation``, ``locojax/locomotion/_variation.py``). This script prints, on
subject 16's fifteen trials (``trial_signals``):

1. per trial, the std of the vertical zig-zag (up, heading frame), of the model's
   periodic zig-zag on the trial's own phase and speed, of the trial's own least-squares
   fit on three harmonics of the legs' stride phase, and what six harmonics leave
   unexplained (its std and the share of its power above ``HIGH_PASS_HZ``);
2. per trial and axis, the std of the residual zig-zag (recorded minus the model's),
   high-passed at ``HIGH_PASS_HZ``, on all frames and on the straight ones (the frames
   the variation is fitted to), and the model's processes: stationary and innovation
   std, largest root modulus;
3. the benchmark walks of ``benchmarks/gait.py`` (60 s lines at 0.8, 1.2, 1.6 m/s, the
   S-curve at 1.2 m/s) synthesised with the clean-up, without the variation
   (``seed=None``) and with it (seeds ``--seeds``): bob, bob about the floor plane, sway,
   foot skate, GMD ratio, lean into turns (``gait_statistics``, as ``benchmarks/gait.py``).

    python benchmarks/zigzag_variation.py [--model PATH] [--data DIR] [--seeds 0 1 2]

The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217.
"""

import argparse
import sys

import numpy as np
import scipy.signal

from gait import S_CURVE, S_CURVE_SPEED, SPEEDS, SUBJECT_16, header, load_recordings
from locojax.datasets import cmu_data_dir
from locojax.locomotion import (
    LocomotionModel,
    gait_statistics,
    load_pretrained,
    path_from_spec,
    phase_features,
    synthesize,
    trial_signals,
)
from locojax.locomotion._metrics import STRAIGHT_RATE
from locojax.locomotion._variation import HIGH_PASS_HZ

AXES = ("forward", "left", "up")


def _own_fit(z: np.ndarray, phase: np.ndarray, harmonics: int) -> np.ndarray:
    G = np.concatenate([np.ones((len(phase), 1)), phase_features(phase, harmonics)], axis=1)
    return G @ np.linalg.lstsq(G, z, rcond=None)[0]


def trial_table(sig: dict, gait, high_pass: float) -> None:
    print("\n## Vertical zig-zag of subject 16's trials (mm, std)\n")
    print(f"| trial | kind | zig-zag | model's pooled | own fit, 3 harmonics | left by 6 harmonics | its power above {high_pass:g} Hz |")
    print("|---|---|---|---|---|---|---|")
    for name, s in sig.items():
        up = s.zigzag[:, 2]
        resid = up - _own_fit(up, s.phase, 6)
        f = np.fft.rfftfreq(len(resid), 1 / s.fps)
        power = np.abs(np.fft.rfft(resid * np.hanning(len(resid)))) ** 2
        print(f"| {name} | {SUBJECT_16[name]} | {up.std() * 1e3:.1f} | "
              f"{gait.generate_zigzag(s.phase, s.speed)[:, 2].std() * 1e3:.1f} | "
              f"{_own_fit(up, s.phase, 3).std() * 1e3:.1f} | {resid.std() * 1e3:.1f} | "
              f"{100 * power[f >= high_pass].sum() / power.sum():.0f} % |")


def residual_table(sig: dict, gait, variation) -> None:
    fps = next(iter(sig.values())).fps
    sos = scipy.signal.butter(4, HIGH_PASS_HZ, btype="high", fs=fps, output="sos")
    print(f"\n## Residual zig-zag above {HIGH_PASS_HZ:g} Hz (mm, std; forward / left / up)\n")
    print("| trial | kind | all frames | straight frames | straight share |")
    print("|---|---|---|---|---|")
    for name, s in sig.items():
        r = scipy.signal.sosfiltfilt(sos, s.zigzag - gait.generate_zigzag(s.phase, s.speed), axis=0)
        keep = np.abs(s.turn) < STRAIGHT_RATE
        fmt = lambda x: " / ".join(f"{v * 1e3:.1f}" for v in x)
        straight = fmt(r[keep].std(0)) if keep.sum() > 1 else "n/a"
        print(f"| {name} | {SUBJECT_16[name]} | {fmt(r.std(0))} | {straight} | {keep.mean() * 100:.0f} % |")
    if variation is None:
        print("\nThe model has no variation.")
        return
    print(f"\nThe model's processes (AR({variation.order}), fitted on the straight frames):\n")
    print("| axis | stationary std mm | innovation std mm | largest root modulus |")
    print("|---|---|---|---|")
    for c, sd in enumerate(variation.stationary_std()):
        root = np.abs(np.roots(np.r_[1.0, -np.asarray(variation.ar[c])])).max()
        print(f"| {AXES[c]} | {sd * 1e3:.2f} | {variation.std[c] * 1e3:.2f} | {root:.3f} |")


def walks_table(model, seeds, seconds: float = 60.0) -> None:
    print("\n## Benchmark walks, clean-up on: without the variation (seed none) and with it\n")
    print("| walk | seed | bob mm | bob about floor mm | sway mm | skate % | GMD % | lean L | lean R |")
    print("|---|---|---|---|---|---|---|---|---|")
    walks = [(f"line {v} m/s", f"line {v * seconds:g}", v) for v in SPEEDS] + [("S-curve", S_CURVE, S_CURVE_SPEED)]
    for label, spec, v in walks:
        path = path_from_spec(spec, speed=v, fps=model.fps, height=float(model.pelvis_height))
        for seed in (None, *seeds):
            g = gait_statistics(synthesize(model, path, seed=seed))  # as benchmarks/gait.py
            lean = ["n/a" if x is None else f"{x:.1f}" for x in (g.lean_left_turns, g.lean_right_turns)]
            print(f"| {label} | {'none' if seed is None else seed} | {g.bob * 1e3:.1f} | "
                  f"{g.bob_about_floor * 1e3:.1f} | {g.sway * 1e3:.1f} | {g.foot_skate * 100:.1f} | "
                  f"{g.skate_gmd * 100:.1f} | {lean[0]} | {lean[1]} |", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=None, help="model file (default: the pretrained model)")
    ap.add_argument("--data", default=None, help="CMU data directory (default: $LOCOJAX_CMU_DATA or ../shared/data/cmu)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds of the varied walks")
    args = ap.parse_args(argv)
    model = LocomotionModel.load(args.model) if args.model else load_pretrained()
    header(f"{args.model or 'load_pretrained()'}, preset {model.preset.name}; zig-zag variation study")
    data = cmu_data_dir(args.data)
    if data is None:
        sys.exit("no CMU data found: the study needs subject 16's trials")
    recs = load_recordings(data)
    sig = {n: trial_signals(recs[n][1], model.spec) for n in SUBJECT_16 if n in recs}
    gait = model.gait.on_host()
    trial_table(sig, gait, HIGH_PASS_HZ)
    residual_table(sig, gait, model.variation)
    walks_table(model, args.seeds)


if __name__ == "__main__":
    main()
