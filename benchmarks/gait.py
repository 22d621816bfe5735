"""Gait on artificial paths: does a synthesised walk step like the recordings?

Synthesises, with one model (``--model PATH``, default ``load_pretrained()``):

- straight lines at 0.8, 1.2 and 1.6 m/s, 60 s each (``--seconds``);
- the S-curve ``line 2; arc 2 120; line 2; arc 2 -120; line 2`` at 1.2 m/s;

through the public API (``path_from_spec`` at the model's frame rate and pelvis height,
``synthesize``) and measures each walk with ``locojax.locomotion.gait_statistics``:
cadence over the first and the last 10 s (``cadence_over_time``) and over the whole
walk, stride length, pelvis bob and sway, lean into turns, foot skate (the project's
measure and the GMD skating ratio) before and after foot-plant clean-up (when
``synthesize`` takes ``cleanup=``; "n/a" otherwise).

The recordings are measured the same way: every subject-16 and subject-07 trial
(AMC), the cadence-speed relation cadence = a v^b fitted on them (least squares in
log-log), and at each benchmark speed the straight recorded walks within 0.2 m/s of it.

``--loo``: leave-one-out over the fifteen subject-16 trials, for each preset of
``--presets``: identify on fourteen (``identify_locomotion``), ``evaluate`` on the
held-out one (VAF per chain with the real pelvis path driving; gait figures of the
model walking the trial's main path as an artificial path, beside the recording's).

``--ceiling``: how much of each held-out subject-16 trial a model driven by the stride
phase, speed and lateral acceleration could explain at best, with no dynamics: each
chain's joint angles regressed (least squares) on the harmonics [1, cos k phi, sin k phi],
k <= 3, of the legs' own stride phase (the recorded one, not an estimate from the path),
each times 1, the speed and the bounded lateral acceleration (21 columns), fitted on
the other fourteen trials ("across trials": what generalises), and on the held-out trial
itself ("own fit": how much of it those inputs can describe at all). A second table adds more
inputs computable from any path (`CEILING_INPUTS`: the lateral acceleration ahead and
behind, the forward acceleration, squares; a ridge on the base inputs), across trials only.

    python benchmarks/gait.py [--model PATH] [--data DIR] [--seconds 60] [--reference 16 07] [--loo] [--presets heading paper] [--ceiling]

A goals table checks the targets for synthesis (cadence within 10 % of the recorded
relation and steady within 3 %, bob and sway within 30 % of the straight recordings of
the ``--reference`` subjects near that speed, foot skate at or below theirs, GMD ratio
<= 10 %, lean 1-6 deg into both turns of the S-curve). Bob is checked twice: as the std of
the root height (walkcheck's measure) and about the floor plane (``bob_about_floor``),
because subject 07's capture floor rises about 2 cm per metre walked, which the first
counts as bob; the artificial paths are level, so the two agree on synthesis.

Figures: cadence steps/min (starred: the toes' strongest oscillation in 0.2-3.2 Hz
is outside the 0.4-1.6 Hz band, so no stride was found), speed m/s, stride m, bob (about the floor plane too) and sway mm (std), lean deg
(positive = into the turn), skate % of frames, toe accel: the 99th percentile of the toes'
vertical acceleration, m/s^2 (how sharply the feet lift and land). Definitions: ``gait_statistics``.

The data used in this project was obtained from mocap.cs.cmu.edu. The database was
created with funding from NSF EIA-0196217.
"""

import argparse
import inspect
import os
import pathlib
import platform
import subprocess
import sys
import time

import equinox
import jax
import numpy as np

import locojax
from locojax import io
from locojax.datasets import CMU_ACKNOWLEDGEMENT, cmu_data_dir
from locojax.locomotion import (
    DEFAULT_PRESET,
    MAX_LATERAL_ACCELERATION,
    LocomotionModel,
    cadence_over_time,
    chain_vaf,
    evaluate,
    gait_statistics,
    identify_locomotion,
    load_pretrained,
    path_from_spec,
    synthesize,
    trial_signals,
)

