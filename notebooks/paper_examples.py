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
# # The paper's two experiments
#
# The pretrained model (`locojax.locomotion.load_pretrained()`: PS, the five chain
# models S1..S5 and the pelvis oscillation, identified from CMU subject 16's trials)
# synthesises full-body walking from a pelvis path (method.md section 6):
#
# 1. an **artificial path**: a straight line followed by an arc of a circle; the
#    oscillation model adds the pelvis's zig-zag;
# 2. **another character's real path**: CMU subject 07's walk 07_01 (a person the model
#    never saw), its pelvis path rescaled to the model's pelvis height, drives the model
#    as is (it has its own zig-zag).
#
# Each walk is written as a viewer page (`locojax.viewer.write_html`: open the `.html`
# file in a browser) and its joint angles are plotted against a recorded walk.
#
# Data: example 2 and the recorded comparisons need the CMU trials
# (`$LOCOJAX_CMU_DATA`, else `../shared/data/cmu`); without them those cells say so and
# skip. `LOCOJAX_FAST=1` gives a quick run (no GIFs; what the test suite does).
#
# *The data used in this project was obtained from mocap.cs.cmu.edu. The database was
# created with funding from NSF EIA-0196217.*

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

from locojax import io as lio
from locojax import rotations as rot
from locojax.datasets import cmu_data_dir
from locojax.locomotion import (
    foot_skate,
    load_pretrained,
    path_error,
    path_from_spec,
    path_length,
    real_path_from_motion,
    synthesize,
)
from locojax.plotting import animate_motion, plot_joint_angles, render_frame
from locojax.viewer import write_html

FAST = os.environ.get("LOCOJAX_FAST", "0") == "1"
DATA = cmu_data_dir()
print("CMU data:", DATA if DATA is not None else "not found (example 2 and the recorded comparisons are skipped)")
TRAINING = "16_15"  # one of the pretrained model's training trials, for comparison
OTHER = "07_01"  # another character's walk, for example 2

model = load_pretrained()
height, speed = float(model.pelvis_height), float(model.walking_speed)
print(f"pretrained model: preset {model.preset.name}, pelvis height {height:.3f} m, "
      f"training speed {speed:.2f} m/s, {model.fps:g} Hz")

# %% [markdown]
# ## Joint angles without a convention
#
# The recorded and synthesised walks may sit on different skeletons (subject 07 is not
# subject 16), whose bones have different local axes, so Euler angles are not comparable
# between them. The rotation *angle* of a joint, `|v|` of its exp map `v = theta * axis`,
# does not depend on the axes: for the knee it is the flexion, for the hip and shoulder
# how far the limb swings away from the rest pose.

# %%
JOINTS = ["lfemur", "ltibia", "rfemur", "rtibia", "lhumerus", "rhumerus"]


def joint_angles_deg(motion):
    """(time, len(JOINTS)) rotation angle of each joint relative to rest, degrees."""
    idx = [motion.skeleton.index(j) for j in JOINTS]
    v = np.asarray(rot.matrix_to_expmap(np.asarray(motion.rotations)[:, idx]))
    return np.degrees(np.linalg.norm(v, axis=-1))


def report(name, motion, path):
    root = motion.root_positions * motion.skeleton.metres_per_unit
    err = path_error(root, path)
    print(f"{name}: {path_length(path):.2f} m, {motion.n_frames} frames, path error {err * 1000:.1f} mm, "
          f"foot skate {100 * foot_skate(motion):.1f} % of frames")


def read_cmu(trial):
    subject = trial.split("_")[0]
    return lio.read_amc(DATA / subject / f"{trial}.amc", DATA / subject / f"{subject}.asf")


recorded_training = read_cmu(TRAINING) if DATA is not None else None

# %% [markdown]
# ## Example 1: a line, then an arc
#
# `path_from_spec` samples the path at the model's walking speed and frame rate, at its
# pelvis height; `synthesize(real=False)` adds the oscillation model's zig-zag to it.

