"""The stick-figure GIF and angle plots produce valid files, atomically."""

import subprocess
import sys
import types

import numpy as np
import pytest
from PIL import Image

from locojax.plotting import animate_motion, plot_joint_angles, plot_pose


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


def test_gif_is_valid_and_animated(tmp_path):
    motion, root = _walker()
    out = animate_motion(motion, path=root * [1, 0, 1], out=tmp_path / "walk.gif", fps=15)
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == 15  # 120 frames at stride 8
        assert im.size == (640, 320)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.gif"]


def test_pose_and_angle_plots(tmp_path):
    motion, _ = _walker()
    plot_pose(motion, 10, out=tmp_path / "pose.png")
    rec = np.sin(np.linspace(0, 6, 200))[:, None] * np.ones((1, 4))
    plot_joint_angles(rec, rec[:150] * 0.9, ["a.x", "a.y", "a.z", "b.x"], 120.0, out=tmp_path / "angles.png")
    for name in ("pose.png", "angles.png"):
        with Image.open(tmp_path / name) as im:
            assert im.format == "PNG" and im.size[0] > 100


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
