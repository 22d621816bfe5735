"""Full-body synthesis against a vectorised numpy peer of the same maths, in character-frames per second.

locojax: ``synthesize_batch(model, paths, dtype=float32)`` with the pretrained model: one
jitted, vmapped call that runs the heading from the path tangent, the gait generator
(speed from the path, cadence law f(v) = f_ref (v / v_ref)^b, stride phase integrated
from it, the harmonic zig-zag W [1, dv, z, dv z]), the path features [z, v z, v,
clipped lateral acceleration], PS, the five chains as one cascade (``chain_cascade``)
and every joint's exp-map -> Euler angles, for batches of B paths of 10 s (1200 frames
at 120 Hz); batches above ``--chunk`` use its ``chunk`` argument to stay within memory.
It is timed with the foot-plant clean-up off (``cleanup=False``) and without the
zig-zag's stride-to-stride variation (``seed=None``): the maths the peer implements; and,
in a locojax-only column, with both on (the defaults).

Peer: the same maths in numpy, vectorised over the batch and over time wherever there is
no recursion: the heading (central differences, hold, unwrap), speed and turn rate, the
stride phase (a cumulative sum of the cadence law's increments), the harmonics, the
zig-zag and the path features, every input product and output map, and all the
rotation conversions (Rodrigues, yaw, matrix -> Euler) run on whole (batch, time, ...)
arrays; only the two state recursions (PS and the chain cascade: x_{t+1} = A x_t + B w_t)
loop over time, each step one matrix product for the whole batch. The cascade's
matrices come from locojax's ``chain_cascade`` (built once per model, not timed). It
runs in the same dtype as locojax (float32) and in the same chunks. Before timing, it is
checked against ``synthesize_batch(..., cleanup=False, seed=None)`` in float64 on a few paths (max
deviation printed).

Threads: the process is pinned with ``os.sched_setaffinity`` to ``--cores`` (default CPU
0) before numpy and jax start, OpenBLAS gets one thread per pinned core, and on one core
XLA's Eigen pool is off (``--xla_cpu_multi_thread_eigen=false``): both sides use the same
core(s).

    python benchmarks/synthesis_numpy.py [--batches 1 64 1024 8192] [--chunk 128] [--cores 0]

Warm times are medians of runs interleaved between the two sides; compile time is the
first call minus the warm median; peak RSS is the process's so far (batches run in
increasing size). float32 runs with x64 disabled, so every intermediate is float32.
"""

import os

import _bench

CORES = _bench.pin(_bench.cores_arg())
if len(CORES) == 1:
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()

import argparse
import statistics
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import locojax
from locojax import simulate
from locojax.locomotion import chain_cascade, euler_orders, load_pretrained, synthesize_batch
from locojax.locomotion import MAX_LATERAL_ACCELERATION

AXIS = {"X": 0, "Y": 1, "Z": 2}


# ----------------------------------------------------------------------------- numpy peer


