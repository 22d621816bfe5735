"""Foot-plant clean-up: planted feet that stay put, on the character's own bones.

Synthesised walks skate: a foot that should be planted slides over the ground. This
module detects the contacts of each foot, gives every contact one plant position and
moves the legs (analytic two-bone IK, with a small root adjustment where a plant is out of
reach) so that the foot stays on it, blending the change into the neighbouring frames. It
follows Kovar, Schreiner & Gleicher, "Footskate cleanup for motion capture editing"
(SCA 2002): constraints per joint (heel = ankle, toe), plants chosen per contact, root
moved just enough and smoothly, IK with the knee kept in its original swivel plane, and
the foot's world orientation kept.

Only rotations of the hip, knee and ankle joints and the root position change: every other
translation stays as given (the rest offsets), so bone lengths are kept exactly.

Conventions are those of `locojax.io.Motion`: local rotations ``v_parent = R v_child``,
``translations[:, 0]`` is the root position, world y up, ground plane (x, z), file units
(``metres_per_unit`` converts; every threshold below is in metres, m/s or seconds and is
scaled by it and by the frame rate).

The algorithm (`footplant_cleanup`), per leg ``(hip, knee, ankle, toe)``:

1. **Contacts**, per joint: the toe while it is low and slow; the ankle while the whole
   foot is flat (ankle and toe low) and the ankle slow, so the heel's roll at heel strike
   and its rise at toe-off, when the ankle moves although the foot is down, are toe
   contacts only. Height is above the joint's ground level: the lowest of its 5-frame
   median heights within ``ground_window`` seconds (the CMU floor differs by up to ~5 cm
   from step to step within one trial), or with ``ground_window=0`` the
   ``ground_percentile`` percentile over the walk; speed is horizontal (central
   differences). Hysteresis: a joint enters contact below ``height_on`` *and* slower than
   ``speed_on``; it leaves above ``height_off``, faster than ``speed_off`` or once it has
   risen ``lift_off`` above its lowest point in the contact. Gaps shorter than
   ``min_gap`` are closed, contacts shorter than ``min_contact`` dropped.
2. **One plant per contact**: the joint's mean position over the contact, each frame
   weighted by ``1 / (1 + (v / plant_speed)^2)`` so the stillest frames count most, at
   the lowest height of the contact (``plant_on_floor``: the foot rests on the floor);
   segment ids come from a cumulative sum of contact starts (``jax.ops.segment_sum``).
   A toe contact that overlaps an ankle contact is put on the sphere of the foot's length
   around that ankle plant, so that the two plants fit the rigid foot.
3. **Targets**: the toe's plant during its contact; before and after, the displacement
   ``plant - original`` fades out with a smoothstep over ``blend`` seconds (between two
   contacts closer than ``2 blend`` the two displacements are interpolated, the weights
   summing to one). Without an ankle constraint the foot hangs from that toe target with
   its original orientation (the heel rises at toe-off as in the original, about the
   planted toe); the ankle's plant blends in and out around that the same way. Where the
   toe is planted and the ankle is not, the ankle is kept on the sphere of the foot's
   length around the toe and within the leg's reach (the circle where the two spheres
   meet): the heel rises further rather than the toe sliding.
   Ankle-contact frames the leg cannot reach without root help end the ankle contact
   where the toe is planted too (the heel rises: a walker's heel comes up when the
   straight stance leg can no longer reach it), and wherever even the largest root
   adjustment does not reach; toe-only frames that cannot be reached end the toe contact
   (``trim_passes`` rounds of trimming and re-planting).
   **Swing lift**: between contacts the foot is raised so that the toe clears the lower of
   its neighbouring toe plants by about ``swing_clearance`` (a smooth shortfall, nothing
   where it is already that high), faded in over ``swing_rise`` seconds from each contact.
4. **Root adjustment**: a leg may stretch to ``max_extension`` of thigh + shin (or as far
   as the original motion stretched it in that frame, if further). Beyond that the root
   is lowered (at most ``max_root_drop``), then shifted horizontally toward the target
   (at most ``max_root_shift``). The per-frame requirement is smoothed conservatively (a
   running maximum over ``2 root_smooth`` seconds, then two box filters of ``root_smooth``
   seconds), so the smoothed adjustment is never less than needed and changes at most by
   ``max / (root_smooth fps)`` per frame.
5. **Analytic two-bone IK**: the knee rotates about the leg-plane normal (its hinge; a
   hinge axis estimated from the whole walk when the leg is straight; knees bend forward
   about it, so a hyperextended knee, which synthesis sometimes gives, comes out mirrored
   to the same flexion) to give the hip-ankle distance, the hip rotates minimally to aim the ankle at the target and then
   about the hip-target axis to put the knee back in the plane of the original knee (the
   pole), faded out for nearly straight legs where that plane is undefined. The ankle's
   local rotation then keeps the foot's original world orientation, turned (with the toe
   constraint's weight) to aim the toe at its target.
6. **NaN-safe**: straight legs, parallel vectors and zero-length vectors go through
   double-``where`` guards (as in jaxlie), so values and gradients stay finite.

The maths is written once and runs in two namespaces, with static joint indices: on NumPy
arrays on the host (nothing compiled, so cleaning one walk of a new length costs
milliseconds, not a compilation), and on JAX arrays as pure JAX: `footplant_cleanup` can
be jitted and vmapped (`footplant_cleanup_batch` is the jitted vmap over a batch of
motions). `clean_footplants` is the host convenience on a `locojax.io.Motion`, and
`clean_chain_rotations` works on the arrays of the synthesis pipeline (pelvis path,
pelvis rotation, per-chain joint rotations).
"""

import functools
import itertools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .._xp import namespace as _ns
from ..io import Motion, Skeleton


