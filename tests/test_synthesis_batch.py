"""synthesize_batch (many characters in one vmapped call) against per-path synthesize.

The reference is `synthesize`, which rolls out one path and writes a Motion of rotation
matrices; the batch returns Euler angles (or another output kind), so both are compared
as rotation matrices (robust to the +-180 degree branch of Euler angles) or positions.
Several devices and several processes run in subprocesses: a process's device count is
fixed when JAX starts.
"""

import os
import socket
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import REPO
from scipy.spatial.transform import Rotation

from locojax import rotations as rot
from locojax.locomotion import (
    OUTPUT_KINDS,
    BatchSynthesis,
    FootplantOptions,
    distributed_shard,
    leg_joints,
    load_pretrained,
    path_from_spec,
    synthesize,
    synthesize_batch,
)
from locojax.locomotion import euler_orders as _euler_orders
from locojax.locomotion._batch import _convert

T = 240  # 2 s at 120 Hz: short, but long enough for the stride-phase FFT


@pytest.fixture(scope="module")
def model():
    return load_pretrained()


@pytest.fixture(scope="module")
def paths(model):
    h, v = float(model.pelvis_height), float(model.walking_speed)
    out = [path_from_spec(f"line 1; arc 1.5 {a}; line 3", speed=v, fps=120, height=h)[:T] for a in (-60.0, 30.0, 90.0, 120.0)]
    assert all(p.shape == (T, 3) for p in out)
    return np.stack(out)


def _batch(model, paths, **kw):
    res = synthesize_batch(model, paths, **kw)
    assert isinstance(res, BatchSynthesis)
    return res.full_paths, res.pelvis, res.chains


def _matrices(euler, order):
    return np.asarray(rot.euler_to_matrix(jnp.asarray(euler, jnp.float64), order, degrees=True))


@pytest.fixture(scope="module")
def batch64(model, paths):
    return jax.tree_util.tree_map(np.asarray, _batch(model, paths, dtype=jnp.float64))


def test_batch_equals_separate_synthesize(model, paths, batch64):
    full, pelvis, chains = batch64
    orders = _euler_orders(model)
    sk = model.skeleton
    assert full.shape == (4, T, 3) and pelvis.shape == (4, T, 3)
    for b in range(paths.shape[0]):
        motion = synthesize(model, paths[b], seed=b)  # the batch's default seeds: 0 + b
        assert motion.n_frames == T
        np.testing.assert_allclose(full[b], motion.root_positions * model.skeleton.metres_per_unit, atol=1e-9)
        # the pelvis is the root's child with identity rotations between: local = world
        np.testing.assert_allclose(
            _matrices(pelvis[b], orders[0]), motion.rotations[:, sk.index(model.spec.pelvis)], atol=1e-9
        )
        for (_, joints), euler, chain_orders in zip(model.spec.chains, chains, orders[1:]):
            assert euler.shape == (4, T, len(joints), 3)
            for j, (name, order) in enumerate(zip(joints, chain_orders)):
                np.testing.assert_allclose(_matrices(euler[b, :, j], order), motion.rotations[:, sk.index(name)], atol=1e-9)
    # the paths differ, so must the roots and pelvis yaws (a broadcast bug would make them
    # equal; the limbs may coincide: the heading preset drives them by the stride phase only)
    assert np.abs(full[0] - full[2]).max() > 0.5 and np.abs(pelvis[0] - pelvis[2]).max() > 10.0


def test_chunked_equals_unchunked(model, paths, batch64):
    # chunks of 3: the second holds one path and two padding copies, cut off on the host
    chunked = _batch(model, paths, dtype=jnp.float64, chunk=3)
    for a, b in zip(jax.tree_util.tree_leaves(chunked), jax.tree_util.tree_leaves(batch64)):
        assert isinstance(a, np.ndarray) and a.dtype == np.float64  # streamed into host arrays
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)


def test_streamed_calls_equal_one_call(model, paths, monkeypatch):
    """One chunk per call: the host arrays are filled by two calls, the second padded."""
    from locojax.locomotion import _batch

    kw = dict(output="expmap", dtype=jnp.float64, cleanup=False)
    ref = synthesize_batch(model, paths, **kw)
    monkeypatch.setattr(_batch, "_CHUNKS_PER_CALL", 1)
    got = synthesize_batch(model, paths, chunk=3, **kw)
    for a, b in zip(jax.tree_util.tree_leaves(ref), jax.tree_util.tree_leaves(got)):
        assert isinstance(b, np.ndarray) and a.shape == b.shape
        np.testing.assert_allclose(b, np.asarray(a), rtol=0, atol=1e-10)


