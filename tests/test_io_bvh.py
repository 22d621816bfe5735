"""BVH reading/writing against pybvh (an independent reader) and scipy rotations."""


import numpy as np
import pybvh
import pytest
from scipy.spatial.transform import Rotation

import locojax.io as lio


BVH_FILES = {
    "07_01.bvh": (31, 317),
    "35_01.bvh": (31, 359),
    "131_01.bvh": (31, 994),
    "16_15_daz.bvh": (43, 472),
    "16_15_motionbuilder.bvh": (29, 471),
}


@pytest.fixture(scope="module")
def motions(cmu_dir):
    return {name: lio.read_bvh(cmu_dir / "bvh" / name) for name in BVH_FILES}


@pytest.mark.parametrize("name", sorted(BVH_FILES))
def test_shared_files_match_pybvh(cmu_dir, motions, name):
    m = motions[name]
    n_joints, n_frames = BVH_FILES[name]
    assert m.skeleton.n_joints == n_joints and m.n_frames == n_frames
    ref = pybvh.read_bvh_file(cmu_dir / "bvh" / name, world_up="+y")
    ref_names = [n.name for n in ref.nodes if not n.name.startswith("EndSite")]
    assert list(m.skeleton.names) == ref_names
    assert m.frame_time == pytest.approx(float(open(cmu_dir / "bvh" / name, "rb").read().split(b"Frame Time:")[1].split()[0]))
    jp = ref.joint_positions
    np.testing.assert_allclose(m.positions(), np.asarray(jp() if callable(jp) else jp), atol=1e-9)
    np.testing.assert_allclose(m.root_positions, np.asarray(ref.root_pos), atol=1e-12)


def test_131_01_mixed_line_endings_and_3dsmax_names(cmu_dir, motions):
    raw = (cmu_dir / "bvh" / "131_01.bvh").read_bytes()
    assert b"\r\n" in raw and raw.count(b"\n") > raw.count(b"\r\n")  # really mixed
    m = motions["131_01.bvh"]
    assert "LeftHip" in m.skeleton.names and m.skeleton.parents[m.skeleton.index("LeftHip")] == m.skeleton.index("LHipJoint")
    # Per-joint orders differ in this file (ZXY and ZYX): check one of each against scipy.
    text = raw.decode().replace("\r\n", "\n").split("\n")
    first = [float(x) for x in text[text.index(next(ln for ln in text if ln.startswith("Frame Time"))) + 1].split()]
    col = 0
    checked = set()
    for j, ch in enumerate(m.skeleton.channels):
        rot = [c for c in ch if c.endswith("rotation")]
        order = "".join(c[0] for c in rot)
        vals = [first[col + k] for k, c in enumerate(ch) if c.endswith("rotation")]
        np.testing.assert_allclose(m.rotations[0, j], Rotation.from_euler(order, vals, degrees=True).as_matrix(), atol=1e-12)
        checked.add(order)
        col += len(ch)
    assert checked == {"ZXY", "ZYX"}


@pytest.mark.user_input
def test_metres_per_unit_inferred_from_hip_height(motions, cmu_dir):
    cmu_unit = 0.0254 / 0.45
    assert motions["07_01.bvh"].skeleton.metres_per_unit == pytest.approx(cmu_unit)
    assert motions["16_15_motionbuilder.bvh"].skeleton.metres_per_unit == pytest.approx(0.01)
    m = lio.read_bvh(cmu_dir / "bvh" / "07_01.bvh", metres_per_unit=0.05)
    assert m.skeleton.metres_per_unit == 0.05
    with pytest.raises(ValueError, match="metres_per_unit"):
        lio.read_bvh(cmu_dir / "bvh" / "07_01.bvh", metres_per_unit=-1.0)


@pytest.mark.parametrize("name", sorted(BVH_FILES))
def test_write_read_round_trip(tmp_path, motions, name):
    m = motions[name]
    out = tmp_path / "out.bvh"
    lio.write_bvh(out, m, precision=6)
    raw = out.read_bytes()
    assert b"\r" not in raw
    assert [p.name for p in tmp_path.iterdir()] == ["out.bvh"]  # no temp file left behind
    m2 = lio.read_bvh(out, metres_per_unit=m.skeleton.metres_per_unit)
    assert m2.skeleton.names == m.skeleton.names and m2.skeleton.channels == m.skeleton.channels
    np.testing.assert_array_equal(m2.skeleton.offsets, m.skeleton.offsets)
    # 6 decimals of a degree: 0.5e-6 deg per angle, three angles -> < 3e-8 rad.
    np.testing.assert_allclose(m2.rotations, m.rotations, atol=3e-8)
    scale = np.abs(m.positions()).max()
    np.testing.assert_allclose(m2.positions(), m.positions(), atol=3e-8 * scale * 10 + 1e-6)
    assert m2.frame_time == m.frame_time


@pytest.mark.user_input
def test_write_with_other_rotation_order(tmp_path, motions):
    m = motions["07_01.bvh"]
    lio.write_bvh(tmp_path / "zxy.bvh", m, rotation_order="ZXY", precision=8)
    m2 = lio.read_bvh(tmp_path / "zxy.bvh")
    assert all(ch[-3:] == ("Zrotation", "Xrotation", "Yrotation") for ch in m2.skeleton.channels)
    np.testing.assert_allclose(m2.rotations, m.rotations, atol=1e-9)
    with pytest.raises(ValueError, match="rotation_order"):
        lio.write_bvh(tmp_path / "bad.bvh", m, rotation_order="XXY")
    with pytest.raises(ValueError, match="precision"):
        lio.write_bvh(tmp_path / "bad.bvh", m, precision=-1)
    assert not (tmp_path / "bad.bvh").exists()