class FootplantOptions(NamedTuple):
    """Thresholds and limits of the clean-up (metres, m/s, seconds; hashable, static under jit)."""

    #: a joint enters contact below this height (m) above its ground level ...
    height_on: float = 0.03
    #: ... and slower than this horizontal speed (m/s)
    speed_on: float = 1.0
    #: it leaves contact above this height (m) ...
    height_off: float = 0.04
    #: ... or faster than this speed (m/s)
    speed_off: float = 1.5
    #: ... or rises more than this (m) above its lowest point since the contact began (heel rise)
    lift_off: float = 0.03
    #: contacts shorter than this (s) are dropped
    min_contact: float = 0.05
    #: gaps between contacts shorter than this (s) are closed
    min_gap: float = 0.03
    #: ground level of each joint: the lowest of its (5-frame median) heights within this
    #: many seconds either side (the floor of a recording may differ by centimetres from step
    #: to step); 0 uses one level for the whole walk, the ``ground_percentile`` percentile
    ground_window: float = 0.5
    ground_percentile: float = 5.0
    #: a contact's plant is its mean position, each frame weighted by 1 / (1 + (v / this)^2)
    #: with v its speed (m/s): the stillest frames count most
    plant_speed: float = 0.1
    #: the plant's height is the lowest of the contact (the foot rests on the floor; else
    #: the weighted mean height)
    plant_on_floor: bool = True
    #: the plant displacement fades in and out over this long (s); shorter leaves fewer
    #: frames in which a low foot moves (measured: 0.1 s gives more foot skate than 0.06 s
    #: on every trial tried), at the price of faster foot motion around contacts
    blend: float = 0.06
    #: legs may stretch to this fraction of thigh + shin (or as far as the original did)
    max_extension: float = 0.98
    #: largest lowering of the root (m)
    max_root_drop: float = 0.03
    #: largest horizontal shift of the root (m)
    max_root_shift: float = 0.01
    #: time scale (s) of the root adjustment's smoothing
    root_smooth: float = 0.1
    #: rounds of ending contacts whose plant is out of reach
    trim_passes: int = 3
    #: a swing foot is raised so that its toe clears the ground (the lower of the toe plants
    #: before and after) by about this much (m; 0 turns it off). Without it a synthesised
    #: swing toe skims the floor, which the GMD skating ratio (toe below 5 cm and moving)
    #: counts as skating. Measured at its fastest 15 % of frames (mid-swing), the toe is
    #: 4.3-4.5 cm up in subject 16's straight walks, 7.4-8.8 cm in subject 07's, and
    #: 6.4-7.3 cm in the default model's walks at 0.8-1.6 m/s with this default
    swing_clearance: float = 0.06
    #: the lift fades in and out over this long (s) from the nearest contact. Short, so the
    #: toe is up by the time it moves fast, at the price of a quick lift (toe vertical
    #: acceleration, `GaitStatistics.toe_vertical_accel`, on 0.8-1.6 m/s lines: 95-111
    #: m/s^2 at 0.05 s, 60-80 at 0.1 s, 44-68 without the lift; recordings 30-49); 0.1 s
    #: leaves more low, fast toe frames (GMD ratio 11-13 % at 0.8-1.2 m/s instead of
    #: 6-8 %), measured
    swing_rise: float = 0.05

    def validated(self) -> "FootplantOptions":
        pos = ("height_on", "speed_on", "height_off", "speed_off", "lift_off", "plant_speed", "blend", "max_extension")
        for name in pos:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"footplant option {name} must be a positive number, got {v!r}")
        nonneg = ("min_contact", "min_gap", "ground_window", "max_root_drop", "max_root_shift", "root_smooth",
                  "swing_clearance", "swing_rise")
        for name in nonneg:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"footplant option {name} must be a non-negative number, got {v!r}")
        if self.height_off < self.height_on or self.speed_off < self.speed_on:
            raise ValueError(
                "footplant options: height_off >= height_on and speed_off >= speed_on are needed for hysteresis, "
                f"got heights {self.height_on}/{self.height_off} m and speeds {self.speed_on}/{self.speed_off} m/s"
            )
        if not 0 <= self.ground_percentile <= 100:
            raise ValueError(f"footplant option ground_percentile must be in [0, 100], got {self.ground_percentile}")
        if self.max_extension > 1:
            raise ValueError(f"footplant option max_extension must be at most 1 (of thigh + shin), got {self.max_extension}")
        if not isinstance(self.plant_on_floor, bool):
            raise ValueError(f"footplant option plant_on_floor must be True or False, got {self.plant_on_floor!r}")
        if isinstance(self.trim_passes, bool) or not isinstance(self.trim_passes, int) or self.trim_passes < 0:
            raise ValueError(f"footplant option trim_passes must be a non-negative int, got {self.trim_passes!r}")
        return self


#: the defaults (documented on each field of `FootplantOptions`)
DEFAULT_OPTIONS = FootplantOptions()


class Footplants(NamedTuple):
    """Result of `footplant_cleanup`.

    ``rotations`` and ``translations`` are the cleaned motion (same shapes as the input);
    ``contacts`` is ``(time, legs, 2)`` bool, the final ankle and toe contacts of each leg;
    ``root_offset`` is ``(time, 3)``, what was added to the root position (file units).
    NumPy arrays for NumPy input, JAX arrays otherwise.
    """

    rotations: jax.Array | np.ndarray
    translations: jax.Array | np.ndarray
    contacts: jax.Array | np.ndarray
    root_offset: jax.Array | np.ndarray


# --------------------------------------------------------------------------- two namespaces
#
# Every function below runs on NumPy arrays (on the host: one walk of any length cleaned
# without compiling anything) or on JAX arrays and tracers (jit, vmap, grad). The maths is
# written once against ``xp``; the few lax primitives without a NumPy counterpart have
# their host twin here.


def _stop(x):
    """``x`` with no gradient (NumPy arrays carry none)."""
    return x if _ns(x) is np else lax.stop_gradient(x)


def _set(a, idx, v, add: bool = False):
    """``a`` with ``a[idx]`` set to (or, with ``add``, increased by) ``v``, ``a`` unchanged."""
    if _ns(a, v) is not np:
        return a.at[idx].add(v) if add else a.at[idx].set(v)
    out = a.copy()
    if add:
        out[idx] += v
    else:
        out[idx] = v
    return out


_SEGMENT = {"sum": (jax.ops.segment_sum, np.add), "min": (jax.ops.segment_min, np.minimum),
            "max": (jax.ops.segment_max, np.maximum)}


def _segment(op: str, data, ids, n: int):
    """Sum, min or max of ``data`` rows per segment id (``n`` segments; empty ones 0, +inf, -inf)."""
    traced, ufunc = _SEGMENT[op]
    if _ns(data, ids) is not np:
        return traced(data, ids, num_segments=n)
    if op == "sum":
        init = 0
    elif np.issubdtype(data.dtype, np.floating):
        init = np.inf if op == "min" else -np.inf
    else:
        init = np.iinfo(data.dtype).max if op == "min" else np.iinfo(data.dtype).min
    out = np.full((n,) + data.shape[1:], init, data.dtype)
    ufunc.at(out, ids, data)
    return out


def _window(op: str, x, size: int):
    """Min, max or sum of ``x`` over windows of ``size`` frames along axis 0 ("VALID").

    Min and max by doubling (windows of 1, 2, 4, ... frames, then two overlapping ones:
    min and max are idempotent, so the overlap is free): about log2(size) operations per
    frame instead of ``size`` (XLA's CPU reduce_window is direct), exact either way.
    """
    xp = _ns(x)
    if op == "sum":
        if xp is np:
            return np.lib.stride_tricks.sliding_window_view(x, size, axis=0).sum(axis=-1)
        return lax.reduce_window(x, 0.0, lax.add, (size,) + (1,) * (x.ndim - 1), (1,) * x.ndim, "VALID")
    pick = xp.minimum if op == "min" else xp.maximum
    m, w = x, 1
    while 2 * w <= size:
        m = pick(m[: m.shape[0] - w], m[w:])
        w *= 2
    if w < size:
        m = pick(m[: m.shape[0] - (size - w)], m[size - w :])
    return m


