"""Path generators, the spec language, eq. 19-20 split and heading helpers.

References are analytic: circle geometry, exact line lengths, constructed sway.
"""

import math
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from locojax.locomotion import (
    PathSpecError,
    arc_path,
    bezier_path,
    heading_from_path,
    line_path,
    parse_path_spec,
    path_error,
    path_from_spec,
    path_length,
    path_to_heading_frame,
    polyline_path,
    real_path_from_motion,
    split_path,
)

SPEED, FPS = 1.2, 120.0
DS = SPEED / FPS


def _steps(p):
    return np.linalg.norm(np.diff(p[:, [0, 2]], axis=0), axis=1)


def test_line_along_plus_z_uniform_speed_constant_height():
    p = line_path(3.0, speed=SPEED, fps=FPS, height=0.95)
    assert p.shape == (301, 3)
    np.testing.assert_allclose(p[0], [0.0, 0.95, 0.0], atol=1e-12)
    np.testing.assert_allclose(p[-1], [0.0, 0.95, 3.0], atol=1e-9)
    np.testing.assert_allclose(_steps(p), DS, rtol=1e-9)
    np.testing.assert_allclose(p[:, 1], 0.95)


def test_line_start_and_heading():
    p = line_path(2.0, speed=SPEED, fps=FPS, start=(1.0, -1.0), heading=math.pi / 2)
    np.testing.assert_allclose(p[-1, [0, 2]], [3.0, -1.0], atol=1e-9)  # heading pi/2 walks +x


@pytest.mark.parametrize("angle, centre_x", [(90.0, 1.5), (-90.0, -1.5)])
def test_arc_positive_turns_left(angle, centre_x):
    # Walking along +z with y up, the walker's left is +x: a left turn curves towards +x.
    p = arc_path(1.5, angle, speed=SPEED, fps=FPS)
    r = np.hypot(p[:, 0] - centre_x, p[:, 2])
    np.testing.assert_allclose(r, 1.5, atol=1e-5)
    np.testing.assert_allclose(p[-1, [0, 2]], [centre_x, 1.5], atol=DS)
    np.testing.assert_allclose(_steps(p), DS, rtol=1e-4)  # chord vs arc: (ds/R)^2/24
    h = np.asarray(heading_from_path(jnp.asarray(p)))
    assert np.sign(h[-1]) == np.sign(angle)
    np.testing.assert_allclose(h[-3], math.radians(angle), atol=0.02)


def test_spec_line_arc_line_geometry():
    p = path_from_spec("line 3; arc 1.5 90; line 2", speed=SPEED, fps=FPS, height=0.9)
    total = 3 + 1.5 * math.pi / 2 + 2
    assert abs(path_length(p) - total) < DS
    np.testing.assert_allclose(p[-1, [0, 2]], [3.5, 4.5], atol=DS)
    np.testing.assert_allclose(_steps(p), DS, rtol=1e-4)
    # samples of the first 3 m lie on the z axis, the arc on its circle
    first = p[: int(3 / DS)]
    np.testing.assert_allclose(first[:, 0], 0.0, atol=1e-9)
    arc = p[int(3 / DS) + 1 : int((3 + 1.5 * math.pi / 2) / DS)]
    np.testing.assert_allclose(np.hypot(arc[:, 0] - 1.5, arc[:, 2] - 3.0), 1.5, atol=1e-5)


def test_spec_separators_and_case():
    a = path_from_spec("LINE 2\narc 1 45 ;; line 1")
    b = path_from_spec("line 2; arc 1 45; line 1")
    np.testing.assert_array_equal(a, b)


def test_bezier_quarter_circle():
    # The standard cubic approximation of a quarter circle (k = 0.5523) stays within
    # 0.03 % of the radius (Dokken et al.); as a left turn from heading +z.
    k = 4 / 3 * (math.sqrt(2) - 1)
    ctrl = np.array([[0.0, 0.0], [0.0, k], [1 - k, 1.0], [1.0, 1.0]])
    p = bezier_path(ctrl * 2.0, speed=SPEED, fps=FPS)
    r = np.hypot(p[:, 0] - 2.0, p[:, 2])
    np.testing.assert_allclose(r, 2.0, rtol=3e-4)
    np.testing.assert_allclose(_steps(p), DS, rtol=1e-4)
    q = path_from_spec("bezier " + " ".join(f"{v:.17g}" for v in (ctrl[1:] * 2.0).ravel()), speed=SPEED, fps=FPS)
    np.testing.assert_allclose(p, q, atol=1e-9)


