"""Acclaim ASF (skeleton) and AMC (motion) reading.

ASF semantics (Acclaim 1994, as used by the CMU database):

- ``:root`` has ``order`` (the AMC value order, e.g. ``TX TY TZ RX RY RZ``), ``axis``
  (the order of the ``orientation`` angles), ``position`` and ``orientation``.
- Each bone has a unit ``direction`` and a ``length`` (world axes, rest pose), an
  ``axis a b c ORDER`` giving its local frame ``C`` (Euler angles applied about fixed
  world axes in ``ORDER``: ``XYZ`` means ``C = Rz(c) Ry(b) Rx(a)``), and 0 to 3
  rotational ``dof`` whose AMC values are applied in the listed order about the axes of
  ``C``: ``dof rx ry rz`` with values (x, y, z) gives ``M = Rz(z) Ry(y) Rx(x)``.
- Bone ``b`` starts where its parent bone ends and its world rotation is
  ``W_b = W_parent C_b M_b C_b^-1``; its end is ``start + length W_b direction``.

Conversion to :class:`Motion` (so ASF/AMC and BVH motions are interchangeable): joint
``b`` sits at the start of bone ``b``; its rest offset is the parent bone's
``length * direction`` (zero for the root's children); its local rotation is
``L_b = C_b M_b C_b^-1`` (in world-aligned rest axes, so ``W_b = W_parent L_b``); leaf
bones get an end site ``length * direction``.

Units: ``:units length s`` means one file unit is ``1/s`` inch (CMU: ``s = 0.45``), so
``metres_per_unit = 0.0254 / s``; ``angle deg|rad`` applies to ``axis``/``orientation``
and to AMC values unless the AMC says ``:DEGREES``/``:RADIANS``.
"""

import math
import os

import numpy as np

from ._text import read_number, read_text
from ._errors import MocapFormatError
from ._motion import Motion, Skeleton


class _Bone:
    __slots__ = ("name", "direction", "length", "axis", "axis_order", "dofs", "line")

    def __init__(self, line):
        self.name = None
        self.direction = np.zeros(3)
        self.length = 0.0
        self.axis = np.zeros(3)
        self.axis_order = "XYZ"
        self.dofs = ()
        self.line = line


def _floats(path, line, tokens, n, what):
    if len(tokens) != n:
        raise MocapFormatError(path, line, f"{what} needs {n} numbers, got {len(tokens)}")
    out = [read_number(path, line, t, what) for t in tokens]
    return np.array(out)


def _axis_order(path, line, tok):
    order = tok.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise MocapFormatError(path, line, f"axis order {tok!r} is not a permutation of XYZ")
    return order


_ROT_DOFS = ("rx", "ry", "rz")
_TRANS_DOFS = ("tx", "ty", "tz")


