"""BVH (Biovision hierarchy) reading and writing.

Format: a ``HIERARCHY`` block of nested ``ROOT``/``JOINT``/``End Site`` sections with
``OFFSET x y z`` and ``CHANNELS n name...``, then ``MOTION``, ``Frames: N``,
``Frame Time: dt`` and N lines of numbers, one per channel in hierarchy order.

Rotation channels are Euler angles in degrees, *intrinsic* in the listed order:
``Zrotation Yrotation Xrotation`` with values (a, b, c) give ``R = Rz(a) Ry(b) Rx(c)``
and ``v_parent = R v_child``. Position channels replace the matching component of the
joint's OFFSET (so a root OFFSET equal to the first frame's position, as MotionBuilder
writes, is not counted twice).
"""

import math
import os
import warnings

import numpy as np

from .._atomic import atomic_write
from ._errors import MocapFormatError
from ._text import read_number, read_text
from ._motion import CHANNEL_NAMES, Motion, Skeleton


# Hip height (rest root height above the lowest joint or end site) of an adult, used to
# guess the length unit of a BVH file, which has no unit field.
_TYPICAL_HIP_HEIGHT_M = 0.9
_CANDIDATE_UNITS_M = {
    "metre": 1.0,
    "centimetre": 0.01,
    "millimetre": 0.001,
    "inch": 0.0254,
    "foot": 0.3048,
    "CMU ASF unit (1/0.45 inch)": 0.0254 / 0.45,
}


def infer_metres_per_unit(skeleton: Skeleton) -> float:
    """Guess the metres per file unit of a skeleton from its hip height.

    The rest-pose height of the root above its lowest joint or end site (the leg length,
    feet included) is compared with an adult's ~0.9 m, and the candidate unit (metre,
    centimetre, millimetre, inch, foot, CMU's ASF unit of 1/0.45 inch) whose scaled hip
    height is nearest in log-ratio wins. A skeleton with no vertical extent gets 1.0.
    Pass ``metres_per_unit`` to :func:`read_bvh` when the guess is wrong (e.g. a child).
    """
    rest = skeleton.rest_positions()
    points = [rest]
    for j, off in skeleton.end_sites.items():
        points.append((rest[j] + np.asarray(off, dtype=np.float64))[None])
    height = float(rest[0, 1] - np.concatenate(points)[:, 1].min())
    if not (height > 0 and math.isfinite(height)):
        return 1.0
    return min(
        _CANDIDATE_UNITS_M.values(),
        key=lambda u: abs(math.log(height * u / _TYPICAL_HIP_HEIGHT_M)),
    )


def _rotation_order(path, line, channels) -> str:
    axes = "".join(c[0] for c in channels if c.endswith("rotation"))
    if len(set(axes)) != len(axes):
        raise MocapFormatError(
            path, line, f"repeated rotation channel in {' '.join(channels)} (proper Euler orders are not supported)"
        )
    return axes