# %%
spec = "line 2; arc 1.5 90" if FAST else "line 3; arc 1.5 90"
line_arc = path_from_spec(spec, speed=speed, fps=model.fps, height=height)
walk1 = synthesize(model, line_arc)
report(f"example 1 ('{spec}')", walk1, line_arc)

page1 = write_html([walk1], "paper_example1.html", ["synthesised: " + spec], paths=[line_arc],
                   title="example 1: line + arc")
print("viewer:", page1)
if not FAST:
    animate_motion(walk1, path=line_arc, out="paper_example1.gif")

fig, ax = plt.subplots(figsize=(6.4, 4.8))
ax.imshow(render_frame(walk1, walk1.n_frames * 2 // 3, path=line_arc))
ax.set_axis_off()
ax.set_title("example 1, two thirds of the way")
fig.tight_layout()
fig.savefig("paper_example1_frame.png", dpi=80)

# %% [markdown]
# The synthesised joint angles against a recorded walk of the training subject (16_15).
# The knees flex to about 70 degrees as in the recording and the strides keep a steady
# rhythm through the arc; the phase relative to the recording is arbitrary (the two
# walks start differently).

# %%
if recorded_training is None:
    print(f"CMU data not found: skipping the comparison with the recorded {TRAINING}")
else:
    out = plot_joint_angles(joint_angles_deg(recorded_training), joint_angles_deg(walk1), JOINTS, model.fps,
                            out="paper_example1_angles.png", units="deg",
                            labels=(f"recorded {TRAINING}", "example 1"))
    print("wrote", out)

# %% [markdown]
# ## Example 2: another character's real path
#
# Subject 07 is a different person: `real_path_from_motion(..., target_height=...)`
# scales the whole pelvis path by the ratio of the model's pelvis height to the
# recording's, about its start on the ground, so the walk keeps its shape.
# `synthesize(real=True)` splits it into the intended path and the zig-zag (eq. 19-20)
# and uses both as they are.

# %%
walk2 = recorded_other = None
if DATA is None:
    print(f"CMU data not found: skipping example 2 (needs {OTHER}.amc and its ASF)")
else:
    recorded_other = read_cmu(OTHER)
    if FAST:
        recorded_other = recorded_other.select_frames(slice(0, 240))
    real = real_path_from_motion(recorded_other, target_height=height)
    own = real_path_from_motion(recorded_other)
    print(f"scale applied to {OTHER}'s path: {height / own[:, 1].mean():.3f}")
    walk2 = synthesize(model, real, real=True)
    report(f"example 2 ({OTHER}'s path)", walk2, real)
    page2 = write_html([recorded_other, walk2], "paper_example2.html",
                       [f"recorded {OTHER}", "synthesised on its path"],
                       paths=[None, real], title="example 2: another character's real path")
    print("viewer:", page2)
    if not FAST:
        animate_motion(walk2, path=real, out="paper_example2.gif")

# %% [markdown]
# The synthesised joint angles against subject 07's own, on the same path. The stride
# phase is estimated from the path, so the strides line up in time with 07_01's and the
# knee flexion matches; the hips swing less than subject 07's: the amplitudes are the
# model's, learnt from subject 16.

# %%
if walk2 is not None:
    out = plot_joint_angles(joint_angles_deg(recorded_other), joint_angles_deg(walk2), JOINTS, model.fps,
                            out="paper_example2_angles.png", units="deg", labels=(f"recorded {OTHER}", "example 2"))
    print("wrote", out)

    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot(own[:, 2], own[:, 0], color="0.6", lw=1, label=f"{OTHER} as recorded")
    ax.plot(real[:, 2], real[:, 0], color="k", lw=1.5, label="rescaled to the model")
    r2 = walk2.root_positions * walk2.skeleton.metres_per_unit
    ax.plot(r2[:, 2], r2[:, 0], color="tab:red", lw=1, ls="--", label="synthesised root")
    ax.set_aspect("equal")
    ax.set_xlabel("z (m)")
    ax.set_ylabel("x (m)")
    ax.set_title("example 2: pelvis paths, top view")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig("paper_example2_paths.png", dpi=80)
