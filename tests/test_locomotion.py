"""The locomotion model: cascade, persistence, synthesis, identification, bad input.

Independent references: the five chain blocks simulated one by one (``Block.run``) for
the block-matrix cascade, numpy eigenvalues for its spectral radius, the BVH text parsed
by hand and by ``pybvh`` for the written file, ``distances_to_path`` geometry for the root
path, and a mean-predictor baseline computed here with numpy for the VAF.

Cost: the pretrained model is used wherever identification is not under test; one
session-scoped identification (heading preset, 3 subject-07 trials) serves the rest, and
one more on the same trials with ``upright=True``. The straight-walk tilt is checked on
joint positions computed from the written BVH by ../shared/tools/walkcheck.py (its own
reader and forward kinematics).
"""

import dataclasses
import json
import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import locojax.locomotion as loco
from locojax.locomotion import chains as lchains
from locojax.io import Motion, read_amc, read_bvh, write_bvh
from locojax.locomotion import CHAIN_NAMES, Block

PATH_SPEC = "line 3; arc 1.5 90; line 2"
TRAIN = ("07_01", "07_02", "07_03")
HELD_OUT = "07_06"


@pytest.fixture(scope="module")
def pretrained():
    return loco.load_pretrained()


@pytest.fixture(scope="module")
def walk_path(pretrained):
    return loco.path_from_spec(
        PATH_SPEC, speed=float(pretrained.walking_speed), fps=pretrained.fps, height=float(pretrained.pelvis_height)
    )


@pytest.fixture(scope="module")
def walk(pretrained, walk_path):
    return loco.synthesize(pretrained, walk_path)


@pytest.fixture(scope="session")
def amc07(cmu_dir):
    d = cmu_dir / "07"
    return {t: read_amc(d / f"{t}.amc", d / "07.asf") for t in TRAIN + (HELD_OUT,)}


@pytest.fixture(scope="session")
def identified(amc07):
    """The one identification of the session (heading preset, 3 trials)."""
    return loco.identify_locomotion([amc07[t] for t in TRAIN], preset="heading")


def _metres(motion):
    return np.asarray(motion.root_positions) * motion.skeleton.metres_per_unit


def _parse_bvh(path):
    """Independent minimal BVH reader: (frames, frame_time, root xyz per frame, n_channels)."""
    lines = path.read_text().splitlines()
    i = lines.index("MOTION")
    n_channels = sum(int(ln.split()[1]) for ln in lines[:i] if ln.strip().startswith("CHANNELS"))
    root_ch = next(ln.split()[2:] for ln in lines[:i] if ln.strip().startswith("CHANNELS"))
    frames = int(lines[i + 1].split(":")[1])
    frame_time = float(lines[i + 2].split(":")[1])
    data = np.array([[float(x) for x in ln.split()] for ln in lines[i + 3 :] if ln.strip()])
    cols = [root_ch.index(a + "position") for a in "XYZ"]
    return frames, frame_time, data[:, cols], n_channels, data


# ----------------------------------------------------------------------------- cascade


def _separately(model_chains, neck, preset, w, x0s):
    """Reference: S1..S3 on their columns of w, the arms on [trunk lower neck; phase]."""
    outs = []
    for k in range(3):
        cols = list(loco._features.chain_columns(preset, k))
        outs.append(model_chains[k].run(w[:, cols], x0s[k]))
    neck_out = outs[2][:, neck[0] : neck[1]]
    nf = preset.n_features
    for k in (3, 4):
        parts = []
        if preset.pelvis_inputs[k]:
            parts.append(neck_out)
        if preset.phase_inputs[k]:
            parts.append(w[:, 3 : 3 + nf])
        outs.append(model_chains[k].run(jnp.concatenate(parts, axis=1), x0s[k]))
    return outs


def _random_block(rng, n, m, p, rho):
    A = rng.standard_normal((n, n))
    A *= rho / np.max(np.abs(np.linalg.eigvals(A)))
    mats = [A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m))]
    from locojax import StateSpace

    return Block(
        StateSpace(*(jnp.asarray(x) for x in mats)),
        jnp.asarray(rng.standard_normal(m)),
        jnp.asarray(rng.uniform(0.5, 2.0, m)),
        jnp.asarray(rng.standard_normal(p)),
        jnp.asarray(rng.standard_normal(n)),
    )


def _cascade_case(request, pretrained):
    if request == "pretrained":
        return pretrained.chains, pretrained.neck_columns, pretrained.preset
    # the paper's structure with random blocks: S1..S3 on the pelvis exp-map (3), arms on the neck (3)
    rng = np.random.default_rng(0)
    preset = loco.PRESETS["paper"]
    # one shape for all five (n=4, m=3, p=12): one compilation of simulate serves them all
    radii = [0.5, 0.9, 0.7, 0.95, 0.3]
    blocks = tuple(_random_block(rng, 4, 3, 12, r) for r in radii)
    return blocks, (9, 12), preset