def numpy_model(model, dtype) -> dict:
    """The model's matrices as numpy arrays of ``dtype`` (call with x64 enabled).

    Implements the gait generator of ``_gait.py`` (cadence law, stride phase integrated
    from speed, harmonic zig-zag), the heading-frame path features of ``_features.py``
    and PS -> the chain cascade; the foot-plant clean-up is locojax's only."""
    pre = model.preset
    if pre.pelvis_frame != "heading" or not hasattr(model, "gait"):
        raise SystemExit(
            f"the numpy peer implements heading-frame models with a gait generator; this model (preset {pre.name!r}) is not one"
        )
    width = 3 + pre.n_features  # chain input: [PS exp-map (3); path features]
    cas = chain_cascade(model.chains, model.neck_columns, pre, width)
    f = lambda a: np.asarray(a, dtype)
    g, ps = model.gait, model.ps
    return {
        "joint": _joint_system(ps, cas),
        "gait": {
            "f_ref": f(g.frequency_ref), "b": f(g.exponent), "v_ref": f(g.speed_ref), "phase0": f(g.phase0),
            "W": f(g.zigzag), "harmonics": g.harmonics,
        },
        "ps": (f(ps.model.A), f(ps.model.B), f(ps.model.C), f(ps.model.D), f(ps.u_mean), f(ps.u_scale), f(ps.y_mean), f(ps.x0)),
        "cascade": (f(cas.A), f(cas.B), f(cas.C), f(cas.D), np.concatenate([f(b.x0) for b in model.chains])),
        "harmonics": pre.harmonics,
        "speed_inputs": pre.speed_inputs,
        "turn_inputs": pre.turning,
        "max_lateral": MAX_LATERAL_ACCELERATION,
        "fps": model.fps,
        "orders": euler_orders(model),
        "split": np.cumsum([0] + [b.model.noutputs // 3 for b in model.chains]),
        "dtype": dtype,
    }


def _joint_system(ps, cas):
    """(A, B) in float64 of PS and the cascade as one system on [path features; 1]: PS's
    normalisation folded into its input columns, its output fed to the cascade's first
    three input columns (derived here, not taken from locojax's ``ps_cascade``)."""
    f = lambda a: np.asarray(a, np.float64)
    pA, pB, pC, pD = (f(M) for M in (ps.model.A, ps.model.B, ps.model.C, ps.model.D))
    um, us, py = f(ps.u_mean), f(ps.u_scale), f(ps.y_mean)
    cA, cB = f(cas.A), f(cas.B)
    # PS on w = [features; 1]: x+ = pA x + Bp w, out = pC x + Dp w
    Bp = np.concatenate([pB / us, -(pB @ (um / us))[:, None]], axis=1)
    Dp = np.concatenate([pD / us, (py - pD @ (um / us))[:, None]], axis=1)
    n_p, n_c = pA.shape[0], cA.shape[0]
    A = np.block([[pA, np.zeros((n_p, n_c))], [cB[:, :3] @ pC, cA]])
    B = np.concatenate([Bp, cB[:, :3] @ Dp + cB[:, 3:]], axis=0)
    return A, B, n_p


def np_periodic_state(M: dict, speed0: np.ndarray, turn0: np.ndarray, phase0: np.ndarray) -> np.ndarray:
    """(B, states) float64: the joint system's periodic steady state at each path's first
    stride phase, speed and turn rate, where a walk starts (``_synthesis.periodic_state``).

    At a constant pace the input [features; 1] is c + sum_k (a_k cos k phi + b_k sin k phi)
    with the coefficients read off the features' definition, and the phase advances by
    omega = 2 pi f(v) / fps a frame, so x(phi) = (I - A)^-1 B c + sum_k Re((e^{ik omega} I -
    A)^-1 B (a_k - i b_k) e^{ik phi}), by linear solves (locojax sums the resolvent series
    and takes c, a_k, b_k by a discrete Fourier transform)."""
    A, Bj, _ = M["joint"]
    H, n, m = M["harmonics"], A.shape[0], Bj.shape[1]
    v0 = np.asarray(speed0, np.float64)
    Bn = v0.shape[0]
    c = np.zeros((Bn, m))
    a = np.zeros((Bn, H, m))
    b = np.zeros((Bn, H, m))
    k = np.arange(H)
    a[:, k, 2 * k], b[:, k, 2 * k + 1] = 1.0, 1.0  # z = [cos k phi, sin k phi] per k
    col = 2 * H
    if M["speed_inputs"]:
        a[:, k, col + 2 * k], b[:, k, col + 2 * k + 1] = v0[:, None], v0[:, None]  # v z
        c[:, col + 2 * H] = v0  # v
        col += 2 * H + 1
    if M["turn_inputs"]:
        c[:, col] = np.clip(v0 * np.asarray(turn0, np.float64), -M["max_lateral"], M["max_lateral"])
    c[:, -1] = 1.0
    G = M["gait"]
    freq = float(G["f_ref"]) * (np.maximum(v0, 1e-3) / float(G["v_ref"])) ** float(G["b"])
    omega = 2 * np.pi * freq / M["fps"]
    eye = np.eye(n)
    x = np.linalg.solve(np.broadcast_to(eye - A, (Bn, n, n)), (c @ Bj.T)[..., None])[..., 0]
    for h in range(1, H + 1):
        lhs = np.exp(1j * h * omega)[:, None, None] * eye - A
        g = (a[:, h - 1] - 1j * b[:, h - 1]) @ Bj.T
        r = np.linalg.solve(lhs, g[..., None])[..., 0]
        x += np.real(r * np.exp(1j * h * np.asarray(phase0, np.float64))[:, None])
    return x


def np_rodrigues(v: np.ndarray) -> np.ndarray:
    """Exp-maps (..., 3) rad -> rotation matrices (..., 3, 3): I + sin t K + (1 - cos t) K^2."""
    t = np.sqrt(np.sum(v * v, axis=-1))
    small = t < 1e-4 if v.dtype == np.float32 else t < 1e-8
    ts = np.where(small, 1.0, t).astype(v.dtype)
    a = np.where(small, 1.0 - t * t / 6.0, np.sin(ts) / ts).astype(v.dtype)
    b = np.where(small, 0.5 - t * t / 24.0, (1.0 - np.cos(ts)) / (ts * ts)).astype(v.dtype)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    zero = np.zeros_like(x)
    K = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2)
    return np.eye(3, dtype=v.dtype) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def np_matrix_to_euler(R: np.ndarray, order: str) -> np.ndarray:
    """(..., 3, 3) -> intrinsic Euler angles (..., 3) in degrees, R = R_i(a) R_j(b) R_k(c)."""
    i, j, k = (AXIS[c] for c in order)
    s = 1.0 if (j - i) % 3 == 1 else -1.0
    cb = np.hypot(R[..., i, i], R[..., i, j])
    b = np.arctan2(s * R[..., i, k], cb)
    gimbal = cb <= 64 * np.finfo(R.dtype).eps
    a = np.arctan2(np.where(gimbal, s * R[..., k, j], -s * R[..., j, k]), np.where(gimbal, R[..., j, j], R[..., k, k]))
    ca, sa = np.cos(a), np.sin(a)
    c = np.arctan2(s * (ca * R[..., j, i] + s * sa * R[..., k, i]), ca * R[..., j, j] + s * sa * R[..., k, j])
    return np.degrees(np.stack([a, b, c], axis=-1))


def np_heading(main: np.ndarray, min_step: float = 1e-4) -> np.ndarray:
    """Heading (B, T) of the ground tangent, held where the path stands still, unwrapped."""
    ground = main[..., [0, 2]]
    tangent = np.gradient(ground, axis=1)
    moving = np.linalg.norm(tangent, axis=-1) > min_step
    raw = np.arctan2(tangent[..., 0], tangent[..., 1])
    idx = np.arange(main.shape[1])
    last = np.maximum.accumulate(np.where(moving, idx, -1), axis=1)
    first = np.argmax(moving, axis=1)[:, None]
    src = np.where(last >= 0, last, first)
    held = np.where(moving.any(axis=1, keepdims=True), np.take_along_axis(raw, src, axis=1), 0.0)
    return np.unwrap(held, axis=1).astype(main.dtype)


def np_harmonics(phase: np.ndarray, harmonics: int) -> np.ndarray:
    """[cos k phi, sin k phi], k = 1..harmonics, interleaved per k: (B, T, 2H)."""
    arg = phase[..., None] * np.arange(1, harmonics + 1, dtype=phase.dtype)
    return np.stack([np.cos(arg), np.sin(arg)], axis=-1).reshape(*phase.shape, 2 * harmonics)


def np_gait(G: dict, speed: np.ndarray, fps: float):
    """Stride phase and heading-frame zig-zag (forward, left, up) of the gait generator.

    phi_t = phi_0 + sum_{s<t} 2 pi f(v_s) / fps with f(v) = f_ref (v / v_ref)^b (a
    cumulative sum over time), zig-zag W [1, dv, z, dv z] with dv = v / v_ref - 1."""
    dt = speed.dtype
    freq = G["f_ref"] * (np.maximum(speed, dt.type(1e-3)) / G["v_ref"]) ** G["b"]
    inc = dt.type(2 * np.pi) * freq / dt.type(fps)
    phase = G["phase0"] + np.concatenate([np.zeros_like(inc[:, :1]), np.cumsum(inc[:, :-1], axis=1)], axis=1)
    z = np_harmonics(phase, G["harmonics"])
    dv = (speed / G["v_ref"] - 1.0)[..., None]
    reg = np.concatenate([np.ones_like(dv), dv, z, dv * z], axis=-1)
    return phase, reg @ G["W"].T


def np_rollout(A, BW, x0):
    """States (B, T, n) of x_{t+1} = A x_t + BW_t from x0: the only loop over time."""
    Bn, T, n = BW.shape
    X = np.empty((Bn, T, n), A.dtype)
    x = np.broadcast_to(x0, (Bn, n)).astype(A.dtype)  # one x0, or one per path
    At = np.ascontiguousarray(A.T)
    for t in range(T):
        X[:, t] = x
        x = x @ At + BW[:, t]
    return X


def numpy_batch(M: dict, mains: np.ndarray):
    """(B, T, 3) paths -> (full paths, pelvis Euler (B, T, 3), five chain Euler (B, T, joints, 3)),
    as ``synthesize_batch(..., cleanup=False)``."""
    dt = M["dtype"]
    mains = np.asarray(mains, dt)
    Bn, T, _ = mains.shape
    fps = M["fps"]
    psi = np_heading(mains)
    speed = np.linalg.norm(np.gradient(mains[..., [0, 2]], axis=1), axis=-1) * dt(fps)
    turn = np.gradient(psi, axis=1) * dt(fps)
    phase, zig = np_gait(M["gait"], speed, fps)
    s, c = np.sin(psi), np.cos(psi)
    off = np.stack([zig[..., 0] * s + zig[..., 1] * c, zig[..., 2], zig[..., 0] * c - zig[..., 1] * s], -1)
    full = mains + off
    z = np_harmonics(phase, M["harmonics"])  # path features: [z, v z, v, lateral acceleration]
    feats = [z]
    if M["speed_inputs"]:
        v = speed[..., None]
        feats += [v * z, v]
    if M["turn_inputs"]:
        feats.append(np.clip(speed * turn, -M["max_lateral"], M["max_lateral"])[..., None])
    feats = np.concatenate(feats, axis=-1)
    pA, pB, pC, pD, um, us, py, _ = M["ps"]
    # the walk starts mid-stride: the periodic state of its first frame's pace
    x0 = np_periodic_state(M, speed[:, 0], turn[:, 0], phase[:, 0]).astype(dt)
    n_p = M["joint"][2]
    un = (feats - um) / us
    Xp = np_rollout(pA, un @ pB.T, x0[:, :n_p])
    ps_out = py + Xp @ pC.T + un @ pD.T  # heading-relative pelvis exp-map
    cA, cB, cC, cD, _ = M["cascade"]
    cx0 = x0[:, n_p:]
    w = np.concatenate([ps_out, feats, np.ones((Bn, T, 1), dt)], axis=-1)
    Xc = np_rollout(cA, w @ cB.T, cx0)
    y = Xc @ cC.T + w @ cD.T
    z, o = np.zeros_like(psi), np.ones_like(psi)
    yaw = np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)
    orders, split = M["orders"], M["split"]
    pelvis = np_matrix_to_euler(yaw @ np_rodrigues(ps_out), orders[0])
    mats = np_rodrigues(y.reshape(Bn, T, -1, 3))
    chains = []
    for k in range(5):
        ch, ords = mats[:, :, split[k] : split[k + 1]], orders[k + 1]
        if all(o == ords[0] for o in ords):  # a CMU chain's joints share one order: one call
            chains.append(np_matrix_to_euler(ch, ords[0]))
        else:
            chains.append(np.stack([np_matrix_to_euler(ch[:, :, j], order) for j, order in enumerate(ords)], axis=2))
    return full, pelvis, tuple(chains)


