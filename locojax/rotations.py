r"""Rotations: Euler angles <-> rotation matrix <-> unit quaternion (wxyz) <-> exponential map.

All functions are JAX (jit / vmap / grad safe), accept NumPy or JAX input and work on
arbitrary leading batch dimensions: vectors ``(..., 3)``, matrices ``(..., 3, 3)`` and
quaternions ``(..., 4)``.

``host`` holds the same functions (`euler_to_matrix`, `matrix_to_euler`,
`expmap_to_matrix`, `matrix_to_expmap`, `make_expmap_continuous`) run in NumPy: one
formula, evaluated by NumPy on NumPy input, so converting a recording of any length on
the host compiles no XLA program. They return NumPy arrays.

Conventions (method.md section 2)
---------------------------------
* Rotation matrices act on column vectors and map child-frame coordinates to
  parent-frame coordinates: ``v_parent = R @ v_child``.
* Quaternions are **scalar first**, ``q = [w, x, y, z]`` (the ``_wxyz`` in every name);
  ``q`` and ``-q`` are the same rotation. SciPy's ``Rotation.as_quat`` is ``xyzw``.
* Euler angles are **intrinsic Tait-Bryan** angles as in BVH: the order string lists
  the axes in the order the channels appear, so ``order="ZYX"`` with angles
  ``(a, b, c)`` is ``R = Rz(a) @ Ry(b) @ Rx(c)``. This equals SciPy's
  ``Rotation.from_euler("ZYX", ...)`` (upper case = intrinsic). Units are never
  implied: every Euler function takes a required keyword ``degrees``.
* Exponential map (Grassia 1998): a vector ``v = theta * u`` (angle ``theta`` in
  radians about the unit axis ``u``) with
  ``exp(v) = [cos(theta/2), sin(theta/2) u]`` (wxyz) and
  ``log(q) = 2 atan2(|q_v|, q_w) q_v / |q_v|`` after choosing the sign of ``q`` with
  ``q_w >= 0``, so the log map returns angles in ``[0, pi]``. It equals SciPy's
  ``as_rotvec``.

Gradient safety
---------------
Functions such as ``sin(theta/2)/theta`` are smooth at ``theta = 0`` but their direct
formulas give ``0/0`` there, and ``|v| = sqrt(v.v)`` has an infinite derivative at 0.
Below a small threshold they switch to a Taylor series. A single ``jnp.where`` is not
enough: the gradient flows through *both* branches and ``0 * nan = nan``, so the
exact branch is fed a harmless dummy input in the small-angle region (the
"double-where" trick) and its NaN never appears.
"""

import functools
import math
import types

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Real

from ._xp import namespace as _xp


class _InputType:
    """``_Input["*batch 3"]``: what the conversions accept, arrays (numpy or JAX) of real
    numbers, integers included, or nested lists of them, with that shape."""

    def __getitem__(self, shape: str):
        return Real[ArrayLike, shape] | Sequence


class _OutputType:
    """``_Output["*batch 3"]``: what they return, a JAX array, or a NumPy one for NumPy
    input (the host twins, module docstring)."""

    def __getitem__(self, shape: str):
        return Float[Array, shape] | Float[np.ndarray, shape]


_Input = _InputType()
_Output = _OutputType()
#: The private formulas run on JAX or NumPy arrays alike (one formula, two namespaces).
_Array = Array | np.ndarray | np.generic


__all__ = [
    "euler_to_matrix",
    "matrix_to_euler",
    "euler_to_quat_wxyz",
    "quat_wxyz_to_euler",
    "matrix_to_quat_wxyz",
    "quat_wxyz_to_matrix",
    "quat_wxyz_multiply",
    "quat_wxyz_conjugate",
    "quat_wxyz_normalize",
    "expmap_to_quat_wxyz",
    "quat_wxyz_to_expmap",
    "expmap_to_matrix",
    "matrix_to_expmap",
    "euler_to_expmap",
    "expmap_to_euler",
    "make_expmap_continuous",
    "make_quat_continuous",
    "TAIT_BRYAN_ORDERS",
]

_HIGHEST = jax.lax.Precision.HIGHEST

#: The six Tait-Bryan orders accepted by the Euler functions (case-insensitive).
TAIT_BRYAN_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")

# Taylor-branch thresholds on theta^2 (radians^2). With the series truncated after the
# theta^4 term the truncation error is ~theta^6 / 6e5 < 1e-18 at theta^2 = 1e-4, below
# float64 resolution, for the values and (one power lower) their derivatives.
_SMALL_SQ = 1e-4


#: NumPy twins of the functions decorated with `_with_host` (see the module docstring).
host = types.SimpleNamespace()


def _with_host(fn):
    """``eqx.filter_jit(fn)``; ``fn`` itself, which runs in NumPy on NumPy input, as ``host.<name>``."""

    def on_host(x, *args, **kwargs):
        return fn(np.asarray(x), *args, **kwargs)

    on_host.__name__, on_host.__doc__ = fn.__name__, fn.__doc__
    setattr(host, fn.__name__, on_host)
    return eqx.filter_jit(fn)


def _matmul(a, b):
    if _xp(a) is np:
        return a @ b
    return jnp.matmul(a, b, precision=_HIGHEST)


# ----------------------------------------------------------------------------- checks