def _median5(a, b, c, d, e):
    """Elementwise median of five arrays with seven min/max (a sort network; exact)."""
    xp = _ns(a, b, c, d, e)
    lo, hi = xp.maximum(xp.minimum(a, b), xp.minimum(c, d)), xp.minimum(xp.maximum(a, b), xp.maximum(c, d))
    return xp.maximum(xp.minimum(e, lo), xp.minimum(xp.maximum(e, lo), hi))


def _cumulative(op: str, x, reverse: bool = False):
    """Running max or min along axis 0."""
    if _ns(x) is not np:
        return (lax.cummax if op == "max" else lax.cummin)(x, reverse=reverse)
    acc = (np.maximum if op == "max" else np.minimum).accumulate
    return acc(x[::-1])[::-1] if reverse else acc(x)


def _map(f, in_axes: tuple, out_axes: int, *args):
    """``jax.vmap(f, in_axes, out_axes)(*args)``; on NumPy arguments a loop over the mapped axis."""
    if _ns(*(a for a in args if a is not None)) is not np:
        return jax.vmap(f, in_axes=in_axes, out_axes=out_axes)(*args)
    n = next(a.shape[ax] for a, ax in zip(args, in_axes, strict=True) if ax is not None)
    outs = [f(*(a if ax is None else np.take(a, i, axis=ax) for a, ax in zip(args, in_axes, strict=True)))
            for i in range(n)]
    if isinstance(outs[0], tuple):
        return tuple(np.stack(parts, axis=out_axes) for parts in zip(*outs, strict=True))
    return np.stack(outs, axis=out_axes)


# --------------------------------------------------------------------------- safe maths


def _tiny(dtype):
    # squared lengths below this count as zero (file units are cm or inches: bones are 1-100)
    return 1e-20 if np.finfo(dtype).bits >= 64 else 1e-10


def _sq(v):
    return (v * v).sum(axis=-1)


def _safe_norm(v):
    xp = _ns(v)
    sq = _sq(v)
    ok = sq > _tiny(v.dtype)
    return xp.where(ok, xp.sqrt(xp.where(ok, sq, 1.0)), 0.0)


def _safe_sqrt(x):
    """sqrt(max(x, 0)) with a zero (not infinite) gradient at and below 0."""
    xp = _ns(x)
    ok = x > _tiny(x.dtype)
    return xp.where(ok, xp.sqrt(xp.where(ok, x, 1.0)), 0.0)


def _safe_normalize(v):
    """v / |v|, and the zero vector (zero gradient) where |v| is ~0."""
    xp = _ns(v)
    sq = _sq(v)
    ok = sq > _tiny(v.dtype)
    safe = xp.where(ok, sq, 1.0)
    inv = xp.where(ok, 1.0 / np.sqrt(safe) if xp is np else lax.rsqrt(safe), 0.0)
    return v * inv[..., None]


def _safe_atan2(y, x):
    xp = _ns(y, x)
    ok = (y * y + x * x) > _tiny(x.dtype)
    return xp.where(ok, xp.arctan2(xp.where(ok, y, 0.0), xp.where(ok, x, 1.0)), 0.0)


def _safe_acos(c):
    xp = _ns(c)
    c = xp.clip(c, -1.0, 1.0)
    s2 = 1.0 - c * c
    ok = s2 > _tiny(c.dtype)
    s = xp.where(ok, xp.sqrt(xp.where(ok, s2, 1.0)), 0.0)
    return xp.arctan2(s, c)


def _dot(a, b):
    return (a * b).sum(axis=-1)


def _cross(a, b):
    return _ns(a, b).cross(a, b)


def _skew(v):
    xp = _ns(v)
    z = xp.zeros_like(v[..., 0])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return xp.stack(
        [xp.stack([z, -w, y], -1), xp.stack([w, z, -x], -1), xp.stack([-y, x, z], -1)], -2
    )


def _eye_like(v):
    xp = _ns(v)
    return xp.broadcast_to(xp.eye(3, dtype=v.dtype), v.shape[:-1] + (3, 3))


def _axis_angle(axis, angle):
    """Rodrigues: rotation by ``angle`` about the unit ``axis`` (identity for a zero axis)."""
    xp = _ns(axis, angle)
    K = _skew(axis)
    s, c1 = xp.sin(angle)[..., None, None], (1.0 - xp.cos(angle))[..., None, None]
    return _eye_like(axis) + s * K + c1 * (K @ K)


def _rotation_between(a, b, weight=None):
    """The smallest rotation turning direction ``a`` toward ``b``, by ``weight`` (0..1) of its angle.

    Written on ``v = a^ x b^`` (not its unit axis) with a series branch for ``|v| -> 0``,
    so parallel (and zero) vectors give the identity with finite gradients.
    """
    xp = _ns(a, b) if weight is None else _ns(a, b, weight)
    ua, ub = _safe_normalize(a), _safe_normalize(b)
    v = _cross(ua, ub)
    c = _dot(ua, ub)
    s = _safe_norm(v)
    theta = _safe_atan2(s, c)  # (0, 0) when a or b is zero
    w = xp.ones_like(c) if weight is None else weight
    ang = w * theta
    small = s < 1e-4
    s_ = xp.where(small, 1.0, s)
    k1 = xp.where(small, w, xp.sin(ang) / s_)  # sin(w theta) / |v|
    k2 = xp.where(small, 0.5 * w * w, (1.0 - xp.cos(ang)) / (s_ * s_))  # (1 - cos) / |v|^2
    K = _skew(v)
    return _eye_like(v) + k1[..., None, None] * K + k2[..., None, None] * (K @ K)


def _mv(R, v):
    return _ns(R, v).einsum("...ab,...b->...a", R, v)


def _mT(R):
    return _ns(R).swapaxes(R, -1, -2)


def _smoothstep(x):
    x = _ns(x).clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


# --------------------------------------------------------------------------- contacts


def _runs(c):
    """Per frame: the length of its run of equal values, and whether the run is interior."""
    xp = _ns(c)
    T = c.shape[0]
    change = xp.concatenate([xp.ones((1,), bool), c[1:] != c[:-1]])
    rid = xp.cumsum(change.astype(xp.int32)) - 1
    length = _segment("sum", xp.ones((T,), xp.int32), rid, T)[rid]
    interior = (rid > 0) & (rid < rid[-1])
    return length, interior


def _drop_short(c, min_frames: int):
    if min_frames <= 1:
        return c
    length, _ = _runs(c)
    return c & (length >= min_frames)


def _close_gaps(c, min_frames: int):
    if min_frames <= 1:
        return c
    length, interior = _runs(c)
    return c | (~c & interior & (length < min_frames))


