"""Motion quality measures the paper does not report: foot skating, path following and gait
figures (cadence, stride, bob, sway, lean into turns).

All run on the host in numpy (they are evaluation, not part of any model). Units: metres
and seconds; the world is y up with the ground plane (x, z), as in `locojax.locomotion`.
"""

import dataclasses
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


# ----------------------------------------------------------------------------- gait figures

#: Toe joints looked up by name, left then right: ASF (``ltoes``), CMU BVH conversions
#: (``LeftToeBase``), DAZ-style (``lToe``) and others.
TOE_NAMES = (("ltoes", "rtoes"), ("LeftToeBase", "RightToeBase"), ("lToe", "rToe"), ("LeftToe", "RightToe"))
#: Lower-neck joints looked up by name (ASF ``lowerneck``, CMU BVH ``Neck``, ...).
NECK_NAMES = ("lowerneck", "Neck", "neck", "Neck1")
#: Stride-frequency band searched for the cadence (Hz): about 48-192 steps/min.
STRIDE_BAND_HZ = (0.4, 1.6)
#: Turn rate (rad/s) above which a frame counts as turning for the lean into turns.
TURN_RATE = 0.3
#: Turn rate (rad/s) below which a frame counts as walking straight (`straight_tilt`).
STRAIGHT_RATE = 0.1
#: GMD skating ratio thresholds: toe height (m) and horizontal toe speed (m/s).
GMD_HEIGHT = 0.05
GMD_SPEED = 0.5
_FFT_LENGTH = 1 << 16  # zero-padded spectrum: 120 fps / 65536 = 0.002 Hz bins (0.2 steps/min)
_MIN_TURN_FRAMES = 10  # this many turning frames or fewer: no lean is reported


@dataclasses.dataclass(frozen=True)
class GaitStatistics:
    """Gait figures of one walk, measured from joint positions (see `gait_statistics`).

    Attributes (SI units):
        frames, seconds: length of the walk.
        speed: median horizontal speed of the main path (m/s).
        cadence: steps per minute (two steps per stride).
        stride_frequency: strides per second (Hz), ``cadence / 120``.
        stride_peak_in_band: False when the toe lead's spectrum is larger somewhere in
            0.2-3.2 Hz outside the 0.4-1.6 Hz band than inside it: the strongest
            oscillation is not a walking stride, and the cadence is not a measurement.
        stride_length: ``speed / stride_frequency`` (m per stride, two steps).
        bob: standard deviation of the root height (m).
        bob_about_floor: standard deviation of the root height about the plane that
            best fits it over the main path (m): ``bob`` without a sloping floor's rise.
        sway: standard deviation of the root's lateral offset from the main path (m).
        lean_left_turns, lean_right_turns: mean lean (deg, positive = into the turn) over
            the frames turning left / right faster than ``TURN_RATE``; ``None`` when fewer
            than 11 frames turn that way, or when the skeleton has no lower neck.
        lean_into_turns: the same over all turning frames, both directions together.
        foot_skate: the project's measure, `foot_skate` (2.5 cm, 0.3 m/s; ankle and toe).
        skate_strict: the GMD rule at 2.5 cm and 0.3 m/s (toes only).
        skate_gmd: the GMD skating ratio (toes, 5 cm, 0.5 m/s).
        toe_vertical_accel: 99th percentile of the toes' vertical acceleration
            magnitude (m/s^2, both toes, central differences twice): how sharply the
            feet lift and land (straight CMU walks of subjects 16 and 07: 30-49).
    """

    frames: int
    seconds: float
    speed: float
    cadence: float
    stride_frequency: float
    stride_peak_in_band: bool
    stride_length: float
    bob: float
    bob_about_floor: float
    sway: float
    lean_left_turns: float | None
    lean_right_turns: float | None
    lean_into_turns: float | None
    foot_skate: float
    skate_strict: float
    skate_gmd: float
    toe_vertical_accel: float

    def to_dict(self) -> dict:
        """The figures as a plain dict (JSON-ready: ``None`` where there is no turn)."""
        return dataclasses.asdict(self)