def numpy_synthesize(M: dict, paths: np.ndarray, chunk: int | None):
    """numpy_batch over ``chunk`` paths at a time (the whole batch when None)."""
    if chunk is None or chunk >= paths.shape[0]:
        return numpy_batch(M, paths)
    parts = [numpy_batch(M, paths[i : i + chunk]) for i in range(0, paths.shape[0], chunk)]
    return (
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
        tuple(np.concatenate([p[2][k] for p in parts]) for k in range(5)),
    )


def angle_diff(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0)


# ----------------------------------------------------------------------------- timing


def time_batch(model, M32, paths, chunk, repeats, budget_s):
    """locojax (clean-up off and on) and numpy on the same ``paths``, warm runs interleaved.

    Returns name -> (first call s, warm times) for "locojax", "numpy" and "locojax+cleanup".
    """
    p = jnp.asarray(paths, jnp.float32)
    p_np = np.asarray(paths, np.float32)
    fns = {
        "locojax": lambda: jax.block_until_ready(synthesize_batch(model, p, output="euler", dtype=jnp.float32, chunk=chunk, cleanup=False, seed=None)),
        "numpy": lambda: numpy_synthesize(M32, p_np, chunk),
        "locojax+cleanup": lambda: jax.block_until_ready(synthesize_batch(model, p, output="euler", dtype=jnp.float32, chunk=chunk, cleanup=True)),
    }
    first, warm = {}, {name: [] for name in fns}
    for name, fn in fns.items():
        t0 = time.perf_counter()
        fn()
        first[name] = time.perf_counter() - t0
    start = time.perf_counter()
    while len(warm["locojax"]) < repeats and (len(warm["locojax"]) < 2 or time.perf_counter() - start < budget_s):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            out = fn()
            warm[name].append(time.perf_counter() - t0)
            del out
    return {name: (first[name], warm[name]) for name in fns}