SPEEDS = (0.8, 1.2, 1.6)
S_CURVE = "line 2; arc 2 120; line 2; arc 2 -120; line 2"
S_CURVE_SPEED = 1.2
WINDOW_S = 10.0
NEAR_SPEED = 0.2  # recorded straight walks within this of a benchmark speed (m/s) are its reference

# Subject 16's trials by kind, as listed in the data README (../shared/data/cmu/README.md).
SUBJECT_16 = {
    "16_15": "straight", "16_16": "straight", "16_31": "straight", "16_47": "straight",
    "16_21": "straight", "16_33": "straight (stops)",
    "16_11": "veer left", "16_32": "veer left", "16_13": "veer right", "16_23": "veer left", "16_26": "veer right",
    "16_17": "turn left", "16_19": "turn right", "16_27": "turn left", "16_30": "turn right",
}
SUBJECT_07 = ("07_01", "07_02", "07_03", "07_06", "07_07", "07_08")


def header(model_desc: str) -> None:
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=pathlib.Path(__file__).parent, check=False).stdout.strip()
    except OSError:
        rev = ""
    mem = ""
    try:
        kb = int(next(ln for ln in open("/proc/meminfo") if ln.startswith("MemTotal")).split()[1])
        mem = f", {kb / 2**20:.0f} GiB"
    except (OSError, StopIteration, ValueError):
        pass
    print(f"# gait benchmark, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores{mem}, {platform.system()} {platform.release()}")
    print(f"# python {platform.python_version()}, locojax {locojax.__version__} ({rev or 'no git'}), "
          f"jax {jax.__version__}, equinox {equinox.__version__}, numpy {np.__version__}, devices {jax.devices()}")
    print(f"# model: {model_desc}")
    print(f"# {CMU_ACKNOWLEDGEMENT}")


def _f(v, scale=1.0, digits=1):
    return "n/a" if v is None else f"{v * scale:.{digits}f}"


def _cad(g):
    """Cadence, starred when the toes' strongest oscillation lies outside 0.4-1.6 Hz."""
    return f"{g.cadence:.1f}" + ("" if g.stride_peak_in_band else "*")


# ---------------------------------------------------------------- recordings


def load_recordings(data: pathlib.Path):
    """name -> (kind, Motion) for every subject-16 and subject-07 trial present."""
    out = {}
    for subject, names, kinds in (("16", SUBJECT_16, SUBJECT_16), ("07", SUBJECT_07, None)):
        asf = data / subject / f"{subject}.asf"
        for name in names:
            amc = data / subject / f"{name}.amc"
            if asf.is_file() and amc.is_file():
                out[name] = (kinds[name] if kinds else "straight", io.read_amc(amc, asf))
    return out


def floor_rise(m) -> tuple[float, float]:
    """How far (mm per metre walked) the root and the planted toes rise along the walk: least
    squares slopes over the distance the root travels on the ground; the toes' over the
    frames where each is in its lowest 15 % (the stance), both toes' slopes averaged. A
    level floor gives about 0 for both; a sloping one about its gradient for both."""
    pos = m.positions() * m.skeleton.metres_per_unit
    root = pos[:, 0]
    d = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(root[:, [0, 2]], axis=0), axis=1))])
    toes = []
    for name in ("ltoes", "rtoes"):
        h = pos[:, m.skeleton.index(name), 1]
        low = h < np.quantile(h, 0.15)
        toes.append(np.polyfit(d[low], h[low], 1)[0])
    return 1e3 * float(np.polyfit(d, root[:, 1], 1)[0]), 1e3 * float(np.mean(toes))


