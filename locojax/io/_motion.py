"""Skeleton and Motion: the in-memory form every mocap reader produces.

Conventions (shared by BVH and ASF/AMC):

- Joints are listed parents-first; ``parents[j] < j`` and the root has parent ``-1``.
- ``offsets[j]`` is the rest position of joint ``j`` relative to its parent joint,
  expressed in the parent's frame, in file units. In the rest pose every local
  rotation is the identity, so rest offsets are also in world axes.
- ``rotations[t, j]`` is the local rotation matrix of joint ``j`` at frame ``t``,
  mapping child-frame vectors to parent-frame vectors: ``v_parent = R v_child``.
  World rotations compose root-first: ``W_j = W_parent(j) @ R_j``.
- ``translations[t, j]`` is the local offset of joint ``j`` at frame ``t``: the
  rest offset, except for joints with position channels (row ``j = 0`` is the root
  position in world/file units).
- Forward kinematics: ``p_j = p_parent + W_parent @ translations[:, j]``.
- World axes are those of the file: y is up (BVH, CMU), the ground plane is (x, z).
"""

import math

import equinox as eqx
import numpy as np
from jaxtyping import Float


_POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
_ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
CHANNEL_NAMES = _POSITION_CHANNELS + _ROTATION_CHANNELS


class Skeleton(eqx.Module):
    """A joint hierarchy at rest.

    Attributes:
        names: joint names, parents first.
        parents: index of each joint's parent, ``-1`` for the root.
        offsets: ``(joints, 3)`` rest offset of each joint from its parent, in the
            parent's frame, file units.
        channels: per joint, the BVH channel names in file order (``"Xposition"``,
            ``"Zrotation"``, ...). ASF bones with rotational DOFs get
            ``("Zrotation", "Yrotation", "Xrotation")`` because their local rotation
            ``C M C^-1`` is a general rotation; the root also gets the three position
            channels.
        end_sites: joint index -> ``(3,)`` end-site offset in that joint's frame.
        metres_per_unit: length of one file unit in metres.
    """

    names: tuple[str, ...] = eqx.field(static=True)
    parents: tuple[int, ...] = eqx.field(static=True)
    offsets: Float[np.ndarray, "joints 3"]
    channels: tuple[tuple[str, ...], ...] = eqx.field(static=True)
    end_sites: dict
    metres_per_unit: float = eqx.field(static=True)

    def __check_init__(self):
        n = len(self.names)
        if n == 0:
            raise ValueError("Skeleton: `names` is empty; a skeleton needs at least a root joint.")
        if len(set(self.names)) != n:
            dup = sorted({x for x in self.names if self.names.count(x) > 1})
            raise ValueError(f"Skeleton: joint names must be unique, repeated: {dup}.")
        if len(self.parents) != n or len(self.channels) != n:
            raise ValueError(
                f"Skeleton: `parents` ({len(self.parents)}) and `channels` ({len(self.channels)}) "
                f"must have one entry per joint ({n})."
            )
        if self.parents[0] != -1 or any(not (-1 < p < j) for j, p in enumerate(self.parents) if j):
            raise ValueError(
                "Skeleton: `parents` must list parents before children, with -1 only for joint 0 "
                f"(the root); got {self.parents}."
            )
        if np.shape(self.offsets) != (n, 3):
            raise ValueError(f"Skeleton: `offsets` must have shape ({n}, 3), got {np.shape(self.offsets)}.")
        for ch in self.channels:
            bad = [c for c in ch if c not in CHANNEL_NAMES]
            if bad:
                raise ValueError(f"Skeleton: unknown channel names {bad}; allowed: {CHANNEL_NAMES}.")
        for j in self.end_sites:
            if not 0 <= j < n:
                raise ValueError(f"Skeleton: end site on joint index {j}, but there are {n} joints.")
        if not (math.isfinite(self.metres_per_unit) and self.metres_per_unit > 0):
            raise ValueError(f"Skeleton: `metres_per_unit` must be positive, got {self.metres_per_unit}.")

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the joint called ``name`` (ValueError listing the names if absent)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(f"Skeleton has no joint {name!r}; joints: {', '.join(self.names)}.") from None

    def children(self, j: int) -> tuple[int, ...]:
        return tuple(k for k, p in enumerate(self.parents) if p == j)

    def bone_lengths(self) -> Float[np.ndarray, " joints"]:
        """``|offsets[j]|``: the rest length of the bone from each joint's parent to it."""
        return np.linalg.norm(np.asarray(self.offsets, dtype=np.float64), axis=-1)

    def rest_positions(self) -> Float[np.ndarray, "joints 3"]:
        """World joint positions in the rest pose (all rotations identity, root at 0)."""
        offsets = np.asarray(self.offsets, dtype=np.float64)
        p = np.zeros_like(offsets)
        for j in range(1, self.n_joints):
            p[j] = p[self.parents[j]] + offsets[j]
        return p

    def replace(self, **changes) -> "Skeleton":
        """A copy with some fields changed (e.g. ``metres_per_unit``)."""
        fields = dict(
            names=self.names,
            parents=self.parents,
            offsets=self.offsets,
            channels=self.channels,
            end_sites=self.end_sites,
            metres_per_unit=self.metres_per_unit,
        )
        fields.update(changes)
        return Skeleton(**fields)