def _box_lowpass(x: np.ndarray, fps: float, seconds: float = 1.0) -> np.ndarray:
    """Moving average over ``round(seconds * fps)`` frames, ends padded with the edge values.

    A 1 s box has gain sinc(f / 1 Hz): it removes a sway at exactly 1 Hz and leaves at
    most a quarter of one at 0.8-1.2 Hz (16-23 %), so what is left is the intended path
    plus a little of the zig-zag."""
    k = max(1, int(round(seconds * fps)))
    kernel = np.ones(k) / k
    padded = np.pad(x, ((k, k), (0, 0)), mode="edge")
    return np.stack([np.convolve(padded[:, i], kernel, "same") for i in range(x.shape[1])], 1)[k:-k]


#: Extent (m) below which `_about_plane` fits no slope along a direction: a straight walk
#: spans a few centimetres across its path, which a least-squares plane would tilt to
#: follow any height change that moves with the sway.
FLOOR_RIDGE_M = 0.1


def _about_plane(height: np.ndarray, ground: np.ndarray) -> np.ndarray:
    """``height`` (T,) about its plane ``a + s . (ground - mean)`` over ``ground`` (T, 2):
    least squares with a ridge of ``T FLOOR_RIDGE_M^2`` on the slope ``s``, so that only
    directions the walk spans by more than about ``FLOOR_RIDGE_M`` are fitted."""
    g = ground - ground.mean(axis=0)
    h = height - height.mean()
    slope = np.linalg.solve(g.T @ g + len(h) * FLOOR_RIDGE_M**2 * np.eye(2), g.T @ h)
    return h - g @ slope


def _find_pair(names, candidates, what):
    for pair in candidates:
        if all(n in names for n in pair):
            return tuple(names.index(n) for n in pair)
    raise ValueError(f"no {what} joints found (looked for {candidates}); pass toes=(left, right) joint names")


def _skating_ratio(toes: np.ndarray, fps: float, height: float, speed: float) -> float:
    """Frames in which either toe skates / all frame steps, the GMD rule.

    ``toes`` is ``(time, 2, 3)`` in metres. Ground = the 5th percentile of both toes'
    heights. Over each step t -> t+1: a toe is in contact when it is below ``height``
    in both frames, and skates when in contact and its horizontal speed (forward
    difference) exceeds ``speed`` both in that step and in the 5-step centred mean
    (zero beyond the ends, as ``np.convolve(..., "same")``)."""
    y = toes[..., 1] - np.percentile(toes[..., 1], 5)
    vel = np.linalg.norm(np.diff(toes[..., [0, 2]], axis=0), axis=-1) * fps  # (T-1, 2)
    contact = (y[:-1] < height) & (y[1:] < height)
    kernel = np.ones(5) / 5
    mean = np.stack([np.convolve(vel[:, j], kernel, mode="same") for j in range(2)], 1)
    skate = contact & (vel > speed) & (mean > speed)
    return float(skate.any(axis=1).mean())


def _walk_frame(root_xz: np.ndarray, main_xz: np.ndarray | None, fps: float):
    """Main path, its unit direction and speed (m/s), per frame."""
    main = _box_lowpass(root_xz, fps) if main_xz is None else main_xz
    d = np.gradient(main, axis=0)
    speed = np.linalg.norm(d, axis=1) * fps
    direction = d / (np.linalg.norm(d, axis=1, keepdims=True) + 1e-12)
    return main, direction, speed


def _toe_lead(pos, toes, direction):
    """Left toe minus right toe along the walking direction (m), mean removed."""
    li, ri = toes
    lead = np.sum((pos[:, li, [0, 2]] - pos[:, ri, [0, 2]]) * direction, axis=1)
    return lead - lead.mean()


def _stride_peak(lead: np.ndarray, fps: float) -> tuple[float, bool]:
    """Dominant frequency (Hz) in ``STRIDE_BAND_HZ`` of the Hann-windowed toe lead, and
    whether it is also the largest value an octave either side of the band (False: the
    strongest oscillation lies outside the band; the in-band maximum is its skirt)."""
    spec = np.abs(np.fft.rfft(lead * np.hanning(len(lead)), _FFT_LENGTH))
    f = np.fft.rfftfreq(_FFT_LENGTH, 1.0 / fps)
    band = (f > STRIDE_BAND_HZ[0]) & (f < STRIDE_BAND_HZ[1])
    wide = (f > STRIDE_BAND_HZ[0] / 2) & (f < STRIDE_BAND_HZ[1] * 2)
    peak = float(np.max(spec[band]))
    return float(f[band][np.argmax(spec[band])]), bool(peak >= np.max(spec[wide]))


