"""Pelvis paths: generators, the path-spec language, real paths, and the split of eq. 19-20.

Conventions (used by every function here and by the locomotion model):

- Units are metres and seconds. The world is **y up**; the ground plane is (x, z), as in
  BVH.
- A *path* is a ``(time, 3)`` array of pelvis positions ``[x, y, z]`` sampled at the frame
  rate. Generated paths have constant pelvis height ``y`` and uniform speed: samples are
  spaced by arc length ``speed / fps`` along the ground-plane curve.
- *Heading* ``h`` is the yaw about +y of the walking direction: the unit forward vector is
  ``f(h) = (sin h, 0, cos h)``, so ``h = 0`` walks along +z and ``h = pi/2`` along +x.
  The walker's *left* is ``l(h) = (cos h, 0, -sin h)`` (for a y-up walker facing +z, +x is
  on the left, since right = forward x up = -x). A positive rotation about +y (counter-
  clockwise seen from above) therefore **turns left**: ``arc 1.5 90`` turns 90 degrees to
  the walker's left, ``arc 1.5 -90`` to the right.
- Local coordinates ``(x, z)`` in the path-spec ``bezier`` and ``polyline`` keywords are
  (left, forward) metres in the frame of the walker at the end of the previous segment.
  With the default start ``(0, 0)`` and heading 0 the local frame *is* the world frame.
"""

import dataclasses
from collections.abc import Sequence
import math
import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Real

from .. import _checks
from .. import rotations as _rot
from .._xp import namespace as _xp
from ._limits import check_segments_size, check_synthesis_size, polygon_length

# Dense tracing step of the ground-plane curve before arc-length resampling. The linear
# interpolation error on an arc is the sagitta step^2 / (8 R): 3 micrometres at R = 1 m.
_TRACE_STEP = 0.005

#: Default pelvis height (m) of generated paths when no model supplies its own.
DEFAULT_HEIGHT = 0.9
#: Default walking speed (m/s) of generated paths when no model supplies its own.
DEFAULT_SPEED = 1.3
#: Default corner (fillet) radius (m) of polylines.
DEFAULT_CORNER_RADIUS = 0.5


class PathSpecError(ValueError):
    """A path spec string (``"line 3; arc 1.5 90"``) could not be parsed."""


# --------------------------------------------------------------------------- segments


def _forward(h: float) -> np.ndarray:
    return np.array([math.sin(h), math.cos(h)])  # (x, z)


def _left(h: float) -> np.ndarray:
    return np.array([math.cos(h), -math.sin(h)])  # (x, z)


def _to_world(local: np.ndarray, origin: np.ndarray, h: float) -> np.ndarray:
    """Local (left, forward) coordinates -> world (x, z)."""
    local = np.asarray(local, dtype=np.float64).reshape(-1, 2)
    return origin + local[:, :1] * _left(h) + local[:, 1:] * _forward(h)


def _heading_of(direction: np.ndarray) -> float:
    return math.atan2(float(direction[0]), float(direction[1]))


def _trace_line(p: np.ndarray, h: float, length: float) -> np.ndarray:
    n = max(2, math.ceil(length / _TRACE_STEP) + 1)
    s = np.linspace(0.0, length, n)
    return p + s[:, None] * _forward(h)


def _trace_arc(p: np.ndarray, h: float, radius: float, angle: float) -> np.ndarray:
    # Centre on the walker's left for a left (positive) turn, on the right otherwise;
    # p(phi) = c - sgn R l(h + phi) starts at p and moves along f(h + phi).
    sgn = 1.0 if angle > 0 else -1.0
    c = p + sgn * radius * _left(h)
    n = max(2, math.ceil(radius * abs(angle) / _TRACE_STEP) + 1)
    phi = h + np.linspace(0.0, angle, n)
    return c - sgn * radius * np.stack([np.cos(phi), -np.sin(phi)], axis=1)