def _parse_asf(path):
    lines = read_text(path).split("\n")
    units = {"length": 1.0, "angle": "deg"}
    root = {"order": ("TX", "TY", "TZ", "RX", "RY", "RZ"), "axis": "XYZ", "position": np.zeros(3), "orientation": np.zeros(3)}
    bones = {}
    hierarchy = []  # (parent, child, line)
    section = None
    bone = None
    in_hier = False
    seen_any = False
    for i, raw in enumerate(lines):
        ln = i + 1
        s = raw.split("#", 1)[0].strip()
        if not s:
            continue
        tok = s.split()
        if tok[0].startswith(":"):
            section = tok[0][1:].lower()
            seen_any = True
            if bone is not None:
                raise MocapFormatError(path, ln, f"bone starting at line {bone.line} has no 'end'")
            if section == "units":
                continue
            if section in ("version", "name", "documentation", "bonedata", "root", "hierarchy"):
                continue
            continue  # unknown sections (e.g. :skin) are ignored
        if not seen_any:
            raise MocapFormatError(path, ln, "expected an ASF keyword line such as ':version' first")
        key = tok[0].lower()
        if section == "units":
            if key == "length" and len(tok) == 2:
                units["length"] = float(_floats(path, ln, tok[1:], 1, "length unit")[0])
                if units["length"] <= 0:
                    raise MocapFormatError(path, ln, "':units length' must be positive")
            elif key == "angle" and len(tok) == 2:
                if tok[1].lower() not in ("deg", "rad"):
                    raise MocapFormatError(path, ln, f"':units angle' must be deg or rad, got {tok[1]!r}")
                units["angle"] = tok[1].lower()
        elif section == "root":
            if key == "order":
                order = tuple(t.upper() for t in tok[1:])
                allowed = {"TX", "TY", "TZ", "RX", "RY", "RZ"}
                if not set(order) <= allowed or len(set(order)) != len(order):
                    raise MocapFormatError(path, ln, f"root order {' '.join(tok[1:])!r}: use distinct TX TY TZ RX RY RZ")
                root["order"] = order
            elif key == "axis":
                if len(tok) != 2:
                    raise MocapFormatError(path, ln, "root axis needs one order such as XYZ")
                root["axis"] = _axis_order(path, ln, tok[1])
            elif key in ("position", "orientation"):
                root[key] = _floats(path, ln, tok[1:], 3, f"root {key}")
            else:
                raise MocapFormatError(path, ln, f"unknown :root field {tok[0]!r}")
        elif section == "bonedata":
            if key == "begin":
                if bone is not None:
                    raise MocapFormatError(path, ln, "'begin' inside a bone (missing 'end')")
                bone = _Bone(ln)
            elif bone is None:
                if key == "limits" or s.startswith("("):
                    raise MocapFormatError(path, ln, "bone data outside 'begin' ... 'end'")
                raise MocapFormatError(path, ln, f"bone data {tok[0]!r} outside 'begin' ... 'end'")
            elif key == "end":
                if bone.name is None:
                    raise MocapFormatError(path, ln, "bone has no 'name'")
                if bone.name in bones or bone.name == "root":
                    raise MocapFormatError(path, ln, f"bone name {bone.name!r} is used twice")
                norm = np.linalg.norm(bone.direction)
                if bone.length > 0 and not abs(norm - 1) < 1e-3:
                    raise MocapFormatError(path, bone.line, f"bone {bone.name!r}: direction is not a unit vector (|d| = {norm:.6g})")
                bones[bone.name] = bone
                bone = None
            elif key == "name":
                if len(tok) != 2:
                    raise MocapFormatError(path, ln, "'name' needs one bone name")
                bone.name = tok[1]
            elif key == "id":
                pass
            elif key == "direction":
                bone.direction = _floats(path, ln, tok[1:], 3, "direction")
            elif key == "length":
                bone.length = float(_floats(path, ln, tok[1:], 1, "length")[0])
                if bone.length < 0:
                    raise MocapFormatError(path, ln, "bone length is negative")
            elif key == "axis":
                if len(tok) != 5:
                    raise MocapFormatError(path, ln, "axis needs three angles and an order, e.g. 'axis 0 0 20 XYZ'")
                bone.axis = _floats(path, ln, tok[1:4], 3, "axis")
                bone.axis_order = _axis_order(path, ln, tok[4])
            elif key == "dof":
                dofs = tuple(t.lower() for t in tok[1:])
                for d in dofs:
                    if d in _TRANS_DOFS or d == "l":
                        raise MocapFormatError(path, ln, f"translational/length DOF {d!r} is not supported")
                    if d not in _ROT_DOFS:
                        raise MocapFormatError(path, ln, f"unknown DOF {d!r} (expected rx ry rz)")
                if len(set(dofs)) != len(dofs):
                    raise MocapFormatError(path, ln, f"repeated DOF in {' '.join(dofs)}")
                bone.dofs = dofs
            elif key in ("limits", "bodymass", "cofmass") or s.startswith("("):
                pass  # joint limits and masses do not affect the kinematics
            else:
                raise MocapFormatError(path, ln, f"unknown bone field {tok[0]!r}")
        elif section == "hierarchy":
            if key == "begin":
                in_hier = True
            elif key == "end":
                in_hier = False
            elif not in_hier:
                raise MocapFormatError(path, ln, "hierarchy line outside 'begin' ... 'end'")
            else:
                if len(tok) < 2:
                    raise MocapFormatError(path, ln, f"hierarchy line names a parent ({tok[0]!r}) but no children")
                hierarchy.extend((tok[0], c, ln) for c in tok[1:])
    if bone is not None:
        raise MocapFormatError(path, bone.line, "bone has no 'end' (truncated file?)")
    if not seen_any:
        raise MocapFormatError(path, 1, "not an ASF file (no ':' keyword lines)")
    if in_hier:
        raise MocapFormatError(path, len(lines), "':hierarchy' has no 'end' (truncated file?)")
    return units, root, bones, hierarchy


