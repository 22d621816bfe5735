"""Synthesis: path -> PS -> the five-chain cascade -> a Motion, for one path or a batch."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from . import chains as _chains
from .. import rotations as _rot
from .. import _checks
from .._statespace import StateSpace, simulate
from .._ident import estimate_x0
from .._ident._x0 import x0_host
from ..io import Motion
from .._xp import namespace as _xp
from ._block import Block, affine, simulate_host
from ._features import (
    chain_columns,
    from_heading_frame,
    to_heading_frame,
    leg_trunk_input,
    path_features,
    pelvis_rotation,
    ps_input,
    ps_target,
)
from ._limits import check_frame_count
from ._model import LocomotionModel
from ._footplant import FootplantOptions, clean_footplants, cleanup_options
from ._gait import path_speed_turn
from ._paths import heading_from_path, split_path
from ._preset import Preset
from ._variation import check_seed, sample as sample_variation


def _put(M, idx, value):
    """``M`` with ``M[idx] = value``: in place for a NumPy array, ``.at[].set`` for JAX."""
    if isinstance(M, np.ndarray):
        M[idx] = value
        return M
    return M.at[idx].set(value)


def _scatter_columns(M, cols, width):
    """M (rows, len(cols) + 1) acting on [u[cols]; 1] -> acting on [u (width); 1]."""
    xp = _xp(M)
    out = xp.zeros((M.shape[0], width + 1), M.dtype)
    out = _put(out, (slice(None), xp.asarray(cols, dtype=int)), M[:, :-1])
    return _put(out, (slice(None), -1), M[:, -1])


def chain_cascade(model_chains: tuple["Block", ...], neck: tuple[int, int], preset: "Preset", width: int) -> StateSpace:
    r"""S1..S5 as one linear system: input w = [chain input (width); 1], output all five chains.

    The arms are driven by the trunk's lower-neck output (and the path features,
    channels 3.. of the chain input), which is linear in the trunk state and w, so the
    cascade is block lower-triangular,

        A = [[A1, 0, 0, 0, 0], [0, A2, 0, 0, 0], [0, 0, A3, 0, 0],
             [0, 0, G4 C3n, A4, 0], [0, 0, G5 C3n, 0, A5]],

    where G_a maps the neck channels into arm a's state. Its spectral radius is the
    largest of the five, and one ``lax.scan`` rolls out all five chains at once.
    Every block's input normalisation and output mean are folded into B, D via the
    constant channel of w. Blocks with NumPy leaves give a NumPy system.
    """
    lo, hi = neck
    trunk = model_chains[2]
    _, D3 = affine(trunk)
    D3 = _scatter_columns(D3, chain_columns(preset, 2), width)
    ns = [b.model.nstates for b in model_chains]
    ps_ = [b.model.noutputs for b in model_chains]
    so, po = np.cumsum([0] + ns), np.cumsum([0] + ps_)
    dt = trunk.model.A.dtype  # float32 in batch synthesis: keep it
    xp = _xp(trunk.model.A)
    A = xp.zeros((so[-1], so[-1]), dt)
    B = xp.zeros((so[-1], width + 1), dt)
    C = xp.zeros((po[-1], so[-1]), dt)
    D = xp.zeros((po[-1], width + 1), dt)
    t3 = slice(so[2], so[3])
    for k, b in enumerate(model_chains):
        xs, ys = slice(so[k], so[k + 1]), slice(po[k], po[k + 1])
        Bk, Dk = affine(b)
        A = _put(A, (xs, xs), b.model.A)
        C = _put(C, (ys, xs), b.model.C)
        if k < 3:
            cols = chain_columns(preset, k)
            B = _put(B, xs, _scatter_columns(Bk, cols, width))
            D = _put(D, ys, _scatter_columns(Dk, cols, width))
            continue
        # arm input a = F_x x3 + F_w w (physical units)
        fx, fw = [], []
        if preset.pelvis_inputs[k]:
            fx.append(trunk.model.C[lo:hi])
            fw.append(D3[lo:hi])
        if preset.phase_inputs[k]:
            nf = preset.n_features
            fx.append(xp.zeros((nf, trunk.model.nstates), dt))
            fw.append(xp.eye(nf, width + 1, 3, dtype=dt))
        F_x, F_w = xp.concatenate(fx, axis=0), xp.concatenate(fw, axis=0)
        e_const = xp.eye(1, width + 1, width, dtype=dt)
        A = _put(A, (xs, t3), Bk[:, :-1] @ F_x)
        C = _put(C, (ys, t3), Dk[:, :-1] @ F_x)
        B = _put(B, xs, Bk[:, :-1] @ F_w + Bk[:, -1:] * e_const)
        D = _put(D, ys, Dk[:, :-1] @ F_w + Dk[:, -1:] * e_const)
    return StateSpace(A, B, C, D)


def ps_cascade(model: LocomotionModel, n_features: int, host: bool = False) -> StateSpace:
    r"""PS and the chain cascade as one linear system on [path features; 1].

    The cascade's input is w = [PS output (3); path features; 1] and PS's output is
    C_p x_p + D_p [features; 1], so with the cascade's B = [B_0, B_f] (PS columns, the
    rest) the joint system is block lower-triangular,

        A = [[A_p, 0], [B_0 C_p, A_c]],  B = [B_p; B_0 D_p + B_f],
        C = [[C_p, 0], [D_0 C_p, C_c]],  D = [D_p; D_0 D_p + D_f],

    with the PS output first. In the heading preset the legs and trunk take no PS input
    (B_0 = 0), so the products are exact zeros and one scan gives what two gave. Its
    state is [PS state; cascade state]. ``host``: built in NumPy (float64), no program
    compiled.
    """
    ps_block, chains = (model.ps, model.chains)
    if host:
        ps_block, chains = jax.tree_util.tree_map(lambda a: np.asarray(a, np.float64), (ps_block, chains))
    cas = chain_cascade(chains, model.neck_columns, model.preset, 3 + n_features)
    ps = ps_block.model
    Bp, Dp = affine(ps_block)
    xp = _xp(Bp)
    cat = xp.concatenate
    n_p, n_c = ps.A.shape[0], cas.A.shape[0]
    pA, pC, cA, cB, cC, cD = (xp.asarray(M) for M in (ps.A, ps.C, cas.A, cas.B, cas.C, cas.D))
    A = cat([cat([pA, xp.zeros((n_p, n_c), pA.dtype)], axis=1), cat([cB[:, :3] @ pC, cA], axis=1)], axis=0)
    B = cat([Bp, cB[:, :3] @ Dp + cB[:, 3:]], axis=0)
    C = cat([cat([pC, xp.zeros((pC.shape[0], n_c), pC.dtype)], axis=1), cat([cD[:, :3] @ pC, cC], axis=1)], axis=0)
    D = cat([Dp, cD[:, :3] @ Dp + cD[:, 3:]], axis=0)
    return StateSpace(A, B, C, D)

#: A walk starts at its periodic state (`starts_mid_stride`) when the stability bound's
#: time constant, 1 / (1 - max_radius) frames, is at most this long: the state the first
#: second would reach anyway (the `gait` preset, rho <= 0.99: 0.8 s at 120 Hz). With
#: slower modes the periodic state can lie far from every trial, the DC gain of a
#: near-integrator mode being poorly identified (a `heading` model of subject 07, rho <=
#: 0.999, 8 s: its periodic state tilts the trunk 30 degrees on a straight walk, its
#: trials and its walks from the stored state 4.7), so those keep the stored state.
SETTLE_SECONDS = 1.0


def starts_mid_stride(model: LocomotionModel) -> bool:
    """Whether an artificial walk of ``model`` starts at `periodic_state` (heading presets
    whose chains settle within `SETTLE_SECONDS`) rather than at the stored initial
    states, those of the first training trial's first frame."""
    p = model.preset
    return p.pelvis_frame == "heading" and p.stable and 1.0 / (1.0 - p.max_radius) <= SETTLE_SECONDS * model.fps