def _as_float(x, name: str, trailing: tuple[int, ...], func: str) -> _Array:
    """``x`` as a floating array (NumPy for NumPy input, else JAX) whose trailing dims are
    ``trailing``, else ValueError."""
    xp = _xp(x)
    x = xp.asarray(x)
    if not xp.issubdtype(x.dtype, xp.floating):
        x = x.astype(xp.result_type(float))
    k = len(trailing)
    if x.ndim < k or tuple(x.shape[x.ndim - k :]) != trailing:
        want = "(..., " + ", ".join(map(str, trailing)) + ")"
        raise ValueError(f"{func}: `{name}` must have shape {want}, got shape {tuple(x.shape)}")
    return x


def _parse_order(order, func: str) -> tuple[int, int, int]:
    if not isinstance(order, str):
        raise ValueError(
            f"{func}: `order` must be a string of three distinct axis letters such as 'ZYX', got {order!r}"
        )
    up = order.upper()
    if up not in TAIT_BRYAN_ORDERS:
        raise ValueError(
            f"{func}: unknown rotation `order` {order!r}; use one of the Tait-Bryan orders "
            f"{', '.join(TAIT_BRYAN_ORDERS)} (case-insensitive, intrinsic, in channel order)"
        )
    return tuple("XYZ".index(ch) for ch in up)  # type: ignore[return-value]


def _check_degrees(degrees, func: str) -> bool:
    if not isinstance(degrees, (bool, np.bool_)):
        raise ValueError(f"{func}: `degrees` must be True or False, got {degrees!r}")
    return bool(degrees)


# ---------------------------------------------------------------------- small helpers


def _safe_norm(x: _Array, axis: int = -1) -> tuple[_Array, _Array, _Array]:
    """(|x|^2, |x| with a finite gradient at 0, mask |x|^2 > 0)."""
    xp = _xp(x)
    sq = xp.sum(x * x, axis=axis)
    pos = sq > 0
    # double-where: sqrt's derivative is infinite at 0, so differentiate sqrt(1) there.
    n = xp.where(pos, xp.sqrt(xp.where(pos, sq, 1.0)), 0.0)
    return sq, n, pos


def _axis_matrix(axis: int, theta: _Array) -> _Array:
    """Elementary rotation about coordinate axis ``axis`` by ``theta`` rad, (..., 3, 3)."""
    xp = _xp(theta)
    c, s = xp.cos(theta), xp.sin(theta)
    o, z = xp.ones_like(theta), xp.zeros_like(theta)
    if axis == 0:
        rows = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == 1:
        rows = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        rows = [[c, -s, z], [s, c, z], [z, z, o]]
    return xp.stack([xp.stack(r, axis=-1) for r in rows], axis=-2)


def _axis_quat(axis: int, theta: _Array) -> _Array:
    """Quaternion (wxyz) of the rotation about coordinate axis ``axis`` by ``theta`` rad."""
    xp = _xp(theta)
    half = 0.5 * theta
    z = xp.zeros_like(theta)
    comps = [xp.cos(half), z, z, z]
    comps[1 + axis] = xp.sin(half)
    return xp.stack(comps, axis=-1)


def _qmul(q1: _Array, q2: _Array) -> _Array:
    xp = _xp(q1)
    w1, x1, y1, z1 = xp.moveaxis(q1, -1, 0)
    w2, x2, y2, z2 = xp.moveaxis(q2, -1, 0)
    return xp.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def _flat(core: int):
    """Decorator: run an array function on its first argument's leading dims flattened to
    one, ``(..., *core) -> (n, *core)``, and give the result that leading shape back.

    XLA's CPU backend vectorises a fused elementwise kernel along its minor axis; on
    ``(frames, joints, 3)`` the components' minor axis is the 20-odd joints, which
    vectorises poorly. Flattened, it is frames x joints long (with `_exp_parts`' plain square
    root and division, measured in `synthesize_batch`,
    64 paths of 1200 frames, float32, one core: Euler output 0.228 against 0.123 s, matrices
    0.203 against 0.170 s). A reshape of a contiguous array is free, and nested flattened
    functions fuse as before.
    """

    def deco(f):
        @functools.wraps(f)
        def flat(x, *args):
            lead = x.shape[: x.ndim - core]
            y = f(x.reshape((-1,) + x.shape[x.ndim - core :]), *args)
            return y.reshape(lead + y.shape[1:])

        return flat

    return deco


@_flat(1)
def _q2m(q: _Array) -> _Array:
    xp = _xp(q)
    sq, n, pos = _safe_norm(q)
    q = q / xp.where(pos, n, 1.0)[..., None]
    w, x, y, z = xp.moveaxis(q, -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    rows = [
        [1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)],
        [2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)],
        [2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)],
    ]
    return xp.stack([xp.stack(r, axis=-1) for r in rows], axis=-2)