def read_asf(asf_path: "str | os.PathLike"):
    """Parse an ASF file; returns ``(skeleton, info)`` where ``info`` holds what AMC needs."""
    from .. import rotations as _rot

    units, root, bones, hierarchy = _parse_asf(asf_path)
    children = {}
    parent_of = {}
    for par, child, ln in hierarchy:
        if par != "root" and par not in bones:
            raise MocapFormatError(asf_path, ln, f"hierarchy names bone {par!r}, which ':bonedata' lacks")
        if child not in bones:
            raise MocapFormatError(asf_path, ln, f"hierarchy names bone {child!r}, which ':bonedata' lacks")
        if child in parent_of:
            raise MocapFormatError(asf_path, ln, f"bone {child!r} has two parents")
        parent_of[child] = par
        children.setdefault(par, []).append(child)
    order, todo = [], ["root"]
    while todo:  # depth-first from the root, as BVH lists joints: parents precede children
        n = todo.pop()
        if n in order:
            raise MocapFormatError(asf_path, None, f"':hierarchy' has a cycle through bone {n!r}")
        order.append(n)
        todo.extend(reversed(children.get(n, [])))
    if len(order) - 1 != len(bones):
        missing = sorted(set(bones) - set(order))
        raise MocapFormatError(asf_path, None, f"bones not connected to the root by ':hierarchy': {missing}")
    deg = units["angle"] == "deg"
    index = {n: j for j, n in enumerate(order)}
    parents = [-1] + [index[parent_of[n]] for n in order[1:]]
    offsets = np.zeros((len(order), 3))
    offsets[0] = root["position"]
    end_sites = {}
    for j, n in enumerate(order[1:], start=1):
        par = parent_of[n]
        if par != "root":
            offsets[j] = bones[par].length * bones[par].direction
        if n not in children:
            end_sites[j] = bones[n].length * bones[n].direction
    rot_channels = ("Zrotation", "Yrotation", "Xrotation")
    root_pos = tuple(f"{d[1]}position" for d in root["order"] if d.startswith("T"))
    channels = [root_pos + rot_channels] + [rot_channels if bones[n].dofs else () for n in order[1:]]
    skeleton = Skeleton(
        names=tuple(order),
        parents=tuple(parents),
        offsets=offsets,
        channels=tuple(channels),
        end_sites=end_sites,
        metres_per_unit=0.0254 / units["length"],
    )
    # Bone frames C (fixed-axis angles applied in ORDER: intrinsic reversed order).
    axes = [(root["orientation"], root["axis"])] + [(bones[n].axis, bones[n].axis_order) for n in order[1:]]
    C = np.empty((len(order), 3, 3))
    for o in sorted({o for _, o in axes}):
        idx = [j for j, (_, oj) in enumerate(axes) if oj == o]
        C[idx] = _rot.host.euler_to_matrix(np.asarray(np.stack([axes[j][0][::-1] for j in idx]), np.float64), o[::-1], degrees=deg)
    dofs = [tuple(d.lower() for d in root["order"] if d.startswith("R"))] + [bones[n].dofs for n in order[1:]]
    info = {"C": C, "dofs": dofs, "degrees": deg, "root_order": root["order"], "index": index}
    return skeleton, info