@pytest.mark.parametrize("step", [1, 2])
def test_mapped_call_equals_one_vmap(model, paths, batch64, monkeypatch, step):
    """On a CPU a call maps over a few paths at a time (`_map_paths`): a temporaries budget
    that fits ``step`` paths gives that step and the results of one vmap."""
    from locojax.locomotion import _batch as batch_module

    per_path = T * batch_module._TEMP_BYTES["euler"][1] * 2  # float64, with the clean-up
    monkeypatch.setattr(batch_module, "_CPU_TEMP_BUDGET", per_path * step + per_path // 2)
    assert batch_module._map_paths(T, "euler", batch_module.cleanup_options(True), jnp.float64, "cpu") == step
    assert batch_module._map_paths(T, "euler", None, jnp.float64, "gpu") is None
    got = _batch(model, paths, dtype=jnp.float64)
    for a, b in zip(jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(batch64)):
        assert a.shape == b.shape
        np.testing.assert_allclose(np.asarray(a), b, rtol=0, atol=1e-10)


def test_float32_matches_float64(model, paths, batch64):
    # x64 off inside: every intermediate (jnp.zeros defaults included) is then float32.
    with jax.enable_x64(False):
        b32 = jax.tree_util.tree_map(np.asarray, _batch(model, paths, dtype=jnp.float32))
    assert all(a.dtype == np.float32 for a in jax.tree_util.tree_leaves(b32))
    np.testing.assert_allclose(b32[0], batch64[0], atol=1e-4)  # metres
    orders = _euler_orders(model)
    for e32, e64, chain_orders in zip(b32[2], batch64[2], orders[1:]):
        for j, order in enumerate(chain_orders):
            np.testing.assert_allclose(_matrices(e32[:, :, j], order), _matrices(e64[:, :, j], order), atol=1e-3)


def test_cleanup_options_reach_the_batch_as_synthesize(model, paths):
    """``cleanup=FootplantOptions(...)``: the batched clean-up uses those options, as `synthesize` does."""
    flat = FootplantOptions(swing_clearance=0.0)
    res = synthesize_batch(model, paths[:1], output="matrix", dtype=jnp.float64, cleanup=flat)
    motion, lifted = synthesize(model, paths[0], cleanup=flat), synthesize(model, paths[0])
    for (_, joints), R in zip(model.spec.chains, res.chains):
        for j, name in enumerate(joints):
            np.testing.assert_allclose(np.asarray(R)[0, :, j], motion.rotations[:, model.skeleton.index(name)], atol=1e-9)
    # the options made a difference: with the default swing lift the legs move otherwise
    idx = [j for leg in leg_joints(model.skeleton) for j in leg[:3]]
    assert np.abs(lifted.rotations[:, idx] - motion.rotations[:, idx]).max() > 1e-2


@pytest.mark.user_input
def test_bad_chunk(model, paths):
    with pytest.raises(ValueError, match="chunk"):
        synthesize_batch(model, paths, chunk=0)


@pytest.mark.user_input
def test_bad_cleanup(model, paths):
    with pytest.raises(TypeError, match="cleanup must be True, False or a FootplantOptions"):
        synthesize_batch(model, paths, cleanup="yes")
    with pytest.raises(ValueError, match="swing_clearance"):
        synthesize(model, paths[0], cleanup=FootplantOptions(swing_clearance=-1.0))


@pytest.mark.user_input
def test_bad_output_names_the_kinds(model, paths):
    with pytest.raises(ValueError, match="output must be one of 'expmap', 'quat', 'euler', 'matrix', 'positions'"):
        synthesize_batch(model, paths, output="bvh")
    with pytest.raises(ValueError, match="devices"):
        synthesize_batch(model, paths, devices=[])


def test_positions_are_the_motions_forward_kinematics(model, paths):
    res = synthesize_batch(model, paths[:1], output="positions", dtype=jnp.float64, cleanup=False)
    d = res.to_dict()
    assert d["output"] == "positions" and len(d["chains"]) == 5
    motion = synthesize(model, paths[0], cleanup=False)
    sk = model.skeleton
    world = motion.positions() * sk.metres_per_unit
    np.testing.assert_allclose(d["pelvis"][0], world[:, sk.index(model.spec.pelvis)], atol=1e-9)
    np.testing.assert_allclose(d["full_paths"][0], world[:, sk.index(model.spec.pelvis)], atol=1e-9)
    for (_, joints), pos in zip(model.spec.chains, d["chains"]):
        np.testing.assert_allclose(pos[0], world[:, [sk.index(n) for n in joints]], atol=1e-9)


def test_quaternions_without_cleanup_equal_synthesize(model, paths):
    res = synthesize_batch(model, paths[1:2], output="quat", dtype=jnp.float64, cleanup=False)
    motion = synthesize(model, paths[1], cleanup=False)
    sk = model.skeleton
    np.testing.assert_allclose(np.asarray(res.full_paths[0]), motion.root_positions * sk.metres_per_unit, atol=1e-9)
    pelvis = np.asarray(res.pelvis[0])
    np.testing.assert_allclose(np.linalg.norm(pelvis, axis=-1), 1.0, atol=1e-12)
    assert np.all(pelvis[:, 0] >= 0)
    np.testing.assert_allclose(np.asarray(rot.quat_wxyz_to_matrix(pelvis)), motion.rotations[:, sk.index(model.spec.pelvis)], atol=1e-9)
    for (_, joints), q in zip(model.spec.chains, res.chains):
        R = np.asarray(rot.quat_wxyz_to_matrix(q[0]))
        np.testing.assert_allclose(R, motion.rotations[:, [sk.index(n) for n in joints]], atol=1e-9)


def test_expmap_and_quat_pelvis_from_quaternions_equal_the_matrix_route(model, paths):
    """Without the clean-up the pelvis's exp-map and quaternion come from quaternions
    (yaw composed with PS's exp-map); the matrix output takes the matrices."""
    kw = dict(dtype=jnp.float64, cleanup=False)
    R = np.asarray(synthesize_batch(model, paths[:2], output="matrix", **kw).pelvis)
    v = np.asarray(synthesize_batch(model, paths[:2], output="expmap", **kw).pelvis)
    q = np.asarray(synthesize_batch(model, paths[:2], output="quat", **kw).pelvis)
    np.testing.assert_allclose(v, np.asarray(rot.matrix_to_expmap(R)), rtol=0, atol=1e-10)
    np.testing.assert_allclose(q, np.asarray(rot.matrix_to_quat_wxyz(R)), rtol=0, atol=1e-10)


@pytest.mark.parametrize("order_mix", [("ZYX",) * 3, ("XZY", "ZYX", "YXZ")])
@pytest.mark.parametrize("from_matrix", [False, True])
def test_conversions_match_scipy(order_mix, from_matrix):
    """Every output kind, from exp-maps (the cascade) and from matrices (cleaned legs)."""
    r = Rotation.random(5 * len(order_mix), random_state=3)
    v = r.as_rotvec().reshape(5, len(order_mix), 3)
    x = jnp.asarray(r.as_matrix().reshape(5, len(order_mix), 3, 3) if from_matrix else v)
    out = {k: np.asarray(_convert(x, k, order_mix, from_matrix)) for k in OUTPUT_KINDS if k != "positions"}
    R = r.as_matrix().reshape(5, len(order_mix), 3, 3)
    np.testing.assert_allclose(out["matrix"], R, atol=1e-12)
    np.testing.assert_allclose(np.asarray(rot.quat_wxyz_to_matrix(out["quat"])), R, atol=1e-12)
    assert np.all(out["quat"][..., 0] >= 0)
    np.testing.assert_allclose(np.asarray(rot.expmap_to_matrix(out["expmap"])), R, atol=1e-12)
    for j, order in enumerate(order_mix):
        ref = Rotation.from_matrix(R[:, j]).as_euler(order, degrees=True)
        np.testing.assert_allclose(out["euler"][:, j], ref, atol=1e-9)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _run(args, env_extra, timeout=120):
    env = dict(os.environ, PYTHONPATH=str(REPO), **env_extra)
    return subprocess.Popen([sys.executable, *args], cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


_TWO_DEVICES = """
import jax, jax.numpy as jnp, numpy as np
jax.config.update("jax_enable_x64", True)
from locojax.locomotion import load_pretrained, path_from_spec, synthesize_batch
m = load_pretrained()
h, v = float(m.pelvis_height), float(m.walking_speed)
paths = np.stack([path_from_spec(f"line 1; arc 1.5 {a}; line 3", speed=v, fps=120, height=h)[:240] for a in (-60.0, 30.0, 90.0)])
assert len(jax.devices()) == 2
# 3 paths on 2 devices: padded to 4, sharded 2 + 2, cut back to 3
one = synthesize_batch(m, paths, output="expmap", dtype=jnp.float64, devices=jax.devices()[:1])
two = synthesize_batch(m, paths, output="expmap", dtype=jnp.float64)
for a, b in zip(jax.tree_util.tree_leaves(one), jax.tree_util.tree_leaves(two)):
    assert a.shape == b.shape, (a.shape, b.shape)
    assert np.abs(np.asarray(a) - np.asarray(b)).max() <= 1e-6
# a multiple of the device count stays sharded: one path per device
even = synthesize_batch(m, paths[:2], output="expmap", cleanup=False)
for a in jax.tree_util.tree_leaves(even):
    assert [s.data.shape[0] for s in a.addressable_shards] == [1, 1], a.sharding
# chunked on both devices: calls of one path per device, the last padded, streamed to the host
ref = synthesize_batch(m, paths, output="expmap", dtype=jnp.float64, cleanup=False, devices=jax.devices()[:1])
got = synthesize_batch(m, paths, output="expmap", dtype=jnp.float64, cleanup=False, chunk=1)
for a, b in zip(jax.tree_util.tree_leaves(ref), jax.tree_util.tree_leaves(got)):
    assert isinstance(b, np.ndarray) and a.shape == b.shape, (type(b), a.shape, b.shape)
    assert np.abs(np.asarray(a) - b).max() <= 1e-10
print("OK")
"""


def test_two_forced_devices_equal_one():
    flags = "--xla_force_host_platform_device_count=2 --xla_cpu_multi_thread_eigen=false"
    p = _run(["-c", _TWO_DEVICES], {"XLA_FLAGS": flags})
    out, _ = p.communicate(timeout=120)
    assert p.returncode == 0 and "OK" in out, out[-3000:]


@pytest.mark.user_input
def test_distributed_shard_single_process():
    assert distributed_shard(5) == slice(0, 5)
    assert distributed_shard(0) == slice(0, 0)
    with pytest.raises(ValueError, match="n must be"):
        distributed_shard(-1)


def test_two_processes_write_their_shards(model, paths, tmp_path):
    """jax.distributed on localhost: each process synthesises and writes its own slice."""
    port = _free_port()
    script = str(REPO / "benchmarks" / "distributed_synthesis.py")
    common = ["--coordinator", f"localhost:{port}", "--num-processes", "2", "--paths", "3", "--frames", str(T),
              "--output", "expmap", "--dtype", "float64", "--no-cleanup", "--out", str(tmp_path)]
    procs = [_run([script, *common, "--process-id", str(i)], {}) for i in range(2)]
    outs = [p.communicate(timeout=120)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), "\n".join(o[-2000:] for o in outs)
    files = sorted(tmp_path.glob("*.npz"))
    assert [f.name for f in files] == ["walks_000000.npz", "walks_000002.npz"]
    parts = [np.load(f) for f in files]
    assert [p["full_paths"].shape[0] for p in parts] == [2, 1]
    got = np.concatenate([p["paths"] for p in parts])
    ref = synthesize_batch(model, got, output="expmap", dtype=jnp.float64, cleanup=False).to_dict()
    np.testing.assert_allclose(np.concatenate([p["full_paths"] for p in parts]), ref["full_paths"], atol=1e-6)
    np.testing.assert_allclose(np.concatenate([p["pelvis"] for p in parts]), ref["pelvis"], atol=1e-6)
    for k in range(5):
        np.testing.assert_allclose(np.concatenate([p[f"chain{k}"] for p in parts]), ref["chains"][k], atol=1e-6)


def _random_block(rng, n, m, p):
    from locojax import StateSpace
    from locojax.locomotion._block import Block

    A = rng.standard_normal((n, n))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    mats = (A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m)))
    vecs = (rng.standard_normal(m), rng.uniform(0.5, 2.0, m), rng.standard_normal(p), rng.standard_normal(n))
    return Block(StateSpace(*(jnp.asarray(x) for x in mats)), *(jnp.asarray(v) for v in vecs))