def _parse_hierarchy(path, lines):
    """Parse the HIERARCHY block; returns skeleton fields and the index of the MOTION line."""
    tokens = []  # (token, line number), hierarchy part only
    motion_line = None
    for i, ln in enumerate(lines):
        parts = ln.split()
        if parts and parts[0] == "MOTION":
            motion_line = i
            break
        tokens.extend((tok, i + 1) for tok in parts)
    if not tokens or tokens[0][0] != "HIERARCHY":
        line = tokens[0][1] if tokens else 1
        raise MocapFormatError(path, line, "expected 'HIERARCHY' at the start of a BVH file")
    if motion_line is None:
        raise MocapFormatError(path, len(lines), "no 'MOTION' section (truncated file?)")

    names, parents, offsets, channels, end_sites = [], [], [], [], {}
    stack = []  # open sections: joint index, or ("end", joint index)
    pos = 1
    n_tok = len(tokens)

    def need(k, what):
        if pos + k > n_tok:
            raise MocapFormatError(path, tokens[-1][1], f"hierarchy ends inside {what}")

    seen_root = False
    while pos < n_tok:
        tok, line = tokens[pos]
        if tok in ("ROOT", "JOINT"):
            need(3, tok)
            if tok == "ROOT":
                if seen_root:
                    raise MocapFormatError(path, line, "more than one ROOT (multi-root BVH is not supported)")
                if stack:
                    raise MocapFormatError(path, line, "ROOT inside another joint")
                seen_root = True
            elif not stack or not isinstance(stack[-1], int):
                raise MocapFormatError(path, line, "JOINT outside a ROOT/JOINT section")
            name = tokens[pos + 1][0]
            if name in ("{", "}"):
                raise MocapFormatError(path, line, f"{tok} without a name")
            if name in names:
                raise MocapFormatError(path, line, f"joint name {name!r} is used twice")
            if tokens[pos + 2][0] != "{":
                raise MocapFormatError(path, tokens[pos + 2][1], f"expected '{{' after {tok} {name}")
            names.append(name)
            parents.append(stack[-1] if stack else -1)
            offsets.append(None)
            channels.append(())
            stack.append(len(names) - 1)
            pos += 3
        elif tok == "End":
            need(3, "End Site")
            if tokens[pos + 1][0] != "Site" or tokens[pos + 2][0] != "{":
                raise MocapFormatError(path, line, "expected 'End Site {'")
            if not stack or not isinstance(stack[-1], int):
                raise MocapFormatError(path, line, "End Site outside a joint")
            if stack[-1] in end_sites:
                raise MocapFormatError(path, line, f"joint {names[stack[-1]]!r} has two End Sites")
            end_sites[stack[-1]] = None
            stack.append(("end", stack[-1]))
            pos += 3
        elif tok == "OFFSET":
            need(4, "OFFSET")
            if not stack:
                raise MocapFormatError(path, line, "OFFSET outside a joint")
            xyz = [read_number(path, tokens[pos + k][1], tokens[pos + k][0], "OFFSET") for k in (1, 2, 3)]
            top = stack[-1]
            if isinstance(top, int):
                if offsets[top] is not None:
                    raise MocapFormatError(path, line, f"joint {names[top]!r} has two OFFSETs")
                offsets[top] = xyz
            else:
                end_sites[top[1]] = np.array(xyz)
            pos += 4
        elif tok == "CHANNELS":
            need(2, "CHANNELS")
            if not stack or not isinstance(stack[-1], int):
                raise MocapFormatError(path, line, "CHANNELS outside a ROOT/JOINT section")
            try:
                n = int(tokens[pos + 1][0])
            except ValueError:
                raise MocapFormatError(path, line, f"CHANNELS count {tokens[pos + 1][0]!r} is not an integer") from None
            if not 0 <= n <= 6:
                raise MocapFormatError(path, line, f"CHANNELS count {n} is not between 0 and 6")
            need(2 + n, "CHANNELS")
            ch = tuple(t for t, _ in tokens[pos + 2 : pos + 2 + n])
            for t, ln_ in tokens[pos + 2 : pos + 2 + n]:
                if t not in CHANNEL_NAMES:
                    raise MocapFormatError(
                        path, ln_, f"unknown channel name {t!r} (expected one of {', '.join(CHANNEL_NAMES)})"
                    )
            if len(set(ch)) != n:
                raise MocapFormatError(path, line, f"repeated channel in {' '.join(ch)}")
            _rotation_order(path, line, ch)
            if channels[stack[-1]]:
                raise MocapFormatError(path, line, f"joint {names[stack[-1]]!r} has two CHANNELS lines")
            channels[stack[-1]] = ch
            pos += 2 + n
        elif tok == "}":
            if not stack:
                raise MocapFormatError(path, line, "unbalanced braces: '}' without a matching '{'")
            top = stack.pop()
            if isinstance(top, int) and offsets[top] is None:
                raise MocapFormatError(path, line, f"joint {names[top]!r} has no OFFSET")
            if not isinstance(top, int) and end_sites[top[1]] is None:
                raise MocapFormatError(path, line, f"End Site of {names[top[1]]!r} has no OFFSET")
            pos += 1
            if not stack and pos < n_tok:
                tok, line = tokens[pos]
                if tok == "}":
                    raise MocapFormatError(path, line, "unbalanced braces: '}' without a matching '{'")
                raise MocapFormatError(path, line, f"unexpected {tok!r} after the ROOT section")
        else:
            raise MocapFormatError(path, line, f"unexpected token {tok!r} in HIERARCHY")
    if stack:
        raise MocapFormatError(
            path, motion_line + 1, f"unbalanced braces: {len(stack)} section(s) still open at MOTION"
        )
    if not names:
        raise MocapFormatError(path, motion_line + 1, "HIERARCHY has no ROOT")
    return names, parents, offsets, channels, end_sites, motion_line