@_flat(2)
def _m2q(R: _Array) -> _Array:
    xp = _xp(R)
    # Shepperd (1978): of the four algebraically equivalent formulas, use the one built
    # on the largest of 4w^2, 4x^2, 4y^2, 4z^2 (their sum is 4, so the largest is >= 1
    # and the normalisation below never divides by ~0). Only the *selected* unnormalised
    # vector is normalised, so the unselected formulas (which may be 0) never produce a
    # NaN value or gradient.
    r00, r01, r02 = R[..., 0, 0], R[..., 0, 1], R[..., 0, 2]
    r10, r11, r12 = R[..., 1, 0], R[..., 1, 1], R[..., 1, 2]
    r20, r21, r22 = R[..., 2, 0], R[..., 2, 1], R[..., 2, 2]
    tw = 1 + r00 + r11 + r22
    tx = 1 + r00 - r11 - r22
    ty = 1 - r00 + r11 - r22
    tz = 1 - r00 - r11 + r22
    cand_w = xp.stack([tw, r21 - r12, r02 - r20, r10 - r01], axis=-1)  # = 4w q
    cand_x = xp.stack([r21 - r12, tx, r01 + r10, r02 + r20], axis=-1)  # = 4x q
    cand_y = xp.stack([r02 - r20, r01 + r10, ty, r12 + r21], axis=-1)  # = 4y q
    cand_z = xp.stack([r10 - r01, r02 + r20, r12 + r21, tz], axis=-1)  # = 4z q
    case = xp.argmax(xp.stack([tw, tx, ty, tz], axis=-1), axis=-1)[..., None]
    t = xp.where(case == 0, cand_w, xp.where(case == 1, cand_x, xp.where(case == 2, cand_y, cand_z)))
    t = t / xp.sqrt(xp.sum(t * t, axis=-1, keepdims=True))
    return _canonical(t)


def _canonical(q: _Array) -> _Array:
    """Sign choice q_w >= 0 (q and -q are the same rotation)."""
    xp = _xp(q)
    return xp.where(q[..., :1] < 0, -q, q)


def _stack_last(parts, fused: bool = False) -> _Array:
    """``stack(parts, axis=-1)``, built along axis 0 and moved last (unless ``fused``).

    XLA's CPU backend vectorises along the minor axis: a stack onto a minor axis of 3 or
    4 of parts computed in separate kernels ran about 2x slower than this (measured,
    float32 quaternions 38 against 18 ns a vector), and the elementwise maths before it
    is best done on the separate components ("parts"). ``fused``: the parts are one
    expression of shared terms that XLA fuses into one kernel (the Euler angles); stacked
    directly, that kernel evaluates one vector's components together (79 against 104 ns
    a vector, measured).
    """
    xp = _xp(*parts)
    if fused:
        return xp.stack(parts, axis=-1)
    return xp.moveaxis(xp.stack(parts, axis=0), 0, -1)


def _stack_matrix(parts) -> _Array:
    """Nine row-major entries -> (..., 3, 3), as `_stack_last`."""
    xp = _xp(*parts)
    M = xp.stack(parts, axis=0)
    return xp.moveaxis(M.reshape((3, 3) + M.shape[1:]), (0, 1), (-2, -1))


def _exp_parts(x: _Array, y: _Array, z: _Array) -> tuple[_Array, _Array, _Array, _Array]:
    """`_exp` on the components of ``v``: (w, x, y, z) of the quaternion."""
    xp = _xp(x)
    theta2 = x * x + y * y + z * z
    small = theta2 < _SMALL_SQ
    # double-where: the exact branch sees theta = 1 in the small-angle region so
    # sin(theta/2)/theta (0/0 at theta = 0) and sqrt'(0) never enter the gradient.
    t2 = xp.where(small, 1.0, theta2)
    th = xp.sqrt(t2)
    sin_h, cos_h = _sin_cos(th / 2)
    k = sin_h / th
    w = xp.where(small, 1 - theta2 / 8 + theta2 * theta2 / 384, cos_h)
    # sin(theta/2)/theta = 1/2 - theta^2/48 + theta^4/3840 - ...
    k = xp.where(small, 0.5 - theta2 / 48 + theta2 * theta2 / 3840, k)
    return w, k * x, k * y, k * z


@_flat(1)
def _exp(v: _Array) -> _Array:
    return _stack_last(_exp_parts(v[..., 0], v[..., 1], v[..., 2]))


def _q2m_parts(w: _Array, x: _Array, y: _Array, z: _Array) -> tuple[_Array, ...]:
    """`_q2m` on the components of ``q`` (normalised here): the nine entries, row-major."""
    xp = _xp(w)
    n2 = w * w + x * x + y * y + z * z
    pos = n2 > 0
    inv = xp.where(pos, 1.0 / xp.where(pos, n2, 1.0), 1.0)  # 2 / |q|^2 below, as 2 q q^T / |q|^2
    two = 2 * inv
    xx, yy, zz = x * x * two, y * y * two, z * z * two
    xy, xz, yz = x * y * two, x * z * two, y * z * two
    wx, wy, wz = w * x * two, w * y * two, w * z * two
    return (1 - (yy + zz), xy - wz, xz + wy, xy + wz, 1 - (xx + zz), yz - wx, xz - wy, yz + wx, 1 - (xx + yy))


@_flat(1)
def _log(q: _Array) -> _Array:
    xp = _xp(q)
    q = _canonical(q)
    w, qv = q[..., 0], q[..., 1:]
    n2, n, pos = _safe_norm(qv)
    # Near theta = 0 (|q_v| -> 0 with w ~ |q|): 2 atan2(n, w)/n = (2/w)(1 - r/3 + r^2/5),
    # r = n^2/w^2 ~ (theta/2)^2; truncation error r^3/7 < 2e-19 for r < 1e-6. atan2
    # (not acos) keeps the map accurate and differentiable near pi, where w -> 0.
    small = n2 < 1e-6 * w * w
    ws = xp.where(small, w, 1.0)
    r = n2 / (ws * ws)
    taylor = (2.0 / ws) * (1 - r / 3 + r * r / 5)
    ns = xp.where(small, 1.0, n)
    wb = xp.where(small, 1.0, w)
    exact = 2 * xp.arctan2(ns, wb) / ns
    k = xp.where(small, taylor, exact)
    return k[..., None] * qv


