"""Batch synthesis: many artificial paths in one jitted call, in the output kind asked for.

The pipeline per path is `drive` (gait generator, PS, the five-chain cascade: one linear
system rolled out by the lifted recursion, four time steps a scan step), the
optional foot-plant clean-up (`clean_chain_rotations`, on the legs only) and one
conversion of every joint rotation into the requested kind; the batch is ``jax.vmap``
over paths and ``jax.shard_map`` over the local devices (a one-axis ``Mesh`` named
``"batch"``; on a CPU ``lax.map`` over a few paths at a time), and a chunked batch a few
chunks per call, streamed into host arrays. Across hosts, each ``jax.distributed``
process synthesises the slice `distributed_shard` gives it.
"""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P
from jaxtyping import Array, ArrayLike, Float

from .. import rotations as _rot
from ._footplant import FootplantOptions, _fk, clean_chain_rotations, cleanup_options
from ._model import LocomotionModel
from .. import _checks
from .._statespace import StateSpace, _lifted_maps, _lifted_states
from ._features import from_heading_frame, path_features, pelvis_rotation
from ._gait import path_speed_turn
from ._paths import heading_from_path
from ._synthesis import _with_one, check_speed, drive, euler_orders, periodic_state, ps_cascade, starts_mid_stride, zigzag

#: Output kinds of `synthesize_batch`, cheapest first: the cascade's exp-maps as they come,
#: unit quaternions (one sin/cos pair per joint), Euler angles in each joint's BVH order
#: (three atan2 more), rotation matrices, world joint positions (forward kinematics).
OUTPUT_KINDS = ("expmap", "quat", "euler", "matrix", "positions")

_LEGS = 2  # the clean-up changes chains S1, S2 (the legs) and the pelvis position only


class BatchSynthesis(eqx.Module):
    """Result of `synthesize_batch`: B walks of T frames.

    ``full_paths`` (B, T, 3): the pelvis path in metres (zig-zag added; after the
    clean-up's root adjustment). ``pelvis`` and ``chains`` (a tuple of five, S1..S5 in
    the chain spec's order, each (B, T, joints, ...)) hold the pelvis's and every chain
    joint's rotation (local, ``v_parent = R v_child``) in the ``output`` kind:

    * ``"expmap"``: (..., 3) rad, ``v = theta u`` (the cascade's output; the cleaned legs
      and the pelvis have ``|v| <= pi``).
    * ``"quat"``: (..., 4) unit quaternions ``[w, x, y, z]`` with ``w >= 0``.
    * ``"euler"``: (..., 3) degrees, intrinsic, in each joint's BVH channel order
      (``orders``), middle angle in [-90, 90]: ready for a BVH file.
    * ``"matrix"``: (..., 3, 3).
    * ``"positions"``: (..., 3) world joint positions in metres instead of rotations
      (``pelvis`` is the pelvis joint's position).

    ``orders`` is `euler_orders` of the model: the pelvis's, then each chain's joints'.
    The arrays are JAX arrays on the devices after one call, NumPy arrays on the host
    after a chunked run (``chunk`` smaller than the batch).
    """

    full_paths: Float[Array | np.ndarray, "batch time 3"]
    pelvis: Array | np.ndarray
    chains: tuple[Array | np.ndarray, ...]
    output: str = eqx.field(static=True)
    orders: tuple = eqx.field(static=True)

    def __check_init__(self):
        if self.output not in OUTPUT_KINDS:
            raise ValueError(f"BatchSynthesis: output must be one of {', '.join(OUTPUT_KINDS)}, got {self.output!r}")

    def to_dict(self) -> dict:
        """Plain numpy arrays and strings (for ``np.savez`` or JSON): a host copy."""
        return {
            "output": self.output,
            "orders": [self.orders[0], [list(o) for o in self.orders[1:]]],
            "full_paths": np.asarray(self.full_paths),
            "pelvis": np.asarray(self.pelvis),
            "chains": [np.asarray(c) for c in self.chains],
        }


def _check_output(output) -> str:
    if not isinstance(output, str) or output not in OUTPUT_KINDS:
        raise ValueError(f"output must be one of {', '.join(repr(k) for k in OUTPUT_KINDS)}, got {output!r}")
    return output