def test_bezier_composition_is_continuous():
    ctrl = np.array([[0, 0], [0, 1], [1, 1], [1, 2], [1, 3], [0, 3], [0, 4.0]])
    p = bezier_path(ctrl, speed=SPEED, fps=FPS)
    assert np.max(_steps(p)) < DS * 1.0001
    np.testing.assert_allclose(p[-1, [0, 2]], [0.0, 4.0], atol=DS)


def test_polyline_corner_is_an_arc():
    # +z for 3 m then +x: a left turn; with corner radius 1 it equals line 2, arc 1 90, line 2.
    p = polyline_path([[0, 0], [0, 3], [3, 3]], corner_radius=1.0, speed=SPEED, fps=FPS)
    q = path_from_spec("line 2; arc 1 90; line 2", speed=SPEED, fps=FPS)
    assert path_error(p, q) < 1e-4 and path_error(q, p) < 1e-4
    assert abs(path_length(p) - path_length(q)) < 2 * DS
    s = path_from_spec("polyline r=1 0 3 3 3", speed=SPEED, fps=FPS)
    np.testing.assert_allclose(s, p, atol=1e-12)


def test_polyline_sharp_corners_with_zero_radius():
    p = polyline_path([[0, 0], [0, 1], [1, 1]], corner_radius=0.0, speed=SPEED, fps=FPS)
    assert abs(path_length(p) - 2.0) < 2 * DS
    assert np.min(np.hypot(p[:, 0], p[:, 2] - 1.0)) < DS  # passes through the corner


@pytest.mark.user_input
@pytest.mark.parametrize(
    "spec, token",
    [
        ("", "empty"),
        ("  ;  ", "empty"),
        ("walk 3", "'walk'"),
        ("line 3; circle 2", "'circle'"),
        ("line -3", "-3"),
        ("line 0", "line 0"),
        ("arc -1.5 90", "radius"),
        ("arc 1.5 0", "angle"),
        ("arc 1.5", "2 numbers"),
        ("line 3 4", "1 number"),
        ("line abc", "'abc'"),
        ("line nan", "'nan'"),
        ("bezier 1 2 3 4", "multiple of 6"),
        ("polyline 1", "even"),
        ("polyline 0 0", "coincide"),
    ],
)
def test_spec_errors_name_the_problem(spec, token):
    with pytest.raises(PathSpecError, match=None) as info:
        parse_path_spec(spec) if spec.strip(" ;") == "" else path_from_spec(spec)
    assert isinstance(info.value, ValueError)
    assert token in str(info.value)


@pytest.mark.user_input
def test_sampling_errors():
    with pytest.raises(ValueError, match="speed"):
        line_path(3.0, speed=-1.0)
    with pytest.raises(ValueError, match="fps"):
        line_path(3.0, fps=0.0)
    with pytest.raises(ValueError, match="shorter than one frame"):
        line_path(0.001, speed=1.2, fps=120.0)
    with pytest.raises(ValueError, match="3k\\+1"):
        bezier_path(np.zeros((3, 2)))


def test_heading_frame_velocity():
    p = jnp.asarray(path_from_spec("line 1; arc 1 90; line 1", speed=SPEED, fps=FPS))
    v = np.asarray(path_to_heading_frame(p, FPS))
    np.testing.assert_allclose(v[1:-1, 0], SPEED, rtol=1e-3)
    np.testing.assert_allclose(v[1:-1, 1:], 0.0, atol=2e-3 * SPEED)
    # Sideways drift to +x while heading +z is motion to the walker's left.
    t = np.arange(100) / FPS
    q = jnp.asarray(np.stack([0.1 * t, np.full_like(t, 0.9), SPEED * t], axis=1))
    v = np.asarray(path_to_heading_frame(q, FPS, jnp.zeros(100)))
    np.testing.assert_allclose(v[:, 1], 0.1, rtol=1e-9)


def test_heading_holds_while_standing_still():
    line = line_path(1.0, speed=SPEED, fps=FPS, heading=0.7)
    still = np.repeat(line[-1:], 50, axis=0)
    back = np.concatenate([np.repeat(line[:1], 20, axis=0), line, still])
    h = np.asarray(heading_from_path(jnp.asarray(back)))
    assert np.all(np.isfinite(h))
    np.testing.assert_allclose(h, 0.7, atol=1e-9)
    h0 = np.asarray(heading_from_path(jnp.asarray(still)))
    np.testing.assert_array_equal(h0, 0.0)


def test_heading_unwraps_full_circles():
    p = arc_path(1.0, 720.0, speed=SPEED, fps=FPS)
    h = np.asarray(heading_from_path(jnp.asarray(p)))
    assert np.all(np.diff(h) > 0)
    np.testing.assert_allclose(h[-2], 4 * math.pi, atol=0.02)