def _hysteresis(enter, leave, height, lift):
    """(time, k) bool: in contact from an ``enter`` frame until the next ``leave`` frame, or
    until ``height`` rises more than ``lift`` above its lowest value since the contact began."""
    xp = _ns(enter, leave, height)

    def step(carry, inp):
        state, low = carry
        e, l_, h = inp
        new = xp.where(state, ~(l_ | (h - low > lift)), e)
        low = xp.where(new, xp.where(state, xp.minimum(low, h), h), xp.inf)
        return (new, low), new

    carry = (xp.zeros(enter.shape[1:], bool), xp.full(enter.shape[1:], xp.inf, height.dtype))
    if xp is not np:
        return lax.scan(step, carry, (enter, leave, height))[1]
    out = np.empty(enter.shape, bool)
    for t in range(enter.shape[0]):
        carry, out[t] = step(carry, (enter[t], leave[t], height[t]))
    return out


def _speed(x, fps):
    """Horizontal speed (central differences, one-sided at the ends) of (time, ..., 3) positions."""
    xp = _ns(x)
    d = xp.concatenate([x[1:2] - x[0:1], 0.5 * (x[2:] - x[:-2]), x[-1:] - x[-2:-1]], axis=0)
    return xp.sqrt(d[..., 0] ** 2 + d[..., 2] ** 2) * fps


def _ground(y, window: int, percentile: float):
    """Ground level of each column of ``y`` (time, k): running min of the 5-frame median
    over +-``window`` frames, or (``window`` 0) the ``percentile`` percentile of the whole column."""
    xp = _ns(y)
    T = y.shape[0]
    if window < 1:
        return xp.percentile(y, percentile, axis=0)[None]
    pad = xp.pad(y, ((2, 2), (0, 0)), mode="edge")
    med = _median5(*(pad[i : i + T] for i in range(5)))
    return _window("min", xp.pad(med, ((window, window), (0, 0)), mode="edge"), 2 * window + 1)


def detect_contacts(feet, fps: float, metres_per_unit: float = 1.0, options: FootplantOptions = DEFAULT_OPTIONS):
    """Ankle and toe contacts of each foot: ``(time, feet, 2, 3)`` positions -> ``(time, feet, 2)`` bool.

    ``feet[:, i, 0]`` is foot i's ankle, ``feet[:, i, 1]`` its toe (file units). Each joint
    has its own ground level (``FootplantOptions.ground_window``). The *toe* is in contact
    while it is low and slow; the *ankle* only while the whole foot is flat (ankle and toe
    both low) and the ankle is slow, so the heel's roll at heel strike and its rise at
    toe-off, when the ankle moves although the foot is on the ground, are not ankle
    contacts (the toe contact covers toe-off). Hysteresis: enter below ``height_on`` and
    slower than ``speed_on``, leave above ``height_off``, faster than ``speed_off``, or
    ``lift_off`` above the lowest point since the contact began; then gap closing and
    minimum duration. Thresholds in metres and m/s. NumPy in, NumPy out (on the host), or
    JAX (jit, vmap; no gradient flows through the detection).
    """
    o = options
    xp = _ns(feet)
    T = feet.shape[0]
    x = _stop(feet).reshape(T, -1, 3) * metres_per_unit
    h = (x[..., 1] - _ground(x[..., 1], round(o.ground_window * fps), o.ground_percentile)).reshape(feet.shape[:3])
    v = _speed(x, fps).reshape(feet.shape[:3])
    low, high = h < o.height_on, h > o.height_off
    slow, fast = v < o.speed_on, v > o.speed_off
    both_low = low[..., 0] & low[..., 1]
    either_high = high[..., 0] | high[..., 1]
    enter = xp.stack([both_low & slow[..., 0], low[..., 1] & slow[..., 1]], -1)
    leave = xp.stack([either_high | fast[..., 0], high[..., 1] | fast[..., 1]], -1)
    c = _hysteresis(enter.reshape(T, -1), leave.reshape(T, -1), h.reshape(T, -1), o.lift_off)
    gap, short = round(o.min_gap * fps), round(o.min_contact * fps)
    fixed = _map(lambda ci: _drop_short(_close_gaps(ci, gap), short), (1,), 1, c)
    return fixed.reshape(feet.shape[:3])


# --------------------------------------------------------------------------- plants and targets


def _plants(c, x, weight, floor: bool):
    """Weighted mean position of each contact: (segments T + 1, 3), and each frame's segment
    id (T for none); with ``floor`` the plant's height is the lowest of the contact."""
    xp = _ns(c, x, weight)
    T = c.shape[0]
    prev = xp.concatenate([xp.zeros((1,), bool), c[:-1]])
    sid = xp.cumsum((c & ~prev).astype(xp.int32)) - 1
    sid = xp.where(c, sid, T)
    cf = c.astype(x.dtype) * weight
    n = _segment("sum", cf, sid, T + 1)
    s = _segment("sum", x * cf[:, None], sid, T + 1)
    p = s / xp.maximum(n, 1e-30)[:, None]
    if floor:
        low = _segment("min", xp.where(c, x[:, 1], xp.inf), sid, T + 1)
        p = _set(p, (slice(None), 1), xp.where(xp.isfinite(low), low, p[:, 1]))
    return p, sid


def _blend(c, disp, frames: int):
    """Displacement per frame: ``disp`` in contact, faded out around each contact.

    Returns the (time, 3) displacement and the (time,) weights of the previous (or current)
    contact and of the next one: their sum is 1 in contact and 0 far from any.
    """
    xp = _ns(c, disp)
    T = c.shape[0]
    dt = disp.dtype
    idx = xp.arange(T)
    last = _cumulative("max", xp.where(c, idx, -1))
    nxt = _cumulative("min", xp.where(c, idx, T), reverse=True)
    has_l, has_n = last >= 0, nxt < T
    gap = nxt - last - 1
    # (in contact gap + 1 is 0: those frames take weight 1 below, R = 1 keeps them finite)
    R = xp.where(has_l & has_n & (gap + 1 <= 2 * frames), xp.maximum(gap + 1, 1), frames).astype(dt)
    wl = xp.where(has_l, _smoothstep(1.0 - (idx - last).astype(dt) / R), 0.0)
    wn = xp.where(has_n, _smoothstep(1.0 - (nxt - idx).astype(dt) / R), 0.0)
    wl = xp.where(c, 1.0, wl)
    wn = xp.where(c, 0.0, wn)
    d = wl[:, None] * disp[xp.clip(last, 0, T - 1)] + wn[:, None] * disp[xp.clip(nxt, 0, T - 1)]
    return d, wl, wn


