"""Foot skating and path error on synthetic cases with known answers."""

import types

import numpy as np
import pytest

from locojax.locomotion import foot_contacts, foot_skate, line_path, path_error

FPS = 120.0
NAMES = ("Hips", "LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase")


def _motion(pos_m, fps=FPS, metres_per_unit=1.0):
    skel = types.SimpleNamespace(names=NAMES, parents=(-1, 0, 1, 0, 3), metres_per_unit=metres_per_unit)
    pos = np.asarray(pos_m) / metres_per_unit
    return types.SimpleNamespace(skeleton=skel, frame_time=1.0 / fps, positions=lambda: pos)


def _feet(n, fps=FPS, slide_left=0.0, lift_left=0.0):
    """Planted feet (ankle 8 cm, toe 2 cm up); the left foot slides for the 2nd half."""
    t = np.arange(n) / fps
    pos = np.zeros((n, 5, 3))
    pos[:, 0] = [0.0, 0.9, 0.0]
    for j, (x, y, z) in zip(range(1, 5), [(0.1, 0.08, 0), (0.1, 0.02, 0.15), (-0.1, 0.08, 0), (-0.1, 0.02, 0.15)]):
        pos[:, j] = [x, y, z]
    half = t >= t[n // 2]
    shift = np.where(half, slide_left * (t - t[n // 2]), 0.0)
    pos[:, 1:3, 2] += shift[:, None]
    pos[:, 1:3, 1] += np.where(half, lift_left, 0.0)[:, None]
    return pos


def test_planted_feet_do_not_skate():
    fc = foot_contacts(_motion(_feet(240)))
    assert fc.feet == (("LeftFoot", "LeftToeBase"), ("RightFoot", "RightToeBase"))
    assert fc.contact.all() and fc.fraction == 0.0


def test_sliding_foot_counts_half_the_frames():
    assert foot_skate(_motion(_feet(240, slide_left=1.0))) == pytest.approx(0.5, abs=2 / 240)


def test_slow_creep_below_threshold_is_not_skating():
    assert foot_skate(_motion(_feet(240, slide_left=0.1))) == 0.0


def test_lifted_foot_moving_fast_is_not_skating():
    # a swing: the foot is 10 cm up while it moves (the ground level stays from the stance half)
    assert foot_skate(_motion(_feet(240, slide_left=3.0, lift_left=0.10))) == 0.0


def test_units_and_frame_rate_do_not_change_the_answer():
    ref = foot_skate(_motion(_feet(240, slide_left=1.0)))
    cm = foot_skate(_motion(_feet(240, slide_left=1.0), metres_per_unit=0.01))
    slow = foot_skate(_motion(_feet(120, fps=60.0, slide_left=1.0), fps=60.0))
    assert cm == ref and slow == pytest.approx(ref, abs=2 / 120)


@pytest.mark.user_input
def test_explicit_feet_and_bad_names():
    m = _motion(_feet(240, slide_left=1.0))
    assert foot_skate(m, foot_joints=["RightToeBase"]) == 0.0
    assert foot_skate(m, foot_joints=[["LeftFoot", "LeftToeBase"]]) > 0.45
    with pytest.raises(ValueError, match="Nose"):
        foot_skate(m, foot_joints=["Nose"])
    with pytest.raises(ValueError, match="positive"):
        foot_skate(m, speed_threshold=0.0)


def test_recorded_walk_skates_little(cmu_dir):
    from locojax.io import read_amc

    m = read_amc(cmu_dir / "07" / "07_01.amc", cmu_dir / "07" / "07.asf")
    fc = foot_contacts(m)
    assert 0.05 < fc.contact.mean() < 0.6  # feet are planted part of the time
    assert fc.fraction < 0.1


def test_path_error_offset_and_time_shift():
    path = line_path(4.0, speed=1.0, fps=FPS)
    off = path + np.array([0.1, 0.3, 0.0])  # 10 cm to the side, heights ignored
    assert path_error(off, path) == pytest.approx(0.1, abs=1e-12)
    late = path[: len(path) // 2]  # running late along the same line: on the path
    assert path_error(late, path) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.user_input
def test_path_error_nearest_point_inside_a_segment():
    path = np.array([[0.0, 0.9, 0.0], [0.0, 0.9, 10.0]])  # two samples: one segment
    pts = np.array([[3.0, 0.0, 5.0], [0.0, 0.0, 12.0], [-4.0, 2.0, -3.0]])
    assert path_error(pts, path) == pytest.approx((3.0 + 2.0 + 5.0) / 3, abs=1e-12)
    with pytest.raises(ValueError, match="finite"):
        path_error(np.full((2, 3), np.nan), path)
