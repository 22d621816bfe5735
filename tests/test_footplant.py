"""Foot-plant clean-up: locojax.locomotion._footplant.

Independent references: bone lengths and plant positions from `Motion.world_transforms`
(numpy forward kinematics, not the module's JAX one); the analytic two-bone IK against
brute-force numerical solutions with scipy.optimize (reach, and the knee nearest the
original among all solutions); jit against eager, the host (NumPy) evaluation against
the jitted one, vmap against per-item calls; the
project's `foot_skate` measure before and after.

Cost: one pretrained-model synthesis (480 frames) serves most tests; `clean_footplants`
runs on the host, the jitted clean-up compiles once per clip length and dtype (about 10-20 s each on a loaded 2-core machine).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
from scipy.spatial.transform import Rotation

import locojax.locomotion as loco
from locojax.io import Motion, read_amc
from locojax.locomotion import (
    FootplantOptions,
    clean_footplants,
    footplant_cleanup,
    leg_joints,
    two_bone_ik,
)
from locojax.locomotion._footplant import footplant_cleanup_jit

T = 480


@pytest.fixture(scope="module")
def model():
    return loco.load_pretrained()


@pytest.fixture(scope="module")
def walk(model):
    """A synthesised walk on an artificial path, before clean-up."""
    path = loco.path_from_spec("line 6", speed=float(model.walking_speed), fps=model.fps, height=float(model.pelvis_height))
    return loco.synthesize(model, path[:T], cleanup=False)


@pytest.fixture(scope="module")
def cleaned(walk):
    return clean_footplants(walk, return_contacts=True)


def _bones(motion):
    p = motion.world_transforms()[1]
    parents = np.array(motion.skeleton.parents[1:])
    return np.linalg.norm(p[:, 1:] - p[:, parents], axis=-1)


def _intervals(c):
    starts = np.flatnonzero(c & ~np.r_[False, c[:-1]])
    ends = np.flatnonzero(c & ~np.r_[c[1:], False])
    return list(zip(starts, ends + 1))


def _jit_args(motion, dtype=jnp.float64):
    sk = motion.skeleton
    arrays = (jnp.asarray(motion.rotations, dtype), jnp.asarray(motion.translations, dtype), jnp.asarray(sk.offsets, dtype))
    static = {"parents": tuple(sk.parents), "legs": leg_joints(sk), "fps": motion.frame_rate, "metres_per_unit": sk.metres_per_unit}
    return arrays, static


# --------------------------------------------------------------------------- on a synthesised walk


def test_bone_lengths_kept_on_every_frame(walk, cleaned):
    out, _ = cleaned
    assert out.rotations.shape == walk.rotations.shape and out.translations.shape == walk.translations.shape
    np.testing.assert_allclose(_bones(out), _bones(walk), rtol=0, atol=1e-9)
    # only the root moves among the translations; the rest stay the rest offsets
    np.testing.assert_array_equal(out.translations[:, 1:], walk.translations[:, 1:])
    # rotations stay rotations
    R = np.asarray(out.rotations)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)


def test_planted_joints_hold_one_position_per_contact(walk, cleaned):
    out, contacts = cleaned
    assert contacts.shape == (T, 2, 2) and contacts.dtype == bool
    p = out.world_transforms()[1] * walk.skeleton.metres_per_unit
    n = 0
    for i, (_, _, ankle, toe) in enumerate(leg_joints(walk.skeleton)):
        for k, joint in enumerate((ankle, toe)):
            for s, e in _intervals(contacts[:, i, k]):
                seg = p[s:e, joint]
                assert np.linalg.norm(seg - seg.mean(axis=0), axis=1).max() < 1e-3, (walk.skeleton.names[joint], s, e)
                n += 1
    assert n >= 4  # both feet plant at least once in 4 s


def test_foot_skate_drops_on_synthesis(walk, cleaned):
    before, after = loco.foot_skate(walk), loco.foot_skate(cleaned[0])
    assert after < 0.75 * before, (before, after)


def test_swing_lift_clears_the_ground_and_leaves_contacts(walk, cleaned):
    """Between contacts the toe clears its neighbouring plants by about ``swing_clearance``;
    the contacts and the planted positions are those of the clean-up without the lift."""
    out, contacts = cleaned
    flat, flat_contacts = clean_footplants(walk, return_contacts=True, swing_clearance=0.0)
    np.testing.assert_array_equal(contacts, flat_contacts)
    o, mpu = FootplantOptions(), walk.skeleton.metres_per_unit
    p = out.world_transforms()[1] * mpu
    p_flat = flat.world_transforms()[1] * mpu
    rise = round(o.swing_rise * walk.frame_rate)
    idx = np.arange(T)
    checked = 0
    for i, (_, _, ankle, toe) in enumerate(leg_joints(walk.skeleton)):
        for k, joint in enumerate((ankle, toe)):
            c = contacts[:, i, k]
            np.testing.assert_allclose(p[c, joint], p_flat[c, joint], rtol=0, atol=1e-6)
        spans = _intervals(contacts[:, i, 1])
        any_c = contacts[:, i].any(axis=1)
        far = np.array([np.abs(idx[any_c] - t).min() > rise for t in idx])
        for (_, e0), (s1, _) in zip(spans, spans[1:]):
            ground = min(p[e0 - 1, toe, 1], p[s1, toe, 1])
            swing = np.arange(e0, s1)[far[e0:s1]]
            if len(swing):
                assert p[swing, toe, 1].min() >= ground + o.swing_clearance - 1e-3, (i, e0, s1)
                checked += 1
    assert checked >= 2
    toes = [leg[3] for leg in leg_joints(walk.skeleton)]
    assert (p[:, toes, 1] - p_flat[:, toes, 1]).max() > 0.5 * o.swing_clearance  # the lift did raise them


def test_jit_matches_eager(walk):
    short = walk.select_frames(slice(0, 240))
    (rot, tr, off), static = _jit_args(short)
    eager = footplant_cleanup(rot, tr, off, options=FootplantOptions(), **static)
    jitted = footplant_cleanup_jit(rot, tr, off, options=FootplantOptions(), **static)
    for a, b in zip(eager, jitted):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-9)


def _host_matches_jit(motion):
    (rot, tr, off), static = _jit_args(motion)
    host = footplant_cleanup(*(np.asarray(a) for a in (rot, tr, off)), **static)
    jitted = footplant_cleanup_jit(rot, tr, off, **static)
    for a, b in zip(host, jitted):
        assert isinstance(a, np.ndarray)  # NumPy in, NumPy out: nothing ran through XLA
        if a.dtype == bool:
            np.testing.assert_array_equal(a, np.asarray(b))
        else:
            np.testing.assert_allclose(a, np.asarray(b), rtol=0, atol=1e-9)


def test_host_matches_jit_on_synthesis(walk):
    _host_matches_jit(walk.select_frames(slice(0, 240)))


def test_host_matches_jit_on_a_recording(cmu_dir):
    d = cmu_dir / "16"
    _host_matches_jit(read_amc(d / "16_15.amc", d / "16.asf"))


def test_batch_matches_per_item(walk):
    clips = [walk.select_frames(slice(s, s + 240)) for s in (0, 120, 240)]
    (_, _, off), static = _jit_args(clips[0])
    rb = jnp.stack([jnp.asarray(c.rotations) for c in clips])
    tb = jnp.stack([jnp.asarray(c.translations) for c in clips])
    batch = loco.footplant_cleanup_batch(rb, tb, off, **static)
    for b, clip in enumerate(clips):
        (r1, t1, _), _ = _jit_args(clip)
        one = footplant_cleanup_jit(r1, t1, off, **static)
        np.testing.assert_array_equal(np.asarray(batch.contacts)[b], np.asarray(one.contacts))
        # float64 rounding differs between vmapped and single kernels; the knee angle's
        # arccos near a straight leg amplifies it (sqrt of 1e-16), hence 1e-7
        for a, c in zip(batch, one):
            np.testing.assert_allclose(np.asarray(a)[b], np.asarray(c), rtol=0, atol=1e-7)


def test_float32_runs_and_agrees(walk):
    (rot, tr, off), static = _jit_args(walk.select_frames(slice(0, 240)), jnp.float32)
    out32 = footplant_cleanup_jit(rot, tr, off, **static)
    (rot, tr, off), _ = _jit_args(walk.select_frames(slice(0, 240)))
    out64 = footplant_cleanup_jit(rot, tr, off, **static)
    assert out32.rotations.dtype == jnp.float32 and bool(jnp.all(jnp.isfinite(out32.rotations)))
    # contacts are thresholded, so a few boundary frames may differ; poses agree where they do
    same = np.all(np.asarray(out32.contacts) == np.asarray(out64.contacts), axis=(1, 2))
    assert same.mean() > 0.9
    diff = np.abs(np.asarray(out32.rotations, np.float64) - np.asarray(out64.rotations))[same]
    assert np.percentile(diff, 99) < 1e-3


def test_chain_arrays_hook_matches_motion_path(model, walk, cleaned):
    """`clean_chain_rotations` (for the batched synthesis) does what `clean_footplants` does."""
    sk, spec = walk.skeleton, model.spec
    W = walk.world_transforms()[0]
    pelvis = sk.index(spec.pelvis)
    chains = tuple(jnp.asarray(walk.rotations[:, [sk.index(j) for j in joints]]) for _, joints in spec.chains)
    pos = jnp.asarray(walk.world_transforms()[1][:, pelvis] * sk.metres_per_unit)
    hook = jax.jit(lambda p, R, c: loco.clean_chain_rotations(sk, spec, walk.frame_rate, p, R, c))
    new_pos, new_R, new_chains = hook(pos, jnp.asarray(W[:, pelvis]), chains)
    out = cleaned[0]
    np.testing.assert_allclose(np.asarray(new_pos), out.world_transforms()[1][:, pelvis] * sk.metres_per_unit, atol=1e-9)
    np.testing.assert_allclose(np.asarray(new_R), W[:, pelvis], atol=1e-12)
    for (_, joints), r in zip(spec.chains, new_chains):
        np.testing.assert_allclose(np.asarray(r), out.rotations[:, [sk.index(j) for j in joints]], atol=1e-9)


def test_unreachable_plants_lower_the_root_without_nan(walk):
    """Raise the root 4 cm for half a second: feet fall out of reach; the root comes down
    again (up to max_root_drop) and nothing is NaN. Here the foot out of reach is the swing
    foot leaving and reaching its plants, which the swing lift raises into reach itself, so
    the root adjustment is tested without it (the lift keeps the root within 1 mm)."""
    rot = np.asarray(walk.rotations).copy()
    tr = np.asarray(walk.translations).copy()
    bump = np.zeros(T)
    bump[200:260] = 0.04 / walk.skeleton.metres_per_unit
    tr[:, 0, 1] += np.convolve(bump, np.ones(21) / 21, mode="same")
    raised = Motion(walk.skeleton, walk.frame_time, rot, tr)
    out = clean_footplants(raised, swing_clearance=0.0)
    assert np.all(np.isfinite(out.rotations)) and np.all(np.isfinite(out.translations))
    drop = (out.translations[:, 0, 1] - raised.translations[:, 0, 1]) * walk.skeleton.metres_per_unit
    assert drop.min() < -0.005  # the root was lowered somewhere
    assert drop.min() >= -FootplantOptions().max_root_drop - 1e-9
    np.testing.assert_allclose(_bones(out), _bones(raised), rtol=0, atol=1e-9)


def test_gradient_finite_near_straight_legs(walk):
    """The rest pose has perfectly straight legs; gradients through the whole clean-up stay finite."""
    sk = walk.skeleton
    n = 60
    rot = jnp.broadcast_to(jnp.eye(3), (n, sk.n_joints, 3, 3))
    tr = jnp.broadcast_to(jnp.asarray(sk.offsets), (n, sk.n_joints, 3))
    root = jnp.stack([jnp.zeros(n), jnp.full(n, 17.0), jnp.linspace(0.0, 2.0, n)], axis=1)  # 0.23 m/s forward
    tr = tr.at[:, 0].set(root)
    (_, _, off), static = _jit_args(walk)

    def loss(rot, tr):
        out = footplant_cleanup(rot, tr, off, **static)
        return jnp.sum(out.rotations**2 * jnp.arange(9.0).reshape(1, 1, 3, 3)) + jnp.sum(out.translations[:, 0] ** 2)

    g_rot, g_tr = jax.jit(jax.grad(loss, argnums=(0, 1)))(rot, tr)
    assert bool(jnp.all(jnp.isfinite(g_rot))) and bool(jnp.all(jnp.isfinite(g_tr)))
    out = footplant_cleanup_jit(rot, tr, off, **static)
    assert bool(jnp.any(out.contacts))  # the feet did plant
    assert bool(jnp.all(jnp.isfinite(out.rotations)))


# --------------------------------------------------------------------------- on recordings


def test_recorded_walk_barely_changes(cmu_dir):
    rec = read_amc(cmu_dir / "07" / "07_01.amc", cmu_dir / "07" / "07.asf")
    out, contacts = clean_footplants(rec, return_contacts=True)
    mpu = rec.skeleton.metres_per_unit
    moved = np.linalg.norm(out.positions() - rec.positions(), axis=-1) * mpu
    assert moved.mean() < 0.01, moved.mean()
    assert contacts[:, :, 1].mean() > 0.3  # its toes are found planted for much of the walk
    np.testing.assert_allclose(_bones(out), _bones(rec), rtol=0, atol=1e-9)
    assert loco.foot_skate(out) <= loco.foot_skate(rec) + 0.01


def test_driven_synthesis_skate_drops(model, cmu_dir):
    """The model driven along a recorded pelvis path steps at the right cadence but slides."""
    rec = read_amc(cmu_dir / "07" / "07_01.amc", cmu_dir / "07" / "07.asf")
    path = loco.real_path_from_motion(rec, target_height=float(model.pelvis_height))
    walk = loco.synthesize(model, path, real=True, cleanup=False)
    out = clean_footplants(walk)
    before, after = loco.foot_skate(walk), loco.foot_skate(out)
    assert after < 0.6 * before, (before, after)


# --------------------------------------------------------------------------- the analytic IK


def _random_leg(rng):
    hip = rng.normal(size=3)
    l1, l2 = rng.uniform(0.3, 0.5, size=2)
    d1 = rng.normal(size=3)
    d1 /= np.linalg.norm(d1)
    bend = rng.uniform(0.2, 2.0)
    perp = np.cross(d1, rng.normal(size=3))
    perp /= np.linalg.norm(perp)
    d2 = np.cos(bend) * d1 + np.sin(bend) * perp
    knee = hip + l1 * d1
    return hip, knee, knee + l2 * d2, l1, l2


def _apply(G, K, hip, knee, ankle):
    G, K = np.asarray(G), np.asarray(K)
    new_knee = hip + G @ (knee - hip)
    return new_knee, new_knee + G @ K @ (ankle - knee)


@pytest.mark.parametrize("seed", range(4))
def test_two_bone_ik_reaches_and_matches_numerical_optimum(seed):
    rng = np.random.default_rng(seed)
    hip, knee, ankle, l1, l2 = _random_leg(rng)
    direction = rng.normal(size=3)
    target = hip + rng.uniform(abs(l1 - l2) + 0.05, l1 + l2 - 0.02) * direction / np.linalg.norm(direction)
    G, K = two_bone_ik(*(jnp.asarray(x) for x in (hip, knee, ankle, target)))
    new_knee, new_ankle = _apply(G, K, hip, knee, ankle)
    np.testing.assert_allclose(new_ankle, target, atol=1e-9)
    assert abs(np.linalg.norm(new_knee - hip) - l1) < 1e-12 and abs(np.linalg.norm(new_ankle - new_knee) - l2) < 1e-12

    # brute force: of all hip rotations and knee hinge angles that reach the target, the
    # knee nearest the original one (the analytic IK keeps it in the pole plane)
    hinge = np.cross(knee - hip, ankle - knee)
    hinge /= np.linalg.norm(hinge)

    def pose(z):
        R = Rotation.from_rotvec(z[:3]).as_matrix()
        Kz = Rotation.from_rotvec(z[3] * hinge).as_matrix()
        k = hip + R @ (knee - hip)
        return k, k + R @ Kz @ (ankle - knee)

    best = None
    for start in range(6):
        z0 = np.zeros(4) if start == 0 else rng.normal(scale=0.5, size=4)
        res = scipy.optimize.minimize(
            lambda z: np.sum((pose(z)[0] - knee) ** 2),
            z0,
            method="SLSQP",
            constraints=[{"type": "eq", "fun": lambda z: pose(z)[1] - target}],
            options={"ftol": 1e-14, "maxiter": 500},
        )
        if res.success and np.linalg.norm(pose(res.x)[1] - target) < 1e-7 and (best is None or res.fun < best.fun):
            best = res
    assert best is not None
    np.testing.assert_allclose(new_knee, pose(best.x)[0], atol=1e-5)


def test_two_bone_ik_pole_on_the_hip_target_line_turns_the_hip_minimally():
    """A bent leg whose original knee lies nearly on the hip-target line: every swivel
    about that line puts the knee about as near the original, so the swivel is faded out
    (the hip turns little) instead of a 90-degree turn decided by a 4 mm offset, and tiny
    changes of the input change the result little."""
    l1, l2, bend = 0.45, 0.42, np.radians(20.0)
    hip = np.zeros(3)
    knee = hip + l1 * np.array([0.0, -1.0, 0.0])
    ankle = knee + l2 * np.array([0.0, -np.cos(bend), np.sin(bend)])

    def solve(tilt, dk=np.zeros(3)):
        target = hip + 0.8 * np.array([np.sin(tilt), -np.cos(tilt), 0.0])  # the thigh's line, tilted sideways
        G, K = two_bone_ik(*(jnp.asarray(x) for x in (hip, knee + dk, ankle, target)))
        return np.asarray(G), np.asarray(K)

    def angle(R):
        return np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))

    G, K = solve(np.radians(0.5))
    assert angle(G) < 30.0
    dk = np.array([0.0, 0.0, 1e-7])  # 0.1 um
    G2, _ = solve(np.radians(0.5), dk)
    assert np.abs(G2 - G).max() < 100 * 1e-7  # per metre: under 50 times 1 / l1
    # off the line the knee goes to the plane of the original knee: a swivel near 90 degrees
    assert angle(solve(np.radians(12.0))[0]) > 80.0


def test_two_bone_ik_unreachable_and_degenerate():
    rng = np.random.default_rng(7)
    hip, knee, ankle, l1, l2 = _random_leg(rng)
    far = hip + np.array([0.0, -3.0, 0.2])
    G, K = two_bone_ik(*(jnp.asarray(x) for x in (hip, knee, ankle, far)))
    _, new_ankle = _apply(G, K, hip, knee, ankle)
    u = (far - hip) / np.linalg.norm(far - hip)
    np.testing.assert_allclose(new_ankle, hip + (l1 + l2) * u, atol=1e-7)  # straight, pointing at it
    # brute force agrees that nothing gets closer
    res = scipy.optimize.minimize(
        lambda z: np.linalg.norm(
            hip + Rotation.from_rotvec(z[:3]).as_matrix() @ (knee - hip + Rotation.from_rotvec(z[3] * np.array([1.0, 0, 0])).as_matrix() @ (ankle - knee)) - far
        ),
        np.zeros(4),
        method="Nelder-Mead",
        options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000},
    )
    assert np.linalg.norm(new_ankle - far) <= res.fun + 1e-6
    # a straight leg, a target at the ankle, at the hip: finite values and gradients
    straight = (jnp.zeros(3), jnp.array([0.0, -0.4, 0.0]), jnp.array([0.0, -0.8, 0.0]))
    for tgt in (straight[2], jnp.array([0.0, -0.9, 0.0]), jnp.array([0.0, -0.5, 0.1]), straight[0]):
        f = lambda x, tgt=tgt: jnp.sum(jnp.stack(two_bone_ik(straight[0], straight[1], x, tgt, hinge=jnp.array([1.0, 0, 0]))) ** 2)
        assert np.isfinite(float(f(straight[2])))
        assert bool(jnp.all(jnp.isfinite(jax.grad(f)(straight[2]))))


# --------------------------------------------------------------------------- bad input


@pytest.mark.user_input
def test_bad_options_and_skeletons(walk):
    with pytest.raises(ValueError, match="height_off >= height_on"):
        clean_footplants(walk, height_on=0.05, height_off=0.02)
    with pytest.raises(ValueError, match="speed_on"):
        clean_footplants(walk, speed_on=-1.0)
    with pytest.raises(ValueError, match="swing_clearance"):
        clean_footplants(walk, swing_clearance=-0.01)
    with pytest.raises(TypeError, match="unknown foot-plant option"):
        clean_footplants(walk, hieght_on=0.02)
    with pytest.raises(ValueError, match="at least 3 frames"):
        clean_footplants(walk.select_frames(slice(0, 2)))
