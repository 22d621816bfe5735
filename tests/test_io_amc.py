"""ASF/AMC reading: agreement with BVH conversions of the same trials, and with a direct
scipy implementation of the Acclaim bone equations."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import locojax.io as lio

CM_PER_ASF_UNIT = 2.54 / 0.45


@pytest.fixture(scope="module")
def amc16(cmu_dir):
    return lio.read_amc(cmu_dir / "16" / "16_15.amc", cmu_dir / "16" / "16.asf")


@pytest.fixture(scope="module")
def amc07(cmu_dir):
    return lio.read_amc(cmu_dir / "07" / "07_01.amc", cmu_dir / "07" / "07.asf")


def _bone_points(motion):
    """Root-relative world positions of every joint (bone start) and end site, by name."""
    p = motion.positions()
    out = {n: p[:, j] - p[:, 0] for j, n in enumerate(motion.skeleton.names)}
    for j, e in motion.end_site_positions().items():
        out["end:" + motion.skeleton.names[j]] = e - p[:, 0]
    return out


def test_16_15_amc_agrees_with_motionbuilder_bvh(cmu_dir, amc16):
    bvh = lio.read_bvh(cmu_dir / "bvh" / "16_15_motionbuilder.bvh")
    assert bvh.n_frames == amc16.n_frames == 471
    a, b = _bone_points(amc16), _bone_points(bvh)
    # Every one of the 31 ASF bones ends at a BVH joint or end site (the BVH omits the
    # zero-DOF hip joints, whose ends are the femur joints).
    sk = amc16.skeleton
    ends = {}
    for j, n in enumerate(sk.names):
        kids = sk.children(j)
        ends[n] = "root" if n == "root" else ("end:" + n) if not kids else sk.names[kids[0]]
    assert len(ends) == 31 and all(e in b for e in ends.values())
    # Bone length (cm) of each bone, for the relative tolerance.
    length = {n: np.linalg.norm(sk.offsets[sk.children(j)[0]]) if sk.children(j) else np.linalg.norm(sk.end_sites[j]) for j, n in enumerate(sk.names)}
    # MotionBuilder keyed every 4th frame (30 Hz) and interpolated Euler angles between
    # keys, so only the keyed frames hold the AMC pose exactly.
    keyed = slice(0, None, 4)
    worst = 0.0
    for n, e in ends.items():
        err = np.abs(a[e][keyed] * CM_PER_ASF_UNIT - b[e][keyed]).max()
        if n == "root":
            continue
        worst = max(worst, err / (length[n] * CM_PER_ASF_UNIT))
    assert worst < 1e-4, worst
    # Between keys the interpolation is visibly different (this is the file, not us).
    between = np.abs(a["end:lthumb"][1::4] * CM_PER_ASF_UNIT - b["end:lthumb"][1::4]).max()
    assert between > 1.0


LEGS_AND_LOWER_SPINE = {
    "LeftUpLeg": "lfemur", "LeftLeg": "ltibia", "LeftFoot": "lfoot", "LeftToeBase": "ltoes",
    "RightUpLeg": "rfemur", "RightLeg": "rtibia", "RightFoot": "rfoot", "RightToeBase": "rtoes",
    "LowerBack": "lowerback", "Spine": "upperback", "Spine1": "thorax",
    "end:LeftToeBase": "end:ltoes", "end:RightToeBase": "end:rtoes",
}


def test_07_01_amc_agrees_with_cgspeed_bvh(cmu_dir, amc07):
    bvh = lio.read_bvh(cmu_dir / "bvh" / "07_01.bvh").select_frames(slice(1, None))  # drop the T-pose
    assert bvh.n_frames == amc07.n_frames
    a, b = _bone_points(amc07), _bone_points(bvh)
    lengths = amc07.skeleton.bone_lengths()
    tol = 1e-4 * lengths[lengths > 0].min()
    for bn, an in LEGS_AND_LOWER_SPINE.items():
        np.testing.assert_allclose(a[an], b[bn], atol=tol, err_msg=bn)
    # Root paths agree too (same units: cgspeed kept ASF units).
    np.testing.assert_allclose(amc07.root_positions, bvh.root_positions, atol=1e-4)


def _reference_fk(asf, frame, deg=True):
    """Acclaim FK written directly from the spec with scipy: W_b = W_p C M C^-1."""
    bones, parent = asf["bones"], asf["parent"]
    root = frame["root"]
    W = {"root": Rotation.from_euler("xyz", root[3:], degrees=deg).as_matrix()}
    end = {"root": np.array(root[:3])}
    start = {}
    for name in asf["order"]:
        b = bones[name]
        C = Rotation.from_euler(b["axis_order"].lower(), b["axis"], degrees=deg).as_matrix()
        vals = frame.get(name, [])
        M = Rotation.from_euler("".join(d[1] for d in b["dofs"]), vals, degrees=deg).as_matrix() if b["dofs"] else np.eye(3)
        W[name] = W[parent[name]] @ C @ M @ C.T
        start[name] = end[parent[name]]
        end[name] = start[name] + b["length"] * W[name] @ np.array(b["direction"])
    return start, end


SYN_ASF = """# synthetic ASF: radians, non-XYZ axis orders, 1- and 2-DOF bones in odd orders
:version 1.10
:name test
:units
  mass 1.0
  length 0.5
  angle rad
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name a
     direction 0 1 0
     length 2
     axis 0.3 -0.2 0.5 ZXY
     dof rz rx
     limits (-3 3)
            (-3 3)
  end
  begin
     id 2
     name b
     direction 0.6 0 0.8
     length 1.5
     axis 1.0 0.4 -0.7 YZX
     dof ry
  end
  begin
     id 3
     name c
     direction 0 0 1
     length 1
     axis 0 0 0 XYZ
  end
  begin
     id 4
     name d
     direction 1 0 0
     length 0.5
     axis 0.1 0.2 0.3 XYZ
     dof rx ry rz
  end