@pytest.mark.parametrize("case", ["pretrained", "random_paper"])
def test_chain_cascade_equals_blocks_simulated_separately(case, pretrained):
    blocks, neck, preset = _cascade_case(case, pretrained)
    width = 3 + preset.n_features
    rng = np.random.default_rng(1)
    T = 200
    w = jnp.asarray(rng.standard_normal((T, width)))
    x0s = [jnp.asarray(rng.standard_normal(b.model.nstates)) for b in blocks]
    ref = _separately(blocks, neck, preset, w, x0s)

    cascade = loco.chain_cascade(blocks, neck, preset, width)
    from locojax import simulate

    y = simulate(cascade, jnp.concatenate([w, jnp.ones((T, 1))], axis=1), jnp.concatenate(x0s))
    p = np.cumsum([0] + [b.model.noutputs for b in blocks])
    assert y.shape == (T, p[-1])
    for k in range(5):
        np.testing.assert_allclose(y[:, p[k] : p[k + 1]], ref[k], rtol=1e-9, atol=1e-9, err_msg=CHAIN_NAMES[k])

    rho = np.max(np.abs(np.linalg.eigvals(np.asarray(cascade.A))))
    rho_blocks = max(np.max(np.abs(np.linalg.eigvals(np.asarray(b.model.A)))) for b in blocks)
    assert rho == pytest.approx(rho_blocks, rel=1e-9)


@pytest.mark.parametrize("speed, turn", [(0.8, 0.0), (1.6, 0.0), (1.2, 0.5)])
def test_periodic_state_is_where_a_long_walk_settles(pretrained, speed, turn):
    """`periodic_state` against brute force: the joint system of PS and the chains driven
    for 60 s at a constant pace from the zero state has forgotten its start (spectral
    radius <= 0.99) and sits at the periodic state of its last frame's phase; also the
    same in NumPy (float64, host) and JAX, jitted."""
    from locojax.locomotion._synthesis import _with_one, periodic_state, ps_cascade

    m, fps = pretrained, pretrained.fps
    T = int(60 * fps)
    gait = m.gait.on_host()
    phase = gait.generate_phase(np.full(T + 1, speed), fps)
    w = _with_one(np.asarray(loco._features.path_features(m.preset, phase, np.full(T + 1, speed), np.full(T + 1, turn))))
    joint = ps_cascade(m, m.preset.n_features, host=True)
    A, B = np.asarray(joint.A), np.asarray(joint.B)
    x = np.zeros(A.shape[0])
    for t in range(T):
        x = A @ x + B @ w[t]
    ref = periodic_state(m, gait, A, B, phase[T], speed, turn)
    assert isinstance(ref, np.ndarray) and ref.dtype == np.float64
    np.testing.assert_allclose(ref, x, rtol=1e-8, atol=1e-8 * np.abs(x).max())
    on_device = jax.jit(lambda p, v, r: periodic_state(m, m.gait, joint.A, joint.B, p, v, r))
    np.testing.assert_allclose(np.asarray(on_device(phase[T], speed, turn)), ref, rtol=1e-9, atol=1e-9 * np.abs(x).max())


def test_artificial_walk_starts_mid_stride(pretrained):
    """Started at the periodic state, a straight walk at constant speed repeats itself
    stride after stride from its first frame: no start-up transient in any joint."""
    m, v = pretrained, 1.6
    path = loco.path_from_spec("line 20", speed=v, fps=m.fps, height=float(m.pelvis_height))
    _, _, pelvis_R, outs = loco._synthesis.drive(m, path, None, m.fps)
    y = np.concatenate([pelvis_R.reshape(len(path), -1)] + list(outs), axis=1)
    period = m.fps / float(m.gait.stride_frequency(v))
    strides = 8  # the frame shift nearest to whole strides
    shift = int(round(strides * period))
    residual = abs(shift - strides * period) / period  # of a stride, from rounding the shift
    d = np.abs(y[:-shift] - y[shift:]).max(axis=1)
    # the first quarter second repeats as well as a late one (a stored initial state from
    # a training trial left up to 50 degrees there)
    assert residual < 0.05
    assert d[: int(0.25 * m.fps)].max() < 1.2 * d[int(3 * m.fps) : int(4 * m.fps)].max() + 1e-6
    assert np.degrees(d.max()) < 2.0


# ----------------------------------------------------------------------------- persistence


def test_save_load_round_trip_reproduces_synthesis(tmp_path, pretrained, walk_path, walk):
    f = tmp_path / "m.model"
    pretrained.save(f)
    again = loco.LocomotionModel.load(f)
    assert again.preset == pretrained.preset and again.spec == pretrained.spec
    assert again.frame_time == pretrained.frame_time
    assert again.skeleton.names == pretrained.skeleton.names
    np.testing.assert_array_equal(again.skeleton.offsets, pretrained.skeleton.offsets)
    m2 = loco.synthesize(again, walk_path)
    np.testing.assert_array_equal(m2.rotations, walk.rotations)
    np.testing.assert_array_equal(m2.translations, walk.translations)
    assert list(tmp_path.iterdir()) == [f]  # atomic write: no temporary left