def test_heading_helpers_jit_and_vmap():
    a = line_path(1.0, heading=0.3)
    b = arc_path(1.0, -30.0)
    n = min(len(a), len(b))
    batch = jnp.asarray(np.stack([a[:n], b[:n]]))
    hv = jax.vmap(heading_from_path)(batch)
    vv = jax.vmap(lambda x: path_to_heading_frame(x, FPS))(batch)
    for i in range(2):
        np.testing.assert_allclose(hv[i], heading_from_path(batch[i]), atol=1e-12)
        np.testing.assert_allclose(vv[i], path_to_heading_frame(batch[i], FPS), atol=1e-12)
    np.testing.assert_allclose(hv[0], 0.3, atol=1e-9)


def test_split_path_recovers_line_and_sway():
    # A straight 10 s walk along +z with lateral sway at the stride frequency (0.9 Hz,
    # 3 cm) and vertical bounce at the step frequency (1.8 Hz, 2 cm).
    t = np.arange(1200) / FPS
    sway = 0.03 * np.sin(2 * np.pi * 0.9 * t)
    bounce = 0.02 * np.sin(2 * np.pi * 1.8 * t)
    line = np.stack([0.2 + 0 * t, 0.9 + 0 * t, SPEED * t], axis=1)
    path = line + np.stack([sway, bounce, 0 * t], axis=1)
    main, zz = split_path(path, FPS)
    np.testing.assert_allclose(main + zz, path, atol=1e-12)
    inner = slice(240, -240)  # away from the ends (2 s)
    np.testing.assert_allclose(main[inner], line[inner], atol=1.5e-3)
    np.testing.assert_allclose(zz[inner, 0], sway[inner], atol=1.5e-3)
    np.testing.assert_allclose(zz[inner, 1], bounce[inner], atol=1e-3)
    # the ends stay on the line too (odd padding continues the trend)
    assert np.max(np.abs(main[:, 2] - line[:, 2])) < 0.01


@pytest.mark.user_input
def test_split_path_short_record_and_errors():
    t = np.arange(60) / FPS  # 0.5 s
    path = np.stack([0 * t, 0.9 + 0 * t, SPEED * t], axis=1)
    main, zz = split_path(path, FPS)
    np.testing.assert_allclose(main, path, atol=1e-6)  # a line passes unchanged
    with pytest.raises(ValueError, match="cutoff_hz"):
        split_path(path, FPS, cutoff_hz=100.0)
    with pytest.raises(ValueError, match="shape"):
        split_path(path[:, :2], FPS)


def _fake_motion(root, metres_per_unit):
    skel = types.SimpleNamespace(metres_per_unit=metres_per_unit, names=("root",), parents=(-1,))
    return types.SimpleNamespace(skeleton=skel, frame_time=1 / FPS, positions=lambda: root[:, None, :])


@pytest.mark.user_input
def test_real_path_rescaled_to_target_height():
    t = np.arange(240) / FPS
    root_m = np.stack([1.0 + 0.02 * np.sin(5 * t), 0.8 + 0.01 * np.sin(11 * t), 2.0 + 1.1 * t], axis=1)
    motion = _fake_motion(root_m / 0.05, 0.05)  # file units of 5 cm
    np.testing.assert_allclose(real_path_from_motion(motion), root_m, atol=1e-12)
    p = real_path_from_motion(motion, target_height=1.0)
    assert abs(np.mean(p[:, 1]) - 1.0) < 1e-12
    k = 1.0 / np.mean(root_m[:, 1])
    np.testing.assert_allclose(p[0, [0, 2]], root_m[0, [0, 2]], atol=1e-12)  # anchored at the start
    np.testing.assert_allclose(path_length(p), k * path_length(root_m), rtol=1e-12)
    with pytest.raises(ValueError, match="target_height"):
        real_path_from_motion(motion, target_height=-1.0)


def test_real_path_of_another_character(cmu_dir):
    from locojax.io import read_amc

    m = read_amc(cmu_dir / "16" / "16_15.amc", cmu_dir / "16" / "16.asf")
    p = real_path_from_motion(m, target_height=0.94)
    assert p.shape == (m.n_frames, 3)
    assert abs(p[:, 1].mean() - 0.94) < 1e-9
    main, zz = split_path(p, 1 / m.frame_time)
    assert 0.003 < np.std(zz[:, 0] if np.ptp(p[:, 2]) > np.ptp(p[:, 0]) else zz[:, 2]) < 0.06
