"""Motion quality measures the paper does not report: foot skating and path following.

Both run on the host in numpy (they are evaluation, not part of any model). Units: metres
and seconds; the world is y up with the ground plane (x, z), as in `locojax.locomotion`.
"""

import re
from typing import NamedTuple

import numpy as np
from jaxtyping import Float

#: Default contact height (m): a foot is planted when all its joints are this close to their ground level.
DEFAULT_HEIGHT_THRESHOLD = 0.025
#: Default sliding speed (m/s): a planted foot moving faster than this skates.
DEFAULT_SPEED_THRESHOLD = 0.3

_FOOT_NAME = re.compile(r"foot|toe|ankle", re.IGNORECASE)
_SIDE = (("left", re.compile(r"^(left|l(?=[a-z_]*(foot|toe|ankle)))", re.IGNORECASE)),
         ("right", re.compile(r"^(right|r(?=[a-z_]*(foot|toe|ankle)))", re.IGNORECASE)))


class FootContacts(NamedTuple):
    """Per-frame foot contact and sliding of one trial (see `foot_contacts`).

    ``feet`` names each foot's joints; ``height`` (m above each foot's own ground level,
    the highest of its joints) and ``speed`` (horizontal, the fastest of its joints, m/s)
    are ``(time, nfeet)``; ``contact`` and ``sliding`` are boolean ``(time, nfeet)``;
    ``fraction`` is the fraction of frames in which at least one foot slides.
    """

    feet: tuple[tuple[str, ...], ...]
    height: np.ndarray
    speed: np.ndarray
    contact: np.ndarray
    sliding: np.ndarray
    fraction: float


def _foot_groups(names: tuple[str, ...], foot_joints) -> list[list[int]]:
    if foot_joints is None:
        groups: dict[str, list[int]] = {}
        for i, n in enumerate(names):
            if not _FOOT_NAME.search(n):
                continue
            side = next((s for s, pat in _SIDE if pat.search(n)), n)
            groups.setdefault(side, []).append(i)
        if not groups:
            raise ValueError("no joint name contains 'foot', 'toe' or 'ankle'; pass foot_joints=[[names], ...]")
        return list(groups.values())
    out = []
    for group in foot_joints:
        group = [group] if isinstance(group, str) else list(group)
        idx = []
        for name in group:
            if name not in names:
                raise ValueError(f"foot_joints: {name!r} is not a joint of the skeleton; joints: {list(names)}")
            idx.append(names.index(name))
        if not idx:
            raise ValueError("foot_joints: a foot has no joints; name at least one per foot")
        out.append(idx)
    if not out:
        raise ValueError("foot_joints is empty; name at least one foot joint")
    return out


def foot_contacts(
    motion,
    *,
    foot_joints=None,
    height_threshold: float = DEFAULT_HEIGHT_THRESHOLD,
    speed_threshold: float = DEFAULT_SPEED_THRESHOLD,
    ground_percentile: float = 5.0,
) -> FootContacts:
    """Detect planted feet and foot skating (planted feet that slide) in a motion.

    A *foot* is a group of joints (default: per side, every joint whose name contains
    ``foot``, ``toe`` or ``ankle``, i.e. ankle and toe: ``LeftFoot``/``LeftToeBase`` in
    CMU BVH, ``lfoot``/``ltoes`` in ASF). ``foot_joints`` overrides it: a list of names
    (each its own foot) or of lists of names. Per foot joint j and frame t:

    - ground level ``g_j`` = the ``ground_percentile`` (5 %) percentile of the joint's
      height over the trial (an ankle in stance sits ~8 cm up, a toe ~2 cm, so each joint
      has its own; a floor offset or a model's slight hovering does not matter);
    - the foot is *planted* at t when **all** its joints are within ``height_threshold``
      (2.5 cm) of their ground level: the foot is flat. Heel strike (toe still up),
      toe-off (heel already up) and swing (toe clearance is only 1-2 cm, but the ankle is
      high) are not contacts, so recorded walks score low;
    - it *slides* when planted and the horizontal (x, z) speed of its fastest joint
      (central difference times the frame rate) exceeds ``speed_threshold`` (0.3 m/s).

    Thresholds are in metres and m/s, converted with ``motion.skeleton.metres_per_unit``
    and ``motion.frame_time``, so the same defaults hold for any units and frame rate.
    Measured with the defaults on recorded CMU trials: 07_01, 07_03, 07_08 give 2.7-4.4 %
    of frames, 16_15 4.5 %, 35_01 (BVH) 11 % (marker drift on planted feet).

    ``motion`` needs ``positions() -> (time, joints, 3)``, ``frame_time`` (s) and
    ``skeleton.names`` / ``skeleton.metres_per_unit`` (a `locojax.io.Motion`).
    """
    if not (height_threshold > 0 and speed_threshold > 0):
        raise ValueError(
            f"height_threshold and speed_threshold must be positive, got {height_threshold}, {speed_threshold}"
        )
    names = tuple(motion.skeleton.names)
    groups = _foot_groups(names, foot_joints)
    scale = float(motion.skeleton.metres_per_unit)
    fps = 1.0 / float(motion.frame_time)
    pos = np.asarray(motion.positions(), dtype=np.float64) * scale  # metres
    if pos.shape[0] < 3:
        raise ValueError(f"motion has {pos.shape[0]} frames; foot skating needs at least 3")
    heights, speeds = [], []
    for idx in groups:
        feet = pos[:, idx, :]
        h = feet[:, :, 1] - np.percentile(feet[:, :, 1], ground_percentile, axis=0)
        v = np.linalg.norm(np.gradient(feet[:, :, [0, 2]], axis=0) * fps, axis=-1)
        heights.append(h.max(axis=1))
        speeds.append(v.max(axis=1))
    height = np.stack(heights, axis=1)
    speed = np.stack(speeds, axis=1)
    contact = height < height_threshold
    sliding = contact & (speed > speed_threshold)
    fraction = float(np.mean(np.any(sliding, axis=1)))
    feet_names = tuple(tuple(names[i] for i in idx) for idx in groups)
    return FootContacts(feet_names, height, speed, contact, sliding, fraction)