def periodic_state(model: LocomotionModel, gait, A, B, phase0, speed0, turn0):
    r"""The state of the system ``A``, ``B`` (those of `ps_cascade`; ``gait`` the model's
    `GaitModel`, on the host for NumPy) in its periodic steady state at stride phase
    ``phase0``, walking straight on at ``speed0`` with turn rate ``turn0``: the state the
    model settles into after a few seconds at that pace, and so an initial state that
    starts a walk mid-stride, with no start-up transient.

    At constant speed and turn rate the input w(phi) = [path features; 1] is a
    trigonometric polynomial of the stride phase, w = c + sum_k Re(g_k e^{ik phi}), and the
    phase advances by omega = 2 pi f(v) / fps a frame (`GaitModel.generate_phase`), so
    x_{t+1} = A x_t + B w_t has the periodic solution

        x(phi) = (I - A)^{-1} B c + sum_k Re((e^{ik omega} I - A)^{-1} B g_k e^{ik phi}).

    c and g_k come from `path_features` itself, sampled at 2H + 1 phases (a discrete
    Fourier transform, exact for the H harmonics); the resolvents are summed as series
    (`_resolvents`), with no linear solve. NumPy in, NumPy out.
    """
    xp = _xp(A, B, phase0, speed0)
    dtype = A.dtype
    H = model.preset.harmonics
    N = 2 * H + 1
    phis = xp.arange(N, dtype=dtype) * (2 * math.pi / N)
    ones = xp.ones((N,), dtype)
    w = _with_one(path_features(model.preset, phis, ones * speed0, ones * turn0))  # (N, m)
    k = xp.arange(H + 1, dtype=dtype)
    # columns k = 0..H: (1/N) sum_j w_j e^{-ik phi_j}, doubled for k >= 1, as real and
    # imaginary parts: Re(g_k e^{ik phi}) = a_k cos k phi + b_k sin k phi
    scale = xp.where(k > 0, 2.0 / N, 1.0 / N)
    c, s = xp.cos(phis[:, None] * k[None]), xp.sin(phis[:, None] * k[None])
    g_re, g_im = (w.T @ c) * scale[None], -(w.T @ s) * scale[None]  # (m, H + 1)
    omega = 2 * math.pi / model.fps * gait.stride_frequency(speed0)
    h_re, h_im = _resolvents(A, B @ g_re, B @ g_im, k * omega)
    return h_re @ xp.cos(k * phase0) - h_im @ xp.sin(k * phase0)


