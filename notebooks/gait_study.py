# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Gait study: recorded walks against synthesised ones
#
# Cadence, stride length, pelvis bob and sway against walking speed, lean against
# turning, and foot skate, measured with `locojax.locomotion.gait_statistics` from
# joint positions alone, on the CMU recordings (subjects 16 and 07) and on walks the
# pretrained model synthesises along artificial paths (straight lines at three speeds
# and an S-curve). The definitions are in `gait_statistics`'s docstring; in short:
#
# - cadence (steps/min): 120 x the dominant 0.4-1.6 Hz frequency of the toes' separation
#   along the walking direction (one stride = two steps); stride length = speed / stride
#   frequency;
# - bob, sway (m): std of the root height, and of the root's lateral offset from its 1 s
#   low-passed path;
# - lean into turns (deg): root -> lower-neck tilt toward the turn centre while turning
#   faster than 0.3 rad/s (`None` without a turn);
# - foot skate: the project's measure (2.5 cm, 0.3 m/s) and the GMD skating ratio (5 cm,
#   0.5 m/s).
#
# Data: `$LOCOJAX_CMU_DATA`, else `../shared/data/cmu` beside the repository; without
# it the recorded cells are skipped. `LOCOJAX_FAST=1` (the test suite) uses fewer trials
# and shorter walks.
#
# *The data used in this project was obtained from mocap.cs.cmu.edu. The database was
# created with funding from NSF EIA-0196217.*

# %%
import inspect
import os
import pathlib

import matplotlib.pyplot as plt
import numpy as np

from locojax import io
from locojax.locomotion import cadence_over_time, gait_statistics, load_pretrained, path_from_spec, synthesize

FAST = os.environ.get("LOCOJAX_FAST", "0") == "1"
SECONDS = 20.0 if FAST else 60.0  # length of the synthetic straight walks


def find_cmu_data() -> pathlib.Path | None:
    explicit = os.environ.get("LOCOJAX_CMU_DATA")
    candidates = [pathlib.Path(explicit)] if explicit else []
    here = pathlib.Path(globals().get("__file__", pathlib.Path.cwd() / "x")).resolve().parent
    candidates += [here.parent.parent / "shared" / "data" / "cmu", pathlib.Path.cwd().parent / "shared" / "data" / "cmu"]
    return next((c for c in candidates if (c / "16" / "16.asf").is_file()), None)


CMU = find_cmu_data()
print("data:", CMU if CMU is not None else "not found: the recorded cells are skipped")

# %% [markdown]
# ## The recordings
#
# Subject 16 walks straight at four speeds, veers and turns; subject 07's six walks are
# straight at about 1.3 m/s (the data README lists the trials).

# %%
KINDS = {
    "16_15": "straight", "16_16": "straight", "16_31": "straight", "16_47": "straight", "16_21": "straight",
    "16_33": "straight", "16_11": "veer", "16_32": "veer", "16_13": "veer", "16_23": "veer", "16_26": "veer",
    "16_17": "turn", "16_19": "turn", "16_27": "turn", "16_30": "turn",
    "07_01": "straight", "07_03": "straight", "07_06": "straight", "07_08": "straight",
}
if FAST:  # one trial per speed and kind
    KINDS = {k: KINDS[k] for k in ("16_33", "16_15", "16_21", "16_17", "16_30", "07_01")}

recorded = {}
if CMU is not None:
    for name, kind in KINDS.items():
        subject = name[:2]
        m = io.read_amc(CMU / subject / f"{name}.amc", CMU / subject / f"{subject}.asf")
        recorded[name] = (kind, gait_statistics(m))
    print(f"{'trial':6s} {'kind':8s} {'speed':>6s} {'cadence':>8s} {'stride':>7s} {'bob mm':>7s} {'sway mm':>8s} {'lean':>6s}")
    for name, (kind, g) in recorded.items():
        lean = "-" if g.lean_into_turns is None else f"{g.lean_into_turns:.1f}"
        print(f"{name:6s} {kind:8s} {g.speed:6.2f} {g.cadence:8.1f} {g.stride_length:7.2f} "
              f"{g.bob * 1e3:7.1f} {g.sway * 1e3:8.1f} {lean:>6s}")

# %% [markdown]
# Cadence grows with speed roughly as a power law (Grieve: cadence ~ v^(1 - beta), beta
# about 0.42-0.54); a least-squares fit in log-log on the recordings:

# %%
fit = None
if len(recorded) >= 2:
    v = np.array([g.speed for _, g in recorded.values()])
    c = np.array([g.cadence for _, g in recorded.values()])
    b, log_a = np.polyfit(np.log(v), np.log(c), 1)
    fit = (float(np.exp(log_a)), float(b))
    print(f"cadence = {fit[0]:.1f} v^{fit[1]:.3f} steps/min")

# %% [markdown]
# ## Synthesised walks
#
# The pretrained model walks straight lines at 0.8, 1.2 and 1.6 m/s and the S-curve
# `line 2; arc 2 120; line 2; arc 2 -120; line 2` at 1.2 m/s. Where `synthesize` has a
# foot-plant clean-up (`cleanup=`), the walks are measured with it and the foot skate
# also without it.