@_rot._flat(1)
def _from_expmap(v: Array, kind: str, order: str) -> Array:
    """(..., 3) exp-maps -> ``kind``, computed on the separate components (`_stack_last`)."""
    if kind == "expmap":
        return v
    w, x, y, z = _rot._exp_parts(v[..., 0], v[..., 1], v[..., 2])  # |q| = 1
    if kind == "quat":
        sign = jnp.where(w < 0, -1.0, 1.0)  # w >= 0, as `matrix_to_quat_wxyz`
        return _rot._stack_last((sign * w, sign * x, sign * y, sign * z))
    if kind == "euler":
        angles = _rot._q2e_parts(w, x, y, z, _rot._parse_order(order, "synthesize_batch"))
        return _rot._stack_last(tuple(jnp.rad2deg(a) for a in angles), fused=True)
    return _rot._stack_matrix(_rot._q2m_parts(w, x, y, z))


def _from_matrix(R: Array, kind: str, order: str) -> Array:
    if kind == "matrix":
        return R
    if kind == "euler":
        return jnp.rad2deg(_rot._m2e(R, _rot._parse_order(order, "synthesize_batch")))
    q = _rot._m2q(R)
    return q if kind == "quat" else _rot._log(q)


def _convert(x: Array, kind: str, orders: tuple, from_matrix: bool) -> Array:
    """(T, joints, 3) exp-maps or (T, joints, 3, 3) matrices -> (T, joints, ...) of ``kind``.

    Joints sharing an Euler order are converted as one array (one fused kernel, not one
    per joint); other kinds do not depend on the order.
    """
    f = _from_matrix if from_matrix else _from_expmap
    if kind != "euler" or len(set(orders)) == 1:
        return f(x, kind, orders[0])
    out = [None] * len(orders)
    for order in dict.fromkeys(orders):
        idx = [j for j, o in enumerate(orders) if o == order]
        y = f(x[:, np.asarray(idx)], kind, order)
        for n, j in enumerate(idx):
            out[j] = y[:, n]
    return jnp.stack(out, axis=1)


def _positions(skeleton, spec, full, pelvis_R, mats):
    """World positions (metres) of the pelvis and of every chain joint, as `chains_to_motion`
    poses the skeleton: dropped joints identity, rest offsets, pelvis ancestors identity."""
    T, dtype = full.shape[0], full.dtype
    pelvis = skeleton.index(spec.pelvis)
    offsets = jnp.asarray(skeleton.offsets).astype(dtype)
    # the pelvis's offsets from the root (identity rotations between), as in
    # `clean_chain_rotations`: the root sits at the pelvis position minus them
    ancestors = _ancestry(skeleton.parents, pelvis)[:-1]
    shift = jnp.sum(offsets[np.asarray(ancestors, dtype=int)], axis=0) if ancestors else jnp.zeros(3, dtype)
    idx = [[skeleton.index(n) for n in joints] for _, joints in spec.chains]
    flat = [pelvis] + [i for c in idx for i in c]
    rot = jnp.broadcast_to(jnp.eye(3, dtype=dtype), (T, skeleton.n_joints, 3, 3))
    rot = rot.at[:, np.asarray(flat)].set(jnp.concatenate([pelvis_R[:, None]] + list(mats), axis=1))
    tr = jnp.broadcast_to(offsets[None], (T, skeleton.n_joints, 3))
    tr = tr.at[:, 0].set(full / skeleton.metres_per_unit - shift[None])
    parents = tuple(skeleton.parents)
    needed = sorted({a for i in flat for a in _ancestry(parents, i)})
    _, pos = _fk(rot, tr, parents, needed)
    mpu = skeleton.metres_per_unit
    return pos[pelvis] * mpu, tuple(jnp.stack([pos[i] for i in c], axis=1) * mpu for c in idx)


def _ancestry(parents, j):
    out = []
    while j >= 0:
        out.append(j)
        j = parents[j]
    return out


