"""Pictures of walks: an animated stick figure and recorded-vs-synthesised joint angles.

Kept out of the numerical core: nothing in locojax imports this module, and matplotlib is
imported inside the functions. Figures are drawn on matplotlib's Agg canvas directly (no
``pyplot``, no GUI backend, no global state), so this works headless and in threads.
Every file is written atomically (`locojax._atomic`): a failed render leaves nothing.

Two layouts: ``"follow"``, a perspective 3D view from a camera that travels with the
walker (ground grid, path, footprints, planted feet marked), and ``"panels"``, a side
view beside a top view. Conventions as in `locojax.locomotion`: metres, y up, ground
plane (x, z). The top view
looks down from +y with z to the right and x up the page, so a left turn (towards +x
when walking along +z) appears counter-clockwise, as seen from above.
"""

import math
import os

import numpy as np

from ._atomic import atomic_path


def _positions_m(motion) -> np.ndarray:
    pos = np.asarray(motion.positions(), dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] == 0:
        raise ValueError(f"motion.positions() must be (time, joints, 3) and non-empty, got {pos.shape}")
    return pos * float(motion.skeleton.metres_per_unit)


class _Stage:
    """One figure with a side view and a top view, updated in place frame by frame."""

    def __init__(self, motion, path, size, dpi, trail: bool):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure

        self.pos = _positions_m(motion)
        parents = np.asarray(motion.skeleton.parents)
        self.bones = np.array([(j, p) for j, p in enumerate(parents) if p >= 0], dtype=int)
        self.frame_time = float(motion.frame_time)
        self.path = None if path is None else np.asarray(path, dtype=np.float64)
        if self.path is not None and (self.path.ndim != 2 or self.path.shape[1] != 3):
            raise ValueError(f"path must be a (time, 3) array in metres, got shape {self.path.shape}")
        root = self.pos[:, 0]

        # Side view: horizontal axis along the overall walking direction, so a straight
        # walk is seen exactly from the side and a curved one is not squashed to a point.
        travel = root[-1, [0, 2]] - root[0, [0, 2]]
        self.u = travel / np.linalg.norm(travel) if np.linalg.norm(travel) > 1e-6 else np.array([0.0, 1.0])

        self.fig = Figure(figsize=size, dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        gs = self.fig.add_gridspec(1, 2, width_ratios=[1.0, 1.0])
        self.ax_side = self.fig.add_subplot(gs[0])
        self.ax_top = self.fig.add_subplot(gs[1])

        pts = self.pos.reshape(-1, 3)
        if self.path is not None:
            pts = np.concatenate([pts, self.path, self.path * np.array([1.0, 0.0, 1.0])])
        along = pts[:, [0, 2]] @ self.u
        self._limits(self.ax_side, along, pts[:, 1], pad=0.15, floor=0.0)
        self._limits(self.ax_top, pts[:, 2], pts[:, 0], pad=0.2)
        self.ax_side.set_title("side view")
        self.ax_side.set_xlabel("along the walk (m)")
        self.ax_side.set_ylabel("height y (m)")
        self.ax_top.set_title("top view")
        self.ax_top.set_xlabel("z (m)")
        self.ax_top.set_ylabel("x (m)")
        self.ax_side.axhline(0.0, color="0.6", lw=1.0)
        if self.path is not None:
            self.ax_side.plot(self.path[:, [0, 2]] @ self.u, np.zeros(len(self.path)), color="tab:orange", lw=3, alpha=0.6)
            self.ax_top.plot(self.path[:, 2], self.path[:, 0], color="tab:orange", lw=1.5, ls="--", label="path")
            self.ax_top.legend(loc="upper right", fontsize=7, frameon=False)
        self.side = LineCollection([], colors="tab:blue", linewidths=2.0)
        self.top = LineCollection([], colors="tab:blue", linewidths=1.5)
        self.ax_side.add_collection(self.side)
        self.ax_top.add_collection(self.top)
        (self.trail,) = self.ax_top.plot([], [], color="tab:green", lw=1.0) if trail else (None,)
        (self.head_side,) = self.ax_side.plot([], [], "o", color="tab:blue", ms=4)
        self.title = self.fig.suptitle("")
        self.fig.tight_layout()

    @staticmethod
    def _limits(ax, h, v, pad, floor=None):
        h0, h1, v0, v1 = h.min(), h.max(), v.min(), v.max()
        if floor is not None:
            v0 = min(v0, floor)
        span = max(h1 - h0, v1 - v0, 0.5)
        hc, vc = (h0 + h1) / 2, (v0 + v1) / 2
        half = span / 2 + pad
        ax.set_xlim(hc - half, hc + half)
        ax.set_ylim(vc - half, vc + half)
        ax.set_aspect("equal", adjustable="box")

    def draw(self, t: int) -> np.ndarray:
        p = self.pos[t]
        a, b = p[self.bones[:, 0]], p[self.bones[:, 1]]
        along_a, along_b = a[:, [0, 2]] @ self.u, b[:, [0, 2]] @ self.u
        self.side.set_segments(np.stack([np.stack([along_a, a[:, 1]], 1), np.stack([along_b, b[:, 1]], 1)], 1))
        self.top.set_segments(np.stack([np.stack([a[:, 2], a[:, 0]], 1), np.stack([b[:, 2], b[:, 0]], 1)], 1))
        top_joint = int(np.argmax(p[:, 1]))
        self.head_side.set_data([p[top_joint, [0, 2]] @ self.u], [p[top_joint, 1]])
        if self.trail is not None:
            self.trail.set_data(self.pos[: t + 1, 0, 2], self.pos[: t + 1, 0, 0])
        self.title.set_text(f"t = {t * self.frame_time:5.2f} s")
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


#: Colours of the 3D ("follow") layout; the figure's colour is what the tests look for.
FIGURE_COLOUR = "#1f5fbf"
CONTACT_COLOUR = "#e03131"
PATH_COLOUR = "#f08c00"
BACKGROUND = "#f4f2ee"
LAYOUTS = ("follow", "panels")


def _bones_and_ends(motion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint positions (T, J, 3), end-site positions (T, E, 3) in metres, and the bone list
    as index pairs into their concatenation (joints first, then end sites)."""
    scale = float(motion.skeleton.metres_per_unit)
    parents = [int(p) for p in motion.skeleton.parents]
    pos = _positions_m(motion)
    ends = np.zeros((pos.shape[0], 0, 3))
    end_parents: list[int] = []
    if hasattr(motion, "end_site_positions"):
        sites = motion.end_site_positions()
        end_parents = sorted(sites)
        if end_parents:
            ends = np.stack([sites[j] for j in end_parents], axis=1) * scale
    n = pos.shape[1]
    bones = [(p, j) for j, p in enumerate(parents) if p >= 0] + [(p, n + e) for e, p in enumerate(end_parents)]
    return pos, ends, np.array(bones, dtype=int).reshape(-1, 2)


def _contacts(motion, n_frames: int) -> tuple[list[list[int]], np.ndarray]:
    """Foot joint groups and planted frames ``(time, feet)`` from `foot_contacts`; none
    when the skeleton has no joint named like a foot."""
    from .locomotion import foot_contacts

    try:
        fc = foot_contacts(motion)
    except (ValueError, AttributeError):
        return [], np.zeros((n_frames, 0), dtype=bool)
    names = list(motion.skeleton.names)
    return [[names.index(x) for x in foot] for foot in fc.feet], np.asarray(fc.contact, dtype=bool)


class _FollowStage:
    """A perspective view of the walker from a camera that travels with it.

    Pinhole camera, vertical field of view `FOV_DEG`, at `DISTANCE_M` from a target that
    follows the root (smoothed over `SMOOTH_S` so the stride's sway does not shake the
    picture), from a fixed direction: a three-quarter view of the overall direction of
    travel, `ELEVATION_DEG` above the horizon. At 3.6 m a 1.7 m figure spans about 65 %
    of the frame height. Ground grid, the root path travelled so far and the intended
    ``path``, footprints where the feet were planted, planted feet marked. The grid is
    1 m squares drawn without anti-aliasing: a moving grid is what costs most in a GIF
    (0.5 m anti-aliased squares made the file twice as large).
    """

    FOV_DEG = 40.0
    DISTANCE_M = 3.6
    ELEVATION_DEG = 12.0
    SMOOTH_S = 1.0
    NEAR_M = 0.1
    GRID_STEP_M = 1.0
    GRID_RADIUS_M = 6.0

    def __init__(self, motion, path, size, dpi):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection, PolyCollection
        from matplotlib.figure import Figure

        self.pos, self.ends, self.bones = _bones_and_ends(motion)
        self.frame_time = float(motion.frame_time)
        self.path = None if path is None else np.asarray(path, dtype=np.float64)
        if self.path is not None and (self.path.ndim != 2 or self.path.shape[1] != 3):
            raise ValueError(f"path must be a (time, 3) array in metres, got shape {self.path.shape}")
        t_count = self.pos.shape[0]
        allp = np.concatenate([self.pos, self.ends], axis=1)
        self.ground = float(np.percentile(allp[..., 1].min(axis=1), 10.0))
        self.feet, self.contact = _contacts(motion, t_count)
        self.prints = self._footprints()

        root = self.pos[:, 0]
        k = max(1, int(round(self.SMOOTH_S / self.frame_time)))
        pad = np.pad(root[:, [0, 2]], ((k // 2, k - 1 - k // 2), (0, 0)), mode="edge")
        kernel = np.ones(k) / k
        self.follow = np.stack([np.convolve(pad[:, i], kernel, mode="valid") for i in range(2)], axis=1)
        self.look_y = self.ground + 0.55 * (float(np.mean(allp[..., 1].max(axis=1))) - self.ground)
        travel = root[-1, [0, 2]] - root[0, [0, 2]]
        d = travel / np.linalg.norm(travel) if np.linalg.norm(travel) > 0.3 else np.array([0.0, 1.0])
        left = np.array([d[1], -d[0]])  # (x, z) to the walker's left (y up: along +z, left is +x)
        side = 0.87 * left + 0.5 * d  # from the left and a little ahead: a three-quarter view
        el = math.radians(self.ELEVATION_DEG)
        self.eye_dir = np.array([side[0] * math.cos(el), math.sin(el), side[1] * math.cos(el)])

        self.fig = Figure(figsize=size, dpi=dpi, facecolor=BACKGROUND)
        self.canvas = FigureCanvasAgg(self.fig)
        self.width, self.height = self.canvas.get_width_height()
        self.focal = (self.height / 2) / math.tan(math.radians(self.FOV_DEG) / 2)
        ax = self.fig.add_axes((0, 0, 1, 1))
        ax.set_xlim(0, self.width)
        ax.set_ylim(self.height, 0)
        ax.set_axis_off()
        ax.set_facecolor(BACKGROUND)
        self.ax = ax
        self.grid = LineCollection([], linewidths=0.8, zorder=1, antialiaseds=False)
        self.footprints = PolyCollection([], zorder=2, linewidths=0)
        self.intended = LineCollection([], colors="0.35", linewidths=1.2, linestyles="--", zorder=3)
        self.travelled = LineCollection([], colors=PATH_COLOUR, linewidths=2.0, zorder=3)
        self.shadow = LineCollection([], colors=(0, 0, 0, 0.12), linewidths=3.0, zorder=4, capstyle="round")
        self.figure = LineCollection([], colors=FIGURE_COLOUR, linewidths=3.0, zorder=5, capstyle="round")
        for c in (self.grid, self.footprints, self.intended, self.travelled, self.shadow, self.figure):
            ax.add_collection(c)
        (self.head,) = ax.plot([], [], "o", color=FIGURE_COLOUR, zorder=6)
        (self.planted,) = ax.plot([], [], "o", color=CONTACT_COLOUR, ms=5, zorder=7)
        self.title = ax.text(10, 20, "", fontsize=10, color="0.2", zorder=8)

    def _footprints(self) -> list[tuple[int, int, np.ndarray]]:
        """(start, end, ground polygon (4, 3)) per run of planted frames of each foot."""
        out = []
        for f, idx in enumerate(self.feet):
            c = self.contact[:, f].astype(np.int8)
            edges = np.flatnonzero(np.diff(np.concatenate([[0], c, [0]])))
            for a, b in zip(edges[::2], edges[1::2]):
                seg = self.pos[a:b][:, idx][:, :, [0, 2]]
                heel, toe = seg[:, 0].mean(axis=0), seg[:, -1].mean(axis=0)
                d = toe - heel
                d = d / np.linalg.norm(d) if np.linalg.norm(d) > 0.02 else np.array([0.0, 1.0])
                n = np.array([-d[1], d[0]]) * 0.05
                back, front = heel - 0.06 * d, toe + 0.04 * d
                quad = np.array([back + n, front + 0.8 * n, front - 0.8 * n, back - n])
                out.append((int(a), int(b - 1), np.stack([quad[:, 0], np.full(4, self.ground), quad[:, 1]], 1)))
        return out

    def _camera(self, t: int):
        target = np.array([self.follow[t, 0], self.look_y, self.follow[t, 1]])
        eye = target + self.DISTANCE_M * self.eye_dir
        f = (target - eye) / np.linalg.norm(target - eye)
        r = np.cross(f, [0.0, 1.0, 0.0])
        r /= np.linalg.norm(r)
        return eye, target, r, np.cross(r, f), f

    def _cam(self, pts, cam):
        eye, _, r, u, f = cam
        d = np.asarray(pts, dtype=np.float64) - eye
        return np.stack([d @ r, d @ u, d @ f], axis=-1)

    def _screen(self, c):
        return np.stack([self.width / 2 + self.focal * c[..., 0] / c[..., 2],
                         self.height / 2 - self.focal * c[..., 1] / c[..., 2]], axis=-1)

    def _segments(self, a, b, cam):
        """Screen segments (N, 2, 2) of world segments a -> b clipped at the near plane, and
        which of them survive."""
        ca, cb = self._cam(a, cam), self._cam(b, cam)
        keep = (ca[:, 2] > self.NEAR_M) | (cb[:, 2] > self.NEAR_M)
        s = np.clip((self.NEAR_M - ca[:, 2]) / np.where(cb[:, 2] == ca[:, 2], 1.0, cb[:, 2] - ca[:, 2]), 0.0, 1.0)
        cut = ca + s[:, None] * (cb - ca)
        ca = np.where((ca[:, 2] <= self.NEAR_M)[:, None], cut, ca)
        cb = np.where((cb[:, 2] <= self.NEAR_M)[:, None], cut, cb)
        return np.stack([self._screen(ca), self._screen(cb)], axis=1)[keep], keep

    def _grid(self, cam):
        step, radius = self.GRID_STEP_M, self.GRID_RADIUS_M
        cx, cz = np.round(cam[1][[0, 2]])
        ticks = np.arange(-radius, radius + 1e-9, step)
        a, b, fade = [], [], []
        for i in ticks:
            for k in ticks[:-1]:
                for p, q in (((cx + i, cz + k), (cx + i, cz + k + step)), ((cx + k, cz + i), (cx + k + step, cz + i))):
                    a.append((p[0], self.ground, p[1]))
                    b.append((q[0], self.ground, q[1]))
                    w = 1.0 - min(1.0, math.hypot(i, k + step / 2) / radius)
                    fade.append(w * (0.9 if abs(i - round(i)) < 1e-9 else 0.45))
        segs, keep = self._segments(np.array(a).reshape(-1, 3), np.array(b).reshape(-1, 3), cam)
        colours = np.zeros((len(segs), 4))
        colours[:, :3] = 0.55
        colours[:, 3] = np.asarray(fade)[keep]
        return segs, colours

    def _polyline(self, pts, cam):
        if len(pts) < 2:
            return np.zeros((0, 2, 2))
        return self._segments(pts[:-1], pts[1:], cam)[0]

    def draw(self, t: int) -> np.ndarray:
        cam = self._camera(t)
        segs, colours = self._grid(cam)
        self.grid.set_segments(segs)
        self.grid.set_colors(colours)
        on_ground = lambda p: np.stack([p[:, 0], np.full(len(p), self.ground + 0.002), p[:, 2]], 1)
        if self.path is not None:
            self.intended.set_segments(self._polyline(on_ground(self.path[:: max(1, len(self.path) // 400)]), cam))
        step = max(1, t // 400)
        self.travelled.set_segments(self._polyline(on_ground(np.concatenate([self.pos[: t + 1 : step, 0], self.pos[t : t + 1, 0]])), cam))
        polys, faces = [], []
        for a, b, quad in self.prints:
            if a > t:
                continue
            c = self._cam(quad, cam)
            if np.all(c[:, 2] > self.NEAR_M):
                polys.append(self._screen(c))
                faces.append((0.878, 0.192, 0.192, 0.8) if b >= t else (0.12, 0.37, 0.75, 0.3))
        self.footprints.set_verts(polys)
        self.footprints.set_facecolors(faces if faces else "none")
        pts = np.concatenate([self.pos[t], self.ends[t]])
        a, b = pts[self.bones[:, 0]], pts[self.bones[:, 1]]
        self.shadow.set_segments(self._segments(on_ground(a), on_ground(b), cam)[0])
        segs, keep = self._segments(a, b, cam)
        depth = self._cam((a + b) / 2, cam)[keep, 2]
        self.figure.set_segments(segs[np.argsort(-depth)])
        self.figure.set_linewidths(np.clip(self.focal * 0.03 / np.sort(depth)[::-1], 1.5, 6.0) * 72 / self.fig.dpi)
        top = int(np.argmax(pts[:, 1]))
        ct = self._cam(pts[top : top + 1], cam)
        if ct[0, 2] > self.NEAR_M:
            s = self._screen(ct)
            self.head.set_data(s[:, 0], s[:, 1])
            self.head.set_markersize(max(4.0, self.focal * 0.13 / ct[0, 2]) * 72 / self.fig.dpi)
        planted = [j for f, idx in enumerate(self.feet) if self.contact[t, f] for j in idx]
        cp = self._cam(self.pos[t, planted], cam) if planted else np.zeros((0, 3))
        cp = cp[cp[:, 2] > self.NEAR_M]
        sp = self._screen(cp) if len(cp) else np.zeros((0, 2))
        self.planted.set_data(sp[:, 0], sp[:, 1])
        self.title.set_text(f"t = {t * self.frame_time:5.2f} s")
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()


def _stage(motion, path, layout: str, size, dpi):
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if layout == "panels":
        return _Stage(motion, path, size or (8.0, 4.0), dpi, trail=True)
    return _FollowStage(motion, path, size or (8.0, 6.0), dpi)


def render_frame(motion, frame: int = 0, path=None, *, layout: str = "follow", size=None, dpi: int = 80) -> np.ndarray:
    """One frame of `animate_motion`'s picture as an RGB array ``(height, width, 3)``, uint8.

    ``layout`` and ``size`` (inches, default 8 x 6 for ``"follow"``, 8 x 4 for
    ``"panels"``) as in `animate_motion`; at ``dpi`` pixels per inch.
    """
    n = _positions_m(motion).shape[0]
    if not (-n <= frame < n):
        raise ValueError(f"frame must be in [0, {n}), got {frame}")
    return _stage(motion, path, layout, size, dpi).draw(frame % n)


def animate_motion(
    motion,
    path=None,
    out: "str | os.PathLike[str]" = "walk.gif",
    fps: float = 15.0,
    stride: int | None = None,
    *,
    layout: str = "follow",
    size: tuple[float, float] | None = None,
    dpi: int = 80,
) -> str:
    """Write an animated GIF of the walk.

    ``layout="follow"`` (default, 640 x 480 at the default ``size`` 8 x 6 inches and
    ``dpi``): a perspective 3D view from a camera travelling with the walker, over a
    1 m ground grid, with the root path so far, the intended ``path`` dashed,
    footprints where the feet were planted (`locojax.locomotion.foot_contacts`; the
    current one red) and the planted foot's joints marked red. ``layout="panels"``
    (640 x 320 at 8 x 4 inches): a side view and a top view side by side.

    ``motion`` is a `locojax.io.Motion` (``positions()``, ``skeleton.parents``,
    ``skeleton.metres_per_unit``, ``frame_time``). ``path`` (optional, ``(time, 3)``
    metres) is drawn on the ground. Frames are subsampled to about ``fps`` frames per
    second (``stride`` mocap frames per GIF frame overrides it) and play back in real
    time; at the defaults a 10 s walk is 150 frames and renders in seconds. Returns the
    path written.
    """
    from PIL import Image

    if stride is None:
        if not (fps > 0):
            raise ValueError(f"fps must be positive, got {fps}")
        stride = max(1, round(1.0 / (float(motion.frame_time) * fps)))
    if int(stride) < 1:
        raise ValueError(f"stride must be a positive integer, got {stride}")
    stride = int(stride)
    stage = _stage(motion, path, layout, size, dpi)
    frames = [Image.fromarray(stage.draw(t)) for t in range(0, stage.pos.shape[0], stride)]
    # One shared palette keeps colours steady and encoding fast: 56 colours by median cut
    # over a few frames spread over the walk, plus the picture's key colours exactly
    # (a planted foot's red covers too few pixels to win a median-cut box of its own).
    sample = frames[:: max(1, len(frames) // 4)][:5]
    montage = Image.new("RGB", (sample[0].width, sample[0].height * len(sample)))
    for k, f in enumerate(sample):
        montage.paste(f, (0, k * f.height))
    keys = [FIGURE_COLOUR, CONTACT_COLOUR, PATH_COLOUR, BACKGROUND, "#000000", "#ffffff", "#595959", "#1f77b4"]
    rgb = [int(c[i : i + 2], 16) for c in keys for i in (1, 3, 5)]
    palette = Image.new("P", (1, 1))
    palette.putpalette(montage.quantize(colors=56, method=Image.Quantize.MEDIANCUT).getpalette()[: 56 * 3] + rgb)
    frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    duration = max(20, int(round(1000.0 * stride * stage.frame_time)))  # ms, GIF has 10 ms ticks
    with atomic_path(out) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=duration, loop=0)
    return os.fspath(out)


def plot_pose(
    motion,
    frame: int = 0,
    path=None,
    out: "str | os.PathLike[str]" = "pose.png",
    *,
    layout: str = "follow",
    dpi: int = 100,
) -> str:
    """Write one frame of `animate_motion`'s picture (``layout`` as there) as a still
    image (format by the suffix of ``out``: png, pdf, svg)."""
    n = np.asarray(motion.positions()).shape[0]
    if not (-n <= frame < n):
        raise ValueError(f"frame must be in [0, {n}), got {frame}")
    stage = _stage(motion, path, layout, None, dpi)
    stage.draw(frame % n)
    fmt = os.path.splitext(os.fspath(out))[1].lstrip(".").lower() or "png"
    with atomic_path(out) as tmp:
        stage.fig.savefig(tmp, format=fmt)
    return os.fspath(out)


def plot_joint_angles(
    recorded,
    synthesised,
    names,
    fps: float,
    out: "str | os.PathLike[str]" = "angles.png",
    *,
    ncols: int = 3,
    units: str = "rad",
    labels: tuple[str, str] = ("recorded", "synthesised"),
) -> str:
    """Plot recorded vs synthesised joint-angle channels, one panel per channel.

    ``recorded`` and ``synthesised`` are time-major ``(time, channels)`` arrays (their
    lengths may differ, each gets its own time axis at ``fps``); ``names`` labels the
    channels (e.g. ``"LeftLeg.x"``); ``units`` labels the y axes. The file format follows
    the suffix of ``out`` (png, pdf, svg). Returns the path written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rec = np.asarray(recorded, dtype=np.float64)
    syn = np.asarray(synthesised, dtype=np.float64)
    if rec.ndim == 1:
        rec = rec[:, None]
    if syn.ndim == 1:
        syn = syn[:, None]
    names = list(names)
    if rec.ndim != 2 or syn.ndim != 2 or rec.shape[1] != syn.shape[1]:
        raise ValueError(
            f"recorded and synthesised must be (time, channels) with the same channels, got {rec.shape} and {syn.shape}"
        )
    if len(names) != rec.shape[1]:
        raise ValueError(f"names has {len(names)} entries for {rec.shape[1]} channels")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    nch = rec.shape[1]
    ncols = max(1, min(int(ncols), nch))
    nrows = math.ceil(nch / ncols)
    fig = Figure(figsize=(4.0 * ncols, 1.8 * nrows + 0.6), dpi=90)
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True)
    tr = np.arange(rec.shape[0]) / fps
    ts = np.arange(syn.shape[0]) / fps
    for k in range(nrows * ncols):
        ax = axes[k // ncols][k % ncols]
        if k >= nch:
            ax.set_visible(False)
            continue
        ax.plot(tr, rec[:, k], color="0.2", lw=1.2, label=labels[0])
        ax.plot(ts, syn[:, k], color="tab:red", lw=1.0, ls="--", label=labels[1])
        ax.set_title(names[k], fontsize=8)
        ax.tick_params(labelsize=7)
        if k % ncols == 0:
            ax.set_ylabel(units, fontsize=7)
        if k // ncols == nrows - 1:
            ax.set_xlabel("time (s)", fontsize=7)
    axes[0][0].legend(fontsize=7, frameon=False)
    fig.tight_layout()
    fmt = os.path.splitext(os.fspath(out))[1].lstrip(".").lower() or "png"
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format=fmt)
    return os.fspath(out)