def recorded_table(recs: dict) -> dict:
    print("\n## Recordings (AMC, all frames)\n")
    print("Floor rise: how far the root / the planted toes rise per metre walked (mm/m, `floor_rise`).\n")
    print("| trial | kind | s | speed | cadence | stride | bob mm | bob about floor mm | floor rise root / toes | sway mm "
          "| lean L | lean R | skate % | GMD % | toe accel |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    stats = {}
    for name, (kind, m) in recs.items():
        g = gait_statistics(m)
        stats[name] = (kind, g)
        print(f"| {name} | {kind} | {g.seconds:.1f} | {g.speed:.2f} | {_cad(g)} | {g.stride_length:.2f} | "
              f"{g.bob * 1e3:.1f} | {g.bob_about_floor * 1e3:.1f} | {'{:+.1f} / {:+.1f}'.format(*floor_rise(m))} | "
              f"{g.sway * 1e3:.1f} | {_f(g.lean_left_turns)} | "
              f"{_f(g.lean_right_turns)} | {g.foot_skate * 100:.1f} | {g.skate_gmd * 100:.1f} | {g.toe_vertical_accel:.0f} |")
    return stats


def fit_cadence(stats: dict) -> tuple[float, float]:
    v = np.array([g.speed for _, g in stats.values()])
    c = np.array([g.cadence for _, g in stats.values()])
    b, log_a = np.polyfit(np.log(v), np.log(c), 1)
    a = float(np.exp(log_a))
    resid = np.log(c) - (log_a + b * np.log(v))
    print(f"\nRecorded cadence-speed relation (subjects 16 and 07, {len(v)} trials, least squares in log-log): "
          f"cadence = {a:.1f} v^{b:.3f} steps/min (v in m/s), i.e. stride length ~ v^{1 - b:.3f}; "
          f"rms residual {100 * np.sqrt(np.mean(resid**2)):.1f} %.")
    return a, float(b)


def near(stats: dict, speed: float, subjects=("16", "07")):
    return [(n, g) for n, (k, g) in stats.items()
            if n[:2] in subjects and k.startswith("straight") and abs(g.speed - speed) <= NEAR_SPEED]


_REF_KEYS = ("cadence", "stride_length", "bob", "bob_about_floor", "sway", "foot_skate", "skate_gmd")


def reference(stats: dict, speed: float, subjects) -> dict | None:
    """Mean figures of the straight recorded walks near ``speed`` (None if there are none)."""
    rows = near(stats, speed, subjects)
    if not rows:
        return None
    out = {k: float(np.mean([getattr(g, k) for _, g in rows])) for k in _REF_KEYS}
    out["trials"] = " ".join(n for n, _ in rows)
    return out


def reference_at_speeds(stats: dict, a: float, b: float) -> None:
    print(f"\n## Recordings near each benchmark speed (straight walks within {NEAR_SPEED} m/s)\n")
    print("| speed | subjects | trials | cadence a v^b | cadence | stride | bob mm | bob about floor mm | sway mm | skate % | GMD % |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for v in SPEEDS:
        for subjects in (("16", "07"), ("16",), ("07",)):
            r = reference(stats, v, subjects)
            if r is None:
                print(f"| {v} | {'+'.join(subjects)} | none | {a * v**b:.1f} | n/a | n/a | n/a | n/a | n/a | n/a | n/a |")
                continue
            print(f"| {v} | {'+'.join(subjects)} | {r['trials']} | {a * v**b:.1f} | {r['cadence']:.1f} | "
                  f"{r['stride_length']:.2f} | {r['bob'] * 1e3:.1f} | {r['bob_about_floor'] * 1e3:.1f} | {r['sway'] * 1e3:.1f} | "
                  f"{r['foot_skate'] * 100:.1f} | {r['skate_gmd'] * 100:.1f} |")
    turns = [(n, g) for n, (k, g) in stats.items() if k.startswith("turn")]
    if turns:
        lean = "; ".join(f"{n} {_f(g.lean_left_turns)} / {_f(g.lean_right_turns)}" for n, g in turns)
        print(f"\nRecorded lean into turns (deg, left / right turning frames): {lean}")


# ---------------------------------------------------------------- synthesis


def first_last_cadence(m, window=WINDOW_S):
    n = m.n_frames
    w = int(round(window * m.frame_rate))
    if n < w:
        return None, None
    _, cad = cadence_over_time(m, window, step=max(n - w, 1) / m.frame_rate)
    return float(cad[0]), float(cad[-1])


def synth_table(model, seconds: float, fit) -> list:
    """Synthesise and measure the benchmark walks; returns (label, speed, stats, stats
    before clean-up or None, first-10-s cadence, last-10-s cadence) per walk."""
    has_cleanup = "cleanup" in inspect.signature(synthesize).parameters
    a, b = fit if fit else (None, None)
    print(f"\n## Synthesis on artificial paths ({'clean-up on; skate before / after clean-up' if has_cleanup else 'synthesize has no cleanup= parameter: after clean-up n/a'})\n")
    print("| walk | s | speed | cadence first 10 s | last 10 s | last/first % | whole | recorded a v^b | whole vs rec. % "
          "| stride | bob mm | bob about floor mm | sway mm | lean L | lean R | skate % before | after | GMD % before | after "
          "| toe accel before | after | synth s (1st, warm) |")
    print("|" + "---|" * 22)
    walks = [(f"line {v} m/s", f"line {v * seconds:g}", v) for v in SPEEDS] + [("S-curve", S_CURVE, S_CURVE_SPEED)]
    results = []
    for label, spec, v in walks:
        path = path_from_spec(spec, speed=v, fps=model.fps, height=float(model.pelvis_height))
        t0 = time.perf_counter()
        m = synthesize(model, path, cleanup=True) if has_cleanup else synthesize(model, path)
        t1 = time.perf_counter()
        m = synthesize(model, path, cleanup=True) if has_cleanup else synthesize(model, path)
        t2 = time.perf_counter()
        before = synthesize(model, path, cleanup=False) if has_cleanup else m
        g, g0 = gait_statistics(m), gait_statistics(before)
        c0, c1 = first_last_cadence(m)
        steady = None if c0 is None else 100 * (c1 / c0 - 1)
        rec = None if a is None else a * g.speed**b
        diff = None if rec is None else 100 * (g.cadence / rec - 1)
        after_skate = _f(g.foot_skate, 100) if has_cleanup else "n/a"
        after_gmd = _f(g.skate_gmd, 100) if has_cleanup else "n/a"
        print(f"| {label} | {g.seconds:.1f} | {g.speed:.2f} | {_f(c0)} | {_f(c1)} | {_f(steady)} | {_cad(g)} | "
              f"{_f(rec)} | {_f(diff)} | {g.stride_length:.2f} | {g.bob * 1e3:.1f} | {g.bob_about_floor * 1e3:.1f} | "
              f"{g.sway * 1e3:.1f} | "
              f"{_f(g.lean_left_turns)} | {_f(g.lean_right_turns)} | {_f(g0.foot_skate, 100)} | {after_skate} | "
              f"{_f(g0.skate_gmd, 100)} | {after_gmd} | {g0.toe_vertical_accel:.0f} | "
              f"{f'{g.toe_vertical_accel:.0f}' if has_cleanup else 'n/a'} | {t1 - t0:.1f}, {t2 - t1:.2f} |")
        results.append((label, v, g, g0 if has_cleanup else None, c0, c1))
    return results


def goals_table(results, stats: dict, fit, subjects) -> None:
    """The targets for synthesis on artificial paths, checked walk by walk."""
    print(f"\n## Goals (recordings at a speed: straight walks of subject(s) {'+'.join(subjects)} within {NEAR_SPEED} m/s)\n")
    print("| goal | walk | value | target | met |")
    print("|---|---|---|---|---|")

    def row(goal, label, value, target, ok):
        print(f"| {goal} | {label} | {value} | {target} | {'n/a' if ok is None else ('yes' if ok else 'no')} |")

    for label, v, g, g0, c0, c1 in results:
        if not label.startswith("line"):
            continue
        ref = reference(stats, v, subjects) if stats else None
        if fit:
            rec = fit[0] * g.speed ** fit[1]
            row("cadence within 10 % of recorded", label, f"{g.cadence:.1f}", f"{0.9 * rec:.1f}-{1.1 * rec:.1f}",
                abs(g.cadence / rec - 1) <= 0.10)
        if c0 is not None:
            row("steady: last vs first 10 s within 3 %", label, f"{c0:.1f} -> {c1:.1f}", "+-3 %", abs(c1 / c0 - 1) <= 0.03)
        for key, name in (("bob", "bob"), ("bob_about_floor", "bob about the floor plane"), ("sway", "sway")):
            if ref is None:
                row(f"{name} within 30 % of recorded", label, f"{getattr(g, key) * 1e3:.1f} mm", "no recording", None)
                continue
            r = ref[key]
            row(f"{name} within 30 % of recorded", label, f"{getattr(g, key) * 1e3:.1f} mm",
                f"{0.7 * r * 1e3:.1f}-{1.3 * r * 1e3:.1f} mm", abs(getattr(g, key) / r - 1) <= 0.30)
        after = "after clean-up" if g0 is not None else "no clean-up"
        if ref is not None:
            row(f"foot skate <= recorded ({after})", label, f"{g.foot_skate * 100:.1f} %",
                f"<= {ref['foot_skate'] * 100:.1f} %", g.foot_skate <= ref["foot_skate"])
        row(f"GMD ratio <= 10 % ({after})", label, f"{g.skate_gmd * 100:.1f} %", "<= 10 %", g.skate_gmd <= 0.10)
    for label, v, g, g0, c0, c1 in results:
        if label == "S-curve":
            for side, lean in (("left", g.lean_left_turns), ("right", g.lean_right_turns)):
                row(f"lean into the {side} turn", label, _f(lean), "1-6 deg", None if lean is None else 1 <= lean <= 6)


# ---------------------------------------------------------------- leave-one-out


def loo(recs: dict, presets, held_out=None) -> None:
    names = [n for n in SUBJECT_16 if n in recs]
    motions = [recs[n][1] for n in names]
    folds = [k for k, n in enumerate(names) if held_out is None or n in held_out]
    print(f"\n## Leave-one-out over subject 16 ({len(names)} trials; identify on the others, evaluate the held-out one)\n")
    print("VAF: real pelvis path driving, initial states from the first 0.5 s. Gait: the model walking the "
          "trial's main path as an artificial path (syn) beside the recording (rec).\n")
    keys = ("cadence", "stride_length", "bob", "sway", "lean_into_turns", "foot_skate", "skate_gmd",
            "foot_skate_cleaned", "skate_gmd_cleaned")
    scales = (1.0, 1.0, 1e3, 1e3, 1.0, 100.0, 100.0, 100.0, 100.0)
    digits = (1, 2, 1, 1, 1, 1, 1, 1, 1)
    print("| preset | trial | kind | mean VAF | S1 | S2 | S3 | S4 | S5 | cadence syn/rec | stride | bob mm | sway mm "
          "| lean | skate % | GMD % | skate % after clean-up | GMD % after clean-up | identify s |")
    print("|" + "---|" * 19)
    for preset in presets:
        rows = []
        for k in folds:
            name = names[k]
            train = [m for j, m in enumerate(motions) if j != k]
            t0 = time.perf_counter()
            model = identify_locomotion(train, preset=preset)
            t_id = time.perf_counter() - t0
            try:
                r = evaluate(model, [motions[k]]).to_dict()
            except ValueError as e:  # e.g. a trial the model refuses to walk (its speed range)
                print(f"| {preset} | {name} | {SUBJECT_16[name]} | evaluate refused: {e} |" + " |" * 15 + f" {t_id:.1f} |",
                      flush=True)
                continue
            rows.append((name, r))
            syn = r["synthesis"]
            gait = " | ".join(f"{_f(syn[q], s, d)}/{_f(syn[q + '_recorded'], s, d)}" for q, s, d in zip(keys, scales, digits))
            print(f"| {preset} | {name} | {SUBJECT_16[name]} | {r['mean_vaf']:.1f} | "
                  + " | ".join(f"{v:.1f}" for v in r["chains"].values()) + f" | {gait} | {t_id:.1f} |", flush=True)
        for group in ("all", "straight", "veer", "turn"):
            sel = [r for n, r in rows if group == "all" or SUBJECT_16[n].startswith(group)]
            if not sel:
                continue
            chains = {c: np.mean([r["chains"][c] for r in sel]) for c in sel[0]["chains"]}
            syn = {}
            for q in sel[0]["synthesis"]:
                vals = [r["synthesis"][q] for r in sel if r["synthesis"][q] is not None]
                syn[q] = float(np.mean(vals)) if vals else None
            gait = " | ".join(f"{_f(syn[q], s, d)}/{_f(syn[q + '_recorded'], s, d)}" for q, s, d in zip(keys, scales, digits))
            print(f"| **{preset}** | **mean, {group}** | {len(sel)} evaluated | **{np.mean([r['mean_vaf'] for r in sel]):.1f}** | "
                  + " | ".join(f"{v:.1f}" for v in chains.values()) + f" | {gait} | |", flush=True)


def _shift(x: np.ndarray, seconds: float, fps: float) -> np.ndarray:
    """``x`` (time, ...) moved ``seconds`` earlier (positive: the value that far ahead),
    the ends held."""
    k = int(round(seconds * fps))
    if k > 0:
        return np.concatenate([x[k:], np.repeat(x[-1:], k, axis=0)])
    if k < 0:
        return np.concatenate([np.repeat(x[:1], -k, axis=0), x[:k]])
    return x


#: Input sets of the ceiling's second table: each multiplies the harmonics [1, cos k phi,
#: sin k phi] (k <= 3); "base" is the ceiling's own (1, speed, lateral acceleration).
CEILING_INPUTS = {
    "base": (),
    "+ lateral acceleration 0.5 s and 1 s ahead": ("ahead",),
    "+ lateral acceleration 0.5 s behind": ("behind",),
    "+ forward acceleration": ("acc",),
    "+ lateral acceleration squared": ("lat2",),
    "+ speed squared": ("v2",),
    "+ all of the above but behind": ("ahead", "acc", "lat2", "v2"),
    "base, ridge 1e-3 x rows": ("ridge=1e-3",),
    "base, ridge 1e-2 x rows": ("ridge=1e-2",),
}


def _ceiling_features(sig, extra=()) -> np.ndarray:
    h = [np.ones_like(sig.phase)]
    for k in range(1, 4):
        h += [np.cos(k * sig.phase), np.sin(k * sig.phase)]
    H = np.stack(h, axis=1)
    lateral = np.clip(sig.speed * sig.turn, -MAX_LATERAL_ACCELERATION, MAX_LATERAL_ACCELERATION)[:, None]
    cols = [H, H * sig.speed[:, None], H * lateral]
    if "ahead" in extra:
        cols += [H * _shift(lateral, 0.5, sig.fps), H * _shift(lateral, 1.0, sig.fps)]
    if "behind" in extra:
        cols += [H * _shift(lateral, -0.5, sig.fps)]
    if "acc" in extra:
        cols += [H * (np.gradient(sig.speed) * sig.fps)[:, None]]
    if "lat2" in extra:
        cols += [H * lateral**2]
    if "v2" in extra:
        cols += [H * sig.speed[:, None] ** 2]
    return np.concatenate(cols, axis=1)


def _across_trials(sig: dict, X: dict, held: str, ridge: float = 0.0) -> list:
    """VAF per chain of the held-out trial, the map fitted (least squares; with ``ridge``,
    a ridge of ``ridge`` times the rows) on the others."""
    train = [n for n in sig if n != held]
    A = np.concatenate([X[n] for n in train])
    out = []
    for c in range(5):
        Y = np.concatenate([sig[n].chains[c] for n in train])
        if ridge:
            W = np.linalg.solve(A.T @ A + ridge * len(A) * np.eye(A.shape[1]), A.T @ Y)
        else:
            W = np.linalg.lstsq(A, Y, rcond=None)[0]
        out.append(chain_vaf(sig[held].chains[c], X[held] @ W))
    return out


def ceiling(recs: dict) -> None:
    names = [n for n in SUBJECT_16 if n in recs]
    spec = load_pretrained().spec
    sig = {n: trial_signals(recs[n][1], spec) for n in names}
    X = {n: _ceiling_features(sig[n]) for n in names}
    print("\n## Static ceiling over subject 16: legs' stride phase x (1, speed, lateral acceleration), no dynamics\n")
    print("| trial | kind | across trials: mean VAF | S1 | S2 | S3 | S4 | S5 | own fit: mean VAF | S1 | S2 | S3 | S4 | S5 |")
    print("|" + "---|" * 14)
    rows = []
    for held in names:
        across = _across_trials(sig, X, held)
        own = []
        for c in range(5):
            W = np.linalg.lstsq(X[held], sig[held].chains[c], rcond=None)[0]
            own.append(chain_vaf(sig[held].chains[c], X[held] @ W))
        rows.append((held, np.mean(across), np.mean(own)))
        print(f"| {held} | {SUBJECT_16[held]} | {np.mean(across):.1f} | " + " | ".join(f"{v:.1f}" for v in across)
              + f" | {np.mean(own):.1f} | " + " | ".join(f"{v:.1f}" for v in own) + " |", flush=True)
    for group in ("all", "straight", "veer", "turn"):
        sel = [r for r in rows if group == "all" or SUBJECT_16[r[0]].startswith(group)]
        print(f"| **mean, {group}** | {len(sel)} trials | **{np.mean([r[1] for r in sel]):.1f}** |" + " |" * 5
              + f" **{np.mean([r[2] for r in sel]):.1f}** |" + " |" * 5)

    print("\n## Static ceiling across trials with more inputs (each times the harmonics): mean VAF of the held-out trials\n")
    print("| inputs | columns | all | straight | veer | turn |")
    print("|---|---|---|---|---|---|")
    for label, extra in CEILING_INPUTS.items():
        ridge = next((float(e.split("=")[1]) for e in extra if e.startswith("ridge=")), 0.0)
        Xe = {n: _ceiling_features(sig[n], extra) for n in names}
        vaf = {n: np.mean(_across_trials(sig, Xe, n, ridge)) for n in names}
        means = [np.mean([v for n, v in vaf.items() if g == "all" or SUBJECT_16[n].startswith(g)])
                 for g in ("all", "straight", "veer", "turn")]
        print(f"| {label} | {Xe[names[0]].shape[1]} | " + " | ".join(f"{m:.1f}" for m in means) + " |", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=None, help="model file (default: the pretrained model)")
    ap.add_argument("--data", default=None, help="CMU data directory (default: $LOCOJAX_CMU_DATA or ../shared/data/cmu)")
    ap.add_argument("--seconds", type=float, default=60.0, help="length of the straight walks (s)")
    ap.add_argument("--loo", action="store_true", help="leave-one-out over subject 16")
    ap.add_argument("--presets", nargs="+", default=[DEFAULT_PRESET], help="presets for --loo")
    ap.add_argument("--loo-trials", nargs="+", default=None, metavar="TRIAL",
                    help="hold out only these subject-16 trials (e.g. 16_31); the others still train each fold")
    ap.add_argument("--reference", nargs="+", default=["16", "07"], choices=["16", "07"],
                    help="subjects whose straight walks are the bob / sway / skate reference in the goals table")
    ap.add_argument("--no-synthesis", action="store_true", help="skip the artificial-path walks")
    ap.add_argument("--ceiling", action="store_true", help="static stride-phase ceiling over subject 16")
    args = ap.parse_args(argv)

    model = LocomotionModel.load(args.model) if args.model else load_pretrained()
    desc = args.model or "load_pretrained()"
    header(f"{desc}, preset {model.preset.name}, {model.fps:g} fps, pelvis height {float(model.pelvis_height):.3f} m")
    data = cmu_data_dir(args.data)
    fit = None
    recs, stats = {}, {}
    if data is None:
        print("\nno CMU data found: recordings and --loo skipped")
    else:
        recs = load_recordings(data)
        stats = recorded_table(recs)
        fit = fit_cadence(stats)
        reference_at_speeds(stats, *fit)
    if not args.no_synthesis:
        results = synth_table(model, args.seconds, fit)
        goals_table(results, stats if recs else {}, fit, tuple(args.reference))
    if args.loo:
        if not recs:
            sys.exit("--loo needs the CMU subject-16 trials")
        loo(recs, args.presets, args.loo_trials)
    if args.ceiling:
        if not recs:
            sys.exit("--ceiling needs the CMU subject-16 trials")
        ceiling(recs)


if __name__ == "__main__":
    main()