#: Time steps per scan step of the batch's rollout, the lifted recursion of `simulate`
#: with ``block``: 4 was fastest of 2-8 (64 paths of 1200 frames, float32, one core: the
#: joint system's rollout 6.2 ms, 7.4 at 2, 8.5 at 8, 12.9 plain; measured).
_SCAN_BLOCK = 4
_HIGHEST = jax.lax.Precision.HIGHEST  # float32 products in full precision on every device


def _state_blocks(preset) -> tuple[tuple[int, ...], ...]:
    """Per output group of `ps_cascade` (PS, S1..S5) the state blocks (0 PS, 1..5 the
    chains) its outputs depend on: the group's own and, transitively, those that drive it
    (PS drives the chains with ``pelvis_inputs`` among S1..S3, the trunk S3 the arms with
    ``pelvis_inputs``, through the lower neck). The other blocks of C A^i are zero."""
    drivers = {0: ()}
    for k in range(5):
        if k < 3:
            drivers[k + 1] = (0,) if preset.pelvis_inputs[k] else ()
        else:
            drivers[k + 1] = (3,) if preset.pelvis_inputs[k] else ()

    def deps(b):
        return {b}.union(*(deps(d) for d in drivers[b]))

    return tuple(tuple(sorted(deps(b))) for b in range(6))


def _cascade_outputs(model: LocomotionModel, system: StateSpace, w, x0) -> list:
    """`simulate` of `ps_cascade` (lifted, `_SCAN_BLOCK` steps at a time), each output
    group (PS, S1..S5) computed on its own from the state blocks it depends on
    (`_state_blocks`): C is block-sparse, and the groups come out as separate arrays
    without slicing one output."""
    T, K = w.shape[0], _SCAN_BLOCK
    xs, ub = _lifted_states(system, w, x0, K)
    O, L = _lifted_maps(system, K, x0.dtype)
    sizes = [model.ps.model.nstates] + [b.model.nstates for b in model.chains]
    starts = np.cumsum([0] + sizes)
    widths = [model.ps.model.noutputs] + [b.model.noutputs for b in model.chains]
    first = np.cumsum([0] + widths)
    p, out = first[-1], []
    for g, blocks in enumerate(_state_blocks(model.preset)):
        cols = np.concatenate([np.arange(starts[b], starts[b + 1]) for b in blocks])
        rows = (np.arange(K)[:, None] * p + np.arange(first[g], first[g + 1])[None]).ravel()
        y = jnp.dot(xs[:, cols], O[rows][:, cols].T, precision=_HIGHEST) + jnp.dot(ub, L[rows].T, precision=_HIGHEST)
        out.append(y.reshape(-1, widths[g])[:T])
    return out


def _drive(model: LocomotionModel, joint: StateSpace | None, main, phase0, seed, pelvis_quat: bool = False):
    """`drive` of an artificial path -> (full path, pelvis rotations, five chain outputs).

    In the heading preset PS is driven by the path features alone, as are the chains, so
    PS and the cascade roll out as one system (``joint``, the model's `ps_cascade`): one
    scan over time where `drive` runs two, from the same initial state as `drive`. The
    paper's preset (PS on the absolute path, chains on the pelvis exp-map) keeps `drive`. ``pelvis_quat`` (heading preset only) gives the pelvis
    rotation as quaternion components (w, x, y, z), the heading's yaw composed with PS's
    exp-map, ``q_yaw(psi) q(v)``, without the rotation matrices.
    """
    preset = model.preset
    if preset.pelvis_frame != "heading":
        assert not pelvis_quat
        full, _, pelvis_R, outs = drive(model, main, None, model.fps, phase=phase0, seed=seed)
        return full, pelvis_R, outs
    gait, fps = model.gait, model.fps
    psi = heading_from_path(main)
    speed, turn = path_speed_turn(main, psi, fps)
    phase = gait.generate_phase(speed, fps, phase0)
    full = main + from_heading_frame(zigzag(model, gait, phase, speed, seed), psi)
    feats = path_features(preset, phase, speed, turn)
    if starts_mid_stride(model):  # as `drive`
        x0 = periodic_state(model, gait, joint.A, joint.B, phase[0], speed[0], turn[0])
    else:
        x0 = jnp.concatenate([model.ps.x0] + [b.x0 for b in model.chains])
    ps_out, *outs = _cascade_outputs(model, joint, _with_one(feats), x0)
    if pelvis_quat:
        w, x, yq, z = _rot._exp_parts(ps_out[:, 0], ps_out[:, 1], ps_out[:, 2])
        s, c = _rot._sin_cos(psi / 2)  # q_yaw = (c, 0, s, 0): about +y, as `yaw_matrix`
        pelvis = (c * w - s * yq, c * x + s * z, c * yq + s * w, c * z - s * x)
    else:
        pelvis = pelvis_rotation(preset, ps_out, psi)
    return full, pelvis, tuple(outs)