def _bad_files(tmp_path, cmu_dir):
    good = tmp_path / "good.model"
    loco.load_pretrained().save(good)
    raw = good.read_bytes()
    magic, header, rest = raw.split(b"\n", 2)
    future = json.loads(header)
    future["format_version"] = 99
    cases = {
        "random": (np.random.default_rng(0).bytes(4096), "not a locojax locomotion model"),
        "bvh": ((cmu_dir / "bvh" / "07_01.bvh").read_bytes(), "not a locojax locomotion model"),
        "empty": (b"", "not a locojax locomotion model"),
        "truncated": (raw[: len(raw) // 2], "truncated"),
        "header_only": (magic + b"\n" + header + b"\n", "truncated"),
        "bad_header": (magic + b"\n{not json\n" + rest, "corrupt model header"),
        "future": (magic + b"\n" + json.dumps(future).encode() + b"\n" + rest, "newer than this locojax"),
    }
    return cases


@pytest.mark.user_input
@pytest.mark.parametrize("name", ["random", "bvh", "empty", "truncated", "header_only", "bad_header", "future"])
def test_load_rejects_non_model_files(tmp_path, cmu_dir, name):
    data, words = _bad_files(tmp_path, cmu_dir)[name]
    f = tmp_path / f"{name}.model"
    f.write_bytes(data)
    with pytest.raises(ValueError, match=words) as info:
        loco.LocomotionModel.load(f)
    assert str(f) in str(info.value)  # names the file
    if name == "future":
        assert "upgrade" in str(info.value)


# ----------------------------------------------------------------------------- synthesis


def _check_follows(root, path, length):
    assert np.all(np.isfinite(root))
    err = loco.path_error(root, path)
    assert err < 0.05 * length, (err, length)
    # and it gets to the end: the last root sample is near the path's end, not stuck at the start
    assert np.linalg.norm(root[-1, [0, 2]] - path[-1, [0, 2]]) < 0.05 * length
    return err


def test_synthesis_follows_the_path(pretrained, walk_path, walk):
    assert pretrained.is_stable()
    length = loco.path_length(walk_path)
    assert length == pytest.approx(3 + 1.5 * math.pi / 2 + 2, rel=0.01)
    assert walk.n_frames == walk_path.shape[0] and walk.frame_time == pretrained.frame_time
    assert np.all(np.isfinite(walk.rotations)) and np.all(np.isfinite(walk.translations))
    root = _metres(walk)
    _check_follows(root, walk_path, length)
    # heights: the pelvis sways about the model's pelvis height, the walk is not flat
    assert abs(root[:, 1].mean() - float(pretrained.pelvis_height)) < 0.05
    assert np.ptp(walk.rotations[:, pretrained.skeleton.index("lfemur")].reshape(-1, 9), axis=0).max() > 0.2


def _toe_stride_frequency(motion, heading_from):
    """Stride frequency (Hz) from the toes' separation along the path (independent of the
    model's own phase): the dominant frequency in 0.4-1.6 Hz, zero-padded FFT."""
    sk = motion.skeleton
    pos = motion.positions() * sk.metres_per_unit
    sep = pos[:, sk.index("ltoes"), [0, 2]] - pos[:, sk.index("rtoes"), [0, 2]]
    d = np.gradient(heading_from[:, [0, 2]], axis=0)
    lead = np.sum(sep * d / np.linalg.norm(d, axis=1, keepdims=True), axis=1)
    spec = np.abs(np.fft.rfft((lead - lead.mean()) * np.hanning(len(lead)), 1 << 16))
    f = np.fft.rfftfreq(1 << 16, motion.frame_time)
    band = (f > 0.4) & (f < 1.6)
    return f[band][spec[band].argmax()]


def test_long_walk_keeps_stepping_at_the_cadence_law(pretrained):
    """60 s along a line: the toes step in the last 10 s as in the first, at the rate the
    model's cadence law gives for the speed (the stride modes are on the unit circle)."""
    v = 1.2
    path = loco.path_from_spec("line 72", speed=v, fps=pretrained.fps, height=float(pretrained.pelvis_height))
    walk = loco.synthesize(pretrained, path, cleanup=False)
    n = int(10 * pretrained.fps)
    first = _toe_stride_frequency(walk.select_frames(slice(0, n)), path[:n])
    last = _toe_stride_frequency(walk.select_frames(slice(-n, None)), path[-n:])
    law = float(pretrained.gait.stride_frequency(v))
    assert first == pytest.approx(law, rel=0.03) and last == pytest.approx(first, rel=0.03)
    root = _metres(walk)
    assert root[-n:, 1].std() > 0.5 * root[:n, 1].std() > 0.002  # the bob does not die out


def test_cleanup_plants_the_feet_and_keeps_the_bones(pretrained, walk_path):
    raw = loco.synthesize(pretrained, walk_path, cleanup=False)
    clean = loco.synthesize(pretrained, walk_path)
    assert loco.foot_skate(clean) < 0.6 * loco.foot_skate(raw)
    # bone lengths: distances between every joint and its parent, from forward kinematics
    sk = clean.skeleton
    for m in (raw, clean):
        p = m.positions()
        for j in range(1, sk.n_joints):
            d = np.linalg.norm(p[:, j] - p[:, sk.parents[j]], axis=1)
            np.testing.assert_allclose(d, np.linalg.norm(sk.offsets[j]), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("fps", [None, 30.0])
def test_written_bvh_has_the_frames_and_time_asked_for(tmp_path, pretrained, walk_path, fps):
    motion = loco.synthesize(pretrained, walk_path, fps=fps)
    f = tmp_path / "walk.bvh"
    write_bvh(f, motion)
    want_dt = pretrained.frame_time if fps is None else 1 / fps
    duration = (walk_path.shape[0] - 1) * pretrained.frame_time
    want_n = walk_path.shape[0] if fps is None else int(math.floor(duration * fps + 1e-9)) + 1
    frames, dt, root, n_channels, data = _parse_bvh(f)
    assert frames == want_n == data.shape[0]
    assert dt == pytest.approx(want_dt, rel=1e-12)
    assert data.shape[1] == n_channels
    assert np.all(np.isfinite(data))
    _check_follows(root * pretrained.skeleton.metres_per_unit, walk_path, loco.path_length(walk_path))


def test_written_bvh_opens_in_pybvh(tmp_path, pretrained, walk_path, walk):
    import pybvh

    f = tmp_path / "walk.bvh"
    write_bvh(f, walk)
    ref = pybvh.read_bvh_file(f, world_up="+y")
    assert ref.frame_count == walk.n_frames
    assert ref.frame_time == pytest.approx(walk.frame_time)
    np.testing.assert_allclose(np.asarray(ref.root_pos), walk.root_positions, atol=1e-5)


def test_synthesis_under_strict_rank_promotion(pretrained):
    path = loco.line_path(1.0, fps=pretrained.fps, height=float(pretrained.pelvis_height))
    with jax.numpy_rank_promotion("raise"):
        motion = loco.synthesize(pretrained, path)
    assert np.all(np.isfinite(motion.rotations))


def test_real_path_synthesis_paper_example_2(cmu_dir, pretrained):
    other = read_amc(cmu_dir / "16" / "16_15.amc", cmu_dir / "16" / "16.asf")
    path = loco.real_path_from_motion(other, target_height=float(pretrained.pelvis_height))
    assert abs(path[:, 1].mean() - float(pretrained.pelvis_height)) < 1e-9  # rescaled to our pelvis height
    motion = loco.synthesize(pretrained, path, real=True, cleanup=False)
    assert motion.n_frames == path.shape[0]
    assert np.all(np.isfinite(motion.rotations))
    root = _metres(motion)
    # driven by the real path, the root *is* that path (zig-zag included)
    np.testing.assert_allclose(root, path, atol=1e-9)
    # the foot-plant clean-up moves the root only within its bounds (lower, and aside)
    opts = loco.FootplantOptions()
    cleaned = _metres(loco.synthesize(pretrained, path, real=True))
    assert np.all(cleaned[:, 1] <= path[:, 1] + 1e-9)
    assert np.abs(cleaned - path).max() <= opts.max_root_drop + opts.max_root_shift + 1e-9
    _check_follows(root, path, loco.path_length(path))
    # the character moves its legs: left femur rotation varies over the walk
    femur = motion.rotations[:, pretrained.skeleton.index("lfemur")].reshape(-1, 9)
    assert np.ptp(femur, axis=0).max() > 0.2


# ----------------------------------------------------------------------------- identification


def test_identified_model_is_stable(identified):
    r = identified.spectral_radii()
    for k in ("PS",) + CHAIN_NAMES:
        assert r[k] < 1.0, (k, r[k])
    # independent check of the reported radii
    for name, b in zip(CHAIN_NAMES, identified.chains):
        assert r[name] == pytest.approx(np.max(np.abs(np.linalg.eigvals(np.asarray(b.model.A)))), rel=1e-9)
    assert identified.is_stable()
    assert identified.preset.name == "heading" and identified.frame_time == pytest.approx(1 / 120)
    assert 0.6 < float(identified.walking_speed) < 2.0 and 0.7 < float(identified.pelvis_height) < 1.2


def test_evaluate_held_out(identified, amc07):
    held = amc07[HELD_OUT]
    res = loco.evaluate(identified, [held])
    d = json.loads(json.dumps(res.to_dict()))  # plain JSON
    assert {"mean_vaf", "chains", "stable", "foot_skate", "foot_skate_recorded", "path_error", "trials"} <= set(d)
    assert d["trials"][0]["vaf"] == res.trials[0].vaf
    assert set(res.chains) == set(CHAIN_NAMES)
    values = [res.mean_vaf, res.foot_skate, res.foot_skate_recorded, res.path_error, *res.chains.values()]
    assert all(math.isfinite(v) for v in values)
    assert res.stable is True
    assert res.mean_vaf == pytest.approx(np.mean(list(res.chains.values())))
    assert 0 <= res.foot_skate <= 1 and 0 <= res.foot_skate_recorded <= 1
    assert 0 <= res.path_error < 0.2
    # Baseline, computed here from public functions: the static regression of each
    # chain's joint angles on [1, cos k phi, sin k phi], k = 1..3, with phi the stride
    # phase of the pelvis's lateral sway, fitted on the training trials (the best map
    # from the stride phase alone to a pose, no dynamics). Measured: 80.6, 86.1, 73.2,
    # 81.2, 67.3 % against the model's 92.4, 92.7, 77.9, 85.3, 75.3 %.
    def stride_harmonics(motion):
        data = lchains.motion_to_chains(motion, identified.spec)
        fps = 1.0 / data.frame_time
        full = np.asarray(data.pelvis_position)
        main, _ = loco.split_path(full, fps)
        sway = np.asarray(loco.path_to_heading_frame(full, fps, loco.heading_from_path(main)))[:, 1]
        phase = loco.gait_phase(sway, fps)
        F = np.concatenate([np.ones((len(sway), 1)), np.asarray(loco.phase_features(phase, 3))], axis=1)
        return F, [np.asarray(c) for c in data.chains]

    train = [stride_harmonics(amc07[t]) for t in TRAIN]
    F, chains = stride_harmonics(held)
    n_fit = 60
    base = []
    for k in range(5):
        coef = np.linalg.lstsq(np.concatenate([f for f, _ in train]), np.concatenate([c[k] for _, c in train]), rcond=None)[0]
        base.append(loco.chain_vaf(chains[k][n_fit:], (F @ coef)[n_fit:]))
    for k, name in enumerate(CHAIN_NAMES):
        assert res.chains[name] > base[k], (name, res.chains[name], base[k])
    assert res.mean_vaf > np.mean(base) + 3.0


@pytest.fixture(scope="module")
def identified_upright(amc07):
    """The same identification as ``identified``, with the straight-walk tilt removed."""
    return loco.identify_locomotion([amc07[t] for t in TRAIN], preset="heading", upright=True)


def _bvh_straight_tilt(walkcheck, tmp_path, motion):
    """Mean lateral tilt (deg, + left) of root -> lower neck of a walk along +z, from the
    joint positions walkcheck computes from the written BVH (atan of the mean tangent,
    the lean's definition)."""
    f = tmp_path / "straight.bvh"
    write_bvh(f, motion, precision=9)
    joints, data, _ = walkcheck.read_bvh(str(f))
    pos = walkcheck.bvh_positions(joints, data)
    names = [j["name"] for j in joints]
    up = pos[:, names.index("lowerneck")] - pos[:, 0]
    return math.degrees(math.atan(np.mean(up[:, 0] / up[:, 1])))  # heading +z: the left is +x


def test_upright_identification_walks_straight_upright(tmp_path, identified, identified_upright, walkcheck):
    m0, m1 = identified, identified_upright
    v = float(m0.walking_speed)
    line = loco.path_from_spec(f"line {10 * v}", speed=v, fps=m0.fps, height=float(m0.pelvis_height))
    assert np.allclose(np.diff(line[:, [0, 1]], axis=0), 0.0)  # straight along +z
    before = _bvh_straight_tilt(walkcheck, tmp_path, loco.synthesize(m0, line))
    after = _bvh_straight_tilt(walkcheck, tmp_path, loco.synthesize(m1, line))
    bare = _bvh_straight_tilt(walkcheck, tmp_path, loco.synthesize(m1, line, cleanup=False))
    # subject 07 walks tilted (4.72 deg to the left, measured); upright, the walk stands
    # within 0.01 deg of vertical without the foot-plant clean-up (make_upright's
    # tolerance is 0.001 deg; the BVH's 9 decimals add nothing visible), and within
    # 0.05 deg with it (the clean-up moves the root slightly; measured 0.0003 deg both ways)
    assert abs(before) > 2.0
    assert abs(bare) < 0.01, bare
    assert abs(after) < 0.05, after
    assert m0.upright is None
    u = m1.upright
    assert u.joint == "lowerback" and u.axis == 2  # the ASF lowerback's z axis tilts sideways
    assert u.tilt == pytest.approx(loco.model_straight_tilt(m0), abs=1e-12)
    assert u.tilt == pytest.approx(before, abs=0.1)  # clean-up on and off, BVH and library FK
    # the turn is about the tilt's size: the tilt follows lowerback z at about -1 deg per deg
    assert 0.5 < u.degrees / u.tilt < 1.5


def test_upright_changes_one_constant_only(identified, identified_upright):
    m0, m1 = identified, identified_upright
    # every array of the model is as identified, but one entry of the trunk's output mean
    leaves0, leaves1 = jax.tree_util.tree_leaves(m0), jax.tree_util.tree_leaves(m1)
    assert len(leaves0) == len(leaves1)
    changed = [k for k, (a, b) in enumerate(zip(leaves0, leaves1)) if not np.array_equal(np.asarray(a), np.asarray(b))]
    assert len(changed) == 1
    d = np.asarray(m1.chains[2].y_mean) - np.asarray(m0.chains[2].y_mean)
    assert np.count_nonzero(d) == 1 and d[2] == pytest.approx(math.radians(m1.upright.degrees), rel=1e-12)
    # so synthesis differs in the lowerback's rotation alone: every other joint's local
    # rotation and the root path are bit for bit the same
    path = loco.path_from_spec(PATH_SPEC, speed=float(m0.walking_speed), fps=m0.fps, height=float(m0.pelvis_height))
    w0, w1 = (loco.synthesize(m, path, cleanup=False) for m in (m0, m1))
    lb = w0.skeleton.index("lowerback")
    others = [j for j in range(len(w0.skeleton.names)) if j != lb]
    np.testing.assert_array_equal(w0.translations, w1.translations)
    np.testing.assert_array_equal(w0.rotations[:, others], w1.rotations[:, others])
    # the lowerback's rotation differs by about the same angle in every frame
    rel = np.einsum("tji,tjk->tik", w0.rotations[:, lb], w1.rotations[:, lb])
    angle = np.degrees(np.arccos(np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert np.all(np.abs(angle - abs(m1.upright.degrees)) < 0.05 * abs(m1.upright.degrees))


def test_upright_keeps_the_held_out_vaf(identified, identified_upright, amc07):
    # A constant on one output channel leaves the variance of its error as it was; the
    # VAF moves only through the initial states fitted to the first 0.5 s (which take up
    # part of the offset and let it decay over the trial). Tolerance: 0.5 points on the
    # trunk and 0.2 on the mean (the subject-16 folds moved by at most 0.1).
    held = amc07[HELD_OUT]
    r0, r1 = (loco.evaluate(m, [held]) for m in (identified, identified_upright))
    assert r1.chains["S3"] == pytest.approx(r0.chains["S3"], abs=0.5)
    for k in ("S1", "S2"):  # the legs do not see the trunk at all
        assert r1.chains[k] == pytest.approx(r0.chains[k], abs=1e-9)
    assert r1.mean_vaf == pytest.approx(r0.mean_vaf, abs=0.2)


def test_upright_model_round_trips_and_old_files_load(tmp_path, identified_upright):
    m = identified_upright
    f = tmp_path / "m.model"
    m.save(f)
    again = loco.LocomotionModel.load(f)
    assert again.upright == m.upright
    for a, b in zip(jax.tree_util.tree_leaves(again), jax.tree_util.tree_leaves(m)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # a file from before the record existed (no "upright" in the header) loads as it
    # was saved, with upright None; a model without the record writes no key
    magic, header, data = f.read_bytes().split(b"\n", 2)
    h = json.loads(header)
    assert h["upright"] == dataclasses.asdict(m.upright)
    del h["upright"]
    old = tmp_path / "old.model"
    old.write_bytes(magic + b"\n" + json.dumps(h).encode() + b"\n" + data)
    loaded = loco.LocomotionModel.load(old)
    assert loaded.upright is None
    np.testing.assert_array_equal(np.asarray(loaded.chains[2].y_mean), np.asarray(m.chains[2].y_mean))
    plain = tmp_path / "plain.model"
    dataclasses.replace(m, upright=None).save(plain)
    assert "upright" not in json.loads(plain.read_bytes().split(b"\n", 2)[1])


@pytest.mark.user_input
def test_corrupt_upright_record_is_refused(tmp_path, identified_upright):
    f = tmp_path / "m.model"
    identified_upright.save(f)
    magic, header, data = f.read_bytes().split(b"\n", 2)
    h = json.loads(header)
    h["upright"] = {"joint": "lowerback"}
    f.write_bytes(magic + b"\n" + json.dumps(h).encode() + b"\n" + data)
    with pytest.raises(ValueError, match=r"m\.model: corrupt model header \(upright"):
        loco.LocomotionModel.load(f)


@pytest.mark.user_input
def test_make_upright_refuses_a_trunk_that_does_not_tilt(monkeypatch, pretrained):
    from locojax.locomotion import _upright

    monkeypatch.setattr(_upright, "model_straight_tilt", lambda model, speed=None: 0.5)  # no response
    with pytest.raises(ValueError, match="make_upright: turning lowerback tilts the walker by at most 0 deg"):
        loco.make_upright(dataclasses.replace(pretrained, upright=None))


def test_make_upright_twice_changes_nothing_more(identified_upright):
    m = identified_upright
    again = loco.make_upright(m)
    assert again.upright.tilt == m.upright.tilt and again.upright.axis == m.upright.axis
    assert again.upright.degrees == pytest.approx(m.upright.degrees, abs=2e-3)
    assert abs(loco.model_straight_tilt(again)) < 1e-3


def test_pretrained_model_is_upright_and_leans_into_both_turns(tmp_path, pretrained, walkcheck):
    # The shipped model is identified with upright=True (README, "Data"): it walks a
    # straight line upright at slow, normal and fast speeds (as identified it tilted
    # +0.14, -1.02, -2.23 deg at 0.8, 1.2, 1.6 m/s), and the S-curve of benchmarks/gait.py
    # leans into both turns by 1-6 deg at each of them (measured 1.33 / 1.19, 1.74 / 1.55,
    # 2.73 / 2.63 deg; 0.70 / 2.59 at 1.2 m/s as identified), read back from the BVH by
    # walkcheck.
    m = pretrained
    assert m.upright is not None and m.upright.joint == "lowerback"
    assert m.upright.degrees_per_speed != 0.0  # the gait preset's trunk is driven by speed
    h = float(m.pelvis_height)
    for v in (0.8, 1.2, 1.6):
        line = loco.path_from_spec(f"line {10 * v}", speed=v, fps=m.fps, height=h)
        assert abs(_bvh_straight_tilt(walkcheck, tmp_path, loco.synthesize(m, line))) < 0.1, v
        curve = loco.path_from_spec("line 2; arc 2 120; line 2; arc 2 -120; line 2", speed=v, fps=m.fps, height=h)
        f = tmp_path / "s_curve.bvh"
        write_bvh(f, loco.synthesize(m, curve))
        ref = walkcheck.measure(str(f))
        assert 1.0 <= ref["lean_left_turns"] <= 6.0 and 1.0 <= ref["lean_right_turns"] <= 6.0, (v, ref)
        assert abs(ref["lean_left_turns"] - ref["lean_right_turns"]) < 0.5, (v, ref)


def test_identified_model_synthesises_along_a_path(identified):
    path = loco.path_from_spec(
        PATH_SPEC, speed=float(identified.walking_speed), fps=identified.fps, height=float(identified.pelvis_height)
    )
    motion = loco.synthesize(identified, path)
    _check_follows(_metres(motion), path, loco.path_length(path))


def test_inputs_the_trials_do_not_excite_are_left_out(amc07, tmp_path):
    """One straight walk at one speed teaches nothing about speed or turning: the model
    is identified without those inputs (and without the zig-zag's speed modulation), and
    walks other speeds and turns with its own gait. With them, fitted to noise and
    normalised by its tiny spread, a one-trial model leaned tens of degrees into a turn."""
    with pytest.warns(
        UserWarning,
        match=r"speeds only 1\.\d\d-1\.\d\d m/s and turn rates only up to 0\.\d\d rad/s.*identified without the "
        r"speed inputs and the zig-zag's speed modulation and the turning input",
    ) as caught:
        m = loco.identify_locomotion([amc07[HELD_OUT]])
    assert not any("tilted" in str(w.message) for w in caught)  # a steady walk's model
    assert m.variation is not None  # fitted on the walk's straight frames
    H = m.preset.harmonics
    assert m.preset.name == "gait" and not m.preset.speed_inputs and not m.preset.turning
    assert m.preset.n_features == 2 * H and m.chains[0].u_mean.shape == (2 * H,)
    W = np.asarray(m.gait.zigzag)
    assert np.all(W[:, 1] == 0) and np.all(W[:, 2 + 2 * H :] == 0) and np.all(W[:, 2 : 2 + 2 * H] != 0)
    m.save(tmp_path / "one.model")
    assert loco.LocomotionModel.load(tmp_path / "one.model").preset == m.preset

    v0 = float(m.walking_speed)
    h = float(m.pelvis_height)

    def stats(spec, v):
        path = loco.path_from_spec(spec, speed=v, fps=m.fps, height=h)
        return loco.gait_statistics(loco.synthesize(m, path, cleanup=False), main_path=path)

    own = stats("line 6", v0)
    lo, hi = m.gait.allowed_speeds()
    for v in (1.01 * lo, 0.99 * hi):
        s = stats("line 6", v)
        assert s.bob < 1.5 * own.bob and s.sway < 1.5 * own.sway, (v, s.bob, s.sway, own.bob, own.sway)
    # lean into the turns: only the walker's own straight-walk tilt (positive = left)
    tilt = loco.model_straight_tilt(m)
    turns = stats("line 2; arc 2 120; line 2; arc 2 -120; line 2", v0)
    assert abs(turns.lean_left_turns - tilt) < 2.0 and abs(turns.lean_right_turns + tilt) < 2.0, (tilt, turns)


@pytest.mark.skipif(
    os.environ.get("LOCOJAX_SLOW_TESTS") != "1",
    reason="a second cold identification (paper preset) costs ~100 s of compilation; set LOCOJAX_SLOW_TESTS=1",
)
def test_paper_preset_identifies(amc07, cmu_dir):
    # horizon 30 needs > 900 Hankel columns: 3 trials are too short, 4 are enough
    extra = read_amc(cmu_dir / "07" / "07_07.amc", cmu_dir / "07" / "07.asf")
    model = loco.identify_locomotion([amc07[t] for t in TRAIN] + [extra], preset="paper")
    assert model.is_stable()
    assert [b.model.nstates for b in model.chains] == list(loco.PRESETS["paper"].orders[1:6])
    res = loco.evaluate(model, [amc07[HELD_OUT]])
    assert math.isfinite(res.mean_vaf) and res.mean_vaf > 0


# ----------------------------------------------------------------------------- bad input


@pytest.mark.user_input
def test_bvh_trial_with_other_naming_is_a_layout_error(cmu_dir, pretrained):
    bvh = read_bvh(cmu_dir / "bvh" / "07_01.bvh")
    with pytest.raises(ValueError) as info:
        loco.evaluate(pretrained, [bvh])
    assert "trial 0" in str(info.value)


@pytest.mark.user_input
def test_bvh_trial_with_other_naming_names_the_layout(cmu_dir, pretrained):
    bvh = read_bvh(cmu_dir / "bvh" / "07_01.bvh")
    with pytest.raises(ValueError, match="does not fit chain spec 'cmu_asf'"):
        loco.evaluate(pretrained, [bvh])


@pytest.mark.user_input
def test_bvh_frame_time_rounding_is_accepted(amc07):
    m = amc07[TRAIN[0]]
    rounded = Motion(m.skeleton, 0.0083333, m.rotations, m.translations)
    with pytest.raises(ValueError, match="too short|needs more than"):
        # frame time must pass; the (deliberately) too-short trial is what fails
        loco.evaluate(loco.load_pretrained(), [rounded.select_frames(slice(0, 20))])


@pytest.mark.user_input
def test_synthesize_rejects_bad_paths(pretrained, walk_path):
    bad = walk_path.copy()
    bad[10, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        loco.synthesize(pretrained, bad)
    with pytest.raises(ValueError, match=r"\(time, 3\)"):
        loco.synthesize(pretrained, walk_path[:, [0, 2]])
    with pytest.raises(ValueError, match="at least 4"):
        loco.synthesize(pretrained, walk_path[:2])
    with pytest.raises(ValueError, match="fps"):
        loco.synthesize(pretrained, walk_path, fps=-5)
    with pytest.raises(ValueError, match="batch, time, 3"):
        loco.synthesize_batch(pretrained, walk_path)


@pytest.mark.user_input
def test_evaluate_rejects_short_and_empty(pretrained, amc07):
    with pytest.raises(ValueError, match="at least one trial"):
        loco.evaluate(pretrained, [])
    short = amc07[HELD_OUT].select_frames(slice(0, 65))
    with pytest.raises(ValueError, match="trial 0 has 65 frames"):
        loco.evaluate(pretrained, [short])


@pytest.mark.user_input
def test_evaluate_rejects_other_frame_time(pretrained, amc07):
    m = amc07[HELD_OUT]
    slow = Motion(m.skeleton, 1 / 60, m.rotations, m.translations)
    with pytest.raises(ValueError, match="frame time"):
        loco.evaluate(pretrained, [slow])


@pytest.mark.user_input
def test_identify_rejects_mixed_frame_times_and_layouts(amc07, cmu_dir):
    a, b = amc07[TRAIN[0]], amc07[TRAIN[1]]
    slow = Motion(b.skeleton, 1 / 60, b.rotations, b.translations)
    with pytest.raises(ValueError, match="trial 1 has frame time"):
        loco.identify_locomotion([a, slow])
    with pytest.raises(ValueError, match="at least one trial"):
        loco.identify_locomotion([])
    bvh = read_bvh(cmu_dir / "bvh" / "07_01.bvh")
    bvh = Motion(bvh.skeleton, a.frame_time, bvh.rotations, bvh.translations)
    with pytest.raises(ValueError, match="trial 1: its skeleton does not fit"):
        loco.identify_locomotion([a, bvh])
    with pytest.raises((ValueError, KeyError)):
        loco.identify_locomotion([a], preset="nonsense")


@pytest.mark.user_input
def test_identify_unknown_preset_is_value_error(amc07):
    with pytest.raises(ValueError, match="preset"):
        loco.identify_locomotion([amc07[TRAIN[0]]], preset="nonsense")