def _trace_bezier(ctrl: np.ndarray) -> np.ndarray:
    """Dense samples of a chain of cubic Bezier segments, ctrl (3k+1, 2) in world (x, z)."""
    pieces = []
    for i in range(0, len(ctrl) - 1, 3):
        p0, p1, p2, p3 = ctrl[i : i + 4]
        hull = np.linalg.norm(p1 - p0) + np.linalg.norm(p2 - p1) + np.linalg.norm(p3 - p2)
        n = max(64, 2 * math.ceil(hull / _TRACE_STEP) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        b = (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3
        pieces.append(b if not pieces else b[1:])
    return np.concatenate(pieces)


def _bezier_end_heading(ctrl: np.ndarray) -> float:
    p3 = ctrl[-1]
    for q in (ctrl[-2], ctrl[-3], ctrl[-4]):  # tangent at t=1 is p3 - p2 unless they coincide
        if np.linalg.norm(p3 - q) > 1e-12:
            return _heading_of(p3 - q)
    raise PathSpecError("bezier: the last segment's control points all coincide")


def _trace_polyline(pts: np.ndarray, corner_radius: float) -> tuple[np.ndarray, float]:
    """Dense samples of a polyline through pts (k+1, 2) with corners rounded by arcs."""
    legs = np.diff(pts, axis=0)
    lengths = np.linalg.norm(legs, axis=1)
    dirs = legs / lengths[:, None]
    # Tangent length r tan(|alpha|/2) of each corner fillet, clipped so that neighbouring
    # fillets never overlap (each may use at most half of an inner leg, all of an end leg).
    avail = lengths.copy()
    avail[1:-1] /= 2.0
    pieces = [pts[:1]]
    cursor = pts[0]
    for i in range(1, len(pts) - 1):
        u, w = dirs[i - 1], dirs[i]
        # signed turn angle, positive = left: the left of u is (u_z, -u_x) in (x, z)
        alpha = math.atan2(u[1] * w[0] - u[0] * w[1], float(np.dot(u, w)))
        if abs(alpha) < 1e-9 or corner_radius == 0.0:
            pieces.append(_trace_line(cursor, _heading_of(u), float(np.linalg.norm(pts[i] - cursor)))[1:])
            cursor = pts[i]
            continue
        half = abs(alpha) / 2.0
        tangent = min(corner_radius * math.tan(half), avail[i - 1], avail[i])
        radius = tangent / math.tan(half) if half < math.pi / 2 - 1e-9 else 0.0
        a = pts[i] - tangent * u
        run = float(np.linalg.norm(a - cursor))
        if run > 1e-12:
            pieces.append(_trace_line(cursor, _heading_of(u), run)[1:])
        if radius > 1e-9:
            pieces.append(_trace_arc(a, _heading_of(u), radius, alpha)[1:])
        cursor = pts[i] + tangent * w
        if radius <= 1e-9:
            pieces.append(cursor[None])
    run = float(np.linalg.norm(pts[-1] - cursor))
    if run > 1e-12:
        pieces.append(_trace_line(cursor, _heading_of(dirs[-1]), run)[1:])
    return np.concatenate(pieces), _heading_of(dirs[-1])


@dataclasses.dataclass(frozen=True)
class Line:
    """Straight segment of ``length`` metres along the current heading."""

    length: float
    speed: float | None = None

    def __post_init__(self):
        _check_positive("line length (m)", self.length)
        _check_speed(self.speed)

    def trace(self, p, h):
        return _trace_line(p, h, self.length), h


@dataclasses.dataclass(frozen=True)
class Arc:
    """Circular arc of ``radius`` metres turning ``angle_deg`` degrees (positive = left)."""

    radius: float
    angle_deg: float
    speed: float | None = None

    def __post_init__(self):
        _check_positive("arc radius (m)", self.radius)
        _check_speed(self.speed)
        if not math.isfinite(self.angle_deg) or self.angle_deg == 0.0:
            raise PathSpecError(f"arc angle (degrees) must be finite and non-zero, got {self.angle_deg}")

    def trace(self, p, h):
        angle = math.radians(self.angle_deg)
        return _trace_arc(p, h, self.radius, angle), h + angle


@dataclasses.dataclass(frozen=True)
class Bezier:
    """Chain of cubic Bezier segments; ``points`` are the 3k control points after the start.

    Control points are local (left, forward) metres relative to the walker at the start of
    this segment; the start itself is the first control point of the first cubic.
    """

    points: tuple[tuple[float, float], ...]
    speed: float | None = None

    def __post_init__(self):
        _check_speed(self.speed)
        if len(self.points) == 0 or len(self.points) % 3 != 0:
            raise PathSpecError(
                f"bezier needs 3 control points per cubic segment after the start, got {len(self.points)}"
            )
        _check_finite("bezier control point", np.asarray(self.points, dtype=np.float64))

    def trace(self, p, h):
        ctrl = np.concatenate([p[None], _to_world(np.asarray(self.points), p, h)])
        return _trace_bezier(ctrl), _bezier_end_heading(ctrl)


@dataclasses.dataclass(frozen=True)
class Polyline:
    """Polyline through ``points`` (local (left, forward) metres), corners rounded by arcs.

    The first leg starts at the current point in its own direction: if that differs from
    the current heading, the path has an unrounded corner there.
    """

    points: tuple[tuple[float, float], ...]
    corner_radius: float = DEFAULT_CORNER_RADIUS
    speed: float | None = None

    def __post_init__(self):
        _check_speed(self.speed)
        if len(self.points) == 0:
            raise PathSpecError("polyline needs at least one point after the start")
        _check_finite("polyline point", np.asarray(self.points, dtype=np.float64))
        if not math.isfinite(self.corner_radius) or self.corner_radius < 0:
            raise PathSpecError(f"polyline corner radius (m) must be >= 0, got {self.corner_radius}")

    def trace(self, p, h):
        pts = np.concatenate([p[None], _to_world(np.asarray(self.points), p, h)])
        _check_distinct(pts)
        return _trace_polyline(pts, self.corner_radius)


Segment = Line | Arc | Bezier | Polyline


def _check_positive(what: str, value: float) -> None:
    if not math.isfinite(value) or value <= 0:
        raise PathSpecError(f"{what} must be a positive finite number, got {value}")


def _check_speed(speed: float | None) -> None:
    if speed is not None and (not math.isfinite(speed) or speed <= 0):
        raise PathSpecError(f"segment speed (m/s) must be a positive finite number, got {speed}")


def _check_finite(what: str, values: np.ndarray) -> None:
    if not np.all(np.isfinite(values)):
        raise PathSpecError(f"{what} coordinates must be finite numbers")


def _check_distinct(pts: np.ndarray) -> None:
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    bad = np.flatnonzero(gaps < 1e-9)
    if bad.size:
        i = int(bad[0])
        raise PathSpecError(f"polyline points {i} and {i + 1} coincide (counting the start as 0)")


# --------------------------------------------------------------------------- spec strings

_KEYWORDS = ("line", "arc", "bezier", "polyline")
_USAGE = {
    "line": "line LENGTH_M",
    "arc": "arc RADIUS_M ANGLE_DEG (positive turns left)",
    "bezier": "bezier x1 z1 x2 z2 x3 z3 [x4 z4 x5 z5 x6 z6 ...] (local left/forward metres)",
    "polyline": "polyline [r=CORNER_RADIUS_M] x1 z1 [x2 z2 ...] (local left/forward metres)",
}
_USAGE = {k: v + "; optionally @SPEED_M_S at the end" for k, v in _USAGE.items()}


def parse_path_spec(spec: str) -> list[Segment]:
    """Parse a path spec such as ``"line 3; arc 1.5 90; line 2"`` into segments.

    Segments are separated by ``;`` or new lines; each is a keyword and numbers:

    - ``line L``: straight, ``L`` metres along the current heading;
    - ``arc R A``: circular arc of radius ``R`` metres turning ``A`` degrees, positive left;
    - ``bezier x1 z1 x2 z2 x3 z3 [...]``: cubic Bezier segments (6 numbers each), control
      points in local (left, forward) metres of the walker at the segment start;
    - ``polyline [r=R] x1 z1 [x2 z2 ...]``: a polyline through local points, corners
      rounded with radius ``R`` (default 0.5 m).

    Any segment may end with ``@V``: walk it at ``V`` m/s (e.g. ``"line 3 @1.6; arc 2 90"``);
    segments without one take the path's speed. Speed changes are ramped (see
    `path_from_segments`).

    Raises ``PathSpecError`` (a ``ValueError``) naming the offending segment for an empty
    spec, an unknown keyword, a non-numeric token, a wrong count of numbers, or a zero or
    negative length or radius.
    """
    if not isinstance(spec, str):
        raise PathSpecError(f"path spec must be a string, got {type(spec).__name__}")
    parts = [p.strip() for p in re.split(r"[;\n]", spec)]
    parts = [p for p in parts if p]
    if not parts:
        raise PathSpecError("path spec is empty; give segments such as 'line 3; arc 1.5 90; line 2'")
    segments = []
    for k, part in enumerate(parts, start=1):
        tokens = part.split()
        keyword = tokens[0].lower()
        where = f"path spec segment {k} {part!r}"
        if keyword not in _KEYWORDS:
            raise PathSpecError(
                f"{where}: unknown keyword {tokens[0]!r}; use one of {', '.join(_KEYWORDS)}"
            )
        corner = DEFAULT_CORNER_RADIUS
        numbers = []
        speed = None
        for tok in tokens[1:]:
            if tok.startswith("@"):
                if speed is not None:
                    raise PathSpecError(f"{where}: give one speed per segment, got a second {tok!r}")
                speed = _number(tok[1:], tok, where)
                if speed <= 0:
                    raise PathSpecError(f"{where}: speed {tok!r} must be positive (m/s), e.g. @1.3")
                continue
            if keyword == "polyline" and tok.lower().startswith("r="):
                corner = _number(tok[2:], tok, where)
                continue
            numbers.append(_number(tok, tok, where))
        try:
            segments.append(dataclasses.replace(_make_segment(keyword, numbers, corner, where), speed=speed))
        except PathSpecError as err:
            if str(err).startswith(where):
                raise
            raise PathSpecError(f"{where}: {err}") from None
    return segments


# A decimal number in ASCII: float() alone also takes other scripts' digits ("３"),
# underscores ("1_000") and "inf"/"nan" words, which a path spec should not.
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)


def _number(text: str, token: str, where: str) -> float:
    if not _NUMBER.fullmatch(text):
        raise PathSpecError(f"{where}: {token!r} is not a number (use ASCII digits, e.g. 1.5 or 2e-1)")
    value = float(text)
    if not math.isfinite(value):
        raise PathSpecError(f"{where}: {token!r} is not a finite number")
    return value


def _make_segment(keyword: str, nums: list[float], corner: float, where: str) -> Segment:
    def count_error(expected: str) -> PathSpecError:
        return PathSpecError(
            f"{where}: {keyword} takes {expected}, got {len(nums)}; usage: {_USAGE[keyword]}"
        )

    if keyword == "line":
        if len(nums) != 1:
            raise count_error("1 number")
        return Line(nums[0])
    if keyword == "arc":
        if len(nums) != 2:
            raise count_error("2 numbers")
        return Arc(nums[0], nums[1])
    if keyword == "bezier":
        if len(nums) == 0 or len(nums) % 6 != 0:
            raise count_error("a multiple of 6 numbers")
        return Bezier(tuple(zip(nums[0::2], nums[1::2], strict=True)))
    if len(nums) == 0 or len(nums) % 2 != 0:
        raise count_error("an even, non-zero count of numbers")
    return Polyline(tuple(zip(nums[0::2], nums[1::2], strict=True)), corner)


# --------------------------------------------------------------------------- sampling


def _check_sampling(speed: float, fps: float, height: float) -> None:
    for name, value in (("speed (m/s)", speed), ("fps", fps)):
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be a positive number, got {value!r}")
    if not math.isfinite(height):
        raise ValueError(f"height (m) must be finite, got {height!r}")


#: Longest speed ramp (m of arc length) between segments walked at different speeds.
SPEED_RAMP_M = 1.0


def _resample(trace: np.ndarray, ends: np.ndarray, speeds: np.ndarray, fps: float, height: float) -> np.ndarray:
    """Resample a dense ground-plane curve (N, 2) at one frame per 1 / fps seconds.

    ``ends`` are the arc lengths (m) where the segments end, ``speeds`` their speeds
    (m/s). The speed along the arc length is piecewise constant with linear ramps of up to
    `SPEED_RAMP_M` (at most half the shorter neighbour) centred on each change; the
    time to reach arc length s is t(s) = int_0^s ds' / v(s'), and frame k lies at
    t(s) = k / fps.
    """
    steps = np.linalg.norm(np.diff(trace, axis=0), axis=1)
    keep = np.concatenate([[True], steps > 1e-12])  # np.interp needs increasing abscissae
    trace = trace[keep]
    s = np.concatenate([[0.0], np.cumsum(steps[keep[1:]])])
    starts = np.concatenate([[0.0], ends[:-1]])
    knots, values = [0.0], [speeds[0]]
    for k in range(1, len(speeds)):
        if speeds[k] == speeds[k - 1]:
            continue
        half = 0.5 * min(SPEED_RAMP_M, 0.5 * (ends[k - 1] - starts[k - 1]), 0.5 * (ends[k] - starts[k]))
        knots += [ends[k - 1] - half, ends[k - 1] + half]
        values += [speeds[k - 1], speeds[k]]
    knots.append(s[-1])
    values.append(speeds[-1])
    v = np.interp(s, knots, values)
    t = np.concatenate([[0.0], np.cumsum(np.diff(s) * 0.5 * (1.0 / v[1:] + 1.0 / v[:-1]))])
    n = int(math.floor(t[-1] * fps + 1e-9)) + 1
    if n < 2:
        raise ValueError(
            f"path of {s[-1]:.3g} m is shorter than one frame step ({speeds[0] / fps:.3g} m at speed "
            f"{speeds[0]} m/s and {fps} fps); make it longer"
        )
    sk = np.interp(np.arange(n) / fps, t, s)
    x = np.interp(sk, s, trace[:, 0])
    z = np.interp(sk, s, trace[:, 1])
    return np.stack([x, np.full(n, float(height)), z], axis=1)


def _resample_uniform(trace: np.ndarray, speed: float, fps: float, height: float) -> np.ndarray:
    length = float(np.linalg.norm(np.diff(trace, axis=0), axis=1).sum())
    return _resample(trace, np.array([length]), np.array([float(speed)]), fps, height)


def path_from_segments(
    segments: "list[Segment]",
    *,
    speed: float = DEFAULT_SPEED,
    fps: float = 120.0,
    height: float = DEFAULT_HEIGHT,
    start: tuple[float, float] = (0.0, 0.0),
    heading: float = 0.0,
) -> Float[np.ndarray, "time 3"]:
    """Chain ``segments`` from ``start`` = (x, z) m and ``heading`` (rad) into a path.

    Returns a ``(time, 3)`` float64 numpy array of ``[x, height, z]`` samples, one per
    ``1 / fps`` seconds, walked at ``speed`` m/s, or at a segment's own ``speed`` where it
    has one (changes ramped over up to `SPEED_RAMP_M`), starting exactly at ``start``.
    The last sample lies within one step of the end of the curve. Raises ``ValueError``
    before tracing anything if the path needs more than ``MAX_SYNTHESIS_FRAMES`` frames
    (length / speed x fps per segment, `check_synthesis_size`).
    """
    _check_sampling(speed, fps, height)
    if not segments:
        raise ValueError("segments is empty; give at least one segment")
    check_segments_size(segments, speed, fps)
    p = np.asarray(start, dtype=np.float64).reshape(2)
    h = float(heading)
    pieces, ends, speeds, length = [], [], [], 0.0
    for seg in segments:
        pts, h = seg.trace(p, h)
        length += float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        pieces.append(pts if not pieces else pts[1:])
        ends.append(length)
        speeds.append(speed if seg.speed is None else seg.speed)
        p = pts[-1]
    return _resample(np.concatenate(pieces), np.asarray(ends), np.asarray(speeds, dtype=np.float64), fps, height)


def path_from_spec(
    spec: str,
    *,
    speed: float = DEFAULT_SPEED,
    fps: float = 120.0,
    height: float = DEFAULT_HEIGHT,
    start: tuple[float, float] = (0.0, 0.0),
    heading: float = 0.0,
) -> Float[np.ndarray, "time 3"]:
    """The path described by ``spec`` (see `parse_path_spec`), walked at ``speed`` m/s
    except where a segment gives its own (``@V``).

    Example: ``path_from_spec("line 3; arc 1.5 90; line 2", speed=1.3, fps=120)`` walks
    3 m along +z, turns left (towards +x) along a quarter circle of radius 1.5 m, then
    walks 2 m along +x.
    """
    return path_from_segments(
        parse_path_spec(spec), speed=speed, fps=fps, height=height, start=start, heading=heading
    )


def line_path(length: float, **sampling) -> Float[np.ndarray, "time 3"]:
    """A straight path of ``length`` metres; ``sampling`` as in `path_from_segments`."""
    return path_from_segments([Line(float(length))], **sampling)


def arc_path(radius: float, angle_deg: float, **sampling) -> Float[np.ndarray, "time 3"]:
    """A circular arc of ``radius`` m turning ``angle_deg`` degrees (positive = left)."""
    return path_from_segments([Arc(float(radius), float(angle_deg))], **sampling)


def bezier_path(
    control_points: Float[np.ndarray, "ncontrol 2"],
    *,
    speed: float = DEFAULT_SPEED,
    fps: float = 120.0,
    height: float = DEFAULT_HEIGHT,
) -> Float[np.ndarray, "time 3"]:
    """A chain of cubic Bezier curves through world ground-plane control points.

    ``control_points`` is ``(3k+1, 2)`` world ``(x, z)`` metres: segment i uses points
    ``3i .. 3i+3``, so consecutive cubics share end points. The path starts at the first.
    """
    ctrl = np.asarray(control_points, dtype=np.float64)
    if ctrl.ndim != 2 or ctrl.shape[1] != 2 or ctrl.shape[0] < 4 or (ctrl.shape[0] - 1) % 3:
        raise ValueError(
            f"control_points must have shape (3k+1, 2) with k >= 1 (x, z pairs), got {ctrl.shape}"
        )
    _check_finite("bezier control point", ctrl)
    _check_sampling(speed, fps, height)
    check_synthesis_size(polygon_length(ctrl), speed, fps)
    return _resample_uniform(_trace_bezier(ctrl), speed, fps, height)


def polyline_path(
    points: Real[ArrayLike, "npoints 2"] | Sequence[Sequence[float]],
    corner_radius: float = DEFAULT_CORNER_RADIUS,
    *,
    speed: float = DEFAULT_SPEED,
    fps: float = 120.0,
    height: float = DEFAULT_HEIGHT,
) -> Float[np.ndarray, "time 3"]:
    """A polyline through world ground-plane ``points`` ``(k+1, 2)`` = (x, z) metres.

    Each interior corner is replaced by a circular arc of ``corner_radius`` m tangent to
    both legs (the radius shrinks where a leg is too short to fit it; 0 keeps sharp corners).
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
        raise ValueError(f"points must have shape (k+1, 2) with k >= 1 (x, z pairs), got {pts.shape}")
    _check_finite("polyline point", pts)
    if not math.isfinite(corner_radius) or corner_radius < 0:
        raise ValueError(f"corner_radius (m) must be >= 0, got {corner_radius}")
    _check_distinct(pts)
    _check_sampling(speed, fps, height)
    check_synthesis_size(polygon_length(pts), speed, fps)
    return _resample_uniform(_trace_polyline(pts, float(corner_radius))[0], speed, fps, height)


def path_length(path: Float[np.ndarray, "time 3"]) -> float:
    """Ground-plane (x, z) length of a path in metres (sum of horizontal steps)."""
    p = np.asarray(path, dtype=np.float64)
    return float(np.sum(np.linalg.norm(np.diff(p[:, [0, 2]], axis=0), axis=1)))


# --------------------------------------------------------------------------- real paths


def real_path_from_motion(motion, *, target_height: float | None = None) -> Float[np.ndarray, "time 3"]:
    """The pelvis (root) path of a recorded trial in metres, optionally rescaled.

    The paper's example 2 drives a model with another character's real pelvis path. With
    ``target_height`` (the model's mean pelvis height, m) the path is scaled uniformly, all
    three coordinates, by ``k = target_height / mean(y)`` about the start point projected
    on the ground ``(x0, 0, z0)``: the walk keeps its shape, starts at the same place, and
    a shorter character's strides become proportionally longer. The ground is taken to be
    ``y = 0`` of the recording (true of the CMU data).
    """
    positions = np.asarray(motion.positions(), dtype=np.float64)
    root = positions[:, 0, :] * float(motion.skeleton.metres_per_unit)
    if target_height is None:
        return root
    mean_height = float(np.mean(root[:, 1]))
    if not math.isfinite(target_height) or target_height <= 0:
        raise ValueError(f"target_height (m) must be positive, got {target_height}")
    if mean_height <= 0:
        raise ValueError(
            f"the trial's mean pelvis height is {mean_height:.3g} m (not above the y = 0 "
            "ground), so it cannot be rescaled; check the file's up axis"
        )
    anchor = np.array([root[0, 0], 0.0, root[0, 2]])
    return anchor + (target_height / mean_height) * (root - anchor)


# --------------------------------------------------------------------------- eq. 19-20

#: Default cut-off (Hz) separating the intended path from the zig-zag (see `split_path`).
DEFAULT_CUTOFF_HZ = 0.5


def split_path(
    path: Float[np.ndarray, "time 3"],
    fps: float,
    cutoff_hz: float = DEFAULT_CUTOFF_HZ,
    *,
    order: int = 4,
) -> tuple[Float[np.ndarray, "time 3"], Float[np.ndarray, "time 3"]]:
    """Split a pelvis path into the intended path and the zig-zag: X = Xbar + Xtilde.

    ``Xbar`` (eq. 19) is ``path`` low-pass filtered channel by channel (x, y, z) with a
    zero-phase Butterworth filter (``sosfiltfilt``, forward and backward, so no lag and an
    effective order ``2 * order``); ``Xtilde = path - Xbar`` (eq. 20).

    Why 0.5 Hz: the pelvis sways sideways once per stride (about 0.8-1 Hz in normal
    walking) and bounces vertically once per step (about 1.6-2 Hz). A cut-off of half the
    stride frequency removes the sway (the forward-backward order-4 response at 0.9 Hz is
    ``1 / (1 + 1.8^8) ~ 1 %``) while keeping turns of a metre or more at walking speed.

    Short records: the chord between the first and last samples is removed before
    filtering (and added back), then the residual is padded by odd extension over up to
    three cut-off periods; a straight walk passes through exactly, however short.

    Returns ``(main, zigzag)``, numpy float64 arrays of the shape of ``path``.
    """
    x = _checks.path("split_path", path)
    if not (fps > 0 and 0 < cutoff_hz < fps / 2):
        raise ValueError(f"cutoff_hz must be in (0, fps/2) = (0, {fps / 2}), got {cutoff_hz}")
    import scipy.signal  # lazy: importing it costs about as much as importing jax

    sos = scipy.signal.butter(order, cutoff_hz, btype="low", fs=fps, output="sos")
    # Remove the chord from the first to the last sample first: a zero-phase low-pass
    # passes a straight line unchanged, and the residual starts and ends at 0, so the
    # edge transients stay small even when the record is shorter than the filter's memory.
    n = x.shape[0]
    chord = x[0] + (x[-1] - x[0]) * (np.arange(n) / (n - 1))[:, None]
    padlen = min(n - 1, int(math.ceil(3 * fps / cutoff_hz)))
    main = chord + scipy.signal.sosfiltfilt(sos, x - chord, axis=0, padtype="odd", padlen=padlen)
    return main, x - main


# --------------------------------------------------------------------------- heading


def heading_from_path(path: Float[ArrayLike, "time 3"], *, min_step: float = 1e-4) -> Float[Array, " time"] | Float[np.ndarray, " time"]:
    """Heading (yaw about +y, radians, unwrapped) of the ground-plane tangent of ``path``.

    ``h_t = atan2(dx_t, dz_t)`` of the central-difference tangent, so ``h = 0`` walks along
    +z and a left turn increases ``h`` (module docstring). Where the path stands still
    (horizontal step below ``min_step`` metres per sample) the heading is held from the last
    moving sample (or taken from the first moving one at the start; 0 if it never moves),
    so it stays finite and continuous. Pass the *main* path of `split_path` for a real
    trial: the zig-zag would otherwise swing the heading at the stride frequency.

    JAX-traceable: works under ``jit`` and ``vmap``. A NumPy ``path`` is computed in
    NumPy (same formula, NumPy result, no XLA program).
    """
    if isinstance(path, np.ndarray):
        return _heading(path, min_step)
    return _heading_jit(path, min_step)


@eqx.filter_jit
def _heading_jit(path, min_step):
    return _heading(jnp.asarray(path), min_step)


def _heading(path, min_step):
    xp = _xp(path)
    ground = path[:, xp.asarray([0, 2])]
    tangent = xp.gradient(ground, axis=0)
    step = xp.linalg.norm(tangent, axis=1)
    moving = step > min_step
    raw = _rot._atan2(tangent[:, 0], tangent[:, 1])  # float32: the polynomial atan2
    idx = xp.arange(path.shape[0])
    held_idx = xp.where(moving, idx, -1)
    # last moving sample so far
    last = np.maximum.accumulate(held_idx) if xp is np else jax.lax.cummax(held_idx, axis=0)
    first = xp.argmax(moving)  # first moving sample (0 if none)
    src = xp.where(last >= 0, last, first)
    held = xp.where(xp.any(moving), raw[src], xp.zeros_like(raw))
    return xp.unwrap(held)


@eqx.filter_jit
def path_to_heading_frame(
    path: Float[ArrayLike, "time 3"],
    fps: float,
    heading: Float[ArrayLike, " time"] | None = None,
) -> Float[Array, "time 3"] | Float[np.ndarray, "time 3"]:
    """Pelvis velocity (m/s) in the heading frame: columns (forward, left, up).

    ``v_t`` is the central-difference velocity of ``path`` times ``fps``; with
    ``f = (sin h, 0, cos h)`` and ``l = (cos h, 0, -sin h)``, returns
    ``[v . f, v . l, v_y]``. ``heading`` defaults to `heading_from_path` of ``path``
    itself; for a real trial pass the heading of its main path (`split_path`) so that
    the lateral sway shows up in the ``left`` column. JAX-traceable (``jit``, ``vmap``).
    """
    path = jnp.asarray(path)
    if heading is None:
        heading = heading_from_path(path)
    v = jnp.gradient(path, axis=0) * fps
    s, c = jnp.sin(heading), jnp.cos(heading)
    forward = v[:, 0] * s + v[:, 2] * c
    left = v[:, 0] * c - v[:, 2] * s
    return jnp.stack([forward, left, v[:, 1]], axis=1)


# --------------------------------------------------------------------------- gait phase

#: Pass band (Hz) of the lateral sway used to estimate the stride phase: walking strides
#: run at 0.7-1.1 Hz; the step frequency (twice that) must stay outside.
STRIDE_BAND_HZ = (0.4, 1.6)


def gait_phase(
    lateral: Float[ArrayLike, " time"], fps: float, band: tuple[float, float] = STRIDE_BAND_HZ
) -> Float[Array, " time"] | Float[np.ndarray, " time"]:
    """Stride phase (radians) from the pelvis's lateral sway, via the analytic signal.

    The pelvis sways once per stride toward the stance foot, so the phase of the sway is
    a gait phase that any path with a zig-zag provides (a recorded one, or an artificial
    one after the oscillation model added its zig-zag). The sway is mirror-padded on both
    sides (to limit edge ringing), band-passed to ``band`` and turned into its analytic
    signal in the frequency domain (a Hilbert transform); the phase is its angle, wrapped
    to (-pi, pi]. JAX-traceable (``jit``, ``vmap``); NumPy in, NumPy out (no XLA program).
    """
    xp = _xp(lateral)
    x = xp.asarray(lateral)
    x = x - xp.mean(x)
    T = x.shape[0]
    padded = xp.concatenate([x[::-1], x, x[::-1]])
    f = xp.fft.fftfreq(3 * T, d=1.0 / fps)
    gain = xp.where((f > band[0]) & (f < band[1]), 2.0, 0.0)  # positive band only: analytic
    z = xp.fft.ifft(xp.fft.fft(padded) * gain)[T : 2 * T]
    return xp.angle(z)


def phase_features(phase: Float[ArrayLike, " time"], harmonics: int) -> Float[Array, "time features"] | Float[np.ndarray, "time features"]:
    """[cos k phi, sin k phi] for k = 1..harmonics: inputs from which a linear model can
    build any periodic joint-angle pattern up to that harmonic of the stride. NumPy in,
    NumPy out."""
    xp = _xp(phase)
    k = xp.arange(1, harmonics + 1, dtype=phase.dtype)
    arg = phase[:, None] * k[None, :]
    s, c = _rot._sin_cos(arg)  # float32: the polynomial pair
    return xp.stack([c, s], axis=2).reshape(phase.shape[0], 2 * harmonics)