#: Terms 2^16 of the resolvent series: the part left out is rho^65536 of the state, 3e-29
#: at spectral radius 0.999 (the heading preset's bound), 1e-3 at 0.9999.
_SERIES_DOUBLINGS = 16


def _resolvents(A, b_re, b_im, angles):
    r"""Columns of (e^{i a} I - A)^{-1} (b_re + i b_im), one per angle a, as real and
    imaginary parts: for rho(A) < 1 the series e^{-ia} sum_j (e^{-ia} A)^j b, summed by
    doubling (P_{2m} = P_m + e^{-ima} A^m P_m, with A^m squared from A). Only matrix
    products: XLA's CPU runtime can deadlock on several linear solves in one program."""
    xp = _xp(A, b_re)
    p_re, p_im, Am, m = b_re, b_im, A, 1
    for _ in range(_SERIES_DOUBLINGS):
        c, s = xp.cos(m * angles)[None], xp.sin(m * angles)[None]  # e^{-ima} = c - i s
        q_re, q_im = Am @ p_re, Am @ p_im
        p_re, p_im = p_re + c * q_re + s * q_im, p_im + c * q_im - s * q_re
        Am, m = Am @ Am, 2 * m
    c, s = xp.cos(angles)[None], xp.sin(angles)[None]
    return c * p_re + s * p_im, c * p_im - s * p_re