def _stride_frequency(lead: np.ndarray, fps: float) -> float:
    return _stride_peak(lead, fps)[0]


def _turn_rate(direction, fps):
    """Turn rate (rad/s, > 0 left) of the heading ``atan2(d_x, d_z)`` of unit directions."""
    return np.gradient(np.unwrap(np.arctan2(direction[:, 0], direction[:, 1]))) * fps


def _tilt_tan(pos, neck, direction):
    """Per frame, the tangent of the lateral tilt of root -> lower neck toward the left."""
    root = pos[:, 0]
    toward_left = np.stack([direction[:, 1], -direction[:, 0]], 1)  # horizontal, toward a left turn's centre
    up = pos[:, neck, [0, 2]] - root[:, [0, 2]]
    return np.sum(up * toward_left, axis=1) / (pos[:, neck, 1] - root[:, 1])


def _lean(pos, neck, direction, fps):
    """Lean (deg) toward the turn centre over left-, right- and all turning frames."""
    rate = _turn_rate(direction, fps)
    tilt = _tilt_tan(pos, neck, direction)

    def mean_lean(mask, sign):
        if mask.sum() <= _MIN_TURN_FRAMES:
            return None
        return float(np.degrees(np.arctan(np.mean(tilt[mask] * sign[mask]))))

    left, right = rate > TURN_RATE, rate < -TURN_RATE
    ones = np.ones_like(rate)
    return mean_lean(left, ones), mean_lean(right, -ones), mean_lean(left | right, np.sign(rate))


def straight_tilt(motion, main_path: Float[np.ndarray, "time 3"] | None = None) -> float | None:
    """Mean lateral tilt (deg, positive toward the walker's left) of a walk's straight frames.

    The lean of `gait_statistics` measured where the walk does not turn: the tangent of
    the tilt of root -> lower neck toward the left, ``(neck - root)_xz . c_t /
    (neck - root)_y``, averaged over the frames whose main path turns slower than
    ``STRAIGHT_RATE``, and ``atan`` of that mean. The main path is ``main_path`` if
    given, else the 1 s box average of the root, as in `gait_statistics`. ``None`` when
    10 or fewer frames are straight. ValueError when the skeleton has no lower neck (one
    of `NECK_NAMES`).
    """
    pos = _positions_m(motion)
    n = pos.shape[0]
    if n < 8:
        raise ValueError(f"straight_tilt: motion has {n} frames; it needs at least 8")
    names = tuple(motion.skeleton.names)
    neck = next((names.index(k) for k in NECK_NAMES if k in names), None)
    if neck is None:
        raise ValueError(f"straight_tilt: the skeleton has no lower neck (looked for {NECK_NAMES})")
    fps = 1.0 / float(motion.frame_time)
    _, direction, _ = _walk_frame(pos[:, 0, [0, 2]], _check_main_path(main_path, n), fps)
    straight = np.abs(_turn_rate(direction, fps)) < STRAIGHT_RATE
    if straight.sum() <= _MIN_TURN_FRAMES:
        return None
    return float(np.degrees(np.arctan(np.mean(_tilt_tan(pos, neck, direction)[straight]))))


def _positions_m(motion) -> np.ndarray:
    return np.asarray(motion.positions(), dtype=np.float64) * float(motion.skeleton.metres_per_unit)


