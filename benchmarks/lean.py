"""Lean into turns: the static lateral tilt of subject 16 and of the model, and a correction.

The lean into a turn (`gait_statistics`, root -> lower neck tilt toward the turn centre)
adds to whatever lateral tilt the walker holds when walking straight. For each
subject-16 recording this prints the mean tilt (deg, positive toward the walker's left)
over frames turning slower than 0.1 rad/s ("straight"), over frames turning left and
right faster than 0.3 rad/s, and the lean into each turn with and without that
straight-walk tilt taken off. Then the same for a model (``--model``, default the
pretrained one) on a 1.2 m/s line and on the S-curve of ``benchmarks/gait.py``, as
given and with its straight-walk tilt removed by `locojax.locomotion.make_upright` (what
``identify_locomotion(upright=True)`` and ``locojax identify --upright`` do): the trunk's
first joint (lowerback) turned about its z axis by a constant and a static gain on the
speed input that make the model's straight walk upright at every speed (the other joints
and the other dynamic responses untouched); for a model that is
upright already (``model.upright``, the shipped one) the pair is that model with its
correction undone (as identified) and the model itself. Then, for both, the straight-walk
tilt and the S-curve's lean into each turn at 0.8-1.6 m/s. ``--save PATH`` writes the
upright model, for ``python benchmarks/gait.py --model PATH``.

    python benchmarks/lean.py [--model PATH] [--data DIR] [--save PATH] [--loo 16_17 16_26 16_30] [--cores 0]

``--loo TRIAL ...`` holds each named subject-16 trial out in turn: identify on the other
fourteen (default preset, with and without ``upright=True``), and
print, as identified and corrected, the held-out mean and trunk VAF (`evaluate`), the
lean of the model walking the held-out trial's main path beside the recording's, and
the S-curve's lean into each turn.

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

import numpy as np

from locojax import io
from locojax.datasets import cmu_data_dir
from locojax.locomotion import LocomotionModel, load_pretrained, make_upright, model_straight_tilt, path_from_spec, synthesize
from locojax.locomotion import _metrics, _upright, gait_statistics

S_CURVE = "line 2; arc 2 120; line 2; arc 2 -120; line 2"


def tilts(motion):
    """Mean lateral tilt (deg, + toward the left) straight, turning left, turning right,
    as `gait_statistics` measures the lean (frame counts of the turns too)."""
    pos = _metrics._positions_m(motion)
    fps = 1.0 / float(motion.frame_time)
    names = tuple(motion.skeleton.names)
    neck = next(names.index(k) for k in _metrics.NECK_NAMES if k in names)
    _, direction, _ = _metrics._walk_frame(pos[:, 0, [0, 2]], None, fps)
    rate = _metrics._turn_rate(direction, fps)
    tilt = _metrics._tilt_tan(pos, neck, direction)
    masks = (np.abs(rate) < _metrics.STRAIGHT_RATE, rate > _metrics.TURN_RATE, rate < -_metrics.TURN_RATE)
    mean = [float(np.degrees(np.arctan(tilt[m].mean()))) if m.sum() > 10 else float("nan") for m in masks]
    return mean, int(masks[1].sum()), int(masks[2].sum())


def row(label, motion):
    (s, l, r), nl, nr = tilts(motion)
    f = lambda v: "-" if np.isnan(v) else f"{v:+.2f}"
    print(f"| {label} | {f(s)} | {f(l)} ({nl}) | {f(r)} ({nr}) | {f(l)} / {f(-r)} | {f(l - s)} / {f(s - r)} |", flush=True)
    return s, l, r


def loo(data, held_out):
    from locojax.locomotion import evaluate, identify_locomotion

    d = pathlib.Path(data) / "16"
    motions = {a.stem: io.read_amc(a, d / "16.asf") for a in sorted(d.glob("*.amc"))}
    print("\n| held out | model | straight tilt deg | held-out mean VAF % | trunk VAF % | lean on its main path (recorded) | S-curve lean into L / R |")
    print("|---|---|---|---|---|---|---|")
    for held in held_out:
        train = [m for k, m in motions.items() if k != held]
        model = identify_locomotion(train)
        fixed = identify_locomotion(train, upright=True)
        line = path_from_spec("line 12", speed=1.2, fps=model.fps, height=float(model.pelvis_height))
        s0, s1 = (tilts(synthesize(m, line, cleanup=False))[0][0] for m in (model, fixed))
        curve = path_from_spec(S_CURVE, speed=1.2, fps=model.fps, height=float(model.pelvis_height))
        u = fixed.upright
        turn = f"upright=True: lowerback {u.degrees:+.2f} deg {u.degrees_per_speed:+.2f} deg per m/s about axis {u.axis}"
        for label, m, s in (("as identified", model, s0), (turn, fixed, s1)):
            r = evaluate(m, [motions[held]]).to_dict()
            syn = r["trials"][0]["synthesis"]
            (_, l, rr), _, _ = tilts(synthesize(m, curve))
            f = lambda v: "-" if v is None else f"{v:.2f}"
            print(f"| {held} | {label} | {s:+.2f} | {r['mean_vaf']:.1f} | {r['chains']['S3']:.1f} | "
                  f"{f(syn['lean_into_turns'])} ({f(syn['lean_into_turns_recorded'])}) | {l:+.2f} / {-rr:+.2f} |", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=None, help="model file (default: the pretrained model)")
    ap.add_argument("--data", default=None, help="CMU data directory (default: ../shared/data/cmu)")
    ap.add_argument("--save", default=None, help="write the upright model (make_upright) here")
    ap.add_argument("--cores", default="0", help="CPU ids to pin to, comma list, or 'all' (default 0)")
    ap.add_argument("--loo", nargs="+", default=None, metavar="TRIAL", help="held-out subject-16 trials")
    args = ap.parse_args(argv)
    print(_bench.header("lateral tilt and lean into turns (root -> lower neck)", ["jax", "numpy"]))
    print("\n| walk | straight tilt deg | turning left (frames) | turning right (frames) | lean into L / R | lean into L / R, straight tilt off |")
    print("|---|---|---|---|---|---|")
    data = cmu_data_dir(args.data)
    if data is not None and (pathlib.Path(data) / "16").is_dir():
        d = pathlib.Path(data) / "16"
        for amc in sorted(d.glob("*.amc")):
            row(f"recorded {amc.stem}", io.read_amc(amc, d / "16.asf"))
    model = load_pretrained() if args.model is None else LocomotionModel.load(args.model)
    fps, h = model.fps, float(model.pelvis_height)
    line, curve = (path_from_spec(s, speed=1.2, fps=fps, height=h) for s in ("line 12", S_CURVE))
    if model.upright is None:
        kept, fixed = model, make_upright(model)
        u = fixed.upright
        labels = ("model", f"model, make_upright (lowerback {u.degrees:+.2f} deg {u.degrees_per_speed:+.2f} deg per m/s about axis {u.axis})")
    else:
        # an upright model (the shipped one): its correction undone gives the model as identified
        u = model.upright
        kept = dataclasses.replace(_upright._turned(model, u.axis, -u.degrees, -u.degrees_per_speed), upright=None)
        fixed = model
        labels = ("model as identified (upright undone)",
                  f"model, upright (lowerback {u.degrees:+.2f} deg {u.degrees_per_speed:+.2f} deg per m/s about axis {u.axis})")
    for label, m in zip(labels, (kept, fixed)):
        row(f"{label}: line 1.2 m/s", synthesize(m, line))
        row(f"{label}: S-curve 1.2 m/s", synthesize(m, curve))
    speeds = (0.8, 1.0, 1.2, 1.4, 1.6)
    print(f"\n| at (m/s) | {' | '.join(f'{v:g}' for v in speeds)} |")
    print("|---|" + "---|" * len(speeds))
    for label, m in zip(labels, (kept, fixed)):
        print(f"| straight-walk tilt deg, {label} | " + " | ".join(f"{model_straight_tilt(m, v):+.2f}" for v in speeds) + " |", flush=True)
    for label, m in zip(labels, (kept, fixed)):
        leans = []
        for v in speeds:
            g = gait_statistics(synthesize(m, path_from_spec(S_CURVE, speed=v, fps=fps, height=h)))
            leans.append(f"{g.lean_left_turns:.2f} / {g.lean_right_turns:.2f}")
        print(f"| S-curve lean into L / R deg, {label} | " + " | ".join(leans) + " |", flush=True)
    if args.loo:
        loo(data, args.loo)
    if args.save:
        fixed.save(args.save)
        print(f"\n# wrote {args.save}")


if __name__ == "__main__":
    main()