def _amc_slow(amc_path, asf_path, lines, index, n_values, needed, deg):
    """Line-by-line AMC parse with precise errors; returns ({bone: (frames, k)}, degrees)."""
    frames = []  # per frame: dict bone -> (values tokens, line)
    frame_lines = []
    current = None
    for i, raw in enumerate(lines):
        ln = i + 1
        s = raw.split("#", 1)[0].strip()
        if not s:
            continue
        if s.startswith(":"):
            key = s.split()[0].upper()
            if current is not None:
                raise MocapFormatError(amc_path, ln, f"header {key!r} after the first frame")
            if key == ":DEGREES":
                deg = True
            elif key == ":RADIANS":
                deg = False
            continue
        tok = s.split()
        if len(tok) == 1:
            try:
                number = int(tok[0])
            except ValueError:
                number = None
            if number is not None:
                if frames and number != frame_lines[-1][1] + 1:
                    raise MocapFormatError(amc_path, ln, f"frame number {number} does not follow {frame_lines[-1][1]}")
                current = {}
                frames.append(current)
                frame_lines.append((ln, number))
                continue
        if current is None:
            raise MocapFormatError(amc_path, ln, f"expected a frame number, found {s[:40]!r}")
        name = tok[0]
        if name not in index:
            raise MocapFormatError(amc_path, ln, f"bone {name!r} is not in the skeleton {os.fspath(asf_path)!r}")
        j = index[name]
        if len(tok) - 1 != n_values[j]:
            raise MocapFormatError(amc_path, ln, f"bone {name!r} has {len(tok) - 1} values, its ASF DOFs need {n_values[j]}")
        if name in current:
            raise MocapFormatError(amc_path, ln, f"bone {name!r} appears twice in one frame")
        current[name] = (tok[1:], ln)
    if not frames:
        raise MocapFormatError(amc_path, None, "no frames (expected a frame number line such as '1')")
    values = {n: [] for n in needed}
    for f, (ln, number) in zip(frames, frame_lines):
        if len(f) != len(needed):
            missing = [n for n in needed if n not in f]
            last = max((v[1] for v in f.values()), default=ln)
            raise MocapFormatError(amc_path, last, f"frame {number} lacks bones {missing} (truncated file?)")
        for n in needed:
            values[n].append(f[n])
    arrays = {}
    for n in needed:
        try:
            arr = np.array([v[0] for v in values[n]], dtype=np.float64)
        except ValueError:
            for toks, ln in values[n]:
                _floats(amc_path, ln, toks, len(toks), f"bone {n!r}")
            raise  # pragma: no cover
        if not np.isfinite(arr).all():
            k = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
            raise MocapFormatError(amc_path, values[n][k][1], f"bone {n!r}: NaN or infinite value")
        arrays[n] = arr.reshape(len(frames), -1)
    return arrays, deg


def _amc_fast(text, index, n_values, needed):
    """One split of the whole file and a fixed token pattern per frame; ``None`` when the
    file does not fit the pattern (the line-by-line parser then finds the error)."""
    head, sep, body = text.partition("\n1\n")
    if not sep or "#" in body or ":" in body:
        return None
    deg = None
    for ln in head.split("\n"):
        key = ln.split("#", 1)[0].strip().upper()
        if key == ":DEGREES":
            deg = True
        elif key == ":RADIANS":
            deg = False
        elif key and not key.startswith(":"):
            return None
    tokens = ["1"] + body.split()
    pattern, k = [], 1
    while k < len(tokens) and tokens[k] != "2":
        name = tokens[k]
        if name not in index or name in pattern:
            return None
        pattern.append(name)
        k += 1 + n_values[index[name]]
    if sorted(pattern) != sorted(needed) or len(tokens) % k:
        return None
    tok = np.array(tokens).reshape(-1, k)
    cols, c = {}, 1
    for name in pattern:
        if not (tok[:, c] == name).all():
            return None
        cols[name] = slice(c + 1, c + 1 + n_values[index[name]])
        c += 1 + n_values[index[name]]
    try:
        numbers = tok[:, 0].astype(np.int64)
        arrays = {n: tok[:, cols[n]].astype(np.float64) for n in needed}
    except ValueError:
        return None
    if not (numbers == np.arange(1, len(numbers) + 1)).all():
        return None
    if not all(np.isfinite(a).all() for a in arrays.values()):
        return None
    return arrays, deg


