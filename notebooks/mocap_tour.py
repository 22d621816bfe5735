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
# # A tour of `locojax.io` and `locojax.locomotion.chains`
#
# Reads one CMU walking trial in two formats (BVH and ASF/AMC), plots a few joint
# angles as Euler angles and as exponential-map coordinates, draws the skeleton at a
# few frames, and converts the motion to the five per-chain exp-map arrays the
# identification pipeline uses (method.md sections 1-2).
#
# Data: `$LOCOJAX_CMU_DATA`, else `../shared/data/cmu` beside the repository.
# Set `LOCOJAX_FAST=1` for a quick run (fewer frames; what the test suite does).
#
# *The data used in this project was obtained from mocap.cs.cmu.edu. The database was
# created with funding from NSF EIA-0196217.*

# %%
import os
import pathlib
import tempfile

import matplotlib.pyplot as plt
import numpy as np

import locojax
from locojax.locomotion import chains as lc
from locojax import io as lio
from locojax import rotations as rot

FAST = os.environ.get("LOCOJAX_FAST", "0") == "1"


def find_cmu_data() -> pathlib.Path:
    explicit = os.environ.get("LOCOJAX_CMU_DATA")
    candidates = [pathlib.Path(explicit)] if explicit else []
    here = pathlib.Path(globals().get("__file__", pathlib.Path.cwd() / "x")).resolve().parent
    candidates += [here.parent.parent / "shared" / "data" / "cmu", pathlib.Path.cwd().parent / "shared" / "data" / "cmu"]
    for c in candidates:
        if (c / "bvh").is_dir():
            return c
    raise FileNotFoundError("CMU data not found: set LOCOJAX_CMU_DATA to the folder holding bvh/ and 07/")


CMU = find_cmu_data()
print("data:", CMU)

# %% [markdown]
# ## Reading a BVH file
#
# `read_bvh` returns a `Motion`: a `Skeleton` (names, parents, rest offsets, channels,
# end sites, units) plus per-frame local rotation matrices (`v_parent = R v_child`) and
# local translations. BVH has no unit field; the unit is inferred from the hip height
# (here CMU's ASF unit, 1/0.45 inch).

# %%
bvh = lio.read_bvh(CMU / "bvh" / "07_01.bvh")
bvh = bvh.select_frames(slice(1, None))  # frame 0 is a T-pose the converter added
if FAST:
    bvh = bvh.select_frames(slice(0, 120))
sk = bvh.skeleton
print(f"{sk.n_joints} joints, {bvh.n_frames} frames at {bvh.frame_rate:.0f} Hz, "
      f"1 unit = {sk.metres_per_unit * 100:.2f} cm")
print("channels of LeftLeg:", sk.channels[sk.index("LeftLeg")])

# %% [markdown]
# ## The same trial from ASF/AMC
#
# AMC carries no frame rate (CMU records at 120 Hz). Bone `b`'s local rotation is
# `C M C^-1`, with `C` the bone's `axis` frame and `M` the DOF rotations, so the two
# readers produce interchangeable motions: the leg joints agree to round-off.

# %%
amc = lio.read_amc(CMU / "07" / "07_01.amc", CMU / "07" / "07.asf", frame_rate=120.0)
amc = amc.select_frames(slice(0, bvh.n_frames))
pairs = {"LeftUpLeg": "lfemur", "LeftLeg": "ltibia", "LeftFoot": "lfoot", "RightLeg": "rtibia", "Spine1": "thorax"}
pb, pa = bvh.positions(), amc.positions()
for b_name, a_name in pairs.items():
    err = np.abs((pb[:, sk.index(b_name)] - pb[:, 0]) - (pa[:, amc.skeleton.index(a_name)] - pa[:, 0])).max()
    print(f"{b_name:10s} vs {a_name:8s}: max difference {err:.1e} units")

# %% [markdown]
# ## Joint angles: Euler angles and exp-map coordinates
#
# The knee's BVH channels are ZYX Euler angles in degrees; the linear models instead
# use the exp map `v = theta * axis` (radians), made continuous in time.

# %%
t = np.arange(bvh.n_frames) * bvh.frame_time
fig, axes = plt.subplots(2, 2, figsize=(10, 5), sharex=True)
for col, name in enumerate(["LeftLeg", "LeftUpLeg"]):
    R = bvh.rotations[:, sk.index(name)]
    euler = np.asarray(rot.matrix_to_euler(R, "ZYX", degrees=True))
    v = np.asarray(rot.make_expmap_continuous(rot.matrix_to_expmap(R)))
    for k, axis in enumerate("ZYX"):
        axes[0, col].plot(t, euler[:, k], label=f"{axis}rotation")
    for k, axis in enumerate("xyz"):
        axes[1, col].plot(t, v[:, k], label=f"v_{axis}")
    axes[0, col].set_title(name)
    axes[0, col].set_ylabel("Euler angle (deg)")
    axes[1, col].set_ylabel("exp map (rad)")
    axes[1, col].set_xlabel("time (s)")
    axes[0, col].legend(fontsize=7)
    axes[1, col].legend(fontsize=7)
fig.tight_layout()
fig.savefig("mocap_tour_angles.png", dpi=80)

# %% [markdown]
# ## The skeleton at a few frames
#
# World positions from forward kinematics (`Motion.positions()`), y up, drawn as a side
# view (z forward, y up) with one stick figure every quarter second.

# %%
p = bvh.positions() * sk.metres_per_unit
frames = np.linspace(0, bvh.n_frames - 1, 4 if FAST else 8).astype(int)
fig, ax = plt.subplots(figsize=(10, 3.5))
for f in frames:
    for j, par in enumerate(sk.parents):
        if par >= 0:
            ax.plot(p[f, [par, j], 2], p[f, [par, j], 1], "-", color=plt.cm.viridis(f / bvh.n_frames), lw=1.5)
ax.plot(p[:, 0, 2], p[:, 0, 1], "k:", lw=0.8, label="pelvis path")
ax.set_aspect("equal")
ax.set_xlabel("z (m)")
ax.set_ylabel("y (m, up)")
ax.legend()
fig.savefig("mocap_tour_skeleton.png", dpi=80)

# %% [markdown]
# ## Chains: the identification pipeline's view
#
# `detect_chain_spec` picks the shipped spec (`cmu_bvh` here): pelvis `Hips`, five
# chains (23 joints kept), lower neck `Neck`. `motion_to_chains` gives the pelvis path
# in metres, the pelvis exp map and one `(time, 3 * joints)` array per chain;
# `chains_to_motion` inverts it, here onto subject 07's ASF-named skeleton too.

# %%
spec = lc.detect_chain_spec(sk)
data = lc.motion_to_chains(bvh, spec)
for (name, joints), arr in zip(spec.chains, data.chains):
    print(f"{name:10s} {arr.shape}  joints: {' '.join(joints)}")
back = lc.chains_to_motion(data, spec, sk)
kept = [sk.index(j) for j in spec.kept_joints]
print("round trip, max rotation difference:", np.abs(back.rotations[:, kept] - bvh.rotations[:, kept]).max())

# %% [markdown]
# ## Writing BVH
#
# `write_bvh` writes each joint's Euler angles in its own channel order (or the one
# given), atomically, with LF line endings; the file opens in Blender.

# %%
with tempfile.TemporaryDirectory() as d:
    out = pathlib.Path(d) / "roundtrip.bvh"
    lio.write_bvh(out, back, precision=6)
    again = lio.read_bvh(out)
    print("positions after write/read, max difference:", np.abs(again.positions() - back.positions()).max())
print(locojax.__version__)