def _with_one(u):
    xp = _xp(u)
    return xp.concatenate([u, xp.ones((u.shape[0], 1), u.dtype)], axis=1)



def _split_outputs(y, model_chains):
    p = np.cumsum([0] + [b.model.noutputs for b in model_chains])
    return tuple(y[:, p[k] : p[k + 1]] for k in range(len(model_chains)))


def zigzag(model: LocomotionModel, gait, phase, speed, seed):
    """The zig-zag of an artificial path (heading frame, m): the gait generator's, plus
    the model's stride-to-stride variation for ``seed`` (none for ``seed`` None or a
    model without one). NumPy on NumPy input; ``seed`` may be traced."""
    z = gait.generate_zigzag(phase, speed)
    if seed is None or model.variation is None:
        return z
    xp = _xp(phase)
    return z + sample_variation(model.variation, seed, phase.shape[0], xp, np.float64 if xp is np else z.dtype)


def drive(model: LocomotionModel, main, full, fps, n_fit: int = 0, recorded=None, phase=None, seed=None):
    """Path -> PS -> chains; the one pipeline synthesis and evaluation share.

    ``full`` None means an artificial path: the gait generator gives the stride phase
    from the path's speed and adds the zig-zag; otherwise the phase is estimated from
    the recorded zig-zag ``full - main``; ``phase`` (rad) is the artificial walk's stride
    phase at the first frame (None: the model's ``gait.phase0``) and ``seed`` that of
    the zig-zag's stride-to-stride variation (`zigzag`; None: none). With
    ``recorded`` (pelvis rotations and chain outputs of a trial) the initial states of
    PS and of the chains are fitted to its first ``n_fit`` frames (eq. 16); otherwise they
    are the periodic steady state at the first frame's stride phase and pace where
    `starts_mid_stride` (`periodic_state`: no start-up transient), else the stored
    defaults. Returns the full path, heading, pelvis rotations and
    the five chain exp-map arrays. JAX-traceable (jit, vmap). On NumPy paths (and
    ``recorded``) it runs in NumPy on the host and returns NumPy arrays: the same
    formulas, and no program compiled for the path's length.
    """
    preset = model.preset
    host = _xp(main) is np and (full is None or _xp(full) is np)
    gait = model.gait.on_host() if host else model.gait
    psi = heading_from_path(main)
    speed, turn = path_speed_turn(main, psi, fps)
    if full is None:
        phase = gait.generate_phase(speed, fps, phase)
        full = main + from_heading_frame(zigzag(model, gait, phase, speed, seed), psi)
    else:
        phase = gait.phase_from_zigzag(to_heading_frame(full - main, psi), fps)
    feats = path_features(preset, phase, speed, turn)
    ps_in = ps_input(preset, full, feats)
    ps_x0 = x0 = None
    if recorded is not None:
        target = ps_target(preset, recorded[0], psi)
        ps_x0 = model.ps.initial_state(ps_in[:n_fit], target[:n_fit])
    elif starts_mid_stride(model):
        # start mid-stride: the periodic steady state at the first frame's phase and pace
        joint = ps_cascade(model, feats.shape[1], host)
        A, B = (np.asarray(M) for M in (joint.A, joint.B)) if host else (joint.A, joint.B)
        state = periodic_state(model, gait, A, B, phase[0], speed[0], turn[0])
        n_p = model.ps.model.nstates
        ps_x0, x0 = state[:n_p], state[n_p:]
    ps_out = model.ps.run(ps_in, ps_x0)
    pelvis_R = pelvis_rotation(preset, ps_out, psi)
    w = _with_one(leg_trunk_input(preset, ps_out, pelvis_R, feats))
    if host:
        blocks = jax.tree_util.tree_map(np.asarray, model.chains)
        cascade = chain_cascade(blocks, model.neck_columns, preset, w.shape[1] - 1)
        if recorded is not None:
            y_rec = np.concatenate([np.asarray(c, np.float64) for c in recorded[1]], axis=1)
            x0 = x0_host(cascade.A, cascade.B, cascade.C, cascade.D, [w[:n_fit]], [y_rec[:n_fit]])[0]
        elif x0 is None:
            x0 = np.concatenate([np.asarray(b.x0, np.float64) for b in model.chains])
        return full, psi, pelvis_R, _split_outputs(simulate_host(cascade, w, x0), model.chains)
    cascade = chain_cascade(model.chains, model.neck_columns, preset, w.shape[1] - 1)
    if recorded is not None:
        y_rec = jnp.concatenate(recorded[1], axis=1)
        x0 = estimate_x0(cascade, w[:n_fit], y_rec[:n_fit])
    elif x0 is None:
        x0 = jnp.concatenate([b.x0 for b in model.chains])
    y = simulate(cascade, w, x0)
    return full, psi, pelvis_R, _split_outputs(y, model.chains)


