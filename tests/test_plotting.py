"""The stick-figure GIF and angle plots produce valid files, atomically."""

import subprocess
import sys
import types

import numpy as np
import pytest
from PIL import Image

from locojax.plotting import CONTACT_COLOUR, FIGURE_COLOUR, animate_motion, plot_joint_angles, plot_pose, render_frame


def _walker(n=120, fps=120.0):
    t = np.arange(n) / fps
    parents = (-1, 0, 1, 0, 3, 0, 5)
    rest = np.array([[0, 0.9, 0], [0.1, 0.5, 0], [0.1, 0.05, 0], [-0.1, 0.5, 0], [-0.1, 0.05, 0], [0, 1.3, 0], [0, 1.6, 0]])
    swing = 0.3 * np.sin(2 * np.pi * t)
    pos = np.repeat(rest[None], n, axis=0)
    pos[:, :, 2] += 1.2 * t[:, None]
    pos[:, 2, 2] += swing
    pos[:, 4, 2] -= swing
    skel = types.SimpleNamespace(names=tuple("abcdefg"), parents=parents, metres_per_unit=1.0)
    return types.SimpleNamespace(skeleton=skel, frame_time=1 / fps, positions=lambda: pos), pos[:, 0]


@pytest.mark.parametrize("layout, size", [("follow", (640, 480)), ("panels", (640, 320))])
def test_gif_is_valid_and_animated(tmp_path, layout, size):
    motion, root = _walker()
    out = animate_motion(motion, path=root * [1, 0, 1], out=tmp_path / "walk.gif", fps=15, layout=layout)
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == 15  # 120 frames at stride 8
        assert im.size == size
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.gif"]


def _rgb(hex_colour):
    return np.array([int(hex_colour[i : i + 2], 16) for i in (1, 3, 5)])


def _figure_height_px(img, colour=FIGURE_COLOUR, tol=40):
    """Rows spanned by pixels of the figure's colour (and how many such pixels)."""
    mask = np.all(np.abs(img.astype(int) - _rgb(colour)) <= tol, axis=-1)
    rows = np.flatnonzero(mask.any(axis=1))
    return (int(rows.max() - rows.min() + 1) if rows.size else 0), int(mask.sum())


def test_follow_view_figure_is_a_third_of_the_frame():
    motion, root = _walker(n=240)
    for t in (0, 120, 239):
        img = render_frame(motion, t, path=root * [1, 0, 1])
        assert img.shape == (480, 640, 3) and img.dtype == np.uint8
        height, count = _figure_height_px(img)
        # the walker is 1.6 m tall: at least a third of the 480-pixel frame, not all of it
        assert 480 / 3 <= height <= 0.9 * 480, (t, height)
        assert count > 1500
    # the side/top panels draw the same figure far smaller
    assert _figure_height_px(render_frame(motion, 120, layout="panels"), "#1f77b4", tol=10)[0] < 480 / 3


def test_follow_view_of_a_recording_marks_planted_feet(cmu_dir, tmp_path):
    from locojax.io import read_bvh
    from locojax.locomotion import foot_contacts

    motion = read_bvh(cmu_dir / "bvh" / "07_01.bvh").select_frames(slice(1, None))  # frame 0: T-pose
    contact = foot_contacts(motion).contact
    planted, airborne = int(np.flatnonzero(contact.any(axis=1))[10]), int(np.flatnonzero(~contact.any(axis=1))[10])
    for t in (planted, airborne):
        img = render_frame(motion, t)
        height, _ = _figure_height_px(img)
        assert height >= img.shape[0] / 3, (t, height)
    red = lambda img: int(np.all(np.abs(img.astype(int) - _rgb(CONTACT_COLOUR)) <= 25, axis=-1).sum())
    assert red(render_frame(motion, planted)) > 15
    assert red(render_frame(motion, airborne)) == 0
    # the GIF's shared palette keeps the marks: frame 1 of a GIF at stride `planted`
    from PIL import Image

    out = animate_motion(motion, out=tmp_path / "w.gif", stride=planted)
    with Image.open(out) as im:
        im.seek(1)
        assert red(np.asarray(im.convert("RGB"))) > 15


@pytest.mark.user_input
def test_layout_is_checked(tmp_path):
    motion, _ = _walker()
    with pytest.raises(ValueError, match="layout must be one of"):
        animate_motion(motion, out=tmp_path / "w.gif", layout="3d")
    with pytest.raises(ValueError, match="frame must be in"):
        render_frame(motion, 500)
    assert list(tmp_path.iterdir()) == []


def test_pose_and_angle_plots(tmp_path):
    motion, _ = _walker()
    plot_pose(motion, 10, out=tmp_path / "pose.png")
    rec = np.sin(np.linspace(0, 6, 200))[:, None] * np.ones((1, 4))
    plot_joint_angles(rec, rec[:150] * 0.9, ["a.x", "a.y", "a.z", "b.x"], 120.0, out=tmp_path / "angles.png")
    for name in ("pose.png", "angles.png"):
        with Image.open(tmp_path / name) as im:
            assert im.format == "PNG" and im.size[0] > 100


@pytest.mark.user_input
def test_failed_render_leaves_nothing(tmp_path):
    motion, _ = _walker()
    with pytest.raises(ValueError, match="path"):
        animate_motion(motion, path=np.zeros((5, 2)), out=tmp_path / "walk.gif")
    with pytest.raises(ValueError, match="names"):
        plot_joint_angles(np.zeros((5, 2)), np.zeros((5, 2)), ["a"], 120.0, out=tmp_path / "a.png")
    with pytest.raises(FileNotFoundError):
        plot_joint_angles(np.zeros((5, 1)), np.zeros((5, 1)), ["a"], 120.0, out=tmp_path / "no" / "a.png")
    assert list(tmp_path.iterdir()) == []


def test_core_does_not_import_matplotlib():
    code = "import sys, locojax, locojax.locomotion, locojax.cli; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_cli_import_leaves_heavy_modules_for_later():
    """Starting the command line imports neither matplotlib nor scipy.signal (the path
    filter imports it when a recorded path is split)."""
    code = ("import sys, locojax.cli; "
            "print([m for m in ('matplotlib', 'scipy.signal') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