def _header_value(path, lines, i, key):
    """Value after ``key`` (e.g. 'Frames:') on the first non-blank line at or after ``i``."""
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines):
        raise MocapFormatError(path, len(lines), f"file ends before '{key}' (truncated file?)")
    s = lines[i].strip()
    if not s.startswith(key):
        raise MocapFormatError(path, i + 1, f"expected '{key}', found {s[:40]!r}")
    return s[len(key) :].strip(), i


def read_bvh(path: "str | os.PathLike", *, metres_per_unit: float | None = None) -> Motion:
    """Read a BVH file into a :class:`Motion`.

    Arguments:
        path: the ``.bvh`` file. Any channel order per joint, position channels on any
            joint, End Sites, CRLF/LF/CR (mixed) line endings, tabs and trailing spaces
            are accepted.
        metres_per_unit: length of one file unit in metres. BVH has no unit field, so
            when ``None`` it is inferred from the hip height (see
            :func:`infer_metres_per_unit`).

    Returns:
        A :class:`Motion`, rotations as matrices (``v_parent = R v_child``), file units.

    Raises:
        MocapFormatError: (a ``ValueError``) naming the file, line and problem.
    """
    from .. import rotations as _rot  # JAX is only needed once the file has parsed

    lines = read_text(path).split("\n")
    names, parents, offsets, channels, end_sites, motion_line = _parse_hierarchy(path, lines)

    value, i = _header_value(path, lines, motion_line + 1, "Frames:")
    try:
        n_frames = int(value)
    except ValueError:
        raise MocapFormatError(path, i + 1, f"'Frames:' count {value!r} is not an integer") from None
    if n_frames < 0:
        raise MocapFormatError(path, i + 1, f"'Frames:' count {n_frames} is negative")
    frames_line = i + 1
    value, i = _header_value(path, lines, i + 1, "Frame Time:")
    frame_time = read_number(path, i + 1, value, "'Frame Time:'")
    if frame_time <= 0:
        raise MocapFormatError(path, i + 1, f"'Frame Time:' must be positive, got {frame_time}")

    # Vectorised MOTION block: one split per line (to report line numbers), then a single
    # numpy conversion of all the numbers; no Python work per number.
    n_ch = sum(len(c) for c in channels)
    first = i + 1
    rows = [ln.split() for ln in lines[first:]]
    keep = [k for k, r in enumerate(rows) if r]
    counts = np.fromiter((len(rows[k]) for k in keep), dtype=np.int64, count=len(keep))
    bad = np.flatnonzero(counts != n_ch)
    if n_ch == 0:
        keep = []
    elif bad.size:
        k = int(bad[0])
        line = first + keep[k] + 1
        if k == len(keep) - 1 and counts[k] < n_ch:
            raise MocapFormatError(
                path, line, f"truncated file: the last frame has {counts[k]} of {n_ch} numbers"
            )
        raise MocapFormatError(path, line, f"frame has {counts[k]} numbers, expected {n_ch} (one per channel)")
    if len(keep) != n_frames and n_ch:
        raise MocapFormatError(
            path, frames_line, f"'Frames: {n_frames}' disagrees with the data, which has {len(keep)} frames"
        )
    if n_ch:
        # np.fromstring(sep=" ") is one C loop over the whole block; it stops early (with
        # a warning) at a token that is not a number, which the size check catches.
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                data = np.fromstring("\n".join(lines[first:]), dtype=np.float64, sep=" ")
        except ValueError:  # newer numpy raises instead of warning
            data = np.zeros(0)
        if data.size != n_frames * n_ch:
            for k in keep:
                for tok in rows[k]:
                    read_number(path, first + k + 1, tok, "MOTION data")  # raises at the bad token
            raise MocapFormatError(path, first, "MOTION data could not be parsed")  # pragma: no cover
        if not np.isfinite(data).all():
            k = int(np.flatnonzero(~np.isfinite(data))[0]) // n_ch
            raise MocapFormatError(path, first + keep[k] + 1, "MOTION data: NaN or infinite value")
        data = data.reshape(n_frames, n_ch)
    else:
        data = np.zeros((n_frames, 0))

    skeleton = Skeleton(
        names=tuple(names),
        parents=tuple(parents),
        offsets=np.array(offsets, dtype=np.float64).reshape(len(names), 3),
        channels=tuple(channels),
        end_sites=end_sites,
        metres_per_unit=1.0,
    )
    mpu = infer_metres_per_unit(skeleton) if metres_per_unit is None else float(metres_per_unit)
    if not (math.isfinite(mpu) and mpu > 0):
        raise ValueError(f"read_bvh: `metres_per_unit` must be a positive number, got {metres_per_unit!r}.")
    skeleton = skeleton.replace(metres_per_unit=mpu)

    n_j = len(names)
    translations = np.broadcast_to(skeleton.offsets, (n_frames, n_j, 3)).copy()
    angles = np.zeros((n_frames, n_j, 3))
    orders = []
    col = 0
    for j, ch in enumerate(channels):
        order = _rotation_order(path, None, ch)
        k = 0
        for c in ch:
            if c.endswith("position"):
                translations[:, j, "XYZ".index(c[0])] = data[:, col]
            else:
                angles[:, j, k] = data[:, col]
                k += 1
            col += 1
        # Fewer than three rotation channels: complete the order with the missing axes at
        # angle 0, which leaves the rotation unchanged.
        orders.append(order + "".join(a for a in "ZYX" if a not in order))
    rotations = np.empty((n_frames, n_j, 3, 3))
    for order in sorted(set(orders)):
        idx = [j for j, o in enumerate(orders) if o == order]
        rotations[:, idx] = _rot.host.euler_to_matrix(np.asarray(angles[:, idx], np.float64), order, degrees=True)
    return Motion(skeleton, frame_time, rotations, translations)