def _as_tuple(res):
    """(full paths, pelvis Euler, chains' Euler) of a `BatchSynthesis`, as numpy arrays."""
    return np.asarray(res.full_paths), np.asarray(res.pelvis), tuple(np.asarray(c) for c in res.chains)


def check_peer(frames: int, n_paths: int):
    """numpy peer against ``synthesize_batch(..., cleanup=False)`` in float64 on 4 of
    ``n_paths`` paths; prints the largest differences (and float32's against float64),
    stops if float64 disagrees beyond 1e-6. Returns (all paths, the numpy matrices in float32)."""
    with jax.enable_x64(True):
        model64 = load_pretrained()
        paths = _bench.make_paths(model64, max(n_paths, 4), frames)
        check = paths[np.linspace(0, paths.shape[0] - 1, 4).round().astype(int)]
        ref = _as_tuple(synthesize_batch(model64, check, output="euler", dtype=jnp.float64, cleanup=False, seed=None))
        M64 = numpy_model(model64, np.float64)
        M32 = numpy_model(model64, np.float32)
    full, pelvis, chains = numpy_batch(M64, check)
    dev = {
        "path m": np.abs(full - ref[0]).max(),
        "pelvis deg": angle_diff(pelvis, ref[1]).max(),
        "chains deg": max(angle_diff(c, r).max() for c, r in zip(chains, ref[2])),
    }
    print(f"\n# numpy vs synthesize_batch(cleanup=False, seed=None) (float64, {check.shape[0]} paths of {frames} frames), "
          "max |difference|: " + ", ".join(f"{k} {v:.2e}" for k, v in dev.items()))
    if max(dev.values()) > 1e-6:
        raise SystemExit("numpy peer and synthesize_batch disagree: the comparison would not be honest")
    model = load_pretrained()  # x64 off: float32 end to end
    _, _, chains32 = numpy_batch(M32, check.astype(np.float32))
    out32 = _as_tuple(synthesize_batch(model, check, output="euler", dtype=jnp.float32, cleanup=False, seed=None))
    print("# float32 vs the float64 reference, chains max |difference| deg: "
          f"locojax {max(angle_diff(a, r).max() for a, r in zip(out32[2], ref[2])):.2e}, "
          f"numpy {max(angle_diff(a, r).max() for a, r in zip(chains32, ref[2])):.2e}")
    return paths, M32