# float32 1/d and 1/sqrt(d) (d > 0) by integer first guesses refined with three Newton
# steps, relative error below 1.5e-7 (measured over 1e-9 .. 1e9): only multiplications and
# additions, which XLA fuses with their neighbours. A division or square root is an
# expensive op to XLA's fusion pass, so every value it feeds ends a fused kernel, and a
# conversion with several of them ran as 16-19 kernels, each recomputing the quaternion.
_RECIP_MAGIC, _RSQRT_MAGIC = 0x7EF311C3, 0x5F375A86


@jax.custom_jvp
def _recip32(d: Array) -> Array:
    r = jax.lax.bitcast_convert_type(jnp.int32(_RECIP_MAGIC) - jax.lax.bitcast_convert_type(d, jnp.int32), d.dtype)
    for _ in range(3):
        r = r * (2.0 - d * r)
    return r


@_recip32.defjvp
def _recip32_jvp(primals, tangents):
    r = _recip32(primals[0])
    return r, -r * r * tangents[0]


@jax.custom_jvp
def _rsqrt32(d: Array) -> Array:
    i = jax.lax.bitcast_convert_type(d, jnp.int32)
    r = jax.lax.bitcast_convert_type(jnp.int32(_RSQRT_MAGIC) - (i >> 1), d.dtype)
    for _ in range(3):
        r = r * (1.5 - 0.5 * d * r * r)
    return r


@_rsqrt32.defjvp
def _rsqrt32_jvp(primals, tangents):
    r = _rsqrt32(primals[0])
    return r, -0.5 * r * r * r * tangents[0]


def _recip(d: _Array) -> _Array:
    """1 / d for d > 0; for float32 JAX arrays `_recip32`."""
    return _recip32(d) if _xp(d) is jnp and d.dtype == jnp.float32 else 1.0 / d


def _rsqrt(d: _Array) -> _Array:
    """1 / sqrt(d) for d > 0; for float32 JAX arrays `_rsqrt32`."""
    return _rsqrt32(d) if _xp(d) is jnp and d.dtype == jnp.float32 else 1.0 / _xp(d).sqrt(d)


# atan (Cephes atanf): on |t| <= tan(pi/8), atan t = t + t z P(z), z = t^2, with a relative
# error below 2e-7; larger ratios are reduced by atan t = pi/4 + atan((t - 1)/(t + 1)).
_ATAN_P = (8.05374449538e-2, -1.38776856032e-1, 1.99777106478e-1, -3.33329491539e-1)
_TAN_PI_8 = 0.41421356237309503


def _atan2(y: _Array, x: _Array) -> _Array:
    """atan2(y, x) in (-pi, pi]; for float32 a polynomial, else ``xp.arctan2``.

    XLA's CPU atan2 is a scalar library call (about 30 ns an element, measured, against
    12 for sin and 1.5 for sqrt), and batch synthesis takes three per joint and frame. The
    float32 branch folds the octant reduction into one quotient, (min - max) / (min + max)
    above tan(pi/8), takes it with `_recip` and evaluates Cephes' atanf polynomial:
    absolute error below 3e-7 rad (float32 resolution near pi is 2.4e-7). Differentiable;
    at (0, 0) it returns 0 with a finite gradient. Other dtypes keep the library function
    (float64 accuracy).
    """
    xp = _xp(y)
    if y.dtype != xp.float32:
        return xp.arctan2(y, x)
    ax, ay = xp.abs(x), xp.abs(y)
    hi, lo = xp.maximum(ax, ay), xp.minimum(ax, ay)
    big = lo > _TAN_PI_8 * hi
    num = xp.where(big, lo - hi, lo)
    den = xp.where(big, lo + hi, hi)
    t = num * _recip(xp.where(den > 0, den, 1.0))
    z = t * t
    p0, p1, p2, p3 = _ATAN_P
    r = t + t * z * (((p0 * z + p1) * z + p2) * z + p3)
    r = xp.where(big, r + math.pi / 4, r)  # atan(lo / hi) in [0, pi/4]
    r = xp.where(ay > ax, math.pi / 2 - r, r)  # atan(|y| / |x|) in [0, pi/2]
    r = xp.where(x < 0, math.pi - r, r)
    return xp.where(y < 0, -r, r)


