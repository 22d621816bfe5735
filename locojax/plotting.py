"""Pictures of walks: an animated stick figure and recorded-vs-synthesised joint angles.

Kept out of the numerical core: nothing in locojax imports this module, and matplotlib is
imported inside the functions. Figures are drawn on matplotlib's Agg canvas directly (no
``pyplot``, no GUI backend, no global state), so this works headless and in threads.
Every file is written atomically (`locojax._atomic`): a failed render leaves nothing.

Conventions as in `locojax.locomotion`: metres, y up, ground plane (x, z). The top view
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


def animate_motion(
    motion,
    path=None,
    out: "str | os.PathLike[str]" = "walk.gif",
    fps: float = 15.0,
    stride: int | None = None,
    *,
    size: tuple[float, float] = (8.0, 4.0),
    dpi: int = 80,
) -> str:
    """Write an animated GIF of the stick figure: side view and top view side by side.

    ``motion`` is a `locojax.io.Motion` (``positions()``, ``skeleton.parents``,
    ``skeleton.metres_per_unit``, ``frame_time``). ``path`` (optional, ``(time, 3)``
    metres) is drawn on the ground in both views. Frames are subsampled to about ``fps``
    frames per second (``stride`` mocap frames per GIF frame overrides it) and play back
    in real time; at the defaults a 10 s walk is 150 small frames and renders in seconds.
    Returns the path written.
    """
    from PIL import Image

    if stride is None:
        if not (fps > 0):
            raise ValueError(f"fps must be positive, got {fps}")
        stride = max(1, round(1.0 / (float(motion.frame_time) * fps)))
    if int(stride) < 1:
        raise ValueError(f"stride must be a positive integer, got {stride}")
    stride = int(stride)
    stage = _Stage(motion, path, size, dpi, trail=True)
    frames = [Image.fromarray(stage.draw(t)) for t in range(0, stage.pos.shape[0], stride)]
    # One shared palette (from the first frame) keeps colours steady and encoding fast.
    palette = frames[0].quantize(colors=64, method=Image.Quantize.MEDIANCUT)
    frames = [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    duration = max(20, int(round(1000.0 * stride * stage.frame_time)))  # ms, GIF has 10 ms ticks
    with atomic_path(out) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=duration, loop=0)
    return os.fspath(out)


def plot_pose(
    motion, frame: int = 0, path=None, out: "str | os.PathLike[str]" = "pose.png", *, dpi: int = 100
) -> str:
    """Write one frame of `animate_motion`'s picture as a still image (PNG by suffix)."""
    n = np.asarray(motion.positions()).shape[0]
    if not (-n <= frame < n):
        raise ValueError(f"frame must be in [0, {n}), got {frame}")
    stage = _Stage(motion, path, (8.0, 4.0), dpi, trail=True)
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