def _resample(x: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """Linear resampling along time (exp-maps are smooth, so linear is adequate)."""
    if math.isclose(src_fps, dst_fps):
        return x
    t_src = np.arange(x.shape[0]) / src_fps
    t_dst = np.arange(int(math.floor(t_src[-1] * dst_fps)) + 1) / dst_fps
    flat = x.reshape(x.shape[0], -1)
    out = np.stack([np.interp(t_dst, t_src, flat[:, j]) for j in range(flat.shape[1])], axis=1)
    return out.reshape((len(t_dst),) + x.shape[1:])


def check_speed(model: LocomotionModel, main, *, real: bool = False) -> None:
    """ValueError unless the walking speed of ``main`` (m/s) is one the model can walk:
    the speeds it was identified on, widened by ``_gait.SPEED_MARGIN`` at either end (the
    cadence law and the chains' speed inputs extrapolate that far). Every frame of an
    artificial path is checked; a recorded path, which may start from or stop to
    standing, by its median speed."""
    lo, hi = model.gait.allowed_speeds()
    v = np.linalg.norm(np.diff(np.asarray(main)[:, [0, 2]], axis=0), axis=1) * model.fps
    checked = np.array([np.median(v)]) if real else v
    if checked.size and (checked.min() < lo or checked.max() > hi):
        id_lo, id_hi = (float(x) for x in np.asarray(model.gait.speed_range))
        what = f"median speed {checked[0]:.3g}" if real else f"speeds {checked.min():.3g}-{checked.max():.3g}"
        raise ValueError(
            f"path {what} m/s are outside what this model can walk: it was identified on "
            f"{id_lo:.2f}-{id_hi:.2f} m/s and extrapolates to {lo:.2f}-{hi:.2f} m/s; choose a speed in that range"
        )


def synthesize(
    model: LocomotionModel, path, *, real: bool = False, fps: float | None = None,
    cleanup: bool | FootplantOptions = True, phase: float | None = None, seed: int | None = 0,
) -> Motion:
    """A walk along ``path``: a (time, 3) pelvis path in metres sampled at the model's rate.

    ``real=False`` (an artificial path: line, arc, Bezier, polyline) takes the path as the
    intended path Xbar and adds the gait generator's zig-zag, starting mid-stride
    (`periodic_state`, where `starts_mid_stride`); ``real=True`` (a
    recorded pelvis path, see ``real_path_from_motion``) splits it into Xbar + Xtilde
    (eq. 19-20) and uses it as is. ``fps`` resamples the output (default: the model's).
    ``cleanup`` holds planted feet in place (`clean_footplants`: contact detection, one
    plant per contact, two-bone leg IK with a small root adjustment, a swing lift; bone
    lengths kept); a `FootplantOptions` chooses its settings, e.g.
    ``FootplantOptions(swing_clearance=0.0)`` keeps the model's own foot height in swing.
    ``phase`` (radians, artificial paths only) is the stride phase at the first frame
    (default: the model's ``gait.phase0``, the same for every walk): walks of a crowd
    given different phases do not step in unison. ``seed`` (an int in [0, 2^32),
    artificial paths only) draws the zig-zag's stride-to-stride variation
    (``model.variation``), so that no two strides are alike and walks of different seeds
    differ; None leaves it out, and the walk repeats one stride exactly.
    Returns a :class:`Motion` on the model's skeleton. ValueError for a malformed path,
    speeds outside what the model can walk (`check_speed`), a bad ``phase`` or ``seed``.
    """
    p = _checks.path("synthesize", path)
    phase = check_phase("synthesize", phase, real)
    seed = None if real else check_seed("synthesize", seed)
    main, full = (split_path(p, model.fps)[0], p) if real else (p, None)
    check_speed(model, main, real=real)
    options = cleanup_options(cleanup)
    motion = walk(model, main, full, fps, phase, seed)
    return motion if options is None else clean_footplants(motion, model.spec, options=options)


def check_phase(name: str, phase, real: bool = False):
    """``phase`` as a float (radians), or None: ValueError unless a finite real number
    (and only for artificial paths)."""
    if phase is None:
        return None
    if real:
        raise ValueError(f"{name}: phase applies to artificial paths; a recorded path's phase comes from its zig-zag")
    if isinstance(phase, bool) or not isinstance(phase, (int, float, np.integer, np.floating)) or not math.isfinite(phase):
        raise ValueError(f"{name}: phase must be a finite number (radians), got {phase!r}")
    return float(phase)


def walk(
    model: LocomotionModel, main, full=None, fps: float | None = None, phase: float | None = None, seed: int | None = 0
) -> Motion:
    """`synthesize` without the checks: main path (and recorded full path, or None)."""
    main = np.asarray(main, np.float64)
    full = None if full is None else np.asarray(full, np.float64)
    full, psi, pelvis_R, outs = drive(model, main, full, model.fps, phase=phase, seed=seed)
    return _to_motion(model, full, pelvis_R, outs, fps)


def _to_motion(model, full, pelvis_R, outs, fps) -> Motion:
    pelvis_v = _rot.host.make_expmap_continuous(_rot.host.matrix_to_expmap(pelvis_R))
    dst = model.fps if fps is None else float(fps)
    if not dst > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    check_frame_count(full.shape[0] / model.fps * dst, f"{full.shape[0]} frames resampled from {model.fps:g} to {dst:g} fps")
    full, pelvis_v = _resample(full, model.fps, dst), _resample(pelvis_v, model.fps, dst)
    outs = [_resample(o, model.fps, dst) for o in outs]
    data = _chains.ChainData(
        pelvis_position=full,
        pelvis_rotation=pelvis_v,
        chains=tuple(outs),
        lower_neck=outs[2][:, model.spec.lower_neck_columns],
        frame_time=1.0 / dst,
    )
    return _chains.chains_to_motion(data, model.spec, model.skeleton)


def euler_orders(model) -> tuple:
    """Rotation channel order of the pelvis, and of every joint of each chain."""
    sk, spec = model.skeleton, model.spec
    return _euler_orders(sk.names, sk.channels, spec.pelvis, tuple(joints for _, joints in spec.chains))


@functools.lru_cache(maxsize=32)
def _euler_orders(names, channels, pelvis, chains) -> tuple:
    # from the static fields alone, once: `synthesize_batch` asks on every call, and the
    # lookups through the modules' attributes took 3 ms a call
    index = {n: i for i, n in enumerate(names)}

    def order(name):
        if name not in index:
            raise ValueError(f"Skeleton has no joint {name!r}; joints: {', '.join(names)}.")
        letters = "".join(c[0] for c in channels[index[name]] if c.endswith("rotation"))
        return letters if len(letters) == 3 else "ZYX"

    return (order(pelvis),) + tuple(tuple(order(j) for j in joints) for joints in chains)

