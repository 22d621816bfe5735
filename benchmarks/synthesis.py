"""Synthesis throughput of the full body (issue 5, "Speed"), in character-frames per second.

locojax: ``synthesize_batch(model, paths, dtype=float32)`` with the pretrained model: one
jitted, vmapped call that runs the oscillator (zig-zag), the heading from the path
tangent, the stride-phase features (an FFT over each whole path), PS, the five chains as
one cascade (``chain_cascade``) and every joint's exp-map -> Euler angles, for batches of
B paths of 10 s (1200 frames at 120 Hz); large batches use its ``chunk`` argument to stay
within memory.

Peer: a plain numpy per-frame loop doing the same maths (the oscillator step, heading from
the central-difference tangent with unwrapping, the phase FFT once per path, the PS step,
the cascade step x_{t+1} = A x + B w, y = C x + D w with the matrices ``chain_cascade``
builds, then per joint exp-map -> rotation matrix (Rodrigues) -> Euler angles), timed on a
few characters. Before timing, its output is checked against ``synthesize_batch`` in
float64 on one path (max deviation printed), so both do the same work.

    python benchmarks/synthesis.py [--batches 1 64 1024 8192] [--chunk 128] [--numpy-chars 3]

Run it on a quiet machine: warm times are medians, compile time (first call minus the warm
median) is reported separately, peak RSS is the process's so far (batches run in
increasing size). float32 runs with x64 disabled, so every intermediate is float32.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # numpy's tiny matvecs: no thread pool

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import locojax  # noqa: E402
from locojax.locomotion import chain_cascade, load_pretrained, path_from_spec, synthesize_batch  # noqa: E402
from locojax.locomotion._synthesis import _batch_jit, euler_orders as _euler_orders  # noqa: E402
from locojax.locomotion._paths import STRIDE_BAND_HZ  # noqa: E402
from locojax._statespace import simulate  # noqa: E402

AXIS = {"X": 0, "Y": 1, "Z": 2}


def rss_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux


def make_paths(model, n: int, frames: int) -> np.ndarray:
    """n line-arc-line paths (arc angles spread over -135..135 degrees), cropped to ``frames``."""
    h, v = float(model.pelvis_height), float(model.walking_speed)
    out = []
    for a in np.linspace(-135.0, 135.0, n):
        p = path_from_spec(f"line 4; arc 2 {a:.4f}; line 12", speed=v, fps=model.fps, height=h)
        if p.shape[0] < frames:
            raise RuntimeError(f"path of {p.shape[0]} frames is shorter than {frames}; lengthen the spec")
        out.append(p[:frames])
    return np.stack(out)


# ----------------------------------------------------------------------------- numpy peer


def numpy_model(model) -> dict:
    """The model's matrices as float64 numpy arrays (call with x64 enabled)."""
    pre = model.preset
    if pre.pelvis_frame != "heading":
        raise ValueError("the numpy loop implements the heading preset (the pretrained model's) only")
    width = 3 + 2 * pre.harmonics  # chain input: [PS exp-map (3); phase features (2H)]
    cas = chain_cascade(model.chains, model.neck_columns, pre, width)
    f = lambda a: np.asarray(a, np.float64)  # noqa: E731
    osc, ps = model.oscillation, model.ps
    return {
        "osc": (f(osc.model.A), f(osc.model.C), f(osc.y_mean), f(osc.x0)),
        "ps": (f(ps.model.A), f(ps.model.B), f(ps.model.C), f(ps.model.D), f(ps.u_mean), f(ps.u_scale), f(ps.y_mean), f(ps.x0)),
        "cascade": (f(cas.A), f(cas.B), f(cas.C), f(cas.D), np.concatenate([f(b.x0) for b in model.chains])),
        "harmonics": pre.harmonics,
        "fps": model.fps,
        "orders": _euler_orders(model),
        "split": np.cumsum([0] + [b.model.noutputs // 3 for b in model.chains]),
    }


def np_rodrigues(v: np.ndarray) -> np.ndarray:
    """Exp-maps (n, 3) rad -> rotation matrices (n, 3, 3): I + sin t K + (1 - cos t) K^2."""
    t = np.sqrt(np.sum(v * v, axis=1))
    small = t < 1e-8
    ts = np.where(small, 1.0, t)
    a = np.where(small, 1.0 - t * t / 6.0, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t * t / 24.0, (1.0 - np.cos(ts)) / (ts * ts))
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    zero = np.zeros_like(x)
    K = np.stack([np.stack([zero, -z, y], 1), np.stack([z, zero, -x], 1), np.stack([-y, x, zero], 1)], 1)
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)


def np_matrix_to_euler(R: np.ndarray, order: str) -> np.ndarray:
    """(n, 3, 3) -> intrinsic Euler angles (n, 3) in degrees, R = R_i(a) R_j(b) R_k(c)."""
    i, j, k = (AXIS[c] for c in order)
    s = 1.0 if (j - i) % 3 == 1 else -1.0
    cb = np.hypot(R[:, i, i], R[:, i, j])
    b = np.arctan2(s * R[:, i, k], cb)
    gimbal = cb <= 64 * np.finfo(R.dtype).eps
    a = np.arctan2(np.where(gimbal, s * R[:, k, j], -s * R[:, j, k]), np.where(gimbal, R[:, j, j], R[:, k, k]))
    ca, sa = np.cos(a), np.sin(a)
    c = np.arctan2(s * (ca * R[:, j, i] + s * sa * R[:, k, i]), ca * R[:, j, j] + s * sa * R[:, k, j])
    return np.degrees(np.stack([a, b, c], axis=1))


def np_gait_phase(lateral: np.ndarray, fps: float) -> np.ndarray:
    """Stride phase: band-passed analytic signal of the mirror-padded sway (one FFT)."""
    x = lateral - lateral.mean()
    T = x.shape[0]
    padded = np.concatenate([x[::-1], x, x[::-1]])
    f = np.fft.fftfreq(3 * T, d=1.0 / fps)
    gain = np.where((f > STRIDE_BAND_HZ[0]) & (f < STRIDE_BAND_HZ[1]), 2.0, 0.0)
    return np.angle(np.fft.ifft(np.fft.fft(padded) * gain)[T : 2 * T])


def numpy_character(M: dict, main: np.ndarray):
    """One character, frame by frame. Returns (full path, pelvis Euler, chain Euler list)."""
    T = main.shape[0]
    oA, oC, oy, z = M["osc"][0], M["osc"][1], M["osc"][2], M["osc"][3].copy()
    psi = np.empty(T)
    full = np.empty((T, 3))
    lateral = np.empty(T)
    corr, prev, held = 0.0, None, 0.0  # (a path that starts standing still would start at 0)
    # pass 1, per frame: heading from the tangent, the oscillator's zig-zag, the sway
    for t in range(T):
        lo, hi = max(t - 1, 0), min(t + 1, T - 1)
        dx, dz = (main[hi, 0] - main[lo, 0]) / (hi - lo), (main[hi, 2] - main[lo, 2]) / (hi - lo)
        if math.hypot(dx, dz) > 1e-4:  # moving: else hold the last heading
            held = math.atan2(dx, dz)
        if prev is not None:  # np.unwrap, one step at a time
            dd = held - prev
            ddmod = (dd + math.pi) % (2 * math.pi) - math.pi
            if ddmod == -math.pi and dd > 0:
                ddmod = math.pi
            if abs(dd) >= math.pi:
                corr += ddmod - dd
        prev = held
        psi[t] = h = held + corr
        zig = oy + oC @ z  # heading frame: forward, left, up
        z = oA @ z
        s, c = math.sin(h), math.cos(h)
        off = np.array([zig[0] * s + zig[1] * c, zig[2], zig[0] * c - zig[1] * s])
        full[t] = main[t] + off
        lateral[t] = off[0] * c - off[2] * s
    # once per path: the stride phase needs the whole sway (an FFT)
    phase = np_gait_phase(lateral, M["fps"])
    kk = np.arange(1, M["harmonics"] + 1)
    pA, pB, pC, pD, um, us, py, x = M["ps"]
    x = x.copy()
    cA, cB, cC, cD, xc = M["cascade"]
    xc = xc.copy()
    orders, split = M["orders"], M["split"]
    pelvis = np.empty((T, 3))
    chains = [np.empty((T, split[k + 1] - split[k], 3)) for k in range(5)]
    # pass 2, per frame: phase features, PS, the chain cascade, exp-map -> Euler
    for t in range(T):
        arg = phase[t] * kk
        feats = np.stack([np.cos(arg), np.sin(arg)], axis=1).reshape(-1)  # [cos k, sin k]
        un = (feats - um) / us
        ps_out = py + (pC @ x + pD @ un)  # heading-relative pelvis exp-map
        x = pA @ x + pB @ un
        w = np.concatenate([ps_out, feats, [1.0]])
        y = cC @ xc + cD @ w
        xc = cA @ xc + cB @ w
        s, c = math.sin(psi[t]), math.cos(psi[t])
        yaw = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        pelvis[t] = np_matrix_to_euler((yaw @ np_rodrigues(ps_out[None]))[None, 0], orders[0])[0]
        mats = np_rodrigues(y.reshape(-1, 3))
        for k in range(5):
            # the joints of a CMU chain share one order: one vectorised call per chain
            ch = mats[split[k] : split[k + 1]]
            ords = orders[k + 1]
            if all(o == ords[0] for o in ords):
                chains[k][t] = np_matrix_to_euler(ch, ords[0])
            else:
                for jj, order in enumerate(ords):
                    chains[k][t, jj] = np_matrix_to_euler(ch[jj : jj + 1], order)[0]
    return full, pelvis, chains


def angle_diff(a, b):
    return np.abs((np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0)


# ----------------------------------------------------------------------------- timing


def time_batch(model, paths, chunk, repeats, budget_s):
    """(compile s, first call s, warm times list) for synthesize_batch on ``paths``.

    Compile time is measured directly (ahead-of-time lower + compile of the same jitted
    function synthesize_batch calls), since "first call minus warm median" drowns in the
    noise of 100 s runs on a shared machine.
    """
    p = jnp.asarray(paths, jnp.float32)
    cast = jax.tree_util.tree_map(lambda a: a.astype(jnp.float32) if eqx.is_inexact_array(a) else a, model)
    t0 = time.perf_counter()
    _batch_jit.lower(cast, p, chunk).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(synthesize_batch(model, p, dtype=jnp.float32, chunk=chunk))
    first = time.perf_counter() - t0
    warm = []
    start = time.perf_counter()
    while len(warm) < repeats and (len(warm) < 2 or time.perf_counter() - start < budget_s):
        t0 = time.perf_counter()
        out = synthesize_batch(model, p, dtype=jnp.float32, chunk=chunk)
        jax.block_until_ready(out)
        warm.append(time.perf_counter() - t0)
        del out
    return compile_s, first, warm


def time_bare_rollout(model, batch, frames, repeats):
    """The issue's reference: the 5-chain cascade alone, vmapped over ``batch`` inputs."""
    cas = chain_cascade(model.chains, model.neck_columns, model.preset, 3 + 2 * model.preset.harmonics)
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
    ap.add_argument("--chunk", type=int, default=128, help="synthesize_batch chunk for batches larger than this")
    ap.add_argument("--numpy-chars", type=int, default=3, help="characters timed with the numpy loop")
    ap.add_argument("--repeats", type=int, default=5, help="warm runs per batch (at most)")
    ap.add_argument("--budget", type=float, default=60.0, help="seconds of warm runs per batch (at least 2 runs)")
    args = ap.parse_args(argv)

    print(
        f"# locojax {locojax.__version__}, jax {jax.__version__}, jaxlib {jax.lib.__version__ if hasattr(jax.lib, '__version__') else '?'}, "
        f"numpy {np.__version__}, equinox {eqx.__version__}, python {platform.python_version()}"
    )
    cpu = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")), "?")
    print(f"# {platform.machine()} {cpu}, {os.cpu_count()} cores, jax devices {jax.devices()}, load avg {os.getloadavg()}")

    # -- correctness: numpy loop == synthesize_batch in float64 on one path
    with jax.enable_x64(True):
        model64 = load_pretrained()
        M = numpy_model(model64)
        paths = make_paths(model64, max(max(args.batches), args.numpy_chars), args.frames)
        ref = jax.tree_util.tree_map(np.asarray, synthesize_batch(model64, paths[:1], dtype=jnp.float64))
    full, pelvis, chains = numpy_character(M, paths[0])
    dev = {
        "path m": np.abs(full - ref[0][0]).max(),
        "pelvis deg": angle_diff(pelvis, ref[1][0]).max(),
        "chains deg": max(angle_diff(c, r[0]).max() for c, r in zip(chains, ref[2])),
    }
    print(f"\n# numpy loop vs synthesize_batch (float64, one path of {args.frames} frames), max |difference|: "
          + ", ".join(f"{k} {v:.2e}" for k, v in dev.items()))
    if max(dev.values()) > 1e-6:
        raise SystemExit("numpy loop and synthesize_batch disagree: the comparison would not be honest")

    model = load_pretrained()  # x64 off: float32 end to end

    # -- numpy peer timing
    ts = []
    for b in range(args.numpy_chars):
        t0 = time.perf_counter()
        numpy_character(M, paths[b])
        ts.append(time.perf_counter() - t0)
    np_rate = args.frames / statistics.median(ts)

    print(f"\n## Full-body synthesis, {args.frames} frames per path (char-frames/s; warm medians)\n")
    print("| implementation | batch | chunk | compile s | first call s | warm median s (runs) | char-frames/s | vs numpy | peak RSS GiB |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(f"| numpy per-frame loop (float64) | 1 | - | - | - | {statistics.median(ts):.3f} ({len(ts)} chars) | {np_rate:.3g} | 1 | {rss_gib():.2f} |")
    first, warm = time_bare_rollout(model, 64, args.frames, args.repeats)
    med = statistics.median(warm)
    print(
        f"| bare 5-chain cascade rollout f32 (issue's reference) | 64 | - | {first - med:.1f} | {first:.2f} | {med:.4g} ({len(warm)}) | "
        f"{64 * args.frames / med:.3g} | {64 * args.frames / med / np_rate:.3g} | {rss_gib():.2f} |"
    )
    n_all = paths.shape[0]
    for B in args.batches:
        sel = paths[np.linspace(0, n_all - 1, B).round().astype(int)]  # spread of arc angles
        chunk = args.chunk if B > args.chunk else None
        compile_s, first, warm = time_batch(model, sel, chunk, args.repeats, args.budget)
        med = statistics.median(warm)
        rate = B * args.frames / med
        print(
            f"| locojax synthesize_batch f32 | {B} | {chunk or '-'} | {compile_s:.1f} | {first:.3g} | {med:.4g} ({len(warm)}) | "
            f"{rate:.3g} | {rate / np_rate:.3g} | {rss_gib():.2f} |",
            flush=True,
        )
    # after the timings, so that batch 1's compile time is not hidden by this call
    out32 = jax.tree_util.tree_map(np.asarray, synthesize_batch(model, paths[:1], dtype=jnp.float32))
    d32 = max(angle_diff(a, r[0]).max() for a, r in zip(out32[2], ref[2]))
    print(f"\n# float32 synthesize_batch vs the float64 run, same path: chains max |difference| {d32:.2e} deg")
    print(f"# load avg at end {os.getloadavg()}")


if __name__ == "__main__":
    main()