def _onto_reach(a, t, hip, foot_len, radius):
    """``a`` if the hip reaches it, else the nearest point to it that keeps the foot's length
    from the toe ``t`` and is ``radius`` from the hip (the circle where the two spheres meet;
    the point toward the hip when they do not meet)."""
    xp = _ns(a, t, hip, foot_len, radius)
    to_hip = hip - t
    D = xp.maximum(_safe_norm(to_hip), _tiny(a.dtype))
    u = _safe_normalize(to_hip)
    x = xp.clip((foot_len**2 - radius**2 + D**2) / (2.0 * D), -foot_len, foot_len)
    rho = _safe_sqrt(foot_len**2 - x**2)
    centre = t + x[:, None] * u
    v = a - centre
    v = v - _dot(v, u)[:, None] * u
    p = centre + rho[:, None] * _safe_normalize(v)
    return xp.where((_sq(a - hip) > radius**2)[:, None], p, a)


def _swing_lift(c_any, ct, toe_y, plant_y, clear, rise):
    """How far (file units) to raise a swing foot so that its toe clears the ground by about
    ``clear``: the ground is the lower of the toe plants before and after (``plant_y``, the
    plant height of each toe-contact frame), the shortfall is a soft plus
    ``(d + sqrt(d^2 + eps^2)) / 2`` with ``eps = clear / 5`` (smooth, and small where the toe
    is already high), faded in and out by a smoothstep over ``rise`` frames from the nearest
    contact of either joint, so contacts and their plants are untouched."""
    xp = _ns(c_any, ct, toe_y, plant_y)
    T = toe_y.shape[0]
    idx = xp.arange(T)
    near = xp.minimum(
        idx - _cumulative("max", xp.where(c_any, idx, -1)),
        _cumulative("min", xp.where(c_any, idx, T), reverse=True) - idx,
    )
    last = _cumulative("max", xp.where(ct, idx, -1))
    nxt = _cumulative("min", xp.where(ct, idx, T), reverse=True)
    ground = xp.minimum(
        xp.where(last >= 0, plant_y[xp.clip(last, 0, T - 1)], xp.inf),
        xp.where(nxt < T, plant_y[xp.clip(nxt, 0, T - 1)], xp.inf),
    )
    ok = xp.isfinite(ground)
    d = clear - (toe_y - xp.where(ok, ground, 0.0))
    need = 0.5 * (d + xp.sqrt(d * d + (0.2 * clear) ** 2))
    return xp.where(ok, _smoothstep(near.astype(toe_y.dtype) / rise) * need, 0.0)


def _leg_targets(ca, ct, xa, xt, wa, wt, hip, radius, foot_len, foot_len_t, frames, floor, clear, rise):
    """Ankle target, toe target and the ankle and toe weights of one leg (see the module
    docstring); ``wa``, ``wt`` weigh each frame in the mean that gives the plant; ``clear``
    and ``rise`` (file units, frames) are the swing lift's (`_swing_lift`; 0 turns it off)."""
    xp = _ns(ca, ct, xa, xt, wa, wt)
    T = ca.shape[0]
    pa, sa = _plants(ca, xa, wa, floor)
    pt, st = _plants(ct, xt, wt, floor)
    # a toe contact overlapping an ankle contact: put its plant at the foot's length from it
    aseg = _segment("max", xp.where(ca & ct, sa, -1), st, T + 1)
    has = aseg >= 0
    anchor = pa[xp.clip(aseg, 0, T)]
    pt = xp.where(has[:, None], anchor + foot_len * _safe_normalize(pt - anchor), pt)
    dt_, wt_prev, wt_next = _blend(ct, pt[st] - xt, frames)
    t = xt + dt_
    wt = wt_prev + wt_next
    # without an ankle constraint the foot hangs from the toe target with its original
    # orientation (the heel rises at toe-off as in the original); the ankle plant then
    # blends in and out around that
    free = xa + dt_
    da, wa_prev, wa_next = _blend(ca, pa[sa] - free, frames)
    a = free + da
    # The toe constraint keeps the ankle on the sphere of the foot's length around the toe
    # target, and (toe-off) within the leg's reach, pivoting the foot about the toe: fully
    # during a toe contact, except where the ankle is planted itself (its plant wins; the
    # plants of overlapping contacts already fit the foot). Around a toe contact the weight
    # fades with the toe's, and gives way to an ankle contact about to start.
    on_sphere = t + foot_len_t[:, None] * _safe_normalize(a - t)
    on_sphere = _onto_reach(on_sphere, t, hip, foot_len_t, radius)
    w = xp.where(ct, 1.0 - ca.astype(a.dtype), wt * (1.0 - xp.where(ca, 1.0, wa_next)))
    a = a + w[:, None] * (on_sphere - a)
    if clear > 0:
        lift = _swing_lift(ca | ct, ct, t[:, 1], pt[st, 1], clear, rise)
        a = _set(a, (slice(None), 1), a[:, 1] + lift)
        t = _set(t, (slice(None), 1), t[:, 1] + lift)
    return a, t, wa_prev + wa_next, wt


def _reach(hip, target, radius, drop, shift):
    """Hip-target distance left after the largest allowed root drop and shift, minus ``radius``."""
    xp = _ns(hip, target, radius)
    d = target - hip
    rho = xp.sqrt(d[..., 0] ** 2 + d[..., 2] ** 2)
    dy = hip[..., 1] - target[..., 1]
    dy = xp.where(dy > 0, xp.maximum(dy - drop, 0.0), -dy)
    rho = xp.maximum(rho - shift, 0.0)
    return xp.sqrt(rho * rho + dy * dy) - radius


def _smooth_upper(x, k: int):
    """A smooth signal >= x (x >= 0): running max over +-2k, then two box filters of +-k."""
    if k < 1:
        return x
    xp = _ns(x)
    m = _window("max", xp.pad(x, (2 * k, 2 * k), mode="edge"), 4 * k + 1)
    for _ in range(2):
        m = _window("sum", xp.pad(m, (k, k), mode="edge"), 2 * k + 1) / (2 * k + 1)
    return m


def _root_offset(hips, targets, radii, drop_max, shift_max, k):
    """Root displacement (time, 3) that brings every target within its leg's radius.

    ``hips``, ``targets``: (time, legs, 3); ``radii``: (time, legs).
    """
    xp = _ns(hips, targets, radii)
    d = targets - hips
    rho2 = d[..., 0] ** 2 + d[..., 2] ** 2
    dy = hips[..., 1] - targets[..., 1]
    r2 = radii * radii
    # lower the root: the largest drop any leg needs (capped), smoothed
    need = dy - _safe_sqrt(r2 - rho2)
    far = (_sq(d) > r2) & (dy > 0)
    drop = _smooth_upper(xp.where(far, xp.clip(need, 0.0, drop_max), 0.0).max(axis=1), k)
    # then shift it horizontally toward the targets still out of reach (capped, smoothed)
    dy2 = d[..., 1] + drop[:, None]
    flat = xp.stack([d[..., 0], d[..., 2]], -1)
    need = xp.maximum(_safe_norm(flat) - _safe_sqrt(r2 - dy2 * dy2), 0.0)
    shift = (need[..., None] * _safe_normalize(flat)).sum(axis=1)  # (time, 2)
    norm = _safe_norm(shift)
    big = norm > shift_max
    shift = shift * xp.where(big, shift_max / xp.where(big, norm, 1.0), 1.0)[:, None]

    def signed(v):
        return _smooth_upper(xp.maximum(v, 0.0), k) - _smooth_upper(xp.maximum(-v, 0.0), k)

    return xp.stack([signed(shift[:, 0]), -drop, signed(shift[:, 1])], -1)