@pytest.mark.parametrize("case", ["pretrained", "every chain on the pelvis"])
def test_cascade_outputs_equal_one_rollout(model, case):
    """The batch's rollout (lifted, each chain from the state blocks it depends on) against
    `simulate` of the joint system: also where PS drives every chain, so that the legs and
    trunk depend on PS's states and the arms on the trunk's and PS's."""
    import dataclasses

    from locojax import simulate
    from locojax.locomotion._batch import _SCAN_BLOCK, _cascade_outputs, _state_blocks
    from locojax.locomotion._features import chain_columns
    from locojax.locomotion._synthesis import ps_cascade

    m = model
    if case != "pretrained":
        rng = np.random.default_rng(0)
        preset = dataclasses.replace(m.preset, pelvis_inputs=(True,) * 5)
        nf = preset.n_features
        ps = _random_block(rng, 3, nf, 3)
        chains = tuple(
            _random_block(rng, b.model.nstates, len(chain_columns(preset, k)), b.model.noutputs)
            for k, b in enumerate(m.chains)
        )
        m = dataclasses.replace(m, preset=preset, ps=ps, chains=chains)
        assert _state_blocks(preset) == ((0,), (0, 1), (0, 2), (0, 3), (0, 3, 4), (0, 3, 5))
    else:
        assert _state_blocks(m.preset) == ((0,), (1,), (2,), (3,), (3, 4), (3, 5))
    system = ps_cascade(m, m.preset.n_features)
    rng = np.random.default_rng(1)
    T = 4 * _SCAN_BLOCK + 3  # not whole blocks
    w = jnp.asarray(np.concatenate([rng.standard_normal((T, m.preset.n_features)), np.ones((T, 1))], axis=1))
    x0 = jnp.asarray(rng.standard_normal(system.nstates))
    ref = np.asarray(simulate(system, w, x0))
    got = np.concatenate([np.asarray(y) for y in _cascade_outputs(m, system, w, x0)], axis=1)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-10)


