"""The data behind the viewer page, and the page itself.

Everything the page shows is computed here, on the host, in numpy: joint and end-site
positions (forward kinematics, `Motion.world_transforms`), foot contacts, footprints and
where each walk is placed in the scene. The browser only projects and draws, so what a
test reads back from the page can be compared with `read_bvh` + forward kinematics.

Positions travel as integers in millimetres (JSON stays small: about 5 bytes per
coordinate); the page divides by 1000. A walk's *placement offset* (side-by-side layout)
is applied when drawing only, so ``jointPositions`` in the page returns the walk's own
coordinates.
"""

import html
import importlib.resources
import json
import os
import re
from collections.abc import Sequence

import numpy as np

from .._atomic import atomic_write

#: Colours of successive walks, dark enough to read on the light background.
COLOURS = ("#1f5fbf", "#d9480f", "#2b8a3e", "#862e9c", "#c2255c", "#0b7285")
LAYOUTS = ("side", "overlay")
#: Gap (m) between the ground footprints of walks placed side by side.
SIDE_GAP_M = 0.8


def _asset(name: str) -> str:
    return importlib.resources.files("locojax.viewer").joinpath(name).read_text(encoding="utf-8")


def _check_motion(motion, k: int):
    for attr in ("skeleton", "frame_time", "positions"):
        if not hasattr(motion, attr):
            raise TypeError(
                f"motions[{k}] is a {type(motion).__name__}, not a locojax.io.Motion (no .{attr}); "
                "read files with locojax.io.read_bvh or read_amc"
            )