def foot_skate(
    motion,
    *,
    foot_joints=None,
    height_threshold: float = DEFAULT_HEIGHT_THRESHOLD,
    speed_threshold: float = DEFAULT_SPEED_THRESHOLD,
) -> float:
    """Fraction of frames (0..1) in which at least one planted foot slides.

    See `foot_contacts` for the definition and the thresholds (2.5 cm, 0.3 m/s, scaled
    to the file's units and frame rate). Compare a synthesised walk with the recorded
    trials measured the same way: recorded walks are not exactly 0.
    """
    return foot_contacts(
        motion,
        foot_joints=foot_joints,
        height_threshold=height_threshold,
        speed_threshold=speed_threshold,
    ).fraction


def distances_to_path(
    points: Float[np.ndarray, "time 3"], path: Float[np.ndarray, "npath 3"]
) -> Float[np.ndarray, " time"]:
    """Horizontal (x, z) distance (m) of each point to the polyline through ``path``.

    The nearest point on any segment of the polyline, not the sample with the same index:
    a walker running late or early along the path is not penalised.
    """
    p = np.asarray(points, dtype=np.float64)
    q = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or q.ndim != 2 or q.shape[1] != 3:
        raise ValueError(f"points and path must be (time, 3) arrays, got {p.shape} and {q.shape}")
    if q.shape[0] == 0 or p.shape[0] == 0:
        raise ValueError("points and path must not be empty")
    p, q = p[:, [0, 2]], q[:, [0, 2]]
    if q.shape[0] == 1:
        return np.linalg.norm(p - q[0], axis=1)
    a, d = q[:-1], np.diff(q, axis=0)  # segments a + t d, t in [0, 1]
    dd = np.maximum(np.sum(d * d, axis=1), 1e-300)
    out = np.empty(p.shape[0])
    chunk = max(1, 4_000_000 // a.shape[0])  # bound the (chunk, segments, 2) temporaries
    for i in range(0, p.shape[0], chunk):
        r = p[i : i + chunk, None, :] - a[None]
        t = np.clip(np.sum(r * d, axis=2) / dd, 0.0, 1.0)
        gap = r - t[..., None] * d
        out[i : i + chunk] = np.sqrt(np.min(np.sum(gap * gap, axis=2), axis=1))
    return out


def path_error(
    root_positions: Float[np.ndarray, "time 3"], path: Float[np.ndarray, "npath 3"]
) -> float:
    """Mean horizontal distance (m) of the root from the driving path.

    ``root_positions`` and ``path`` are ``(time, 3)`` in metres (y up); the distance of
    each root sample is to the nearest point of the polyline through ``path``
    (`distances_to_path`). Heights are ignored.
    """
    p = np.asarray(root_positions, dtype=np.float64)
    q = np.asarray(path, dtype=np.float64)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise ValueError("root_positions and path must be finite")
    return float(np.mean(distances_to_path(p, q)))