# --------------------------------------------------------------------------- IK


def two_bone_ik(hip, knee, ankle, target, hinge=None, pole=None):
    """Analytic two-bone IK: world rotation changes that put the ankle on ``target``.

    ``hip``, ``knee``, ``ankle``, ``target`` are ``(..., 3)`` world positions. The knee
    turns about its hinge (the normal of the hip-knee-ankle plane, ``hinge`` where the leg
    is straight; with ``hinge`` given the knee always bends forward about it, so a
    hyperextended knee comes out mirrored to the same flexion) to make ``|ankle - hip| = |target - hip|`` (clamped to the reachable
    range: an unreachable target gets a straight, or fully folded, leg pointing at it); the
    hip then turns minimally to aim the ankle at the target, and about the hip-target axis
    so that the knee lies in the plane through hip, target and ``pole`` (default: the
    original knee), faded out for nearly straight legs (bends under ~6 degrees) and for a
    pole within ~6 degrees of the hip-target line (seen from the hip), where the plane is
    ill-defined: the hip then turns minimally.

    Returns ``(G, K)``: ``(..., 3, 3)`` world rotations such that the new hip world rotation
    is ``G @ W_hip`` and the new knee world rotation ``G @ K @ W_knee``; bone lengths are
    unchanged because only rotations are.
    """
    xp = _ns(hip, knee, ankle, target)
    thigh, shin = knee - hip, ankle - knee
    l1, l2 = _safe_norm(thigh), _safe_norm(shin)
    cross = _cross(thigh, shin)
    denom = xp.maximum(l1 * l2, _tiny(hip.dtype))
    sign = xp.ones_like(l1)
    if hinge is not None:
        # the knee bends forward about the hinge: a hyperextended knee has negative bend
        h = _safe_normalize(hinge)
        sign = xp.where(_dot(cross, h) >= 0, 1.0, -1.0)
        n = _safe_normalize(sign[..., None] * cross + 1e-3 * (l1 * l2)[..., None] * h)
    else:
        n = _safe_normalize(cross)
    phi = sign * _safe_atan2(_safe_norm(cross) / denom, _dot(thigh, shin) / denom)
    to_target = target - hip
    d2 = _sq(to_target)
    phi_new = _safe_acos((d2 - l1 * l1 - l2 * l2) / (2.0 * denom))
    K = _axis_angle(n, phi_new - phi)
    ankle1 = knee + _mv(K, shin)
    Q = _rotation_between(ankle1 - hip, to_target)
    knee2 = hip + _mv(Q, thigh)
    u = _safe_normalize(to_target)
    if pole is None:
        # the plane through hip, target and the original knee; a hyperextended knee, which
        # the IK bends forward, is first mirrored across the original hip-ankle line
        u0 = _safe_normalize(ankle - hip)
        off = thigh - _dot(thigh, u0)[..., None] * u0
        p = thigh - (1.0 - sign)[..., None] * off
    else:
        p = pole - hip
    p_len = _safe_norm(p)
    p = p - _dot(p, u)[..., None] * u
    k = (knee2 - hip) - _dot(knee2 - hip, u)[..., None] * u
    psi = _safe_atan2(_dot(u, _cross(k, p)), _dot(k, p))
    # the swivel plane is only defined for a bent leg: full weight once the thigh is 3 degrees
    # off the hip-target line (a knee bend of about 6 degrees), none for a straight leg;
    # and the nearest knee only for a pole off that line: full weight once the pole is 6
    # degrees off it, none on it (every swivel is then about as near, and the one taken,
    # often near 90 degrees, would be decided by rounding errors)
    bend = _safe_norm(k) / xp.maximum(l1, _tiny(hip.dtype))
    off_line = _safe_norm(p) / xp.maximum(p_len, _tiny(hip.dtype))
    psi = psi * _smoothstep(bend / math.sin(math.radians(3.0))) * _smoothstep(off_line / math.sin(math.radians(6.0)))
    G = _axis_angle(u, psi) @ Q
    return G, K


# --------------------------------------------------------------------------- the core


def _chain_to(parents, joints):
    need = set()
    for j in joints:
        while j >= 0 and j not in need:
            need.add(j)
            j = parents[j]
    return sorted(need)


def _fk(rotations, translations, parents, needed):
    W, P = {}, {}
    for j in needed:
        p = parents[j]
        if p < 0:
            W[j], P[j] = rotations[:, j], translations[:, j]
        else:
            W[j] = W[p] @ rotations[:, j]
            P[j] = P[p] + _mv(W[p], translations[:, j])
    return W, P