class Motion(eqx.Module):
    """A skeleton animated over ``frames`` equally spaced frames.

    Attributes:
        skeleton: the :class:`Skeleton`.
        frame_time: seconds between frames.
        rotations: ``(frames, joints, 3, 3)`` local rotations, ``v_parent = R v_child``.
        translations: ``(frames, joints, 3)`` local offsets in file units (rest offsets
            except for joints with position channels; row 0 is the root position).
    """

    skeleton: Skeleton
    frame_time: float = eqx.field(static=True)
    rotations: Float[np.ndarray, "frames joints 3 3"]
    translations: Float[np.ndarray, "frames joints 3"]

    def __check_init__(self):
        n = self.skeleton.n_joints
        r, t = np.shape(self.rotations), np.shape(self.translations)
        if len(r) != 4 or r[1:] != (n, 3, 3):
            raise ValueError(f"Motion: `rotations` must have shape (frames, {n}, 3, 3), got {r}.")
        if t != (r[0], n, 3):
            raise ValueError(f"Motion: `translations` must have shape ({r[0]}, {n}, 3), got {t}.")
        if not (math.isfinite(self.frame_time) and self.frame_time > 0):
            raise ValueError(f"Motion: `frame_time` must be a positive number of seconds, got {self.frame_time}.")

    @property
    def n_frames(self) -> int:
        return int(np.shape(self.rotations)[0])

    @property
    def frame_rate(self) -> float:
        return 1.0 / self.frame_time

    @property
    def root_positions(self) -> Float[np.ndarray, "frames 3"]:
        return np.asarray(self.translations[:, 0])

    def select_frames(self, index) -> "Motion":
        """The motion restricted to ``index`` (a slice or index array), e.g. ``m.select_frames(slice(1, None))``."""
        rot = np.asarray(self.rotations)[index]
        tr = np.asarray(self.translations)[index]
        if rot.ndim != 4:
            raise ValueError("Motion.select_frames: `index` must select frames (a slice or 1-d index array).")
        return Motion(self.skeleton, self.frame_time, rot, tr)

    def world_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """World rotations ``(frames, joints, 3, 3)`` and positions ``(frames, joints, 3)``.

        ``W_j = W_parent @ R_j`` and ``p_j = p_parent + W_parent @ translations_j``; a
        Python loop over joints (parents first), vectorised over frames.
        """
        rot = np.asarray(self.rotations, dtype=np.float64)
        tr = np.asarray(self.translations, dtype=np.float64)
        world_r = np.empty_like(rot)
        world_p = np.empty_like(tr)
        world_r[:, 0] = rot[:, 0]
        world_p[:, 0] = tr[:, 0]
        for j in range(1, self.skeleton.n_joints):
            p = self.skeleton.parents[j]
            world_r[:, j] = world_r[:, p] @ rot[:, j]
            world_p[:, j] = world_p[:, p] + np.einsum("tab,tb->ta", world_r[:, p], tr[:, j])
        return world_r, world_p

    def positions(self) -> Float[np.ndarray, "frames joints 3"]:
        """World joint positions ``(frames, joints, 3)`` in file units (forward kinematics)."""
        return self.world_transforms()[1]

    def end_site_positions(self) -> dict[int, np.ndarray]:
        """World end-site positions: joint index -> ``(frames, 3)`` in file units."""
        world_r, world_p = self.world_transforms()
        return {
            j: world_p[:, j] + world_r[:, j] @ np.asarray(off, dtype=np.float64)
            for j, off in self.skeleton.end_sites.items()
        }

