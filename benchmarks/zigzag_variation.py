"""Study: what stride-to-stride variation of the pelvis zig-zag would change (not a feature).

The gait generator's zig-zag (``GaitModel.generate_zigzag``) is periodic in the stride
phase, so a synthesised walk repeats one stride exactly; the recordings do not. This
script measures, on subject 16's fifteen trials (``trial_signals``):

1. per trial, the std of the vertical zig-zag (up, heading frame), of the model's pooled
   zig-zag on the trial's own phase and speed, of the trial's own least-squares fit on
   three harmonics of the legs' stride phase, and what six harmonics leave unexplained
   (its std and the share of its power above ``--high-pass`` Hz);
2. an AR(``--order``) process per axis (forward, left, up) fitted by Yule-Walker to the
   residuals (zig-zag minus the model's), high-passed at ``--high-pass`` Hz (zero-phase
   Butterworth, order 4) so that the path curvature leaking into the zig-zag stays out;
3. the benchmark walks of ``benchmarks/gait.py`` (60 s lines at 0.8, 1.2, 1.6 m/s, the
   S-curve at 1.2 m/s) synthesised with the clean-up, as shipped and with that process's
   output (seeds ``--seeds``) added to the generated zig-zag of the host synthesis path:
   bob, bob about the floor plane, sway, foot skate, GMD ratio, lean into turns
   (``gait_statistics``).

    python benchmarks/zigzag_variation.py [--model PATH] [--data DIR] [--order 8] [--high-pass 0.7] [--seeds 0 1 2]

The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217.
"""

import argparse
import math
import sys

import numpy as np
import scipy.linalg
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
from locojax.locomotion import _gait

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


def fit_variation(sig: dict, gait, order: int, high_pass: float):
    """AR coefficients (3, order) and innovation stds (3,) of the high-passed residuals."""
    fps = next(iter(sig.values())).fps
    sos = scipy.signal.butter(4, high_pass, btype="high", fs=fps, output="sos")
    ac = np.zeros((3, order + 1))
    n = 0
    for s in sig.values():
        r = scipy.signal.sosfiltfilt(sos, s.zigzag - gait.generate_zigzag(s.phase, s.speed), axis=0)
        n += len(r)
        for c in range(3):
            ac[c] += [np.dot(r[: len(r) - k, c], r[k:, c]) for k in range(order + 1)]
    ac /= n
    coef = np.stack([scipy.linalg.solve_toeplitz(ac[c, :order], ac[c, 1:]) for c in range(3)])
    innov = np.sqrt(ac[:, 0] - np.sum(coef * ac[:, 1:], axis=1))
    print(f"\n## AR({order}) per axis on the residuals above {high_pass:g} Hz (Yule-Walker, all trials pooled)\n")
    print("| axis | residual std mm | innovation std mm | largest root modulus |")
    print("|---|---|---|---|")
    for c in range(3):
        root = np.abs(np.roots(np.r_[1.0, -coef[c]])).max()
        print(f"| {AXES[c]} | {math.sqrt(ac[c, 0]) * 1e3:.2f} | {innov[c] * 1e3:.2f} | {root:.3f} |")
    return coef, innov


def variation(coef, innov, frames: int, seed: int, burn: int = 512) -> np.ndarray:
    """(frames, 3) samples of the AR processes, past their start-up transient."""
    e = np.random.default_rng(seed).standard_normal((frames + burn, 3)) * innov
    x = np.stack([scipy.signal.lfilter([1.0], np.r_[1.0, -coef[c]], e[:, c]) for c in range(3)], axis=1)
    return x[burn:]


def walks_table(model, coef, innov, seeds, seconds: float = 60.0) -> None:
    shipped = _gait.GaitModel.generate_zigzag
    state = {"seed": None}

    def with_variation(self, phase, speed):
        z = shipped(self, phase, speed)
        if state["seed"] is None or not isinstance(z, np.ndarray):
            return z
        return z + variation(coef, innov, len(phase), state["seed"])

    print("\n## Benchmark walks, clean-up on: as shipped, and with the variation (one row per seed)\n")
    print("| walk | seed | bob mm | bob about floor mm | sway mm | skate % | GMD % | lean L | lean R |")
    print("|---|---|---|---|---|---|---|---|---|")
    walks = [(f"line {v} m/s", f"line {v * seconds:g}", v) for v in SPEEDS] + [("S-curve", S_CURVE, S_CURVE_SPEED)]
    _gait.GaitModel.generate_zigzag = with_variation
    try:
        for label, spec, v in walks:
            path = path_from_spec(spec, speed=v, fps=model.fps, height=float(model.pelvis_height))
            for seed in (None, *seeds):
                state["seed"] = seed
                g = gait_statistics(synthesize(model, path))
                lean = ["n/a" if x is None else f"{x:.1f}" for x in (g.lean_left_turns, g.lean_right_turns)]
                print(f"| {label} | {'none' if seed is None else seed} | {g.bob * 1e3:.1f} | "
                      f"{g.bob_about_floor * 1e3:.1f} | {g.sway * 1e3:.1f} | {g.foot_skate * 100:.1f} | "
                      f"{g.skate_gmd * 100:.1f} | {lean[0]} | {lean[1]} |", flush=True)
    finally:
        _gait.GaitModel.generate_zigzag = shipped


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=None, help="model file (default: the pretrained model)")
    ap.add_argument("--data", default=None, help="CMU data directory (default: $LOCOJAX_CMU_DATA or ../shared/data/cmu)")
    ap.add_argument("--order", type=int, default=8, help="AR order per axis")
    ap.add_argument("--high-pass", type=float, default=0.7, help="residuals' high-pass cut-off (Hz)")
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
    trial_table(sig, gait, args.high_pass)
    coef, innov = fit_variation(sig, gait, args.order, args.high_pass)
    walks_table(model, coef, innov, args.seeds)


if __name__ == "__main__":
    main()