def _one_path(model: LocomotionModel, joint, main, phase0, seed, kind: str, cleanup: FootplantOptions | None):
    """One artificial path (T, 3) with its first stride phase and variation seed (None:
    none) -> (full path, pelvis, five chains) in ``kind``; ``cleanup`` the clean-up's
    options, None for none."""
    orders = euler_orders(model)
    # exp-map and quaternion output of the pelvis straight from quaternions (no clean-up,
    # which adjusts the pelvis as a matrix)
    pelvis_quat = cleanup is None and kind in ("expmap", "quat") and model.preset.pelvis_frame == "heading"
    full, pelvis_R, outs = _drive(model, joint, main, phase0, seed, pelvis_quat)
    T = main.shape[0]
    v = [o.reshape(T, -1, 3) for o in outs]
    mats = [None] * len(v)  # chains known as matrices (the cleaned legs)
    if cleanup is not None:
        eye = jnp.eye(3, dtype=full.dtype)
        # the clean-up's forward kinematics reach the toes only: trunk and arms as identity
        given = tuple(
            _from_expmap(x, "matrix", "") if k < _LEGS else jnp.broadcast_to(eye, x.shape[:-1] + (3, 3))
            for k, x in enumerate(v)
        )
        full, pelvis_R, cleaned = clean_chain_rotations(
            model.skeleton, model.spec, model.fps, full, pelvis_R, given, options=cleanup
        )
        mats[:_LEGS] = cleaned[:_LEGS]
    if kind == "positions":
        R = tuple(m if m is not None else _from_expmap(x, "matrix", "") for m, x in zip(mats, v))
        pelvis, chains = _positions(model.skeleton, model.spec, full, pelvis_R, R)
        return full, pelvis, chains
    if pelvis_quat:
        w, x, y, z = pelvis_R
        sign = jnp.where(w < 0, -1.0, 1.0)  # w >= 0, as `matrix_to_quat_wxyz`
        q = _rot._stack_last((sign * w, sign * x, sign * y, sign * z))
        pelvis = q if kind == "quat" else _rot._log(q)
    else:
        pelvis = _from_matrix(pelvis_R, kind, orders[0])
    chains = [None if m is None else _convert(m, kind, o, True) for m, o in zip(mats, orders[1:])]
    # the chains still exp-maps are converted as one array (their joints side by side):
    # one pass over the cascade's output, where five slices of it took twice as long
    rest = [k for k, m in enumerate(mats) if m is None]
    if rest:
        sizes = [v[k].shape[1] for k in rest]
        x = jnp.concatenate([v[k] for k in rest], axis=1)
        y = _convert(x, kind, tuple(o for k in rest for o in orders[1 + k]), False)
        for k, a, b in zip(rest, np.cumsum([0] + sizes[:-1]), np.cumsum(sizes)):
            chains[k] = y[:, a:b]
    return full, pelvis, tuple(chains)


#: XLA's temporaries per float32 character-frame of a call, per output kind, without and
#: with the clean-up (bytes; `memory_analysis` of the compiled call, 64 paths of 10 s).
_TEMP_BYTES = {
    "expmap": (368, 1501),
    "quat": (616, 1501),
    "euler": (580, 1501),
    "matrix": (1408, 1432),
    "positions": (3396, 3536),
}