def footplant_cleanup(
    rotations,
    translations,
    offsets,
    parents: tuple,
    legs: tuple,
    fps: float,
    metres_per_unit: float = 1.0,
    options: FootplantOptions = DEFAULT_OPTIONS,
) -> Footplants:
    """Foot-plant clean-up of one motion.

    On NumPy arrays it runs on the host (nothing is compiled: one walk of any length is
    cleaned in milliseconds); on JAX arrays it is pure JAX (jit with the last five
    arguments static, vmap, grad), with the same maths.

    Arguments:
        rotations: ``(time, joints, 3, 3)`` local rotations (``v_parent = R v_child``).
        translations: ``(time, joints, 3)`` local translations, row 0 the root position
            (file units). Bone vectors are these translations (the rest offsets, as
            `locojax.io` readers give them), so bone lengths are kept exactly.
        offsets: ``(joints, 3)`` rest offsets (the skeleton's); kept in the signature for the
            batch path, which shares them between motions; the maths uses ``translations``.
        parents: static tuple, parent of each joint (``-1`` for the root, joint 0).
        legs: static tuple of ``(hip, knee, ankle, toe)`` joint indices, one per leg
            (`leg_joints`).
        fps: frames per second (static).
        metres_per_unit: file unit in metres (static).
        options: `FootplantOptions` (static).

    Returns:
        `Footplants`: cleaned rotations and translations, the contacts used and the root offset.
    """
    o = options
    del offsets
    if parents[0] != -1:
        raise ValueError("footplant_cleanup: joint 0 must be the root (parents[0] == -1)")
    T = rotations.shape[0]
    if T < 3:
        raise ValueError(f"footplant_cleanup needs at least 3 frames, got {T}")
    xp = _ns(rotations, translations)
    dtype = rotations.dtype
    translations = translations.astype(dtype)
    W, P = _fk(rotations, translations, parents, _chain_to(parents, [leg[3] for leg in legs]))
    frames = max(1, round(o.blend * fps))
    short = round(o.min_contact * fps)
    unit = 1.0 / metres_per_unit
    drop_max, shift_max = o.max_root_drop * unit, o.max_root_shift * unit
    smooth = round(o.root_smooth * fps)
    clear, rise = o.swing_clearance * unit, max(1.0, o.swing_rise * fps)

    def per_leg(k, src):
        return xp.stack([src[leg[k]] for leg in legs], axis=1)

    hip, knee, ankle, toe = (per_leg(k, P) for k in range(4))  # (T, legs, 3)
    w_hip, w_knee, w_ankle = (per_leg(k, W) for k in range(3))  # (T, legs, 3, 3)
    tr_knee, tr_ankle, tr_toe = (xp.stack([translations[:, leg[k]] for leg in legs], axis=1) for k in (1, 2, 3))

    c0 = detect_contacts(xp.stack([ankle, toe], axis=2), fps, metres_per_unit, o)

    l1, l2 = _safe_norm(tr_knee), _safe_norm(tr_ankle)
    radius = xp.minimum(xp.maximum(o.max_extension * (l1 + l2), _safe_norm(ankle - hip)), l1 + l2)  # (T, legs)
    foot_t = _safe_norm(tr_toe)
    foot_mean = foot_t.mean(axis=0)

    # plants: means over each contact weighted toward its stillest frames
    v = _speed(_stop(xp.stack([ankle, toe], axis=2)) * metres_per_unit, fps)  # (T, legs, 2)
    still = 1.0 / (1.0 + (v / o.plant_speed) ** 2)
    def plan(*args):
        return _map(
            lambda ca, ct, xa, xt, wa, wt, h, r, fl, flt: _leg_targets(
                ca, ct, xa, xt, wa, wt, h, r, fl, flt, frames, o.plant_on_floor, clear, rise
            ),
            (1, 1, 1, 1, 1, 1, 1, 1, 0, 1), 1, *args,
        )

    frozen = [_stop(x) for x in (hip, radius)]

    def round_(i, carry):
        c, _ = carry
        tg = plan(c[..., 0], c[..., 1], ankle, toe, still[..., 0], still[..., 1], hip, radius, foot_mean, foot_t)
        a_tg, t_tg = _stop(tg[0]), _stop(tg[1])
        strict = _reach(frozen[0], a_tg, frozen[1], 0.0, 0.0) > 0
        loose = _reach(frozen[0], a_tg, frozen[1], drop_max, shift_max) > 0
        toe_far = _reach(frozen[0], t_tg, frozen[1] + foot_mean[None], drop_max, shift_max) > 0
        # Out of reach: end the ankle contact there; if the toe is planted too, already where
        # the leg would need the root's help (the heel rises at toe-off: the foot pivots about
        # the toe instead). Where the toe is the only constraint left and even the root
        # adjustment cannot bring it within the leg's and the foot's length, end that too.
        ca = c[..., 0] & ~loose & ~(strict & c[..., 1])
        ct = c[..., 1] & ~(toe_far & ~ca)
        trimmed = _map(lambda ci: _drop_short(ci, short), (1,), 1, xp.stack([ca, ct], -1).reshape(T, -1)).reshape(c.shape)
        return xp.where(i < o.trim_passes, trimmed, c), tg

    init = (c0, (ankle, toe, foot_t, foot_t))
    if xp is np:
        carry = init
        for i in range(o.trim_passes + 1):
            carry = round_(i, carry)
    else:
        carry = lax.fori_loop(0, o.trim_passes + 1, round_, init)
    c, (a_target, t_target, _, w_toe) = carry

    delta = _root_offset(hip, a_target, radius, drop_max, shift_max, smooth)

    # hinge axis for straight legs: the walk's mean knee axis, in the hip's frame
    n_loc = _mv(_mT(w_hip), _cross(knee - hip, ankle - knee))
    axis = _safe_normalize(_stop(n_loc).sum(axis=0) + xp.array([[_tiny(dtype), 0.0, 0.0]], dtype))
    hinge = _mv(w_hip, xp.broadcast_to(axis[None], w_hip.shape[:-1]))
    d3 = delta[:, None]
    G, Kr = two_bone_ik(hip + d3, knee + d3, ankle + d3, a_target, hinge=hinge)
    new_hip = G @ w_hip
    new_knee = G @ Kr @ w_knee
    foot_vec = _mv(w_ankle, tr_toe)
    new_foot = _rotation_between(foot_vec, t_target - a_target, w_toe) @ w_ankle

    new_rot = rotations
    for i, (h, k, a, _) in enumerate(legs):
        new_rot = _set(new_rot, (slice(None), h), _mT(W[parents[h]]) @ new_hip[:, i])
        new_rot = _set(new_rot, (slice(None), k), _mT(new_hip[:, i]) @ new_knee[:, i])
        new_rot = _set(new_rot, (slice(None), a), _mT(new_knee[:, i]) @ new_foot[:, i])
    new_tr = _set(translations, (slice(None), 0), delta, add=True)
    return Footplants(new_rot, new_tr, c, delta)


_STATIC = ("parents", "legs", "fps", "metres_per_unit", "options")
# A motion of one shape is seldom cleaned many times on a device, and LLVM's optimisation
# of this program costs more than it gains: without it the compile takes half the CPU time
# (about 3 s instead of 6 s) and cleaning 800 frames 0.2 s instead of 0.09 s, with the
# same results. (`clean_footplants` runs on the host and compiles nothing.)
footplant_cleanup_jit = jax.jit(
    footplant_cleanup, static_argnames=_STATIC, compiler_options={"xla_backend_optimization_level": 0}
)
footplant_cleanup_jit.__doc__ = "`footplant_cleanup`, jitted (keyword arguments for the static ones)."


@functools.partial(jax.jit, static_argnames=_STATIC)
def footplant_cleanup_batch(
    rotations, translations, offsets, parents: tuple, legs: tuple, fps: float, metres_per_unit: float = 1.0,
    options: FootplantOptions = DEFAULT_OPTIONS,
) -> Footplants:
    """`footplant_cleanup` vmapped over a leading batch axis of ``rotations`` (B, T, J, 3, 3)
    and ``translations`` (B, T, J, 3), one skeleton for all; jitted (static arguments by keyword)."""

    def one(r, t):
        return footplant_cleanup(r, t, offsets, parents, legs, fps, metres_per_unit, options)

    return jax.vmap(one)(rotations, translations)


# --------------------------------------------------------------------------- front ends