def time_bare_rollout(model, batch, frames, repeats):
    """The 5-chain cascade alone (locojax.simulate), vmapped over ``batch`` inputs."""
    cas = chain_cascade(model.chains, model.neck_columns, model.preset, 3 + model.preset.n_features)
    cas = jax.tree_util.tree_map(lambda a: a.astype(jnp.float32) if eqx.is_inexact_array(a) else a, cas)
    w = jnp.asarray(np.random.default_rng(0).standard_normal((batch, frames, cas.ninputs)), jnp.float32)
    x0 = jnp.zeros(cas.nstates, jnp.float32)
    f = eqx.filter_jit(lambda c, w: jax.vmap(lambda wb: simulate(c, wb, x0))(w))
    t0 = time.perf_counter()
    jax.block_until_ready(f(cas, w))
    first = time.perf_counter() - t0
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(cas, w))
        warm.append(time.perf_counter() - t0)
    return first, warm


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 8192])
    ap.add_argument("--frames", type=int, default=1200, help="frames per path (1200 = 10 s at 120 Hz)")
    ap.add_argument("--chunk", type=int, default=128, help="chunk (paths) for batches larger than this, both sides")
    ap.add_argument("--repeats", type=int, default=5, help="warm runs per batch and side (at most)")
    ap.add_argument("--budget", type=float, default=60.0, help="seconds of warm runs per batch (at least 2 rounds)")
    ap.add_argument("--cores", default="0", help="CPU ids to pin to, comma list, or 'all' (default 0)")
    args = ap.parse_args(argv)

    print(
        _bench.header(
            "Full-body synthesis throughput: locojax synthesize_batch beside vectorised numpy, float32",
            ["jax", "jaxlib", "equinox", "numpy"],
            [f"locojax {locojax.__version__}, jax devices {jax.devices()}",
             "numpy peer: batch- and time-vectorised except the two state recursions (PS, chain cascade); same dtype, chunks and core(s); "
             "locojax timed with cleanup=False, seed=None (the peer's maths) and with both defaults (foot-plant clean-up and the variation, locojax only)"],
        )
    )

    paths, M32 = check_peer(args.frames, max(args.batches))
    model = load_pretrained()  # x64 off: float32 end to end

    print(f"\n## Full-body synthesis, {args.frames} frames per path (char-frames/s; warm medians, interleaved)\n")
    print("| batch | chunk | locojax compile s | locojax warm s (runs) | locojax char-frames/s | "
          "numpy warm s (runs) | numpy char-frames/s | locojax / numpy | locojax + clean-up char-frames/s (compile s) | peak RSS GiB |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    n_all = paths.shape[0]
    for B in args.batches:
        sel = paths[np.linspace(0, n_all - 1, B).round().astype(int)]  # spread of arc angles
        chunk = args.chunk if B > args.chunk else None
        res = time_batch(model, M32, sel, chunk, args.repeats, args.budget)
        med = {k: statistics.median(w) for k, (_, w) in res.items()}
        rate = {k: B * args.frames / m for k, m in med.items()}
        comp = {k: max(res[k][0] - med[k], 0.0) for k in res}
        print(
            f"| {B} | {chunk or '-'} | {comp['locojax']:.1f} | {med['locojax']:.4g} ({len(res['locojax'][1])}) | "
            f"{rate['locojax']:.3g} | {med['numpy']:.4g} ({len(res['numpy'][1])}) | {rate['numpy']:.3g} | "
            f"{rate['locojax'] / rate['numpy']:.2f}x | {rate['locojax+cleanup']:.3g} ({comp['locojax+cleanup']:.1f}) | {_bench.rss_gib():.2f} |",
            flush=True,
        )
    first, warm = time_bare_rollout(model, 64, args.frames, args.repeats)
    med = statistics.median(warm)
    print(f"\n# bare 5-chain cascade rollout (locojax.simulate, vmapped), float32, batch 64: "
          f"{64 * args.frames / med:.3g} char-frames/s (warm median of {len(warm)}, first call {first:.2f} s)")
    print(f"# load avg at end {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