SYNTHETIC = (
    "HIERARCHY\r\n"
    "ROOT\tpelvis\n"
    "{\n"
    "  OFFSET 0 0 0   \n"
    "  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\t \n"
    "  JOINT thigh\n"
    "  {\r\n"
    "    OFFSET 1 -2 0.5\n"
    "    CHANNELS 3 Xrotation Zrotation Yrotation\n"
    "    JOINT slider\n"
    "    {\n"
    "      OFFSET 0 -3 0\n"
    "      CHANNELS 2 Yposition Zrotation\n"
    "      End Site\n"
    "      {\n"
    "        OFFSET 0 -1 0\n"
    "      }\n"
    "    }\n"
    "  }\n"
    "  JOINT spine { OFFSET 0 2 0\n"
    "    CHANNELS 0\n"
    "  }\n"
    "}\n"
    "MOTION\n"
    "Frames:\t2\n"
    "Frame Time: 0.04\n"
    "1 2 3 10 20 30 40 50 60 -1.5 70 \n"
    "\t0 0 0 0 0 0 -30 0 89.9 -4 -120\r\n"
    "\n"
)


def test_synthetic_orders_position_channels_and_whitespace(tmp_path):
    path = tmp_path / "syn.bvh"
    path.write_bytes(SYNTHETIC.encode())
    m = lio.read_bvh(path, metres_per_unit=0.01)
    assert m.skeleton.names == ("pelvis", "thigh", "slider", "spine")
    assert m.skeleton.parents == (-1, 0, 1, 0)
    assert m.frame_time == 0.04 and m.n_frames == 2
    data = np.array([[1, 2, 3, 10, 20, 30, 40, 50, 60, -1.5, 70], [0, 0, 0, 0, 0, 0, -30, 0, 89.9, -4, -120]], float)
    R = lambda order, v: Rotation.from_euler(order, v, degrees=True).as_matrix()
    for t in range(2):
        d = data[t]
        np.testing.assert_allclose(m.rotations[t, 0], R("YXZ", d[3:6]), atol=1e-12)
        np.testing.assert_allclose(m.rotations[t, 1], R("XZY", d[6:9]), atol=1e-12)
        np.testing.assert_allclose(m.rotations[t, 2], R("Z", [d[10]]), atol=1e-12)
        np.testing.assert_allclose(m.rotations[t, 3], np.eye(3))
        # Position channels replace the matching OFFSET component, others keep it.
        np.testing.assert_allclose(m.translations[t, 0], d[0:3])
        np.testing.assert_allclose(m.translations[t, 2], [0.0, d[9], 0.0])
        # Forward kinematics by hand.
        W0, W1 = m.rotations[t, 0], m.rotations[t, 0] @ m.rotations[t, 1]
        p1 = d[0:3] + W0 @ np.array([1, -2, 0.5])
        p2 = p1 + W1 @ np.array([0.0, d[9], 0.0])
        np.testing.assert_allclose(m.positions()[t], [d[0:3], p1, p2, d[0:3] + W0 @ [0, 2, 0]], atol=1e-12)
        end = m.end_site_positions()[2][t]
        np.testing.assert_allclose(end, p2 + W1 @ m.rotations[t, 2] @ [0, -1, 0], atol=1e-12)
    # Round trip keeps the odd channel layout (2 channels on "slider", 0 on "spine").
    lio.write_bvh(tmp_path / "again.bvh", m)
    m2 = lio.read_bvh(tmp_path / "again.bvh", metres_per_unit=0.01)
    assert m2.skeleton.channels == m.skeleton.channels
    np.testing.assert_allclose(m2.positions(), m.positions(), atol=1e-5)


@pytest.mark.user_input
def test_write_refuses_motion_the_channels_cannot_carry(tmp_path):
    path = tmp_path / "syn.bvh"
    path.write_bytes(SYNTHETIC.encode())
    m = lio.read_bvh(path)
    rot = np.array(m.rotations)
    rot[:, 3] = Rotation.from_euler("x", [[0.3], [0.4]]).as_matrix()  # "spine" has no channels
    bad = lio.Motion(m.skeleton, m.frame_time, rot, m.translations)
    with pytest.raises(ValueError, match="spine"):
        lio.write_bvh(tmp_path / "out.bvh", bad)
    lio.write_bvh(tmp_path / "out.bvh", bad, rotation_order="ZYX")  # the documented fix
    np.testing.assert_allclose(lio.read_bvh(tmp_path / "out.bvh").rotations[:, 3], rot[:, 3], atol=1e-7)


@pytest.mark.user_input
def test_motion_and_skeleton_checks(motions):
    m = motions["07_01.bvh"]
    sk = m.skeleton
    assert sk.index("Hips") == 0
    with pytest.raises(ValueError, match="no joint 'Nope'"):
        sk.index("Nope")
    with pytest.raises(ValueError, match="parents"):
        sk.replace(parents=(0,) + sk.parents[1:])
    with pytest.raises(ValueError, match="rotations"):
        lio.Motion(sk, m.frame_time, m.rotations[:, :3], m.translations)
    sub = m.select_frames(slice(1, None))
    assert sub.n_frames == m.n_frames - 1
    np.testing.assert_array_equal(sub.positions(), m.positions()[1:])