def read_amc(
    amc_path: "str | os.PathLike",
    asf_path: "str | os.PathLike",
    frame_rate: float = 120.0,
) -> Motion:
    """Read an AMC motion with its ASF skeleton into a :class:`Motion`.

    Arguments:
        amc_path: the ``.amc`` file (frames: a frame number line, then ``bone values...``).
        asf_path: the ``.asf`` skeleton it was recorded with.
        frame_rate: frames per second; AMC files carry none (CMU records at 120 Hz).

    Every frame must give every bone with DOFs exactly its DOF count of values; frame
    numbers must count up by one. Positions come out in ASF units (see the module
    docstring for the rotation semantics and units).

    Raises:
        MocapFormatError: naming the file, line and problem.
    """
    from .. import rotations as _rot

    if not (isinstance(frame_rate, (int, float)) and math.isfinite(frame_rate) and frame_rate > 0):
        raise ValueError(f"read_amc: `frame_rate` must be a positive number of frames per second, got {frame_rate!r}.")
    skeleton, info = read_asf(asf_path)
    index, dofs = info["index"], info["dofs"]
    n_values = [len(info["root_order"])] + [len(d) for d in dofs[1:]]
    text = read_text(amc_path)
    needed = [n for j, n in enumerate(skeleton.names) if n_values[j]]
    fast = _amc_fast(text, index, n_values, needed)
    if fast is not None:
        arrays, deg = fast
        deg = info["degrees"] if deg is None else deg
    else:
        arrays, deg = _amc_slow(amc_path, asf_path, text.split("\n"), index, n_values, needed, info["degrees"])
    n_t, n_j = len(arrays[needed[0]]) if needed else 0, skeleton.n_joints
    angles = np.zeros((n_t, n_j, 3))
    translations = np.broadcast_to(skeleton.offsets, (n_t, n_j, 3)).copy()
    for n in needed:
        j = index[n]
        arr = arrays[n]
        if j == 0:
            order = info["root_order"]
            for c, d in enumerate(order):
                if d.startswith("T"):
                    translations[:, 0, "XYZ".index(d[1])] = arr[:, c]
            arr = arr[:, [c for c, d in enumerate(order) if d.startswith("R")]]
        # DOF values are applied in the listed order about fixed axes, so the intrinsic
        # order is the reverse; missing axes are padded with angle 0.
        d = dofs[j]
        axes = "".join(x[1].upper() for x in d)[::-1]
        full = axes + "".join(a for a in "ZYX" if a not in axes)
        ang = np.zeros((n_t, 3))
        ang[:, : len(d)] = arr[:, ::-1]
        angles[:, j] = ang
        info.setdefault("orders", {})[j] = full
    rotations = np.broadcast_to(np.eye(3), (n_t, n_j, 3, 3)).copy()
    orders = info.get("orders", {})
    for order in sorted(set(orders.values())):
        idx = [j for j, o in orders.items() if o == order]
        M = _rot.host.euler_to_matrix(np.asarray(angles[:, idx], np.float64), order, degrees=deg)
        C = info["C"][idx]
        # L = C M C^-1 (local rotation in world-aligned rest axes).
        rotations[:, idx] = np.einsum("jab,tjbc,jdc->tjad", C, M, C)
    return Motion(skeleton, 1.0 / float(frame_rate), rotations, translations)