def leg_joints(skeleton: Skeleton, spec=None) -> tuple:
    """``((hip, knee, ankle, toe), ...)`` joint indices of the two legs, from the chain spec.

    The first four joints of chains S1 (left leg) and S2 (right leg): e.g. ``lfemur,
    ltibia, lfoot, ltoes`` (CMU ASF) or ``LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase`` (BVH).
    ``spec=None`` detects a shipped spec. Each joint must be the previous one's child.
    """
    from .chains import detect_chain_spec

    spec = detect_chain_spec(skeleton) if spec is None else spec
    out = []
    for name, joints in spec.chains[:2]:
        if len(joints) < 4:
            raise ValueError(
                f"foot-plant clean-up: chain {name!r} of spec {spec.name!r} has {len(joints)} joints; "
                "it needs hip, knee, ankle and toe"
            )
        idx = tuple(skeleton.index(j) for j in joints[:4])
        for a, b in itertools.pairwise(idx):
            if skeleton.parents[b] != a:
                raise ValueError(
                    f"foot-plant clean-up: in chain {name!r}, {skeleton.names[b]!r} is not the child of "
                    f"{skeleton.names[a]!r}; the first four joints must be hip -> knee -> ankle -> toe"
                )
        out.append(idx)
    return tuple(out)


def _options(options: FootplantOptions | None, overrides: dict) -> FootplantOptions:
    base = FootplantOptions() if options is None else options
    bad = sorted(set(overrides) - set(FootplantOptions._fields))
    if bad:
        raise TypeError(f"unknown foot-plant option(s) {bad}; options: {', '.join(FootplantOptions._fields)}")
    return base._replace(**overrides).validated()


def cleanup_options(cleanup) -> FootplantOptions | None:
    """The ``cleanup`` argument of the synthesis functions: ``True`` the default options,
    ``False`` none (no clean-up), or a `FootplantOptions` (validated)."""
    if isinstance(cleanup, FootplantOptions):
        return cleanup.validated()
    if isinstance(cleanup, (bool, np.bool_)):
        return DEFAULT_OPTIONS if cleanup else None
    raise TypeError(f"cleanup must be True, False or a FootplantOptions, got {cleanup!r}")


def clean_footplants(motion: Motion, spec=None, *, options: FootplantOptions | None = None,
                     return_contacts: bool = False, **overrides):
    """Foot-plant clean-up of a `locojax.io.Motion` (numpy in, numpy out, float64).

    ``spec`` (a `locojax.locomotion.chains.ChainSpec`, default: detected) names the legs; options are
    `FootplantOptions` fields as keywords (``height_on=0.04``) or an ``options`` object.
    Returns the cleaned Motion (same skeleton and frame time), and with
    ``return_contacts=True`` also the ``(time, 2, 2)`` ankle/toe contacts per leg.
    """
    o = _options(options, overrides)
    sk = motion.skeleton
    legs = leg_joints(sk, spec)
    res = footplant_cleanup(
        np.asarray(motion.rotations, np.float64),
        np.asarray(motion.translations, np.float64),
        np.asarray(sk.offsets, np.float64),
        parents=tuple(sk.parents),
        legs=legs,
        fps=float(motion.frame_rate),
        metres_per_unit=float(sk.metres_per_unit),
        options=o,
    )
    out = Motion(sk, motion.frame_time, np.asarray(res.rotations), np.asarray(res.translations))
    return (out, np.asarray(res.contacts)) if return_contacts else out


def clean_chain_rotations(
    skeleton: Skeleton, spec, fps: float, pelvis_position, pelvis_rotation, chain_rotations,
    options: FootplantOptions = DEFAULT_OPTIONS,
):
    """Clean-up on the synthesis pipeline's arrays (pure JAX: jit, vmap).

    ``skeleton`` and ``spec`` give the joints (their names, parents and ``metres_per_unit``
    must be static; ``skeleton.offsets`` may be traced, as inside an ``eqx.filter_jit``
    that takes the model), ``fps`` and ``options`` are static. ``pelvis_position``
    ``(time, 3)`` in metres, ``pelvis_rotation`` ``(time, 3, 3)`` world, ``chain_rotations``
    five ``(time, joints, 3, 3)`` local rotations (S1..S5, the spec's order). The skeleton
    pose is assembled as `locojax.locomotion.chains.chains_to_motion` does (dropped joints identity,
    rest offsets, pelvis ancestors identity), cleaned, and split again: returns
    ``(pelvis_position, pelvis_rotation, chain_rotations)``; only the pelvis position and
    the leg chains change.
    """
    T = pelvis_position.shape[0]
    dtype = pelvis_position.dtype
    parents = tuple(skeleton.parents)
    pelvis = skeleton.index(spec.pelvis)
    offsets = jnp.asarray(skeleton.offsets).astype(dtype)
    chain = []
    j = pelvis
    while j > 0:
        chain.append(j)
        j = parents[j]
    above = jnp.sum(offsets[jnp.array(chain, dtype=jnp.int32)], axis=0) if chain else jnp.zeros(3, dtype)
    # Only the joints from the root to the toes enter the clean-up (its forward kinematics
    # and IK), so the pose is assembled on them alone: a third of the CMU skeleton's joints.
    legs = leg_joints(skeleton, spec)
    need = _chain_to(parents, [leg[3] for leg in legs])
    sub = {j: i for i, j in enumerate(need)}
    given = {pelvis: pelvis_rotation.astype(dtype)}
    for (_, joints), r in zip(spec.chains, chain_rotations, strict=True):
        given.update((skeleton.index(n), r[:, k].astype(dtype)) for k, n in enumerate(joints))
    eye = jnp.broadcast_to(jnp.eye(3, dtype=dtype), (T, 3, 3))
    rot = jnp.stack([given.get(j, eye) for j in need], axis=1)
    tr = jnp.broadcast_to(offsets[jnp.array(need)][None], (T, len(need), 3))
    tr = tr.at[:, 0].set(pelvis_position / skeleton.metres_per_unit - above[None])
    res = footplant_cleanup(
        rot, tr, offsets[jnp.array(need)], tuple(sub[parents[j]] if parents[j] >= 0 else -1 for j in need),
        tuple(tuple(sub[j] for j in leg) for leg in legs), fps, skeleton.metres_per_unit, options,
    )
    new_pos = (res.translations[:, 0] + above[None]) * skeleton.metres_per_unit
    out = []
    for (_, joints), r in zip(spec.chains, chain_rotations, strict=True):
        idx = [skeleton.index(n) for n in joints]
        if not any(j in sub for j in idx):
            out.append(r)
            continue
        out.append(jnp.stack([res.rotations[:, sub[j]] if j in sub else r[:, k].astype(dtype) for k, j in enumerate(idx)], 1))
    # the clean-up changes hip, knee and ankle rotations and the root position only
    return new_pos, pelvis_rotation.astype(dtype), tuple(out)
