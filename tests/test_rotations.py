"""locojax.rotations against scipy.spatial.transform.Rotation and by mathematical property."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from locojax import rotations as rot

ORDERS = rot.TAIT_BRYAN_ORDERS
BATCH = st.sampled_from([(), (7,), (2, 3)])  # few shapes: each one compiles
SEED = st.integers(0, 2**31 - 1)
FAST = settings(max_examples=10, deadline=None)


def _wxyz(r: Rotation, shape) -> np.ndarray:
    q = r.as_quat()  # scipy: xyzw
    return q[..., [3, 0, 1, 2]].reshape(*shape, 4)


def _random_rotations(rng, shape) -> Rotation:
    n = int(np.prod(shape, dtype=int))
    return Rotation.random(n, random_state=rng)


def _same_quat(q1, q2, atol):
    """q1 and q2 equal up to sign."""
    q1, q2 = np.asarray(q1), np.asarray(q2)
    d = np.minimum(np.abs(q1 - q2).max(axis=-1), np.abs(q1 + q2).max(axis=-1))
    np.testing.assert_array_less(d, atol)


def _random_angles(rng, shape, degrees, middle_max=85.0):
    a = rng.uniform(-179.0, 179.0, size=(*shape, 3))
    a[..., 1] = rng.uniform(-middle_max, middle_max, size=shape)
    return a if degrees else np.deg2rad(a)


# ----------------------------------------------------------------------------- Euler


@functools.partial(jax.jit, static_argnums=(4, 5))
def _euler_bundle(a, R_ref, q_ref, rv_ref, order, degrees):
    """Everything the Euler tests evaluate, compiled once per (order, degrees, shape)."""
    R = rot.euler_to_matrix(a, order, degrees=degrees)
    e = rot.matrix_to_euler(R_ref, order, degrees=degrees)
    return dict(
        R=R,
        e=e,
        R_back=rot.euler_to_matrix(e, order, degrees=degrees),
        q=rot.euler_to_quat_wxyz(a, order, degrees=degrees),
        e_from_q=rot.quat_wxyz_to_euler(q_ref, order, degrees=degrees),
        v=rot.euler_to_expmap(a, order, degrees=degrees),
        R_from_v=rot.expmap_to_matrix(rot.euler_to_expmap(a, order, degrees=degrees)),
        e_from_v=rot.expmap_to_euler(rv_ref, order, degrees=degrees),
    )


def _check_euler(a, order, degrees, gimbal):
    """a (..., 3): rows with gimbal[...] True sit within 1e-6 deg of +-90 deg."""
    shape = a.shape[:-1]
    ref = Rotation.from_euler(order, a.reshape(-1, 3), degrees=degrees)  # upper case = intrinsic
    R_ref = ref.as_matrix().reshape(*shape, 3, 3)
    q_ref = _wxyz(ref, shape)
    rv_ref = ref.as_rotvec().reshape(*shape, 3)
    out = {k: np.asarray(x) for k, x in _euler_bundle(a, R_ref, q_ref, rv_ref, order, degrees).items()}
    ok = ~gimbal
    np.testing.assert_allclose(out["R"], R_ref, atol=1e-13)
    # matrices round-trip everywhere, gimbal-near included
    np.testing.assert_allclose(out["R_back"], R_ref, atol=1e-12)
    np.testing.assert_allclose(Rotation.from_euler(order, out["e"].reshape(-1, 3), degrees=degrees).as_matrix(),
                               R_ref.reshape(-1, 3, 3), atol=1e-12)
    right = 90.0 if degrees else math.pi / 2
    assert np.all(np.abs(out["e"][..., 1]) <= right)
    # away from gimbal lock the decomposition is unique: angles come back
    np.testing.assert_allclose(out["e"][ok], a[ok], atol=1e-9)
    np.testing.assert_allclose(out["e_from_q"][ok], a[ok], atol=1e-9)
    np.testing.assert_allclose(out["e_from_v"][ok], a[ok], atol=1e-9)
    _same_quat(out["q"], q_ref, 1e-13)
    # exp map: compare as matrices (at |v| = pi, v and -v are both valid), and to as_rotvec
    np.testing.assert_allclose(out["R_from_v"], R_ref, atol=1e-12)
    far = np.linalg.norm(rv_ref, axis=-1) < math.pi - 1e-6
    np.testing.assert_allclose(out["v"][far], rv_ref[far], atol=1e-11)
    return out


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("degrees", [True, False])
def test_euler_matches_scipy_including_gimbal_near(order, degrees):
    rng = np.random.default_rng(abs(hash(order)) % 1000 + degrees)
    n_rand, n_gimbal = 60, 40
    a = rng.uniform(-179.0, 179.0, size=(n_rand + n_gimbal, 3))
    a[:n_rand, 1] = rng.uniform(-85.0, 85.0, size=n_rand)
    # middle angle within 1e-6 deg of +-90, some exactly at gimbal lock
    offset = rng.uniform(0.0, 1e-6, size=n_gimbal)
    offset[:6] = 0.0
    offset[6:10] = [1e-12, 1e-10, 1e-8, 1e-7]
    sign = np.where(np.arange(n_gimbal) % 2 == 0, 1.0, -1.0)
    a[n_rand:, 1] = sign * (90.0 - offset)
    gimbal = np.arange(n_rand + n_gimbal) >= n_rand
    if not degrees:
        a = np.deg2rad(a)
    out = _check_euler(a, order, degrees, gimbal)
    # the documented split at exact gimbal lock: last angle 0
    np.testing.assert_allclose(out["e"][n_rand : n_rand + 6, 2], 0.0, atol=1e-9)


@settings(max_examples=10, deadline=None)
@given(shape=BATCH, seed=SEED)
def test_euler_batch_shapes(shape, seed):
    rng = np.random.default_rng(seed)
    a = _random_angles(rng, shape, True)
    _check_euler(a, "ZXY", True, np.zeros(shape, dtype=bool))


def test_euler_order_case_and_bvh_convention():
    a = np.array([30.0, -20.0, 10.0])
    Rz, Ry, Rx = (Rotation.from_euler(ax, ang, degrees=True).as_matrix() for ax, ang in zip("zyx", a))
    # BVH "Zrotation Yrotation Xrotation" -> Rz @ Ry @ Rx, v_parent = R v_child
    np.testing.assert_allclose(rot.euler_to_matrix(a, "zyx", degrees=True), Rz @ Ry @ Rx, atol=1e-15)
    np.testing.assert_allclose(rot.euler_to_matrix(a, "ZyX", degrees=True), Rz @ Ry @ Rx, atol=1e-15)
    # a 90 deg Z rotation maps the child x axis to the parent y axis
    R = rot.euler_to_matrix([90, 0, 0], "ZYX", degrees=True)  # integer input is fine
    np.testing.assert_allclose(R @ np.array([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-15)


def test_matrix_to_euler_gradient_matches_fd():
    rng = np.random.default_rng(3)
    for order in ("ZXY", "ZYX"):  # one cyclic, one anticyclic order
        a = _random_angles(rng, (), False, middle_max=70.0)

        def f(x):
            return rot.matrix_to_euler(rot.euler_to_matrix(x, order, degrees=False), order, degrees=False)

        if order == "ZYX":  # FD for one order keeps the file fast; the code path is shared
            _check_jacobians(f, a, h=1e-6, rtol=1e-7, atol=1e-8)
        np.testing.assert_allclose(_jit_jac(jax.jacfwd, f)(jnp.asarray(a)), np.eye(3), atol=1e-9)
        # finite (if large) gradients exactly at gimbal lock, both signs
        for b in (math.pi / 2, -math.pi / 2):
            R = rot.euler_to_matrix(np.array([0.3, b, -0.2]), order, degrees=False)
            g = _jit_jac(jax.jacrev, functools.partial(rot.matrix_to_euler, order=order, degrees=False))(R)
            assert np.all(np.isfinite(g))


# ------------------------------------------------------------- matrix / quat / expmap


@FAST
@given(shape=BATCH, seed=SEED)
def test_matrix_quat_expmap_match_scipy(shape, seed):
    rng = np.random.default_rng(seed)
    r = _random_rotations(rng, shape)
    R = r.as_matrix().reshape(*shape, 3, 3)
    q = _wxyz(r, shape)
    rv = r.as_rotvec().reshape(*shape, 3)

    r2 = _random_rotations(rng, shape)
    q2 = _wxyz(r2, shape)
    out = {k: np.asarray(x) for k, x in _mqe_bundle(R, q, rv, q2).items()}

    _same_quat(out["qc"], q, 1e-14)
    assert np.all(out["qc"][..., 0] >= 0)
    np.testing.assert_allclose(out["R_q"], R, atol=1e-14)
    np.testing.assert_allclose(out["R_3q"], R, atol=1e-14)  # normalises
    np.testing.assert_allclose(out["R_v"], R, atol=1e-14)
    _same_quat(out["q_v"], q, 1e-14)
    np.testing.assert_allclose(out["v_R"], rv, atol=1e-12)
    np.testing.assert_allclose(out["v_q"], rv, atol=1e-12)
    np.testing.assert_allclose(out["v_mq"], rv, atol=1e-12)  # sign-invariant
    # group operations
    np.testing.assert_allclose(out["R_qq2"], (r * r2).as_matrix().reshape(*shape, 3, 3), atol=1e-14)
    np.testing.assert_allclose(out["R_conj"], np.swapaxes(R, -1, -2), atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(out["q_unit"], axis=-1), 1.0, atol=1e-15)


@jax.jit
def _mqe_bundle(R, q, rv, q2):
    return dict(
        qc=rot.matrix_to_quat_wxyz(R),
        R_q=rot.quat_wxyz_to_matrix(q),
        R_3q=rot.quat_wxyz_to_matrix(3.5 * q),
        R_v=rot.expmap_to_matrix(rv),
        q_v=rot.expmap_to_quat_wxyz(rv),
        v_R=rot.matrix_to_expmap(R),
        v_q=rot.quat_wxyz_to_expmap(q),
        v_mq=rot.quat_wxyz_to_expmap(-q),
        R_qq2=rot.quat_wxyz_to_matrix(rot.quat_wxyz_multiply(q, q2)),
        R_conj=rot.quat_wxyz_to_matrix(rot.quat_wxyz_conjugate(q)),
        q_unit=rot.quat_wxyz_normalize(2 * q),
    )


@pytest.mark.parametrize("eps", [0.0, 1e-12, 1e-9, 1e-6, 1e-3])
def test_log_near_pi_matches_scipy(eps):
    rng = np.random.default_rng(4)
    u = rng.normal(size=(20, 3))
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    v = (math.pi - eps) * u
    R = Rotation.from_rotvec(v).as_matrix()
    got = np.asarray(rot.matrix_to_expmap(R))
    np.testing.assert_allclose(np.linalg.norm(got, axis=-1), math.pi - eps, atol=1e-12)
    np.testing.assert_allclose(rot.expmap_to_matrix(got), R, atol=1e-14)
    if eps >= 1e-9:  # a unique answer: the same vector, not its antipode
        np.testing.assert_allclose(got, v, atol=1e-8)
    got_q = np.asarray(rot.quat_wxyz_to_expmap(rot.expmap_to_quat_wxyz(v)))
    np.testing.assert_allclose(rot.expmap_to_matrix(got_q), R, atol=1e-14)


@FAST
@given(shape=BATCH, seed=SEED, scale=st.sampled_from([0.0, 1e-9, 1e-4, 1.0, 3.0, 9.0]))
def test_exp_log_exp_identity(shape, seed, scale):
    rng = np.random.default_rng(seed)
    v = scale * rng.normal(size=(*shape, 3))
    q, v2, q2, R, R2, v3 = (np.asarray(x) for x in _exp_log_bundle(v))
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15)
    _same_quat(q2, q, 1e-14)  # exp(log(exp(v))) = exp(v)
    np.testing.assert_allclose(R2, R, atol=1e-14)
    np.testing.assert_allclose(R, Rotation.from_rotvec(v.reshape(-1, 3)).as_matrix().reshape(R.shape), atol=1e-14)
    inside = np.linalg.norm(v, axis=-1) < math.pi - 1e-6
    np.testing.assert_allclose(v2[inside], v[inside], atol=1e-12)
    np.testing.assert_allclose(v3[inside], v[inside], atol=1e-12)


@jax.jit
def _exp_log_bundle(v):
    q = rot.expmap_to_quat_wxyz(v)
    v2 = rot.quat_wxyz_to_expmap(q)
    R = rot.expmap_to_matrix(v)
    v3 = rot.matrix_to_expmap(R)
    return q, v2, rot.expmap_to_quat_wxyz(v2), R, rot.expmap_to_matrix(v3), v3


# ------------------------------------------------------------------------- gradients


@functools.cache
def _jit_jac(mode, f):
    return jax.jit(mode(f))  # cached so repeated points reuse one compilation


def _fd_jacobian(f, x, h):
    x = np.asarray(x, dtype=np.float64)
    cols = []
    for idx in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[idx] = h
        # 4th-order central difference
        d = (-np.asarray(f(x + 2 * e)) + 8 * np.asarray(f(x + e)) - 8 * np.asarray(f(x - e)) + np.asarray(f(x - 2 * e)))
        cols.append(d / (12 * h))
    return np.stack(cols, axis=-1).reshape(*np.shape(f(x)), *x.shape)


def _check_jacobians(f, x, h, rtol, atol):
    x = jnp.asarray(x)
    jf = np.asarray(_jit_jac(jax.jacfwd, f)(x))
    jr = np.asarray(_jit_jac(jax.jacrev, f)(x))
    assert np.all(np.isfinite(jf)) and np.all(np.isfinite(jr))
    np.testing.assert_allclose(jf, jr, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(jf, _fd_jacobian(f, x, h), rtol=rtol, atol=atol)


def _test_points():
    rng = np.random.default_rng(5)
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    return {
        "random": rng.normal(size=3),
        "tiny": 1e-7 * u,
        "near_pi": (math.pi - 1e-6) * u,
        "above_pi": (math.pi + 1e-6) * u,
    }


@pytest.mark.parametrize("where", ["random", "tiny", "near_pi", "above_pi"])
def test_exp_jacobians(where):
    v = _test_points()[where]
    # exp is analytic everywhere, so the FD step may straddle 0 or pi
    _check_jacobians(rot.expmap_to_quat_wxyz, v, h=1e-4, rtol=1e-9, atol=1e-10)
    _check_jacobians(rot.expmap_to_matrix, v, h=1e-4, rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("where", ["random", "tiny", "near_pi"])
def test_log_jacobians(where):
    """Log map at q = exp(v), R = exp(v); near pi on the side |v| < pi (q_w ~ 5e-7 > 0),
    with an FD step well below q_w so the stencil stays on one side of the branch."""
    v = _test_points()[where]
    h = 1e-9 if where == "near_pi" else 1e-5
    tol = dict(rtol=1e-6, atol=1e-6) if where == "near_pi" else dict(rtol=1e-8, atol=1e-9)
    q = np.asarray(rot.expmap_to_quat_wxyz(v))
    R = np.asarray(rot.expmap_to_matrix(v))
    _check_jacobians(rot.quat_wxyz_to_expmap, q, h=h, **tol)
    _check_jacobians(rot.matrix_to_expmap, R, h=h, **tol)
    # chain rule on the manifold: d log(exp(v)) / dv = I
    np.testing.assert_allclose(_jit_jac(jax.jacfwd, _log_exp_q)(v), np.eye(3), atol=1e-8)
    np.testing.assert_allclose(_jit_jac(jax.jacrev, _log_exp_R)(v), np.eye(3), atol=1e-8)


def _log_exp_q(v):
    return rot.quat_wxyz_to_expmap(rot.expmap_to_quat_wxyz(v))


def _log_exp_R(v):
    return rot.matrix_to_expmap(rot.expmap_to_matrix(v))


def test_values_and_grads_finite_at_zero():
    z3 = jnp.zeros(3)
    np.testing.assert_array_equal(rot.expmap_to_quat_wxyz(z3), [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(rot.expmap_to_matrix(z3), np.eye(3))
    np.testing.assert_array_equal(rot.quat_wxyz_to_expmap(jnp.array([1.0, 0, 0, 0])), np.zeros(3))
    np.testing.assert_array_equal(rot.matrix_to_expmap(jnp.eye(3)), np.zeros(3))
    np.testing.assert_allclose(_jit_jac(jax.jacfwd, rot.expmap_to_quat_wxyz)(z3)[1:], 0.5 * np.eye(3))
    np.testing.assert_allclose(
        _jit_jac(jax.jacrev, rot.quat_wxyz_to_expmap)(jnp.array([1.0, 0, 0, 0]))[:, 1:], 2 * np.eye(3)
    )
    fs = [
        (rot.expmap_to_quat_wxyz, z3),
        (rot.expmap_to_matrix, z3),
        (rot.quat_wxyz_to_expmap, jnp.array([1.0, 0, 0, 0])),
        (rot.matrix_to_expmap, jnp.eye(3)),
        (lambda a: rot.euler_to_expmap(a, "ZXY", degrees=True), z3),
        (lambda v: rot.expmap_to_euler(v, "ZXY", degrees=False), z3),
        (lambda v: rot.make_expmap_continuous(v), jnp.zeros((4, 3))),
    ]

    @jax.jit
    def values_and_grads(xs):
        return [(f(x), jax.grad(lambda x: jnp.sum(jnp.sin(f(x))))(x)) for (f, _), x in zip(fs, xs)]

    for y, g in values_and_grads([x for _, x in fs]):
        assert np.all(np.isfinite(y)) and np.all(np.isfinite(g))


# --------------------------------------------------------------------- jit and vmap


def test_jit_vmap_and_numpy_input():
    rng = np.random.default_rng(6)
    a = rng.uniform(-80, 80, size=(5, 3))
    v = rng.normal(size=(5, 3))
    q = _wxyz(Rotation.random(5, random_state=rng), (5,))
    R = np.asarray(rot.expmap_to_matrix(v))
    cases = [
        (lambda x: rot.euler_to_matrix(x, "YXZ", degrees=True), a),
        (lambda x: rot.matrix_to_euler(x, "YXZ", degrees=True), R),
        (lambda x: rot.euler_to_expmap(x, "XZY", degrees=True), a),
        (lambda x: rot.expmap_to_euler(x, "XZY", degrees=False), v),
        (rot.matrix_to_quat_wxyz, R),
        (rot.quat_wxyz_to_matrix, q),
        (rot.expmap_to_quat_wxyz, v),
        (rot.quat_wxyz_to_expmap, q),
        (rot.expmap_to_matrix, v),
        (rot.matrix_to_expmap, R),
        (rot.quat_wxyz_conjugate, q),
        (lambda x: rot.quat_wxyz_multiply(x, x), q),
    ]
    xs = [x for _, x in cases]

    def apply_all(xs):
        return [f(x) for (f, _), x in zip(cases, xs)]

    direct = [f(x) for f, x in cases]  # numpy in
    jitted = jax.jit(apply_all)([jnp.asarray(x) for x in xs])
    vmapped = jax.jit(jax.vmap(apply_all))([jnp.asarray(x)[:, None] for x in xs])
    for d, j, vm in zip(direct, jitted, vmapped):
        assert isinstance(d, jax.Array)
        np.testing.assert_allclose(j, d, atol=1e-14)
        np.testing.assert_allclose(vm[:, 0], d, atol=1e-14)
    # float32 in, float32 out
    assert rot.expmap_to_matrix(v.astype(np.float32)).dtype == jnp.float32
    assert rot.matrix_to_euler(R.astype(np.float32), "ZYX", degrees=True).dtype == jnp.float32


# ------------------------------------------------------------------------- continuity


def _smooth_sequence(T=120, J=2):
    """Exp maps of a rotation whose angle sweeps 0 -> 3.3 pi about a slowly turning axis."""
    t = np.linspace(0.0, 1.0, T)
    out = []
    for j in range(J):
        ax = np.stack([np.cos(2 * t + j), np.sin(2 * t + j), 0.5 + 0 * t], axis=-1)
        ax /= np.linalg.norm(ax, axis=-1, keepdims=True)
        out.append((0.3 + 3.3 * math.pi * t)[:, None] * ax)
    return np.stack(out, axis=1)  # (T, J, 3)


def test_make_expmap_continuous_removes_jumps():
    rng = np.random.default_rng(7)
    smooth = _smooth_sequence()
    R = Rotation.from_rotvec(smooth.reshape(-1, 3)).as_matrix().reshape(*smooth.shape, 3)
    canonical = np.asarray(rot.matrix_to_expmap(R))  # |v| <= pi: jumps where the angle passes pi
    theta = np.linalg.norm(canonical, axis=-1, keepdims=True)
    k = rng.integers(-2, 3, size=theta.shape)
    k[0] = 0
    corrupted = canonical + 2 * math.pi * k * canonical / theta  # 2 pi jumps and axis flips
    assert np.abs(np.diff(corrupted, axis=0)).max() > 1.0  # the test input really jumps
    fixed = np.asarray(rot.make_expmap_continuous(corrupted))
    np.testing.assert_allclose(rot.expmap_to_matrix(fixed), R, atol=1e-12)  # same rotations
    step = np.linalg.norm(np.diff(smooth, axis=0), axis=-1).max()
    assert np.linalg.norm(np.diff(fixed, axis=0), axis=-1).max() <= step + 1e-9
    np.testing.assert_allclose(fixed, smooth, atol=1e-9)
    # jit / grad safe
    g = jax.grad(lambda x: jnp.sum(rot.make_expmap_continuous(x) ** 2))(jnp.asarray(corrupted))
    assert np.all(np.isfinite(g))


def test_make_expmap_continuous_through_identity():
    # a rotation about a fixed axis from -0.5 rad through 0 to 2.5 pi, sampled exactly at 0
    u = np.array([0.0, 0.6, 0.8])
    ang = np.concatenate([np.linspace(-0.5, 0.0, 6), np.linspace(0.1, 2.5 * math.pi, 80)])
    v = ang[:, None] * u
    canonical = np.asarray(rot.matrix_to_expmap(rot.expmap_to_matrix(v)))
    fixed = np.asarray(rot.make_expmap_continuous(canonical))
    np.testing.assert_allclose(fixed, v, atol=1e-9)


def test_make_quat_continuous():
    rng = np.random.default_rng(8)
    smooth = _smooth_sequence()
    q = np.asarray(rot.expmap_to_quat_wxyz(smooth))  # continuous (no canonical sign)
    flips = rng.choice([-1.0, 1.0], size=q.shape[:-1] + (1,))
    flips[0] = 1.0
    corrupted = q * flips
    assert np.sum(corrupted[1:] * corrupted[:-1], axis=-1).min() < 0
    fixed = np.asarray(rot.make_quat_continuous(corrupted))
    np.testing.assert_allclose(fixed, q, atol=1e-15)
    assert np.sum(fixed[1:] * fixed[:-1], axis=-1).min() >= 0


# ------------------------------------------------------------------------- bad input


@pytest.mark.user_input
@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: rot.euler_to_matrix(np.zeros(4), "ZYX", degrees=True), "angles"),
        (lambda: rot.euler_to_matrix(np.zeros((2, 3)), "ZYZ", degrees=True), "order"),
        (lambda: rot.euler_to_matrix(np.zeros(3), "XYQ", degrees=True), "order"),
        (lambda: rot.euler_to_matrix(np.zeros(3), "ZY", degrees=True), "order"),
        (lambda: rot.euler_to_matrix(np.zeros(3), 3, degrees=True), "order"),
        (lambda: rot.euler_to_matrix(np.zeros(3), "ZYX", degrees="yes"), "degrees"),
        (lambda: rot.matrix_to_euler(np.eye(4), "ZYX", degrees=True), "R"),
        (lambda: rot.matrix_to_euler(np.eye(3), "xyzw", degrees=True), "order"),
        (lambda: rot.euler_to_expmap(np.zeros(3), "ABC", degrees=False), "order"),
        (lambda: rot.expmap_to_euler(np.zeros(3), "XXY", degrees=False), "order"),
        (lambda: rot.euler_to_quat_wxyz(np.zeros(2), "XYZ", degrees=False), "angles"),
        (lambda: rot.quat_wxyz_to_euler(np.zeros(3), "XYZ", degrees=False), "q"),
        (lambda: rot.matrix_to_quat_wxyz(np.zeros((3, 4))), "R"),
        (lambda: rot.matrix_to_quat_wxyz(np.zeros(9)), "R"),
        (lambda: rot.quat_wxyz_to_matrix(np.zeros(3)), "q"),
        (lambda: rot.quat_wxyz_multiply(np.zeros(4), np.zeros(3)), "q2"),
        (lambda: rot.quat_wxyz_multiply(np.zeros((2, 4)), np.zeros((3, 4))), "q1"),
        (lambda: rot.quat_wxyz_conjugate(np.zeros(5)), "q"),
        (lambda: rot.expmap_to_quat_wxyz(np.zeros(4)), "v"),
        (lambda: rot.quat_wxyz_to_expmap(np.zeros(3)), "q"),
        (lambda: rot.expmap_to_matrix(np.zeros((3, 3, 1))), "v"),
        (lambda: rot.matrix_to_expmap(np.zeros(3)), "R"),
        (lambda: rot.make_expmap_continuous(np.zeros(3)), "v"),
        (lambda: rot.make_expmap_continuous(np.zeros((5, 4))), "v"),
        (lambda: rot.make_quat_continuous(np.zeros((5, 3))), "q"),
    ],
)
def test_bad_input_raises_value_error(call, name):
    with pytest.raises(ValueError, match=f"`{name}`"):
        call()


@pytest.mark.user_input
def test_degrees_is_required():
    with pytest.raises(TypeError):
        rot.euler_to_matrix(np.zeros(3), "ZYX")  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        rot.euler_to_matrix(np.zeros(3), "ZYX", True)  # type: ignore[misc]


# ------------------------------------------------- Euler straight from the quaternion


@pytest.mark.parametrize("order", ORDERS)
def test_quat_to_euler_round_trips_at_and_near_gimbal_lock(order):
    rng = np.random.default_rng(11 + ORDERS.index(order))
    a = rng.uniform(-179.0, 179.0, size=(40, 3))
    off = np.concatenate([np.zeros(8), 10.0 ** -rng.uniform(1, 9, size=32)])
    a[:, 1] = np.where(np.arange(40) % 2 == 0, 1.0, -1.0) * (90.0 - off)
    ref = Rotation.from_euler(order, a, degrees=True)
    q = jnp.asarray(_wxyz(ref, (40,)))
    for scale in (1.0, 3.0):  # the closed form is scale-free
        e = np.asarray(rot.quat_wxyz_to_euler(scale * q, order, degrees=True))
        np.testing.assert_allclose(Rotation.from_euler(order, e, degrees=True).as_matrix(), ref.as_matrix(), atol=1e-12)
        assert np.all(np.abs(e[:, 1]) <= 90.0) and np.all(np.abs(e) <= 180.0)
        np.testing.assert_allclose(e[:8, 2], 0.0, atol=1e-9)  # the split at exact gimbal lock


@pytest.mark.parametrize("order", ORDERS)
def test_float32_euler_matches_scipy(order):
    r = Rotation.random(500, random_state=5)
    R32 = jnp.asarray(r.as_matrix(), jnp.float32)
    v32 = jnp.asarray(r.as_rotvec(), jnp.float32)
    ref = r.as_matrix()
    for e in (rot.matrix_to_euler(R32, order, degrees=False), rot.expmap_to_euler(v32, order, degrees=False)):
        assert e.dtype == jnp.float32
        back = Rotation.from_euler(order, np.asarray(e, np.float64)).as_matrix()
        np.testing.assert_allclose(back, ref, atol=2e-6)


def test_float32_atan2_accuracy_and_gradient():
    rng = np.random.default_rng(2)
    y, x = (rng.standard_normal(20000).astype(np.float32) * 10.0 ** rng.uniform(-3, 3, 20000).astype(np.float32)
            for _ in range(2))
    y[:4], x[:4] = [0.0, 1.0, 0.0, -1.0], [1.0, 0.0, -1.0, 0.0]
    got = np.asarray(rot._atan2(jnp.asarray(y), jnp.asarray(x)))
    np.testing.assert_allclose(got, np.arctan2(y.astype(np.float64), x.astype(np.float64)), rtol=0, atol=3e-7)
    g = jax.jit(jax.grad(lambda y, x: jnp.sum(rot._atan2(y, x)), argnums=(0, 1)))
    gy, gx = g(jnp.asarray(y[4:]), jnp.asarray(x[4:]))
    r2 = (x[4:].astype(np.float64) ** 2 + y[4:].astype(np.float64) ** 2)
    np.testing.assert_allclose(np.asarray(gy), x[4:] / r2, rtol=2e-4, atol=1e-6)
    np.testing.assert_allclose(np.asarray(gx), -y[4:] / r2, rtol=2e-4, atol=1e-6)
    z = jnp.zeros((), jnp.float32)
    assert all(np.isfinite(np.asarray(d)) for d in g(z, z))


def test_float32_recip_and_rsqrt_accuracy_and_gradient():
    d = np.float32(10.0) ** np.random.default_rng(4).uniform(-9, 9, 20000).astype(np.float32)
    d[:3] = [1.0, 2.0, 0.5]
    d64 = d.astype(np.float64)
    for f, ref, dref in ((rot._recip, 1 / d64, -1 / d64**2), (rot._rsqrt, 1 / np.sqrt(d64), -0.5 * d64**-1.5)):
        got = np.asarray(f(jnp.asarray(d)))
        assert got.dtype == np.float32
        np.testing.assert_allclose(got, ref, rtol=1.5e-7)
        g = np.asarray(jax.jit(jax.vmap(jax.grad(f)))(jnp.asarray(d)))
        np.testing.assert_allclose(g, dref, rtol=5e-7)
        # other dtypes and NumPy input: the exact operations
        np.testing.assert_array_equal(np.asarray(f(jnp.asarray(d64))), np.asarray(ref))
        np.testing.assert_array_equal(f(d), np.float32(1) / (np.sqrt(d) if f is rot._rsqrt else d))


def test_float32_sin_cos_accuracy_and_gradient():
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.uniform(-4, 4, 20000), rng.uniform(-1e3, 1e3, 20000)]).astype(np.float32)
    x[:5] = [0.0, math.pi, -math.pi, math.pi / 2, 2 * math.pi]
    s, c = (np.asarray(a) for a in rot._sin_cos(jnp.asarray(x)))
    assert s.dtype == c.dtype == np.float32
    x64 = x.astype(np.float64)
    np.testing.assert_allclose(s, np.sin(x64), rtol=0, atol=6e-7)
    np.testing.assert_allclose(c, np.cos(x64), rtol=0, atol=6e-7)
    g = jax.jit(jax.vmap(jax.grad(lambda t: rot._sin_cos(t)[0])))
    np.testing.assert_allclose(np.asarray(g(jnp.asarray(x[:20000]))), np.cos(x64[:20000]), rtol=0, atol=2e-6)
    # other dtypes: the library functions
    s64, c64 = rot._sin_cos(jnp.asarray(x64))
    np.testing.assert_array_equal(np.asarray(s64), np.asarray(jnp.sin(jnp.asarray(x64))))
    np.testing.assert_array_equal(np.asarray(c64), np.asarray(jnp.cos(jnp.asarray(x64))))


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_expmap_to_euler_gradients_finite_near_zero_and_pi(dtype):
    u = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])
    vs = jnp.asarray(np.stack([0.0 * u, 1e-7 * u, 1e-3 * u, (math.pi - 1e-6) * u, math.pi * u]), dtype)
    f = jax.jit(jax.vmap(jax.jacrev(lambda v: rot.expmap_to_euler(v, "ZYX", degrees=False))))
    J = np.asarray(f(vs))
    assert np.all(np.isfinite(J))
    # at the identity the Euler angles are (v_z, v_y, v_x) to first order
    np.testing.assert_allclose(J[0], np.eye(3)[::-1], atol=1e-6)
    # finite differences away from the branch at exactly pi
    v = np.asarray(vs[3], np.float64) * 0.999
    eps = 1e-6
    fd = np.stack([(np.asarray(rot.expmap_to_euler(jnp.asarray(v + eps * e), "ZYX", degrees=False))
                    - np.asarray(rot.expmap_to_euler(jnp.asarray(v - eps * e), "ZYX", degrees=False))) / (2 * eps)
                   for e in np.eye(3)], axis=1)
    if dtype == jnp.float64:
        Jv = np.asarray(jax.jacrev(lambda v: rot.expmap_to_euler(v, "ZYX", degrees=False))(jnp.asarray(v)))
        np.testing.assert_allclose(Jv, fd, atol=1e-6)