def _check_main_path(main_path, n):
    if main_path is None:
        return None
    q = np.asarray(main_path, dtype=np.float64)
    if q.ndim != 2 or q.shape != (n, 3):
        raise ValueError(f"main_path must be a ({n}, 3) array of the walk's main path in metres, got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("main_path contains NaN or inf")
    return q[:, [0, 2]]


def gait_statistics(
    motion, main_path: Float[np.ndarray, "time 3"] | None = None, *, toes: tuple[str, str] | None = None
) -> GaitStatistics:
    """Gait figures of a walk from its joint positions: speed, cadence, stride, bob, sway,
    lean into turns and foot skate.

    Positions are ``motion.positions()`` times ``motion.skeleton.metres_per_unit`` (m);
    y is up, the ground is (x, z); ``fps = 1 / motion.frame_time``. The *root* is joint 0,
    the toes are ``toes=(left, right)`` (default: the first pair of `TOE_NAMES` present),
    the lower neck the first of `NECK_NAMES` present.

    - **main path** ``m_t`` (x, z): ``main_path`` (``(time, 3)`` m, e.g. the artificial
      path a synthesised walk follows) if given, else the root's horizontal path averaged
      over a centred 1 s box (ends padded with the edge values). Direction
      ``d_t = m'_t / |m'_t|`` (central differences); speed ``|m'_t| fps``.
    - **speed** (m/s): median over frames of the main path's speed.
    - **cadence** (steps/min): ``120 f``, with ``f`` (Hz) the frequency of the largest
      peak in 0.4-1.6 Hz of the amplitude spectrum of the toe lead
      ``s_t = (toe_L - toe_R) . d_t`` (mean removed, Hann window, zero-padded to 65536
      samples). One stride (two steps) is one period of ``s``. ``stride_peak_in_band``
      says whether that peak is also the spectrum's largest value in 0.2-3.2 Hz (an
      octave either side of the band); if not, the strongest oscillation of the toes
      is outside the band and the in-band maximum is only its skirt.
    - **stride length** (m): speed / ``f``.
    - **bob** (m): standard deviation of the root height.
    - **bob_about_floor** (m): standard deviation of ``h_t - (a + b m_x + c m_z)``, the
      root height ``h`` about the least-squares plane over the main path's ground
      position ``m_t`` (the floor): on level ground about ``bob``, on a sloping capture
      floor without its rise (CMU subject 07's root rises 18-22 mm per metre walked,
      which puts 20 of its 22-29 mm of ``bob`` there). The plane is fitted with a ridge
      (`FLOOR_RIDGE_M`): a straight walk spans only its sway across the path, and an
      unregularised plane would tilt that way to take the part of the bob that moves
      with the sway.
    - **sway** (m): standard deviation of ``(root_t - m_t) . n_t`` with
      ``n_t = (-d_z, d_x)`` the lateral direction.
    - **lean into turns** (deg): turn rate ``dpsi/dt`` of the heading
      ``psi = atan2(d_x, d_z)`` (positive = left); per frame the tangent of the lateral
      tilt of root -> lower neck toward the turn centre, ``(neck - root)_xz . c_t /
      (neck - root)_y`` with ``c_t = (d_z, -d_x)`` the direction to a left turn's
      centre; the lean is ``atan`` of its mean (sign flipped for right turns) over the
      frames turning faster than 0.3 rad/s. Reported for left turns, right turns and
      both together; ``None`` (not NaN) when 10 or fewer frames turn that way, e.g. on
      a straight walk, or when the skeleton has no lower neck.
    - **foot_skate**: the project's measure, `foot_skate` (ankle and toe within 2.5 cm
      of their ground, fastest joint above 0.3 m/s).
    - **skate_gmd**: the skating ratio of GMD (Karunratanakul et al., Guided Motion
      Diffusion, ICCV 2023): over each frame step, a toe skates when it is
      below 5 cm (above the 5th percentile of both toes' heights) in both frames and its
      horizontal speed exceeds 0.5 m/s in that step and in a centred 5-step mean; the
      ratio is the fraction of steps in which either toe skates. **skate_strict** is the
      same rule at 2.5 cm and 0.3 m/s.
    - **toe_vertical_accel** (m/s^2): the 99th percentile over frames and both toes of
      ``|y''|``, the toe height differentiated twice by central differences
      (``np.gradient``, one-sided at the ends) times ``fps^2``.

    The definitions are those of the numpy reference checker the tests compare with
    (``bob_about_floor`` is locojax's own; the checker has no such figure).
    For a windowed measure (e.g. cadence in the first and last 10 s) see
    `cadence_over_time`, or measure ``motion.select_frames(...)``.
    """
    pos = _positions_m(motion)
    n = pos.shape[0]
    if n < 8:
        raise ValueError(f"motion has {n} frames; gait statistics need at least 8")
    fps = 1.0 / float(motion.frame_time)
    names = tuple(motion.skeleton.names)
    toe_idx = _find_pair(names, TOE_NAMES if toes is None else (tuple(toes),), "toe")
    root = pos[:, 0]
    main, direction, speed_t = _walk_frame(root[:, [0, 2]], _check_main_path(main_path, n), fps)
    f_stride, in_band = _stride_peak(_toe_lead(pos, toe_idx, direction), fps)
    lateral = np.stack([-direction[:, 1], direction[:, 0]], 1)
    sway = np.sum((root[:, [0, 2]] - main) * lateral, axis=1)
    neck = next((names.index(k) for k in NECK_NAMES if k in names), None)
    lean = (None, None, None) if neck is None else _lean(pos, neck, direction, fps)
    feet = pos[:, list(toe_idx), :]
    speed = float(np.median(speed_t))
    return GaitStatistics(
        frames=n,
        seconds=n / fps,
        speed=speed,
        cadence=120.0 * f_stride,
        stride_frequency=f_stride,
        stride_peak_in_band=in_band,
        stride_length=speed / f_stride,
        bob=float(root[:, 1].std()),
        bob_about_floor=float(_about_plane(root[:, 1], main).std()),
        sway=float(sway.std()),
        lean_left_turns=lean[0],
        lean_right_turns=lean[1],
        lean_into_turns=lean[2],
        foot_skate=float(foot_skate(motion)),
        skate_strict=_skating_ratio(feet, fps, DEFAULT_HEIGHT_THRESHOLD, DEFAULT_SPEED_THRESHOLD),
        skate_gmd=_skating_ratio(feet, fps, GMD_HEIGHT, GMD_SPEED),
        toe_vertical_accel=float(np.percentile(np.abs(np.gradient(np.gradient(feet[..., 1], axis=0), axis=0)), 99) * fps**2),
    )


def cadence_over_time(
    motion,
    window: float = 10.0,
    step: float | None = None,
    main_path: Float[np.ndarray, "time 3"] | None = None,
    *,
    toes: tuple[str, str] | None = None,
) -> tuple[Float[np.ndarray, " nwindows"], Float[np.ndarray, " nwindows"]]:
    """Cadence (steps/min) in sliding windows of ``window`` seconds, every ``step`` s
    (default: ``window``, i.e. back to back).

    The toe lead ``s_t`` and the main path are computed once over the whole walk, as in
    `gait_statistics`; each window's cadence is then the dominant 0.4-1.6 Hz frequency of
    ``s`` over that window (mean removed, Hann window), times 120. A window as long as
    the walk gives `gait_statistics`'s cadence. Returns ``(start_seconds, cadence)``;
    the last window ends at or before the end of the walk. For the first and last 10 s
    of a walk: ``cadence_over_time(m, 10.0, step=m.n_frames * m.frame_time - 10.0)``.
    """
    pos = _positions_m(motion)
    n = pos.shape[0]
    fps = 1.0 / float(motion.frame_time)
    names = tuple(motion.skeleton.names)
    if not window > 0:
        raise ValueError(f"window must be a positive number of seconds, got {window}")
    step = window if step is None else step
    if not step > 0:
        raise ValueError(f"step must be a positive number of seconds, got {step}")
    w = int(round(window * fps))
    if w < 8 or w > n:
        raise ValueError(f"window {window} s is {w} frames; the walk has {n} (need 8 <= window frames <= frames)")
    toe_idx = _find_pair(names, TOE_NAMES if toes is None else (tuple(toes),), "toe")
    _, direction, _ = _walk_frame(pos[:, 0, [0, 2]], _check_main_path(main_path, n), fps)
    li, ri = toe_idx
    lead = np.sum((pos[:, li, [0, 2]] - pos[:, ri, [0, 2]]) * direction, axis=1)
    starts = np.arange(0, n - w + 1, max(1, int(round(step * fps))))
    cad = [120.0 * _stride_frequency(lead[s : s + w] - lead[s : s + w].mean(), fps) for s in starts]
    return starts / fps, np.asarray(cad)