#: The temporaries a call holds at a time on a CPU (``lax.map`` over its paths). XLA's CPU
#: runtime allocates a call's temporaries with malloc, and glibc maps blocks above its
#: mmap threshold (32 MiB at most) afresh on every call, so such a call touches every page
#: of them anew: minor page faults, about 3 us per 4 KiB page here (64 ten-second paths,
#: Euler output, one vmap: 11 thousand a call, a fifth of its time). Below the threshold
#: glibc can reuse the block from call to call; whether it does depends on the heap's
#: history (three of eight fresh processes with exp-map output still mapped their 25.8 MB
#: block afresh on every call: benchmarks/results/synthesis_cpu.md, run 10), and the
#: smaller the block, the fewer pages such a call touches. With the lifted rollout a call
#: computing 16 paths at a time is as fast as one computing 64 (fresh processes, Euler
#: output, three each: 37.7-38.6 ms at 16, 39.1-48.9 at 32; measured), so the budget is
#: well below the threshold.
_CPU_TEMP_BUDGET = 14 * 2**20


def _map_paths(frames: int, kind: str, cleanup, dtype, platform: str) -> int | None:
    """Paths per device that one call computes at a time (``None``: all at once, as on a GPU)."""
    if platform != "cpu":
        return None
    per_path = frames * _TEMP_BYTES[kind][cleanup is not None] * jnp.dtype(dtype).itemsize // 4
    n = max(1, _CPU_TEMP_BUDGET // per_path)
    # a power of two: a batch of 2^k paths splits into equal steps (lax.map computes a
    # remainder in buffers of its own, which would take the call over the threshold)
    return 1 << (n.bit_length() - 1)


def _local_batch(model, joint, x, kind, cleanup, chunk):
    """The paths, their first stride phases and their variation seeds (or None) ``x`` on
    one device: vmapped, ``chunk`` at a time when given."""

    def one(path_phase_seed):
        return _one_path(model, joint, *path_phase_seed, kind, cleanup)

    if chunk is None or chunk >= x[0].shape[0]:
        return jax.vmap(one)(x)
    # lax.map vmaps `one` over `chunk` paths at a time, so only one chunk's intermediates
    # are live, in buffers the call allocates once
    return jax.lax.map(one, x, batch_size=chunk)


def _cast(model, dtype):
    return jax.tree_util.tree_map(lambda a: a.astype(dtype) if eqx.is_inexact_array(a) else a, model)


@eqx.filter_jit
def _batch_jit(model, joint, x, kind, cleanup, mesh, dtype, chunk=None):
    """One call on ``x`` = (paths, first stride phases, variation seeds or None), already
    in ``dtype`` (the seeds uint32), ``chunk``
    paths per device at a time;
    the model and ``joint`` (its `ps_cascade`, built on the host in float64; None in the
    paper's preset) are cast inside, where the casts cost nothing at run time."""
    model, joint = _cast((model, joint), dtype)
    if mesh is None:
        return _local_batch(model, joint, x, kind, cleanup, chunk)
    params, static = eqx.partition((model, joint), eqx.is_array)

    def local(p, xs):
        return _local_batch(*eqx.combine(p, static), xs, kind, cleanup, chunk)

    # every device rolls out its own paths: no collective, the model replicated; the
    # scans start from replicated initial states, so the varying-axis check is off
    return jax.shard_map(local, mesh=mesh, in_specs=(P(), P("batch")), out_specs=P("batch"), check_vma=False)(
        params, x
    )


_CHECK_BLOCK = 256  # paths checked at a time: bounded float64 temporaries


def _check_paths(model, paths: np.ndarray) -> None:
    """`_checks.path` and `check_speed` for every path, vectorised over blocks of paths
    (float64, as `check_speed`); per path to name a bad one."""
    lo, hi = model.gait.allowed_speeds()
    for s in range(0, paths.shape[0], _CHECK_BLOCK):
        block = np.asarray(paths[s : s + _CHECK_BLOCK], np.float64)
        ok = block.shape[1] >= 4 and bool(np.all(np.isfinite(block)))
        if ok:
            v = np.linalg.norm(np.diff(block[:, :, [0, 2]], axis=1), axis=2) * model.fps
            ok = bool(v.min() >= lo and v.max() <= hi)
        if ok:
            continue
        for k, p in enumerate(block):
            try:
                check_speed(model, _checks.path("", p))
            except ValueError as e:
                raise ValueError(f"paths[{s + k}]: {e}") from None


def _mesh(devices) -> Mesh | None:
    if isinstance(devices, Mesh):
        if devices.axis_names != ("batch",):
            raise ValueError(f"devices: a Mesh must have the one axis ('batch',), got {devices.axis_names}")
        return devices if devices.size > 1 else None
    devs = jax.local_devices() if devices is None else list(devices)
    if not devs:
        raise ValueError("devices must name at least one device (or be None: all local devices)")
    return Mesh(np.asarray(devs), ("batch",)) if len(devs) > 1 else None


def _platform(devices) -> str:
    if isinstance(devices, Mesh):
        return devices.devices.flat[0].platform
    return (jax.local_devices() if devices is None else list(devices))[0].platform


def synthesize_batch(
    model: LocomotionModel,
    paths: Float[ArrayLike, "batch time 3"],
    *,
    output: str = "euler",
    dtype=jnp.float32,
    chunk: int | None = None,
    cleanup: bool | FootplantOptions = True,
    devices: Sequence[jax.Device] | Mesh | None = None,
    phase: float | Float[ArrayLike, " batch"] | None = None,
    seed: int | ArrayLike | None = 0,
) -> BatchSynthesis:
    """Many characters at once: artificial paths (batch, time, 3) in metres -> a `BatchSynthesis`.

    One jit-compiled call rolls out the gait generator, PS and the five chains (one
    linear system, `ps_cascade`) for every path (as `synthesize` with ``real=False``), holds planted feet in place (``cleanup``:
    True, False or a `FootplantOptions`, the same clean-up as `synthesize`, run on the legs
    inside the call) and converts each
    rotation once into ``output`` (see `OUTPUT_KINDS` and `BatchSynthesis`): choose the
    kind you use, the conversions are most of the cost. Runs in ``dtype`` (float32 by
    default: synthesis needs no float64; float32 Euler angles use a polynomial atan2
    accurate to 3e-7 rad).

    ``chunk`` (paths per chunk and device, default: all) bounds peak memory: the batch is
    processed ``chunk`` paths (per device) at a time, `_CHUNKS_PER_CALL` chunks per call
    of one compiled program (``lax.map`` inside the call; the last chunk padded with
    copies of its last path), and each call's result is copied into host (NumPy) arrays
    allocated once for the whole batch while the next call computes; the results equal
    those of one call. Besides that output (Euler angles: 288 B per character-frame),
    two calls' results and XLA's temporaries are live (on a CPU those of the few paths a
    call computes at a time, below, 8-21 MiB; elsewhere one chunk's, about 0.6 KiB per
    float32 character-frame with Euler output, 1.5 KiB with the clean-up), so use e.g.
    ``chunk=64`` for thousands of paths (8192 paths of 10 s, Euler output, clean-up on:
    peak resident memory 3.84 GiB on a CPU, of which the output is 2.6 GiB; measured).

    On a CPU a call computes as many paths per device at a time (``lax.map``, a power of
    two) as keep XLA's temporaries under 14 MiB, well below glibc's mmap threshold, so that
    glibc can reuse them from call to call instead of mapping them afresh (10 s paths at 120 Hz,
    float32: 32 with exp-map output, 16 with quaternions and Euler angles, 8 with the
    clean-up). Results the same, and faster than one vmap in fresh processes (64 paths,
    Euler angles: 38 ms against 60, with 12 thousand page faults a call; measured).

    ``devices`` (default: every local device, ``jax.local_devices()``) runs data-parallel:
    the batch axis of a one-axis ``Mesh`` named ``"batch"`` (pass one, or a device list)
    is sharded, each device synthesises its paths (``jax.shard_map``; no communication),
    and the results of one call stay sharded on the devices. A batch that is not a multiple of the
    device count is padded with copies of its last path and the padding dropped. In a
    ``jax.distributed`` run, pass each process's own slice (`distributed_shard`).

    ``phase`` (radians): the stride phase at each path's first frame, one number for all
    or one per path (default: the model's ``gait.phase0`` for all, as `synthesize`), so
    that a crowd does not step in unison, e.g. ``phase=rng.uniform(0, 2 * np.pi, B)``.

    ``seed``: the seed of each path's stride-to-stride variation of the zig-zag (as
    `synthesize`'s): an int ``s`` gives path ``i`` the seed ``s + i``, so that no two
    characters vary alike; or one int per path (in a ``jax.distributed`` run, e.g.
    ``seed=np.arange(len(paths))[distributed_shard(len(paths))]``, so that the processes'
    characters differ too); None leaves the variation out. Path ``i`` equals
    `synthesize` of it with its phase and seed.

    ValueError for malformed paths, speeds the model cannot walk (`check_speed`, per
    path: a host copy of ``paths``), a bad ``chunk``, ``phase``, ``seed`` or ``output``.
    """
    kind = _check_output(output)
    cleanup = cleanup_options(cleanup)
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise ValueError(f"chunk must be a positive int (paths per chunk) or None, got {chunk!r}")
    if not isinstance(paths, (np.ndarray, jax.Array)):
        paths = np.asarray(paths)
    shape = tuple(paths.shape)
    if len(shape) != 3 or shape[2] != 3:
        raise ValueError(f"paths must have shape (batch, time, 3), got {shape}")
    if shape[0] < 1:
        raise ValueError("paths must hold at least one path")
    _check_paths(model, paths)
    x = (paths, _check_phases(model, phase, shape[0]), _check_seeds(seed, shape[0]))
    mesh = _mesh(devices)
    # PS and the cascade as one system, built on the host in float64 and rounded once to
    # ``dtype`` in the call (built in float32, its affine columns lose three digits)
    joint = ps_cascade(model, model.preset.n_features, host=True) if model.preset.pelvis_frame == "heading" else None
    orders = euler_orders(model)
    B, n_dev = shape[0], 1 if mesh is None else mesh.size
    step = None if chunk is None else chunk * n_dev
    inner = _map_paths(shape[1], kind, cleanup, dtype, _platform(devices))
    if step is None or step >= B:
        full, pelvis, chains = _run(model, joint, x, kind, cleanup, mesh, dtype, B, inner)
        return BatchSynthesis(full, pelvis, tuple(chains), kind, orders)
    inner = chunk if inner is None else min(chunk, inner)
    return _streamed(model, joint, x, kind, cleanup, mesh, dtype, chunk, inner, orders)


def _check_phases(model, phase, B: int) -> np.ndarray:
    """``phase`` -> (B,) float64 radians: None (``gait.phase0``), a number or B finite numbers."""
    if phase is None:
        return np.full(B, float(model.gait.phase0))
    if isinstance(phase, (int, float, np.integer, np.floating)) and not isinstance(phase, bool):
        phase = np.full(B, float(phase))
    a = np.asarray(phase)
    if a.shape != (B,) or a.dtype.kind not in "iuf" or not np.all(np.isfinite(a)):
        raise ValueError(f"phase must be None, a finite number or {B} finite numbers (radians, one per path), got {phase!r}"[:300])
    return a.astype(np.float64)


def _check_seeds(seed, B: int) -> np.ndarray | None:
    """``seed`` -> (B,) uint32 seeds, or None: an int s (path i: s + i) or B ints, all in [0, 2^32)."""
    if seed is None:
        return None
    one = isinstance(seed, (int, np.integer)) and not isinstance(seed, bool)
    a = int(seed) + np.arange(B, dtype=np.int64) if one else np.asarray(seed)
    if a.shape != (B,) or a.dtype.kind not in "iu" or a.size and (a.min() < 0 or a.max() >= 2**32):
        raise ValueError(f"seed must be None, an int or {B} ints (one per path), all in [0, 2**32), got {seed!r}"[:300])
    return a.astype(np.uint32)


def _put(x, mesh, dtype, n: int):
    """(paths, phases, seeds), n or fewer -> the device input of one call: floating arrays
    in ``dtype``, padded to ``n`` paths with copies of the last one, sharded over ``mesh``."""
    return jax.tree_util.tree_map(lambda a: _put_one(a, mesh, dtype, n), x)


def _put_one(x, mesh, dtype, n: int):
    dtype = dtype if jnp.issubdtype(x.dtype, jnp.floating) else x.dtype
    x = np.asarray(x, dtype) if isinstance(x, np.ndarray) else jnp.asarray(x, dtype)
    pad = n - x.shape[0]
    if pad:
        xp = np if isinstance(x, np.ndarray) else jnp
        x = xp.concatenate([x, xp.broadcast_to(x[-1:], (pad,) + x.shape[1:])], axis=0)
    if mesh is None:
        return jnp.asarray(x)
    return jax.device_put(x, NamedSharding(mesh, P("batch")))


def _run(model, joint, x, kind, cleanup, mesh, dtype, B, inner):
    """The whole batch in one call, ``inner`` paths per device at a time; on a mesh, padded
    to a multiple of its size."""
    n = B if mesh is None else B + (-B % mesh.size)
    out = _batch_jit(model, joint, _put(x, mesh, dtype, n), kind, cleanup, mesh, dtype, inner)
    if n != B:
        out = jax.tree_util.tree_map(lambda a: a[:B], out)
    return out


#: Chunks per call of a streamed batch: XLA's CPU runtime allocates a call's temporaries
#: afresh (page faults on first touch), so a call runs more than one chunk (``lax.map``)
#: in the same buffers; two calls' results are live at most, beside the host output
#: (8192 paths of 10 s, Euler output, chunks of 128: peak RSS 3.48 GiB at one chunk per
#: call, 3.57 at two, 4.31 at four; measured).
_CHUNKS_PER_CALL = 2


def _streamed(model, joint, x, kind, cleanup, mesh, dtype, chunk, inner, orders) -> BatchSynthesis:
    """The batch in calls of `_CHUNKS_PER_CALL` chunks, copied into host arrays allocated
    once; each call computes ``inner`` paths per device at a time.

    Calls are dispatched asynchronously: call k + 1 is computing while call k's result
    is copied out and its device buffers released, so at most two calls' results and one
    chunk's temporaries are live besides the host output. The last call holds the
    remaining chunks, the last of them padded with copies of its last path.
    """
    B = x[0].shape[0]
    step = chunk * (1 if mesh is None else mesh.size)  # paths per chunk, all devices
    per_call = step * _CHUNKS_PER_CALL
    host = pending = None
    for s in range(0, B, per_call):
        n = min(per_call, -(-(B - s) // step) * step)
        part = _put(jax.tree_util.tree_map(lambda a: a[s : s + n], x), mesh, dtype, n)
        out = _batch_jit(model, joint, part, kind, cleanup, mesh, dtype, inner)
        if host is None:  # shapes and dtypes are known before the values
            host = jax.tree_util.tree_map(lambda a: np.empty((B,) + a.shape[1:], a.dtype), out)
        if pending is not None:
            _copy_out(host, *pending)
        pending = (s, out)
    _copy_out(host, *pending)
    full, pelvis, chains = host
    return BatchSynthesis(full, pelvis, tuple(chains), kind, orders)


def _copy_out(host, start, out) -> None:
    for dst, src in zip(jax.tree_util.tree_leaves(host), jax.tree_util.tree_leaves(out)):
        n = min(src.shape[0], dst.shape[0] - start)
        dst[start : start + n] = np.asarray(src)[:n]
        src.delete()


def distributed_shard(n: int) -> slice:
    """The slice of ``n`` items that this ``jax.distributed`` process handles.

    Contiguous, in process order, sizes differing by at most one; the whole range in a
    single-process run. Each process synthesises and writes its own slice::

        jax.distributed.initialize(coordinator_address="host0:1234", num_processes=P, process_id=i)
        part = distributed_shard(len(paths))
        result = synthesize_batch(model, paths[part])   # this host's devices
        np.savez(f"walks_{part.start:06d}.npz", **flat(result.to_dict()))

    (``benchmarks/distributed_synthesis.py`` is a runnable example.)
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"distributed_shard: n must be a non-negative int (the number of paths), got {n!r}")
    count, index = jax.process_count(), jax.process_index()
    base, extra = divmod(int(n), count)
    start = index * base + min(index, extra)
    return slice(start, start + base + (index < extra))