def _world(motion, k: int) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Joint positions (T, J, 3) and end-site positions (T, E, 3) in metres, end-site parents."""
    scale = float(motion.skeleton.metres_per_unit)
    if hasattr(motion, "world_transforms"):
        world_r, world_p = motion.world_transforms()
        ends = sorted(motion.skeleton.end_sites)
        end_p = [world_p[:, j] + world_r[:, j] @ np.asarray(motion.skeleton.end_sites[j], dtype=np.float64) for j in ends]
    else:  # a duck-typed motion with positions() only
        world_p, ends, end_p = np.asarray(motion.positions(), dtype=np.float64), [], []
    pos = np.asarray(world_p, dtype=np.float64) * scale
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] == 0:
        raise ValueError(f"motions[{k}]: positions() must be (time, joints, 3) and non-empty, got {pos.shape}")
    if not np.all(np.isfinite(pos)):
        raise ValueError(f"motions[{k}]: joint positions contain NaN or inf")
    ends_p = np.stack(end_p, axis=1) * scale if end_p else np.zeros((pos.shape[0], 0, 3))
    return pos, ends_p, ends


def _footprints(motion, pos: np.ndarray) -> tuple[list[list[int]], list[dict]]:
    """Foot joint groups and one footprint per run of planted frames of each foot.

    Planted frames come from `locojax.locomotion.foot_contacts` (all of a foot's joints
    within 2.5 cm of their ground level). A footprint runs from the foot's first joint
    (ankle) to its last (toe), averaged over the run, on the ground.
    """
    from ..locomotion import foot_contacts

    names = tuple(motion.skeleton.names)
    try:
        fc = foot_contacts(motion)
    except ValueError:  # no joint named like a foot, or too few frames: no footprints
        return [], []
    groups = [[names.index(n) for n in foot] for foot in fc.feet]
    prints = []
    for f, idx in enumerate(groups):
        c = np.asarray(fc.contact[:, f], dtype=bool)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], c.astype(np.int8), [0]])))
        for start, stop in zip(edges[::2], edges[1::2]):
            seg = pos[start:stop][:, idx]
            heel, toe = seg[:, 0, [0, 2]].mean(axis=0), seg[:, -1, [0, 2]].mean(axis=0)
            prints.append({
                "foot": f,
                "start": int(start),
                "end": int(stop - 1),
                "heel": [round(float(v) * 1000) for v in heel],
                "toe": [round(float(v) * 1000) for v in toe],
            })
    return groups, prints


def _mm(a: np.ndarray) -> list[int]:
    return np.rint(np.asarray(a, dtype=np.float64) * 1000.0).astype(np.int64).ravel().tolist()


def _placements(pos_list: Sequence[np.ndarray], layout: str) -> list[list[float]]:
    """Drawing offsets (m) that put walks side by side, or none for an overlay.

    Walks are lined up across the first walk's overall direction of travel ``d``: their
    start points are aligned along ``d`` and their ground extents across it are stacked
    with `SIDE_GAP_M` between them, so parallel walks appear as lanes.
    """
    if layout == "overlay" or len(pos_list) == 1:
        return [[0.0, 0.0, 0.0] for _ in pos_list]
    root0 = pos_list[0][:, 0, [0, 2]]
    d = root0[-1] - root0[0]
    d = d / np.linalg.norm(d) if np.linalg.norm(d) > 0.3 else np.array([0.0, 1.0])
    n = np.array([d[1], -d[0]])  # to the left of the walking direction (y up: along +z, left is +x)
    offsets, edge = [], None
    for pos in pos_list:
        ground = pos[:, :, [0, 2]].reshape(-1, 2)
        across = ground @ n
        shift_d = -(pos[0, 0, [0, 2]] - root0[0]) @ d
        shift_n = 0.0 if edge is None else edge + SIDE_GAP_M - across.min()
        edge = across.max() + shift_n
        o = shift_d * d + shift_n * n
        offsets.append([float(o[0]), 0.0, float(o[1])])
    return offsets


def _check_overlay(motions) -> None:
    first = motions[0].skeleton
    for k, m in enumerate(motions[1:], start=1):
        sk = m.skeleton
        if tuple(sk.names) != tuple(first.names) or tuple(sk.parents) != tuple(first.parents):
            diff = sorted(set(sk.names) ^ set(first.names))
            what = (f"joints {', '.join(diff[:4])}{' ...' if len(diff) > 4 else ''} are in one but not the other"
                    if diff else "the same joints are connected differently")
            raise ValueError(
                f"layout='overlay' needs walks on the same skeleton, but motions[{k}] differs from "
                f"motions[0] ({len(sk.names)} vs {len(first.names)} joints; {what}); "
                "use layout='side' to show them side by side"
            )


def scene_data(
    motions,
    labels: Sequence[str] | None = None,
    *,
    layout: str = "side",
    paths: Sequence | None = None,
    stride: int = 1,
    title: str = "locojax walk viewer",
) -> dict:
    """The JSON-ready scene `write_html` embeds (see there for the arguments).

    Keys: ``title``, ``layout``, ``ground`` (m, the floor height the grid is drawn at),
    ``walks``: per walk ``label``, ``colour``, ``frameTime`` (s), ``frameCount``,
    ``jointNames``, ``parents``, ``positions`` (mm, ``frames * joints * 3`` integers,
    frame-major), ``endParents`` and ``endPositions`` (mm, end sites), ``offset`` (m,
    added when drawing), ``footJoints``, ``footprints`` (``foot``, ``start``/``end``
    frames, ``heel``/``toe`` (x, z) in mm) and ``path`` (mm, an intended ground path, or
    ``None``).
    """
    if hasattr(motions, "skeleton"):
        motions = [motions]
    motions = list(motions)
    if not motions:
        raise ValueError("motions is empty; pass one or more locojax.io.Motion objects")
    for k, m in enumerate(motions):
        _check_motion(m, k)
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if labels is None:
        labels = [f"walk {k + 1}" for k in range(len(motions))]
    labels = [str(x) for x in labels]
    if len(labels) != len(motions):
        raise ValueError(f"labels has {len(labels)} entries for {len(motions)} motions; give one label per walk")
    if paths is not None and len(paths) != len(motions):
        raise ValueError(f"paths has {len(paths)} entries for {len(motions)} motions; give one (or None) per walk")
    if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
        raise ValueError(f"stride must be a positive integer (frames per drawn frame), got {stride!r}")
    if layout == "overlay":
        _check_overlay(motions)

    worlds = [_world(m, k) for k, m in enumerate(motions)]
    all_y = np.concatenate([np.concatenate([p[..., 1].ravel(), e[..., 1].ravel()]) for p, e, _ in worlds])
    # The floor: where the lowest point of the body sits most of the time (a recorded
    # floor is y = 0; a synthesised walk may hover or sink by a few millimetres).
    lowest = np.concatenate([np.min(np.concatenate([p, e], axis=1)[..., 1], axis=1) for p, e, _ in worlds])
    ground = float(np.percentile(lowest, 10.0)) if lowest.size else float(all_y.min())
    offsets = _placements([w[0] for w in worlds], layout)

    walks = []
    for k, (m, (pos, ends_p, ends), label) in enumerate(zip(motions, worlds, labels)):
        groups, prints = _footprints(m, pos)
        sel = slice(None, None, int(stride))
        path = None
        if paths is not None and paths[k] is not None:
            p = np.asarray(paths[k], dtype=np.float64)
            if p.ndim != 2 or p.shape[1] != 3 or not np.all(np.isfinite(p)):
                raise ValueError(f"paths[{k}] must be a finite (time, 3) array in metres, got shape {p.shape}")
            path = _mm(p[:, [0, 2]])
        for fp in prints:
            fp["start"] //= int(stride)
            fp["end"] //= int(stride)
        walks.append({
            "label": label,
            "colour": COLOURS[k % len(COLOURS)],
            "frameTime": float(m.frame_time) * int(stride),
            "frameCount": int(pos[sel].shape[0]),
            "jointNames": [str(n) for n in m.skeleton.names],
            "parents": [int(p) for p in m.skeleton.parents],
            "positions": _mm(pos[sel]),
            "endParents": [int(j) for j in ends],
            "endPositions": _mm(ends_p[sel]),
            "offset": offsets[k],
            "footJoints": groups,
            "footprints": prints,
            "path": path,
        })
    return {"title": str(title), "layout": layout, "ground": round(ground, 4), "walks": walks}


def _json_for_script(data: dict) -> str:
    # Inside <script> the sequence "</" would end the element; "<" as \u003c is the same JSON.
    return json.dumps(data, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")


def write_html(
    motions,
    path: "str | os.PathLike[str]",
    labels: Sequence[str] | None = None,
    *,
    layout: str = "side",
    paths: Sequence | None = None,
    stride: int = 1,
    title: str = "locojax walk viewer",
) -> str:
    """Write one self-contained HTML file that plays the walks in 3D; return its path.

    ``motions`` is one `locojax.io.Motion` or a sequence of them (recorded, synthesised,
    any skeletons). ``labels`` names each walk in the legend (default ``walk 1``, ...).
    ``layout="side"`` places walks side by side (starts aligned, lanes across the first
    walk's direction of travel; each walk keeps its own skeleton); ``"overlay"`` draws
    them in place, on top of each other, and needs every walk on the same skeleton
    (joint names and hierarchy) to be comparable, else ``ValueError``. ``paths``
    (optional, one ``(time, 3)`` array in metres or ``None`` per walk) is drawn on the
    ground as the walk's intended path, e.g. the path a synthesised walk was asked to
    follow. ``stride`` keeps every ``stride``-th frame (smaller files for long walks).

    The page embeds the joint positions (metres, rounded to 1 mm) and its script and
    style sheet; it loads nothing from the network. Its script exposes
    ``window.locojaxViewer`` (``walkCount``, ``frameCount(w)``, ``frameTime(w)``,
    ``jointNames(w)``, ``jointPositions(w, frame)`` in metres, ``setFrame(frame, w)``,
    ``setTime(s)``, ``play()``, ``pause()``, ``camera()``) and each legend entry carries
    ``data-frame-count`` and ``data-joint-count``. Written atomically: on error no file
    is left behind.
    """
    data = scene_data(motions, labels, layout=layout, paths=paths, stride=stride, title=title)
    page = _asset("template.html")
    parts = {
        "{{TITLE}}": html.escape(data["title"]),
        "/*{{CSS}}*/": _asset("viewer.css"),
        "{{DATA}}": _json_for_script(data),
        "/*{{JS}}*/": _asset("viewer.js"),
    }
    missing = [key for key in parts if key not in page]
    if missing:
        raise RuntimeError(f"viewer template has no {missing} placeholder")
    # One pass, so nothing inserted (a label, say) is ever taken for a placeholder.
    page = re.sub("|".join(re.escape(k) for k in parts), lambda m: parts[m.group(0)], page)
    with atomic_write(path) as f:
        f.write(page)
    return os.fspath(path)