# %%
model = load_pretrained()
HAS_CLEANUP = "cleanup" in inspect.signature(synthesize).parameters
walks = {f"line {v}": (f"line {v * SECONDS:g}", v) for v in (0.8, 1.2, 1.6)}
walks["S-curve"] = ("line 2; arc 2 120; line 2; arc 2 -120; line 2", 1.2)
synth, before, motions = {}, {}, {}
for label, (spec, speed) in walks.items():
    path = path_from_spec(spec, speed=speed, fps=model.fps, height=float(model.pelvis_height))
    motions[label] = synthesize(model, path, cleanup=True) if HAS_CLEANUP else synthesize(model, path)
    synth[label] = gait_statistics(motions[label])
    before[label] = gait_statistics(synthesize(model, path, cleanup=False)) if HAS_CLEANUP else synth[label]
for label, g in synth.items():
    print(f"{label:8s} speed {g.speed:.2f} cadence {g.cadence:.1f} stride {g.stride_length:.2f} "
          f"bob {g.bob * 1e3:.1f} mm sway {g.sway * 1e3:.1f} mm "
          f"lean L {g.lean_left_turns if g.lean_left_turns is None else round(g.lean_left_turns, 1)} "
          f"R {g.lean_right_turns if g.lean_right_turns is None else round(g.lean_right_turns, 1)}")

# %% [markdown]
# ## Against speed
#
# Recorded trials as dots (by kind), the fitted cadence law as a line, synthesised
# straight walks as crosses.

# %%
colours = {"straight": "tab:blue", "veer": "tab:orange", "turn": "tab:green"}
lines = [k for k in synth if k.startswith("line")]
fig, axes = plt.subplots(1, 4, figsize=(15, 3.6))
for ax, (key, label, scale) in zip(
    axes, [("cadence", "cadence (steps/min)", 1), ("stride_length", "stride length (m)", 1),
           ("bob", "pelvis bob, std (mm)", 1e3), ("sway", "lateral sway, std (mm)", 1e3)]
):
    for kind, col in colours.items():
        pts = [(g.speed, getattr(g, key) * scale) for k, g in recorded.values() if k == kind]
        if pts:
            ax.plot(*zip(*pts), "o", color=col, label=f"recorded, {kind}")
    ax.plot([synth[k].speed for k in lines], [getattr(synth[k], key) * scale for k in lines], "kx", ms=9,
            mew=2, label="synthesised, line")
    if key == "cadence" and fit is not None:
        vv = np.linspace(0.6, 1.8, 50)
        ax.plot(vv, fit[0] * vv ** fit[1], "k:", lw=1, label=f"{fit[0]:.0f} v^{fit[1]:.2f}")
    ax.set_xlabel("speed (m/s)")
    ax.set_ylabel(label)
axes[0].legend(fontsize=7)
fig.tight_layout()
fig.savefig("gait_study_speed.png", dpi=80)

# %% [markdown]
# ## Steadiness: cadence over time
#
# A walk whose stride oscillation decays steps less and less regularly; 10 s windows
# along the synthetic lines (5 s windows in the fast run).

# %%
window = 5.0 if FAST else 10.0
fig, ax = plt.subplots(figsize=(7, 3))
for label in lines:
    starts, cad = cadence_over_time(motions[label], window, step=window / 2)
    ax.plot(starts + window / 2, cad, "o-", label=label + " m/s")
    print(f"{label}: cadence first window {cad[0]:.1f}, last window {cad[-1]:.1f} steps/min")
ax.set_xlabel("window centre (s)")
ax.set_ylabel("cadence (steps/min)")
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig("gait_study_cadence_time.png", dpi=80)

# %% [markdown]
# ## Turning: lean into turns
#
# Recorded veers and turns lean inward by a few degrees (root to lower neck); the
# synthetic S-curve turns left, then right.

# %%
fig, ax = plt.subplots(figsize=(7, 3))
rec_turns = [(n, g) for n, (k, g) in recorded.items() if g.lean_into_turns is not None and k != "straight"]
if rec_turns:
    ax.bar([n for n, _ in rec_turns], [g.lean_into_turns for _, g in rec_turns], color="tab:green", label="recorded")
s = synth["S-curve"]
for side, value in (("S-curve L", s.lean_left_turns), ("S-curve R", s.lean_right_turns)):
    ax.bar([side], [0.0 if value is None else value], color="k", label="synthesised" if side.endswith("L") else None)
ax.axhline(0, color="grey", lw=0.5)
ax.set_ylabel("lean into turn (deg)")
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig("gait_study_lean.png", dpi=80)

# %% [markdown]
# ## Foot skate, before and after foot-plant clean-up

# %%
print(f"{'walk':10s} {'skate %':>8s} {'after':>6s} {'GMD %':>6s} {'after':>6s}")
for label in synth:
    after = (f"{synth[label].foot_skate * 100:6.1f}", f"{synth[label].skate_gmd * 100:6.1f}") if HAS_CLEANUP else ("   n/a",) * 2
    print(f"{label:10s} {before[label].foot_skate * 100:8.1f} {after[0]} {before[label].skate_gmd * 100:6.1f} {after[1]}")
if recorded:
    rec = [g for k, g in recorded.values() if k == "straight"]
    print(f"{'recorded':10s} {np.mean([g.foot_skate for g in rec]) * 100:8.1f} {'':6s} "
          f"{np.mean([g.skate_gmd for g in rec]) * 100:6.1f}   (straight trials, mean)")