def _fmt(x: float) -> str:
    return repr(float(x)) if x != 0 else "0"


def write_bvh(
    path: "str | os.PathLike",
    motion: Motion,
    *,
    precision: int = 6,
    rotation_order: str | None = None,
) -> None:
    """Write ``motion`` as a BVH file (atomically: temporary file, then rename; LF endings).

    Arguments:
        path: output ``.bvh`` path.
        motion: the :class:`Motion`; its skeleton's channels say what is written.
        precision: digits after the decimal point for the MOTION numbers (degrees and
            file units). Offsets are written exactly (shortest round-trip repr).
        rotation_order: e.g. ``"ZYX"`` to give every joint with rotation channels three
            rotation channels in this intrinsic order; ``None`` keeps each joint's own.

    Raises:
        ValueError: if the motion cannot be expressed with the skeleton's channels (a
            joint without rotation channels that rotates, a joint without position
            channels whose offset changes, or fewer than three rotation channels that
            cannot represent the rotation); pass ``rotation_order="ZYX"`` to fix the
            rotation cases.
    """
    from .. import rotations as _rot

    if not (isinstance(precision, int) and 0 <= precision <= 17):
        raise ValueError(f"write_bvh: `precision` must be an int in [0, 17], got {precision!r}.")
    if rotation_order is not None:
        rotation_order = rotation_order.upper()
        if sorted(rotation_order) != ["X", "Y", "Z"]:
            raise ValueError(
                f"write_bvh: `rotation_order` must be a permutation of 'XYZ' such as 'ZYX', got {rotation_order!r}."
            )
    sk = motion.skeleton
    bad = [n for n in sk.names if not n or len(n.split()) != 1 or n in ("{", "}")]
    if bad:
        raise ValueError(f"write_bvh: joint names must be single words without spaces or braces, got {bad}; rename them.")
    rot = np.asarray(motion.rotations, dtype=np.float64)
    tr = np.asarray(motion.translations, dtype=np.float64)
    n_t, n_j = rot.shape[:2]
    eye = np.eye(3)
    channels = []
    for j, ch in enumerate(sk.channels):
        pos = tuple(c for c in ch if c.endswith("position"))
        has_rot = any(c.endswith("rotation") for c in ch)
        if rotation_order is not None and (has_rot or not np.allclose(rot[:, j], eye, atol=1e-9)):
            ch = pos + tuple(a + "rotation" for a in rotation_order)
        channels.append(ch)

    # BVH lists joints depth-first; the columns must follow that order, which need not be
    # the skeleton's (any parents-first order is a valid Skeleton).
    dfs, todo = [], [0]
    while todo:
        j = todo.pop()
        dfs.append(j)
        todo.extend(reversed(sk.children(j)))
    columns = []
    for j in dfs:
        ch = channels[j]
        order = "".join(c[0] for c in ch if c.endswith("rotation"))
        full = order + "".join(a for a in "ZYX" if a not in order)
        eul = _rot.host.matrix_to_euler(np.asarray(rot[:, j], np.float64), full, degrees=True)
        if len(order) < 3:
            lost = np.abs(eul[:, len(order) :]).max(initial=0.0)
            if lost > 10.0 ** (-precision):
                raise ValueError(
                    f"write_bvh: joint {sk.names[j]!r} has rotation channels {order or 'none'} that cannot "
                    f"represent its rotation (residual angle {lost:.3g} deg); pass rotation_order='ZYX'."
                )
        fixed = [a for a in "XYZ" if a + "position" not in ch]
        drift = np.abs(tr[:, j, ["XYZ".index(a) for a in fixed]] - sk.offsets[j, ["XYZ".index(a) for a in fixed]])
        if drift.size and drift.max() > 10.0 ** (-precision):
            raise ValueError(
                f"write_bvh: joint {sk.names[j]!r} moves along {''.join(fixed)} but has no position channel for it; "
                "give its skeleton entry position channels."
            )
        k = 0
        for c in ch:
            if c.endswith("position"):
                columns.append(tr[:, j, "XYZ".index(c[0])])
            else:
                columns.append(eul[:, k])
                k += 1

    out = ["HIERARCHY"]

    def emit(j, depth):
        ind = "\t" * depth
        out.append(f"{ind}{'ROOT' if j == 0 else 'JOINT'} {sk.names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET {' '.join(_fmt(x) for x in sk.offsets[j])}")
        out.append(f"{ind}\tCHANNELS {len(channels[j])}{''.join(' ' + c for c in channels[j])}")
        for c in sk.children(j):
            emit(c, depth + 1)
        if j in sk.end_sites:
            out.append(f"{ind}\tEnd Site")
            out.append(f"{ind}\t{{")
            out.append(f"{ind}\t\tOFFSET {' '.join(_fmt(x) for x in np.asarray(sk.end_sites[j]))}")
            out.append(f"{ind}\t}}")
        out.append(f"{ind}}}")

    emit(0, 0)
    out += ["MOTION", f"Frames: {n_t}", f"Frame Time: {motion.frame_time!r}"]
    text = "\n".join(out) + "\n"
    with atomic_write(path, "wb") as f:
        f.write(text.encode("utf-8"))
        # Frames are formatted and written a block at a time: the text of a long walk
        # (about 1 KB per frame) is never held in memory whole.
        for lo in range(0, n_t, _ROWS_PER_WRITE):
            rows = slice(lo, min(lo + _ROWS_PER_WRITE, n_t))
            if columns:
                data = np.stack([c[rows] for c in columns], axis=1)
                data = np.where(np.abs(data) < 0.5 * 10.0 ** (-precision), 0.0, data)  # no "-0.000000"
                body = "".join(" ".join(f"{x:.{precision}f}" for x in row) + "\n" for row in data.tolist())
            else:
                body = "\n" * (rows.stop - rows.start)
            f.write(body.encode("utf-8"))


_ROWS_PER_WRITE = 1024  # frames formatted per write in write_bvh