def test_phase_per_path_equals_synthesize(model, paths):
    """``phase``: each path's first stride phase, as `synthesize(..., phase=...)`; the
    walks differ by phase, the default is the model's ``phase0``, and a whole cycle more
    gives the same walk (the walk starts at the periodic state of its phase)."""
    phases = np.array([0.3, 2.0, -1.0, 4.0])
    kw = dict(output="matrix", dtype=jnp.float64)
    got = synthesize_batch(model, paths, phase=phases, **kw)
    sk = model.skeleton
    for b in range(paths.shape[0]):
        motion = synthesize(model, paths[b], phase=float(phases[b]), seed=b)
        for (_, joints), R in zip(model.spec.chains, got.chains):
            for j, name in enumerate(joints):
                np.testing.assert_allclose(np.asarray(R[b, :, j]), motion.rotations[:, sk.index(name)], atol=1e-9)
    same = synthesize_batch(model, paths[:1], phase=0.3 + 2 * np.pi, **kw)
    np.testing.assert_allclose(np.asarray(same.chains[0][0]), np.asarray(got.chains[0][0]), atol=1e-9)
    default = synthesize_batch(model, paths[:2], **kw)
    explicit = synthesize_batch(model, paths[:2], phase=float(model.gait.phase0), **kw)
    for a, b in zip(jax.tree_util.tree_leaves(default), jax.tree_util.tree_leaves(explicit)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    other = synthesize_batch(model, paths[:1], phase=0.3 + np.pi, **kw)  # half a stride on
    assert np.abs(np.asarray(other.chains[0][0]) - np.asarray(got.chains[0][0])).max() > 0.1


@pytest.mark.user_input
@pytest.mark.parametrize("phase", [float("nan"), [0.0, 1.0], "1.0", True, np.zeros((4, 1))])
def test_bad_phase(model, paths, phase):
    with pytest.raises(ValueError, match="phase must be"):
        synthesize_batch(model, paths, phase=phase)


@pytest.mark.user_input
def test_synthesize_bad_phase(model, paths):
    with pytest.raises(ValueError, match="phase must be a finite number"):
        synthesize(model, paths[0], phase=float("inf"))
    with pytest.raises(ValueError, match="phase applies to artificial paths"):
        synthesize(model, paths[0], real=True, phase=1.0)