:hierarchy
  begin
    root a c
    a b
    c d
  end
"""

SYN_AMC = """:FULLY-SPECIFIED
:RADIANS
1
root 0.1 0.2 0.3 0.4 -0.5 0.6
a 0.7 -0.8
b 1.1
d 0.2 0.3 -0.4
2
root -1 2 0.5 1.4 0.2 -2.6
a -0.1 0.9
b -2.0
d 1.0 -1.3 0.4
"""


def test_synthetic_asf_matches_direct_acclaim_equations(tmp_path):
    (tmp_path / "s.asf").write_text(SYN_ASF)
    (tmp_path / "s.amc").write_text(SYN_AMC)
    m = lio.read_amc(tmp_path / "s.amc", tmp_path / "s.asf", frame_rate=60)
    assert m.frame_time == pytest.approx(1 / 60)
    assert m.skeleton.metres_per_unit == pytest.approx(0.0254 / 0.5)
    asf = {
        "order": ["a", "b", "c", "d"],
        "parent": {"a": "root", "b": "a", "c": "root", "d": "c"},
        "bones": {
            "a": dict(direction=[0, 1, 0], length=2, axis=[0.3, -0.2, 0.5], axis_order="ZXY", dofs=["rz", "rx"]),
            "b": dict(direction=[0.6, 0, 0.8], length=1.5, axis=[1.0, 0.4, -0.7], axis_order="YZX", dofs=["ry"]),
            "c": dict(direction=[0, 0, 1], length=1, axis=[0, 0, 0], axis_order="XYZ", dofs=[]),
            "d": dict(direction=[1, 0, 0], length=0.5, axis=[0.1, 0.2, 0.3], axis_order="XYZ", dofs=["rx", "ry", "rz"]),
        },
    }
    frames = [
        {"root": [0.1, 0.2, 0.3, 0.4, -0.5, 0.6], "a": [0.7, -0.8], "b": [1.1], "d": [0.2, 0.3, -0.4]},
        {"root": [-1, 2, 0.5, 1.4, 0.2, -2.6], "a": [-0.1, 0.9], "b": [-2.0], "d": [1.0, -1.3, 0.4]},
    ]
    p = m.positions()
    ends = m.end_site_positions()
    for t, f in enumerate(frames):
        start, end = _reference_fk(asf, f, deg=False)
        for name in asf["order"]:
            np.testing.assert_allclose(p[t, m.skeleton.index(name)], start[name], atol=1e-12, err_msg=name)
        np.testing.assert_allclose(ends[m.skeleton.index("b")][t], end["b"], atol=1e-12)
        np.testing.assert_allclose(ends[m.skeleton.index("d")][t], end["d"], atol=1e-12)


def test_cmu_amc_matches_direct_acclaim_equations(cmu_dir, amc07):
    from locojax.io._asf_amc import _parse_asf

    _, _, bones, hier = _parse_asf(cmu_dir / "07" / "07.asf")
    parent = {c: p for p, c, _ in hier}
    asf = {
        "order": list(amc07.skeleton.names[1:]),
        "parent": parent,
        "bones": {n: dict(direction=b.direction, length=b.length, axis=b.axis, axis_order=b.axis_order, dofs=b.dofs) for n, b in bones.items()},
    }
    text = (cmu_dir / "07" / "07_01.amc").read_text().split("\n")
    for t in (0, 157):
        i = text.index(str(t + 1))
        frame = {}
        for ln in text[i + 1 : i + 30]:
            tok = ln.split()
            frame[tok[0]] = [float(x) for x in tok[1:]]
        start, end = _reference_fk(asf, frame)
        p = amc07.positions()[t]
        for name in asf["order"]:
            np.testing.assert_allclose(p[amc07.skeleton.index(name)], start[name], atol=1e-10, err_msg=name)


def test_amc_to_bvh_round_trip(tmp_path, amc16):
    lio.write_bvh(tmp_path / "16_15.bvh", amc16, precision=7)
    m = lio.read_bvh(tmp_path / "16_15.bvh", metres_per_unit=amc16.skeleton.metres_per_unit)
    assert m.skeleton.names == amc16.skeleton.names
    np.testing.assert_allclose(m.positions(), amc16.positions(), atol=1e-5)
    # The inferred unit of the written file is CMU's 1/0.45 inch.
    assert lio.read_bvh(tmp_path / "16_15.bvh").skeleton.metres_per_unit == pytest.approx(0.0254 / 0.45)


@pytest.mark.user_input
def test_crlf_amc_and_frame_rate(cmu_dir):
    raw = (cmu_dir / "07" / "07_02.amc").read_bytes()
    assert b"\r\n" in raw
    m = lio.read_amc(cmu_dir / "07" / "07_02.amc", cmu_dir / "07" / "07.asf")
    assert m.frame_time == pytest.approx(1 / 120) and m.n_frames > 100
    assert np.isfinite(m.positions()).all()
    with pytest.raises(ValueError, match="frame_rate"):
        lio.read_amc(cmu_dir / "07" / "07_02.amc", cmu_dir / "07" / "07.asf", frame_rate=0)


def test_root_order_field_assigns_amc_columns(tmp_path):
    (tmp_path / "s.asf").write_text(SYN_ASF)
    (tmp_path / "s.amc").write_text(SYN_AMC)
    ref = lio.read_amc(tmp_path / "s.amc", tmp_path / "s.asf")
    (tmp_path / "p.asf").write_text(SYN_ASF.replace("order TX TY TZ RX RY RZ", "order RX RY RZ TZ TX TY"))
    amc = []
    for ln in SYN_AMC.split("\n"):
        tok = ln.split()
        if tok and tok[0] == "root":
            tx, ty, tz, rx, ry, rz = tok[1:]
            ln = " ".join(["root", rx, ry, rz, tz, tx, ty])
        amc.append(ln)
    (tmp_path / "p.amc").write_text("\n".join(amc))
    m = lio.read_amc(tmp_path / "p.amc", tmp_path / "p.asf")
    np.testing.assert_allclose(m.positions(), ref.positions(), atol=1e-12)
    assert m.skeleton.channels[0][:3] == ("Zposition", "Xposition", "Yposition")


def test_import_stays_light():
    import subprocess
    import sys

    code = "import sys, locojax.io, locojax.locomotion.chains; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_fast_and_line_by_line_amc_parsers_agree(tmp_path, cmu_dir, amc07):
    lines = (cmu_dir / "07" / "07_01.amc").read_text().split("\n")
    # A comment after the first frame sends the file down the line-by-line parser.
    k = lines.index("2")
    (tmp_path / "c.amc").write_text("\n".join(lines[:k] + ["# a comment"] + lines[k:]))
    slow = lio.read_amc(tmp_path / "c.amc", cmu_dir / "07" / "07.asf")
    np.testing.assert_array_equal(slow.rotations, amc07.rotations)
    np.testing.assert_array_equal(slow.translations, amc07.translations)