# sin and cos (Taylor, to h^11 and h^12) on |h| <= pi/2, h half the argument reduced to
# [-pi, pi] by 2 pi split in two parts (Cody and Waite; n 2 pi exact for |n| < 2^16).
_TWO_PI_HI, _TWO_PI_LO = 6.28125, 2 * math.pi - 6.28125
_SIN_P = tuple(1.0 / math.factorial(k) * (-1) ** (k // 2) for k in (3, 5, 7, 9, 11))
_COS_P = tuple(1.0 / math.factorial(k) * (-1) ** (k // 2) for k in (2, 4, 6, 8, 10, 12))


def _sin_cos(x: _Array) -> tuple[_Array, _Array]:
    """(sin x, cos x); for float32 a polynomial, else ``xp.sin``, ``xp.cos``.

    XLA's CPU sin and cos cost about 17 ns an element each (measured, against 3 for this
    pair), and batch synthesis takes a pair per joint and frame. The float32 branch
    reduces x to r in [-pi, pi], evaluates sine and cosine of r / 2 by their Taylor
    polynomials and doubles the angle: absolute error below 6e-7 for |x| < 1e4 (float32
    resolution at pi is 2.4e-7). Differentiable. Other dtypes keep the library functions.
    """
    xp = _xp(x)
    if x.dtype != xp.float32:
        return xp.sin(x), xp.cos(x)
    n = xp.round(x * (1 / (2 * math.pi)))
    h = 0.5 * ((x - n * _TWO_PI_HI) - n * _TWO_PI_LO)
    z = h * h
    s3, s5, s7, s9, s11 = _SIN_P
    c2, c4, c6, c8, c10, c12 = _COS_P
    sh = h + h * z * (s3 + z * (s5 + z * (s7 + z * (s9 + z * s11))))
    ch = 1 + z * (c2 + z * (c4 + z * (c6 + z * (c8 + z * (c10 + z * c12)))))
    # cos r from the smaller of the two halves' squares: accurate near r = 0 and r = +-pi
    return 2 * sh * ch, xp.where(z < (math.pi / 4) ** 2, 1 - 2 * sh * sh, 2 * ch * ch - 1)


@_flat(1)
def _q2e(q: _Array, axes: tuple[int, int, int]) -> _Array:
    r"""Quaternion (wxyz, any non-zero scale) to intrinsic Euler angles (a, b, c) in rad.

    Bernardes and Viollet (2022), "Quaternion to Euler angles conversion: a direct,
    general and computationally efficient method", PLoS ONE 17(11): no rotation matrix,
    no sin or cos, three atan2 and one sqrt. Intrinsic ``R_i(a) R_j(b) R_k(c)`` is the
    extrinsic sequence (k, j, i) with the angles reversed. For that sequence (e1, e2, e3)
    with permutation sign ``s``, the quaternion is permuted to

        z1 = (w - q_e2) + i (q_e1 + s q_e3),  z2 = (q_e2 + w) + i (s q_e3 - q_e1),

    whose moduli give the middle angle, 2 atan2(|z2|, |z1|) - pi/2, here as
    atan2(|z2|^2 - |z1|^2, 2 |z1| |z2|) (one sqrt, cos b >= 0 by construction), and whose
    arguments are the half sum and half difference of the outer angles: the first angle
    is ``s arg(z1 z2)`` and the last ``arg(z1 conj(z2))``, one atan2 each (the sum of two
    arguments as the argument of a product, so each angle is one expression of the
    quaternion and XLA fuses each into one kernel). At gimbal lock (cos b <= 64 eps, as
    `matrix_to_euler`) one of z1, z2 vanishes and the last angle c is set to 0, the split
    `matrix_to_euler` documents: the first is then ``2 s arg`` of the other, ``s arg(z^2)``.
    Scale-free: the quaternion need not be normalised.
    """
    return _stack_last(_q2e_parts(q[..., 0], q[..., 1], q[..., 2], q[..., 3], axes), fused=True)


def _q2e_parts(w: _Array, qx: _Array, qy: _Array, qz: _Array, axes: tuple[int, int, int]) -> tuple[_Array, _Array, _Array]:
    """`_q2e` on the components of ``q``: the angles (a, b, c) as three arrays."""
    xp = _xp(w)
    i, j, k = axes
    e1, e2, e3 = k, j, i
    s = float((e1 - e2) * (e2 - e3) * (e3 - e1) // 2)
    comps = (w, qx, qy, qz)
    q1, q2, q3 = comps[1 + e1], comps[1 + e2], comps[1 + e3]
    a_, b_, c_, d_ = w - q2, q1 + s * q3, q2 + w, s * q3 - q1  # z1 = a + ib, z2 = c + id
    ab2, cd2 = a_ * a_ + b_ * b_, c_ * c_ + d_ * d_
    p2 = ab2 * cd2
    pos = p2 > 0
    # double-where: sqrt's derivative is infinite at 0 (exactly at gimbal lock)
    p2s = xp.where(pos, p2, 1.0)
    prod = xp.where(pos, p2s * _rsqrt(p2s), 0.0)  # |z1| |z2|
    mid = _atan2(cd2 - ab2, 2 * prod)
    gimbal = 2 * prod <= 64 * xp.finfo(w.dtype).eps * (ab2 + cd2)
    up = cd2 > ab2  # b = +pi/2 side: z1 vanishes
    # z1 z2, or at gimbal lock the square of the one that does not vanish
    fy = xp.where(gimbal, xp.where(up, 2 * c_ * d_, 2 * a_ * b_), b_ * c_ + a_ * d_)
    fx = xp.where(gimbal, xp.where(up, c_ * c_ - d_ * d_, a_ * a_ - b_ * b_), a_ * c_ - b_ * d_)
    # atan2(0, 0) has a NaN gradient: feed (0, 1) where an angle is undefined (q = 0, or
    # the last angle at gimbal lock, where it is set to 0)
    zero = (fx == 0) & (fy == 0)
    first = _atan2(s * fy, xp.where(zero, 1.0, fx))
    last = xp.where(gimbal, 0.0, _atan2(b_ * c_ - a_ * d_, xp.where(gimbal, 1.0, a_ * c_ + b_ * d_)))  # z1 conj(z2)
    return first, mid, last


@_flat(1)
def _exp2e(v: _Array, axes: tuple[int, int, int], degrees: bool) -> _Array:
    """Exponential maps (rad) to Euler angles, ``_q2e(_exp(v))`` on the components."""
    ang = _q2e_parts(*_exp_parts(v[..., 0], v[..., 1], v[..., 2]), axes)
    return _stack_last(tuple(_xp(v).rad2deg(a) for a in ang) if degrees else ang, fused=True)


def _euler_to_rad(angles: _Array, degrees: bool) -> _Array:
    xp = _xp(angles)
    return xp.deg2rad(angles) if degrees else angles


@_flat(2)
def _m2e(R: _Array, axes: tuple[int, int, int]) -> _Array:
    xp = _xp(R)
    i, j, k = axes
    # parity: +1 for the cyclic orders (XYZ, YZX, ZXY), -1 for the others.
    s = 1.0 if (j - i) % 3 == 1 else -1.0
    # Row i of R = R_i(a) R_j(b) R_k(c) depends on b, c only: R[i,k] = s sin b and
    # (R[i,i], R[i,j]) = cos b (cos c, -s sin c), so cos b = hypot(R[i,i], R[i,j]) >= 0
    # and b = atan2(s R[i,k], cos b) lies in [-pi/2, pi/2] (accurate near +-pi/2,
    # unlike asin).
    cb2 = R[..., i, i] ** 2 + R[..., i, j] ** 2
    pos = cb2 > 0
    cb = xp.where(pos, xp.sqrt(xp.where(pos, cb2, 1.0)), 0.0)
    b = _atan2(s * R[..., i, k], cb)
    # First angle a from column k: (R[j,k], R[k,k]) = cos b (-s sin a, cos a).
    # At gimbal lock (cos b ~ 0) that column carries no information about a; there only
    # a + s c (b = +pi/2) or a - s c (b = -pi/2) is defined, and the split chosen here
    # puts all of it in a: column j gives (R[j,j], s R[k,j]) = (cos, sin)(a +- s c), and
    # c (from the residual below) comes out ~0.
    gimbal = cb <= 64 * xp.finfo(R.dtype).eps
    ya = xp.where(gimbal, s * R[..., k, j], -s * R[..., j, k])
    xa = xp.where(gimbal, R[..., j, j], R[..., k, k])
    # atan2(0, 0) has a NaN gradient: feed (0, 1) where both are exactly zero.
    zero = (ya == 0) & (xa == 0)
    a = _atan2(ya, xp.where(zero, 1.0, xa))
    # Last angle c from the residual M = R_i(a)^T R = R_j(b) R_k(c), whose row j is
    # row j of R_k(c): (M[j,j], s M[j,i]) = (cos c, sin c). Computing c from a (rather
    # than from R alone) makes the round trip reproduce R to rounding error even near
    # gimbal lock, where a itself is ill-conditioned (Day 2012, "Euler angles from a
    # rotation matrix", Insomniac Games).
    ca, sa = xp.cos(a), xp.sin(a)
    mji = ca * R[..., j, i] + s * sa * R[..., k, i]
    mjj = ca * R[..., j, j] + s * sa * R[..., k, j]
    yc, xc = s * mji, mjj
    zero_c = (yc == 0) & (xc == 0)
    c = _atan2(yc, xp.where(zero_c, 1.0, xc))
    return _stack_last((a, b, c))


# ----------------------------------------------------------------------------- public


@_with_host
def euler_to_matrix(
    angles: _Input["*batch 3"], order: str, *, degrees: bool
) -> _Output["*batch 3 3"]:
    r"""Intrinsic Tait-Bryan Euler angles to a rotation matrix.

    ``order="ZYX"``, ``angles = (a, b, c)`` gives ``R = Rz(a) @ Ry(b) @ Rx(c)``: the BVH
    convention for channels listed ``Zrotation Yrotation Xrotation``. ``R`` maps child-frame
    vectors to the parent frame, ``v_parent = R v_child``.

    Arguments:
        angles: (..., 3) in degrees if ``degrees`` else radians.
        order: one of ``TAIT_BRYAN_ORDERS`` (case-insensitive).
        degrees: required keyword.
    """
    axes = _parse_order(order, "euler_to_matrix")
    degrees = _check_degrees(degrees, "euler_to_matrix")
    ang = _euler_to_rad(_as_float(angles, "angles", (3,), "euler_to_matrix"), degrees)
    Ra, Rb, Rc = (_axis_matrix(ax, ang[..., n]) for n, ax in enumerate(axes))
    return _matmul(_matmul(Ra, Rb), Rc)


@_with_host
def matrix_to_euler(R: _Input["*batch 3 3"], order: str, *, degrees: bool) -> _Output["*batch 3"]:
    r"""Rotation matrix to intrinsic Tait-Bryan Euler angles (inverse of `euler_to_matrix`).

    Returns ``(a, b, c)`` with the middle angle ``b`` in [-90, 90] deg and ``a``, ``c`` in
    [-180, 180] deg. At gimbal lock (``|b| = 90`` deg, detected as ``cos b <= 64 eps``)
    only the sum or the difference of ``a`` and ``c`` is defined (which one depends on the
    sign of ``b`` and the parity of ``order``); the deterministic split is ``c = 0``. Near (not at) gimbal lock ``a`` is ill-conditioned but ``c`` is computed
    from the residual ``R_a^T R`` so that ``euler_to_matrix`` of the result reproduces
    ``R`` to rounding error. Input is assumed to be a rotation (not re-orthonormalised).
    """
    axes = _parse_order(order, "matrix_to_euler")
    degrees = _check_degrees(degrees, "matrix_to_euler")
    R = _as_float(R, "R", (3, 3), "matrix_to_euler")
    ang = _m2e(R, axes)
    return _xp(ang).rad2deg(ang) if degrees else ang


@eqx.filter_jit
def euler_to_quat_wxyz(
    angles: _Input["*batch 3"], order: str, *, degrees: bool
) -> _Output["*batch 4"]:
    """Intrinsic Euler angles (see `euler_to_matrix`) to a unit quaternion ``[w, x, y, z]``.

    Computed as the product ``q_a q_b q_c`` of the three axis quaternions, sign as it comes
    (not canonicalised).
    """
    axes = _parse_order(order, "euler_to_quat_wxyz")
    degrees = _check_degrees(degrees, "euler_to_quat_wxyz")
    ang = _euler_to_rad(_as_float(angles, "angles", (3,), "euler_to_quat_wxyz"), degrees)
    qa, qb, qc = (_axis_quat(ax, ang[..., n]) for n, ax in enumerate(axes))
    return _qmul(_qmul(qa, qb), qc)


@eqx.filter_jit
def quat_wxyz_to_euler(q: _Input["*batch 4"], order: str, *, degrees: bool) -> _Output["*batch 3"]:
    """Quaternion ``[w, x, y, z]`` (normalised here) to intrinsic Euler angles (see `matrix_to_euler`)."""
    axes = _parse_order(order, "quat_wxyz_to_euler")
    degrees = _check_degrees(degrees, "quat_wxyz_to_euler")
    ang = _q2e(_as_float(q, "q", (4,), "quat_wxyz_to_euler"), axes)
    return jnp.rad2deg(ang) if degrees else ang


@eqx.filter_jit
def matrix_to_quat_wxyz(R: _Input["*batch 3 3"]) -> _Output["*batch 4"]:
    """Rotation matrix to unit quaternion ``[w, x, y, z]`` with ``w >= 0``.

    Shepperd's method: the branch is chosen per matrix from the largest of
    ``1 + tr R`` and ``1 + 2 R_ii - tr R`` so no branch divides by a small number; the
    result is differentiable (piecewise smooth, gradient through the selected branch).
    """
    return _m2q(_as_float(R, "R", (3, 3), "matrix_to_quat_wxyz"))


@eqx.filter_jit
def quat_wxyz_to_matrix(q: _Input["*batch 4"]) -> _Output["*batch 3 3"]:
    """Quaternion ``[w, x, y, z]`` to rotation matrix; ``q`` is normalised first (any non-zero scale)."""
    return _q2m(_as_float(q, "q", (4,), "quat_wxyz_to_matrix"))


@eqx.filter_jit
def quat_wxyz_normalize(q: _Input["*batch 4"]) -> _Output["*batch 4"]:
    """``q / |q|``."""
    q = _as_float(q, "q", (4,), "quat_wxyz_normalize")
    return q / jnp.sqrt(jnp.sum(q * q, axis=-1, keepdims=True))


@eqx.filter_jit
def quat_wxyz_multiply(q1: _Input["*batch 4"], q2: _Input["*batch 4"]) -> _Output["*batch 4"]:
    """Hamilton product ``q1 q2`` (wxyz): the rotation ``q2`` followed by ``q1``,
    ``matrix(q1 q2) = matrix(q1) @ matrix(q2)``. Batch dims must be equal (no implicit
    rank promotion)."""
    q1 = _as_float(q1, "q1", (4,), "quat_wxyz_multiply")
    q2 = _as_float(q2, "q2", (4,), "quat_wxyz_multiply")
    if q1.shape != q2.shape:
        raise ValueError(
            f"quat_wxyz_multiply: `q1` and `q2` must have the same shape, got {q1.shape} and {q2.shape}; "
            "broadcast them explicitly"
        )
    return _qmul(q1, q2)


@eqx.filter_jit
def quat_wxyz_conjugate(q: _Input["*batch 4"]) -> _Output["*batch 4"]:
    """``[w, -x, -y, -z]``: the inverse rotation for a unit quaternion."""
    q = _as_float(q, "q", (4,), "quat_wxyz_conjugate")
    return jnp.concatenate([q[..., :1], -q[..., 1:]], axis=-1)


@eqx.filter_jit
def expmap_to_quat_wxyz(v: _Input["*batch 3"]) -> _Output["*batch 4"]:
    r"""Exponential map (Grassia 1998): ``v = theta u`` (rad) to ``[cos(theta/2), sin(theta/2) u]``.

    Taylor series for ``theta^2 < 1e-4``, so the value and every derivative are finite
    at ``v = 0``. Not canonicalised: ``|v| > pi`` gives ``w < 0``.
    """
    return _exp(_as_float(v, "v", (3,), "expmap_to_quat_wxyz"))


@eqx.filter_jit
def quat_wxyz_to_expmap(q: _Input["*batch 4"]) -> _Output["*batch 3"]:
    r"""Log map: quaternion ``[w, x, y, z]`` (any non-zero scale) to ``v = theta u``, ``theta in [0, pi]``.

    ``log(q) = 2 atan2(|q_v|, q_w) q_v / |q_v|`` with the sign of ``q`` chosen so that
    ``q_w >= 0``. atan2 keeps it accurate near ``theta = pi``; a Taylor branch keeps it
    finite (value and gradient) at the identity. At exactly ``theta = pi`` (``q_w = 0``)
    the map has a genuine branch (``v`` and ``-v`` are the same rotation).
    """
    return _log(_as_float(q, "q", (4,), "quat_wxyz_to_expmap"))


@_with_host
def expmap_to_matrix(v: _Input["*batch 3"]) -> _Output["*batch 3 3"]:
    """Exponential map ``v`` (rad) to rotation matrix (Rodrigues), via the quaternion."""
    return _q2m(_exp(_as_float(v, "v", (3,), "expmap_to_matrix")))


@_with_host
def matrix_to_expmap(R: _Input["*batch 3 3"]) -> _Output["*batch 3"]:
    """Rotation matrix to exponential map ``v`` with ``|v| in [0, pi]``, via Shepperd's quaternion."""
    return _log(_m2q(_as_float(R, "R", (3, 3), "matrix_to_expmap")))


@eqx.filter_jit
def euler_to_expmap(angles: _Input["*batch 3"], order: str, *, degrees: bool) -> _Output["*batch 3"]:
    """Intrinsic Euler angles (see `euler_to_matrix`) to exponential map (rad, ``|v| <= pi``)."""
    axes = _parse_order(order, "euler_to_expmap")
    degrees = _check_degrees(degrees, "euler_to_expmap")
    ang = _euler_to_rad(_as_float(angles, "angles", (3,), "euler_to_expmap"), degrees)
    qa, qb, qc = (_axis_quat(ax, ang[..., n]) for n, ax in enumerate(axes))
    return _log(_qmul(_qmul(qa, qb), qc))


@eqx.filter_jit
def expmap_to_euler(v: _Input["*batch 3"], order: str, *, degrees: bool) -> _Output["*batch 3"]:
    """Exponential map (rad) to intrinsic Euler angles (see `matrix_to_euler`)."""
    axes = _parse_order(order, "expmap_to_euler")
    degrees = _check_degrees(degrees, "expmap_to_euler")
    v = _as_float(v, "v", (3,), "expmap_to_euler")
    return _exp2e(v, axes, degrees)


@_with_host
def make_expmap_continuous(v: _Input["time *batch 3"]) -> _Output["time *batch 3"]:
    r"""Remove ``2 pi`` jumps from an exp-map sequence (time on axis 0).

    ``v`` and ``v + 2 pi k u`` (``u = v/|v|``, integer ``k``) are the same rotation; this
    includes the quaternion sign flip (``k = -1`` gives ``(theta - 2 pi) u``). Frame 0 is
    kept; each later frame takes the representative nearest (Euclidean) to the previous
    *output* frame: with ``t = u . v_prev``, ``k = round((t - theta) / 2 pi)``. The result
    may have ``|v| > pi`` so that a joint turning steadily stays smooth. For ``v = 0`` the
    axis is taken from the previous frame. Implemented with `jax.lax.scan` (a loop over
    frames in ``host.make_expmap_continuous``).
    """
    v = _as_float(v, "v", (3,), "make_expmap_continuous")
    if v.ndim < 2:
        raise ValueError(
            f"make_expmap_continuous: `v` must have shape (time, ..., 3), got shape {tuple(v.shape)}"
        )
    two_pi = 2 * math.pi
    xp = _xp(v)

    def step(prev, cur):
        _, theta, pos = _safe_norm(cur)
        _, pn, ppos = _safe_norm(prev)
        # axis: the frame's own, else (identity rotation) the previous frame's, else x.
        ex = xp.asarray([1.0, 0.0, 0.0], dtype=cur.dtype)
        u_prev = xp.where(ppos[..., None], prev / xp.where(ppos, pn, 1.0)[..., None], ex)
        u = xp.where(pos[..., None], cur / xp.where(pos, theta, 1.0)[..., None], u_prev)
        t = xp.sum(u * prev, axis=-1)
        k = xp.round((t - theta) / two_pi)
        if xp is jnp:
            k = jax.lax.stop_gradient(k)
        out = cur + (two_pi * k)[..., None] * u
        return out, out

    if xp is np:
        out = v.copy()
        for i in range(1, v.shape[0]):
            out[i] = step(out[i - 1], v[i])[0]
        return out
    _, rest = jax.lax.scan(step, v[0], v[1:])
    return jnp.concatenate([v[:1], rest], axis=0)


@eqx.filter_jit
def make_quat_continuous(q: _Input["time *batch 4"]) -> _Output["time *batch 4"]:
    """Flip quaternion signs along time (axis 0) so consecutive frames have ``q_t . q_{t-1} >= 0``.

    Frame 0 is kept. ``q`` and ``-q`` are the same rotation, so the rotations are unchanged.
    """
    q = _as_float(q, "q", (4,), "make_quat_continuous")
    if q.ndim < 2:
        raise ValueError(f"make_quat_continuous: `q` must have shape (time, ..., 4), got shape {tuple(q.shape)}")

    def step(prev, cur):
        out = jnp.where((jnp.sum(prev * cur, axis=-1) < 0)[..., None], -cur, cur)
        return out, out

    _, rest = jax.lax.scan(step, q[0], q[1:])
    return jnp.concatenate([q[:1], rest], axis=0)
