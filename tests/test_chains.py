"""Chain specs and motion <-> per-chain exp-map conversion."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import locojax
from locojax.locomotion import chains as lc
from locojax import io as lio

METHOD_23 = (
    "Hips LeftUpLeg LeftLeg LeftFoot LeftToeBase RightUpLeg RightLeg RightFoot RightToeBase "
    "LowerBack Spine Spine1 Neck Neck1 Head LeftShoulder LeftArm LeftForeArm LeftHand "
    "RightShoulder RightArm RightForeArm RightHand"
).split()


@pytest.fixture(scope="module")
def bvh07(cmu_dir):
    return lio.read_bvh(cmu_dir / "bvh" / "07_01.bvh")


@pytest.fixture(scope="module")
def amc07(cmu_dir):
    return lio.read_amc(cmu_dir / "07" / "07_01.amc", cmu_dir / "07" / "07.asf")


def test_shipped_specs_match_method_md():
    bvh = lc.load_chain_spec("cmu_bvh")
    assert bvh.pelvis == "Hips" and bvh.lower_neck == "Neck"
    assert sorted(bvh.kept_joints) == sorted(METHOD_23) and len(bvh.kept_joints) == 23
    assert [c[0] for c in bvh.chains] == list(lc.CHAIN_NAMES)
    assert dict(bvh.chains)["trunk"][-1] == "Head"
    asf = lc.load_chain_spec("cmu_asf")
    assert len(asf.kept_joints) == 23 and asf.lower_neck == "lowerneck" and dict(asf.chains)["trunk"][-1] == "head"
    mb = lc.load_chain_spec("cmu_motionbuilder")
    assert mb.kept_joints == asf.kept_joints and set(asf.dropped) - set(mb.dropped) == {"lhipjoint", "rhipjoint"}


def test_detect_shipped_specs(cmu_dir, bvh07, amc07):
    assert lc.detect_chain_spec(bvh07.skeleton).name == "cmu_bvh"
    assert lc.detect_chain_spec(lio.read_bvh(cmu_dir / "bvh" / "35_01.bvh").skeleton).name == "cmu_bvh"
    assert lc.detect_chain_spec(lio.read_bvh(cmu_dir / "bvh" / "16_15_motionbuilder.bvh").skeleton).name == "cmu_motionbuilder"
    assert lc.detect_chain_spec(amc07.skeleton).name == "cmu_asf"
    assert lc.detect_chain_spec(lio.read_asf(cmu_dir / "16" / "16.asf")[0]).name == "cmu_asf"


@pytest.mark.user_input
def test_unknown_skeleton_says_how_to_write_a_spec(cmu_dir):
    sk = lio.read_bvh(cmu_dir / "bvh" / "16_15_daz.bvh").skeleton
    with pytest.raises(ValueError) as e:
        lc.detect_chain_spec(sk)
    msg = str(e.value)
    for key in lc.REQUIRED_KEYS:
        assert repr(key) in msg
    assert "load_chain_spec" in msg and "lacks" in msg


@pytest.mark.user_input
def test_spec_json_round_trip_and_custom_file(tmp_path):
    spec = lc.load_chain_spec("cmu_bvh")
    again = lc.ChainSpec.from_json(spec.to_json())
    assert again == spec
    path = tmp_path / "mine.json"
    d = json.loads(spec.to_json())
    d["name"] = "mine"
    path.write_text(json.dumps(d))
    assert lc.load_chain_spec(path).name == "mine"
    d2 = dict(d)
    del d2["pelvis"]
    with pytest.raises(ValueError, match="missing keys \\['pelvis'\\]"):
        lc.ChainSpec.from_dict(d2)
    d3 = json.loads(spec.to_json())
    d3["lower_neck"] = "LeftArm"
    with pytest.raises(ValueError, match="trunk"):
        lc.ChainSpec.from_dict(d3)
    d4 = json.loads(spec.to_json())
    d4["dropped"].append("Neck")
    with pytest.raises(ValueError, match="more than once"):
        lc.ChainSpec.from_dict(d4)
    with pytest.raises(ValueError, match="neither a shipped spec"):
        lc.load_chain_spec(tmp_path / "absent.json")
    with pytest.raises(ValueError, match="not valid JSON"):
        lc.ChainSpec.from_json("{")


def test_motion_to_chains_matches_scipy_rotvec(bvh07):
    spec = lc.load_chain_spec("cmu_bvh")
    data = lc.motion_to_chains(bvh07, spec)
    t = bvh07.n_frames
    assert [c.shape for c in data.chains] == [(t, 12), (t, 12), (t, 18), (t, 12), (t, 12)]
    sk = bvh07.skeleton
    # Joint-major columns; equal to scipy's rotation vector up to the 2 pi k continuity shift.
    for (_, joints), arr in zip(spec.chains, data.chains):
        for k, name in enumerate(joints):
            ref = Rotation.from_matrix(bvh07.rotations[:, sk.index(name)])
            got = Rotation.from_rotvec(arr[:, 3 * k : 3 * k + 3])
            assert (ref.inv() * got).magnitude().max() < 1e-9
    np.testing.assert_allclose(data.pelvis_position, bvh07.root_positions * sk.metres_per_unit)
    np.testing.assert_array_equal(data.lower_neck, data.chains[2][:, 9:12])  # Neck is the 4th trunk joint
    assert np.shares_memory(data.lower_neck, data.chains[2])
    # Continuity: no frame-to-frame jumps near 2 pi (a 120 Hz walk moves < 0.5 rad per frame).
    for arr in data.chains + (data.pelvis_rotation,):
        assert np.abs(np.diff(arr[1:], axis=0)).max() < 0.5  # frame 0 is the added T-pose
    assert data.frame_time == bvh07.frame_time


def test_round_trip_and_other_persons_skeleton(cmu_dir, amc07):
    spec = lc.load_chain_spec("cmu_asf")
    data = lc.motion_to_chains(amc07, spec)
    back = lc.chains_to_motion(data, spec, amc07.skeleton)
    sk = amc07.skeleton
    kept = [sk.index(j) for j in spec.kept_joints]
    np.testing.assert_allclose(back.rotations[:, kept], amc07.rotations[:, kept], atol=1e-10)
    # Dropped joints: identity (CMU's hip joints have no DOF, so the legs are unchanged).
    np.testing.assert_allclose(back.rotations[:, sk.index("lhand")], np.broadcast_to(np.eye(3), (data.n_frames, 3, 3)))
    legs = [sk.index(j) for j in dict(spec.chains)["left_leg"] + dict(spec.chains)["right_leg"]]
    np.testing.assert_allclose(back.positions()[:, legs], amc07.positions()[:, legs], atol=1e-9)
    # Subject 16's skeleton drives the same angles; the pelvis follows the same path in metres.
    sk16 = lio.read_asf(cmu_dir / "16" / "16.asf")[0]
    other = lc.chains_to_motion(data, spec, sk16)
    np.testing.assert_allclose(other.root_positions * sk16.metres_per_unit, data.pelvis_position, atol=1e-12)
    np.testing.assert_allclose(lc.motion_to_chains(other, spec).chains[0], data.chains[0], atol=1e-10)


@pytest.mark.user_input
def test_chains_to_motion_checks_widths(amc07):
    spec = lc.load_chain_spec("cmu_asf")
    data = lc.motion_to_chains(amc07, spec)
    bad = lc.ChainData(data.pelvis_position, data.pelvis_rotation, (data.chains[0][:, :9],) + data.chains[1:], data.lower_neck, data.frame_time)
    with pytest.raises(ValueError, match="left_leg"):
        lc.chains_to_motion(bad, spec, amc07.skeleton)
    with pytest.raises(ValueError, match="lacks"):
        lc.chains_to_motion(data, lc.load_chain_spec("cmu_bvh"), amc07.skeleton)
    assert locojax.locomotion.chains is lc and locojax.io is lio
