"""Identification of a locomotion model from recorded trials (method.md sections 5-6)."""

import dataclasses
import hashlib
import math
import warnings
from collections.abc import Callable, Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from . import chains as _chains
from .. import rotations as _rot
from ..io import Motion, Skeleton
from ._block import Block, fit_block
from ._features import (
    arm_input,
    chain_columns,
    leg_trunk_input,
    path_features,
    pelvis_rotation,
    ps_input,
    ps_target,
    to_heading_frame,
)
from ._model import LocomotionModel
from ._gait import fit_gait, legs_phase, path_speed_turn
from ._paths import heading_from_path, split_path
from ._preset import CHAIN_NAMES, DEFAULT_PRESET, PRESETS, Preset
from ._metrics import STRAIGHT_RATE
from ._upright import make_upright, model_straight_tilt
from ._variation import fit_variation

# BVH files print the frame time with ~7 digits (0.0083333 for 120 Hz): frame times that
# agree to 1e-4 are the same rate.
FRAME_TIME_RTOL = 1e-4


@dataclasses.dataclass
class TrialSignals:
    """The signals of one recorded trial that identification and evaluation use."""

    main: np.ndarray  # (T, 3) low-pass pelvis path, m (eq. 19)
    full: np.ndarray  # (T, 3) recorded pelvis path, m
    psi: np.ndarray  # (T,) heading of the main path
    pelvis_R: np.ndarray  # (T, 3, 3) recorded pelvis rotation
    chains: tuple[np.ndarray, ...]  # five (T, 3k) exp-map arrays
    fps: float
    zigzag: np.ndarray  # (T, 3) full - main in the heading frame (forward, left, up), m
    speed: np.ndarray  # (T,) speed along the main path, m/s
    turn: np.ndarray  # (T,) turn rate of the main path, rad/s
    phase: np.ndarray  # (T,) stride phase from the legs, rad, unwrapped


def trial_signals(motion: Motion, spec) -> TrialSignals:
    data = _chains.motion_to_chains(motion, spec)
    fps = 1.0 / data.frame_time
    full = np.asarray(data.pelvis_position, np.float64)
    main, _ = split_path(full, fps)
    # Everything here runs in NumPy on the host: one-off work on arrays of the trial's
    # own length, which jitted code would compile anew for every length.
    psi = heading_from_path(main)
    speed, turn = path_speed_turn(main, psi, fps)
    pelvis_R = _rot.host.expmap_to_matrix(data.pelvis_rotation)
    sk = motion.skeleton
    pos = motion.positions() * sk.metres_per_unit
    toes = [sk.index(spec.chains[k][1][-1]) for k in (0, 1)]
    separation = to_heading_frame(pos[:, toes[0]] - pos[:, toes[1]], psi)[:, 0]
    return TrialSignals(
        main=main,
        full=full,
        psi=psi,
        pelvis_R=pelvis_R,
        chains=tuple(np.asarray(c, np.float64) for c in data.chains),
        fps=fps,
        zigzag=to_heading_frame(full - main, psi),
        speed=speed,
        turn=turn,
        phase=legs_phase(separation, fps),
    )


#: Shortest trial identification accepts (s): about one stride of normal walking, so that
#: every trial shows a whole gait cycle (the stride phase comes from the pelvis sway).
MIN_TRIAL_SECONDS = 1.0
#: A trial whose joints all stay within this angle (rad) of their first pose, or whose
#: pelvis stays within MIN_TRAVEL_M of its start on the ground, is not a walk.
MOTIONLESS_RAD = 1e-4
MIN_TRAVEL_M = 0.05


def _check_trials(motions: Sequence[Motion], spec) -> None:
    if not motions:
        raise ValueError("identify_locomotion: give at least one trial")
    ft = motions[0].frame_time
    for k, m in enumerate(motions):
        check_layout(spec, m.skeleton, f"trial {k}")
        if not math.isclose(m.frame_time, ft, rel_tol=FRAME_TIME_RTOL):
            raise ValueError(
                f"identify_locomotion: trial {k} has frame time {m.frame_time:.6g} s, trial 0 has "
                f"{ft:.6g} s; resample the trials to one frame rate"
            )
        need = math.ceil(MIN_TRIAL_SECONDS / m.frame_time)
        if m.n_frames < need:
            raise ValueError(
                f"identify_locomotion: trial {k} has {m.n_frames} frames ({m.n_frames * m.frame_time:.3g} s); "
                f"a walking trial needs at least {need} frames ({MIN_TRIAL_SECONDS:g} s, about one stride); "
                "drop it or give a longer recording"
            )
        check_motion(m, f"identify_locomotion: trial {k}")
    _warn_duplicates(motions)


def check_motion(motion: Motion, what: str) -> None:
    """Refuse a trial that does not walk: all joints frozen, or a pelvis that stays put."""
    rot = np.asarray(motion.rotations, np.float64)
    # angle between each frame's rotation and the first frame's: |R_t - R_0|_F = 2 sqrt(2) sin(theta / 2)
    turn = float(np.max(np.linalg.norm(rot - rot[:1], axis=(-2, -1)), initial=0.0)) / (2.0 * math.sqrt(2.0))
    root = np.asarray(motion.translations, np.float64)[:, 0, :] * float(motion.skeleton.metres_per_unit)
    travel = float(np.max(np.linalg.norm(root[:, [0, 2]] - root[:1, [0, 2]], axis=1), initial=0.0))
    if turn < MOTIONLESS_RAD:
        raise ValueError(
            f"{what} has no motion: over its {motion.n_frames} frames no joint turns more than "
            f"{math.degrees(2 * math.asin(min(turn, 1.0))):.2g} degrees (one pose repeated?); give walking trials"
        )
    if travel < MIN_TRAVEL_M:
        raise ValueError(
            f"{what}: its pelvis stays within {travel:.3g} m of its start over {motion.n_frames} frames "
            f"(at least {MIN_TRAVEL_M:g} m needed); the model learns walking along a path, so give trials "
            "that walk (not in place or on a treadmill)"
        )


def _warn_duplicates(motions: Sequence[Motion]) -> None:
    """Warn about trials with identical data (the same file given twice, or a copy)."""
    seen: dict[bytes, int] = {}
    for k, m in enumerate(motions):
        digest = hashlib.sha256()
        for a in (m.rotations, m.translations):
            digest.update(np.ascontiguousarray(np.asarray(a, np.float64)).tobytes())
        key = digest.digest()
        if key in seen:
            warnings.warn(
                f"identify_locomotion: trial {k} is identical to trial {seen[key]} (the same recording "
                "given twice?); it adds no information and weights that walk twice",
                UserWarning,
                stacklevel=3,
            )
        else:
            seen[key] = k


def check_layout(spec, skeleton, what: str) -> None:
    missing = spec.missing_joints(skeleton)
    if missing:
        raise ValueError(
            f"{what}: its skeleton does not fit chain spec {spec.name!r} (missing joints: {', '.join(missing)}); "
            "a trial needs the model's joint layout (other bone lengths are fine)"
        )


def identify_locomotion(
    motions: Sequence[Motion],
    *,
    preset: str | Preset = DEFAULT_PRESET,
    spec=None,
    refine: bool = False,
    upright: bool = False,
    progress: Callable[[str], None] | None = None,
) -> LocomotionModel:
    """Identify a :class:`LocomotionModel` from several walking trials at once.

    Arguments:
        motions: recorded trials (BVH or AMC), one skeleton layout, one frame rate.
        preset: ``"gait"`` (default), ``"heading"``, ``"paper"`` or a :class:`Preset`.
            Speed and turning inputs that the trials do not excite are left out
            (`MIN_SPEED_RATIO`, `MIN_TURN_RATE`, with a warning); the model's
            ``preset`` says which it has.
        spec: the chain spec; detected from the skeleton by default.
        refine: after PO-MOESP, refine each chain by output-error minimisation on the
            training trials (``locojax.refine``), keeping the stability bound.
        upright: after identification, remove the walker's straight-walk lateral tilt
            (`make_upright`: a constant on the trunk's first joint, and a static gain on
            its speed input where it has one, set so that the model walks a straight
            line upright at every speed; the other dynamics are untouched), so that
            the model leans into left and right turns alike. Off by default: the model
            keeps the posture of the walker it was identified on. The shipped model is
            identified with it, as a generic walker. Recorded in ``model.upright``.
        progress: called with a short message before each stage (the CLI shows it).
    """
    if isinstance(preset, str):
        if preset not in PRESETS:
            raise ValueError(f"identify_locomotion: unknown preset {preset!r}; use one of {sorted(PRESETS)} or a Preset")
        preset = PRESETS[preset]
    elif not isinstance(preset, Preset):
        raise ValueError(f"identify_locomotion: preset must be a name in {sorted(PRESETS)} or a Preset, got {preset!r}")
    spec = _chains.detect_chain_spec(motions[0].skeleton) if spec is None and motions else spec
    _check_trials(motions, spec)
    say = progress or (lambda msg: None)
    trials = [trial_signals(m, spec) for m in motions]
    fps = trials[0].fps
    o, h, stab, rmax = preset.orders, preset.horizons, preset.stable, preset.max_radius
    speeds_vary, turns = _excitation(trials, preset)
    preset = dataclasses.replace(preset, speed_inputs=preset.speed_inputs and speeds_vary, turn_inputs=preset.turning and turns)

    say("gait (cadence law, stride phase, zig-zag)")
    gait = fit_gait(
        [t.phase for t in trials], [t.zigzag for t in trials], [t.speed for t in trials], fps, preset.harmonics, speeds_vary
    )
    host_gait = gait.on_host()
    residuals = [t.zigzag - host_gait.generate_zigzag(t.phase, t.speed) for t in trials]
    variation = fit_variation(residuals, [t.turn for t in trials], fps, STRAIGHT_RATE)

    say("PS (path -> pelvis rotations)")
    feats = [np.asarray(path_features(preset, t.phase, t.speed, t.turn)) for t in trials]
    ps_u = [np.asarray(ps_input(preset, t.full, f)) for t, f in zip(trials, feats)]
    ps_y = [np.asarray(ps_target(preset, t.pelvis_R, t.psi)) for t in trials]
    ps, ps_x0 = fit_block(ps_u, ps_y, o[0], h[0], stable=stab, max_radius=rmax, name="PS")
    ps_gen = [np.asarray(ps.run(u, x0)) for u, x0 in zip(ps_u, ps_x0)]  # section IV.2

    chain_u = []
    for t, out, f in zip(trials, ps_gen, feats):
        R = np.asarray(pelvis_rotation(preset, out, t.psi))
        chain_u.append(np.asarray(leg_trunk_input(preset, out, R, f)))

    def fit_chain(k, full_inputs):
        """Identify (and optionally refine) chain k on the columns of its inputs it uses."""
        say(f"{CHAIN_NAMES[k]} ({spec.chains[k][0]})")
        us = [u[:, list(chain_columns(preset, k))] for u in full_inputs]
        ys = [t.chains[k] for t in trials]
        b, x0 = fit_block(us, ys, o[1 + k], h[1 + k], stable=stab, max_radius=rmax, name=CHAIN_NAMES[k])
        if refine:
            say(f"refining {CHAIN_NAMES[k]}")
            b, x0 = _refine_block(b, us, ys, x0, rmax)
        return b, x0, us

    legs_trunk = [fit_chain(k, chain_u) for k in range(3)]
    trunk, trunk_x0, trunk_u = legs_trunk[2]
    lo, hi = _neck_columns(spec)
    neck_gen = [np.asarray(trunk.run(u, x0))[:, lo:hi] for u, x0 in zip(trunk_u, trunk_x0)]
    arm_u = [np.asarray(arm_input(n, f)) for n, f in zip(neck_gen, feats)]
    arms = [fit_chain(k, arm_u) for k in (3, 4)]
    blocks = [b for b, _, _ in legs_trunk + arms]

    speeds = [t.speed.mean() for t in trials]
    model = LocomotionModel(
        ps=ps,
        chains=tuple(blocks),
        gait=gait,
        pelvis_height=jnp.asarray(np.mean([t.full[:, 1].mean() for t in trials])),
        walking_speed=jnp.asarray(float(np.mean(speeds))),
        skeleton=_writable_skeleton(motions[0].skeleton),
        spec=spec,
        preset=preset,
        frame_time=motions[0].frame_time,
        variation=variation,
    )
    _warn_if_tilted(model, trials)
    if upright:
        say("upright (removing the straight-walk lateral tilt)")
        model = make_upright(model)
    return model


#: Lateral tilt (deg) of a straight walk above which an identified model is suspect:
#: models of steady walks tilt a degree or two (the shipped one 0.0 after `make_upright`,
#: 1.0-1.3 before it for subjects 07, 16 and 35); one start-walk-stop trial gave 88.
MAX_STRAIGHT_TILT = 10.0


def _warn_if_tilted(model: LocomotionModel, trials) -> None:
    tilt = model_straight_tilt(model)
    if abs(tilt) > MAX_STRAIGHT_TILT:
        lo, hi = np.percentile(np.concatenate([t.speed for t in trials]), [5, 95])
        warnings.warn(
            f"identify_locomotion: the identified model walks a straight line tilted {tilt:+.0f} degrees "
            f"sideways (models of steady walks tilt a degree or two); the trials may not be steady walking "
            f"(speeds {lo:.2f}-{hi:.2f} m/s within them, 5th-95th percentile) or too few for the orders. "
            "Check a synthesised walk before using the model",
            stacklevel=3,
        )


#: Below these spreads over the training trials the speed and turning inputs carry no
#: information: a chain would fit them to noise, normalised by its tiny spread, and
#: extrapolate that on other paths (a model of one straight 1.3 m/s walk leaned 71
#: degrees into a 2 m turn; on straight lines at other speeds its zig-zag swayed 35 mm
#: and more), so identification leaves them out.
MIN_SPEED_RATIO = 1.2
MIN_TURN_RATE = 0.3  # rad/s


def _excitation(trials, preset: Preset) -> tuple[bool, bool]:
    """Whether ``trials`` vary in speed (fastest over slowest trial mean speed at least
    `MIN_SPEED_RATIO`) and turn (some turn rate at least `MIN_TURN_RATE`), with a warning
    that says what is left out where they do not."""
    speeds = [float(np.mean(t.speed)) for t in trials]
    turn = max(float(np.max(np.abs(t.turn))) for t in trials)
    speeds_vary, turns = max(speeds) >= MIN_SPEED_RATIO * min(speeds), turn >= MIN_TURN_RATE
    have, left = [], []
    if not speeds_vary:
        have.append(f"speeds only {min(speeds):.2f}-{max(speeds):.2f} m/s")
        left.append("the speed inputs and the zig-zag's speed modulation" if preset.speed_inputs else "the zig-zag's speed modulation")
    if not turns and preset.turning:
        have.append(f"turn rates only up to {turn:.2f} rad/s")
        left.append("the turning input")
    if left:
        warnings.warn(
            f"identify_locomotion: the trials have {' and '.join(have)}, too little to learn how they change the "
            f"gait; identified without {' and '.join(left)} (the cadence law still sets the stride rate at every "
            "speed). Add trials at other speeds or with turns to learn them",
            stacklevel=3,
        )
    return speeds_vary, turns


def _writable_skeleton(sk: Skeleton) -> Skeleton:
    """``sk`` with three rotation channels on every joint (and positions on the root).

    ASF bones without DOFs (e.g. lhipjoint) come in with no channels; BVH readers differ
    in how they take ``CHANNELS 0``, so synthesised walks are written with a full set.
    """
    rot = ("Zrotation", "Yrotation", "Xrotation")
    pos = ("Xposition", "Yposition", "Zposition")
    channels = []
    for j, ch in enumerate(sk.channels):
        r = tuple(c for c in ch if c.endswith("rotation"))
        p = tuple(c for c in ch if c.endswith("position"))
        if j == 0 and len(p) != 3:
            p = pos
        channels.append(p + (r if len(r) == 3 else rot))
    return sk.replace(channels=tuple(channels))


def _neck_columns(spec) -> tuple[int, int]:
    cols = spec.lower_neck_columns
    return cols.start, cols.stop


#: Weight of the pull toward the subspace estimate during refinement (``locojax.refine``'s
#: ``regularisation``, in normalised units): five short trials are few data for an
#: output-error fit of every entry of A, B, C, D. Chosen on leave-one-out folds of
#: subject 07 (so mildly optimistic): 1e-2 over-fits (07_08: 71.2 % -> 69.6 % held out),
#: 1 gives 74.9 % -> 75.6 % mean held-out VAF over the six folds (76.0 % when chosen), 10
#: pulls back too hard.
REFINE_REGULARISATION = 1.0
#: Levenberg-Marquardt steps per chain. The chains' output-error fits are large-residual
#: problems on which Gauss-Newton curvature converges slowly: at 200 steps they are still
#: creeping down, and stopping early regularises. Held-out mean VAF over the six folds
#: (chosen on them, so mildly optimistic): 10 steps 76.2 %, 15 76.5 %, 25 76.6 %,
#: 50 76.3 %, 100 76.8 %, 200 75.6 %; 25 keeps the plateau at an eighth of the time.
REFINE_MAX_STEPS = 25


def _refine_block(b: Block, us, ys, x0s, max_radius):
    """Output-error refinement of one block on the training trials.

    Runs before any downstream block is identified, so that the arms are identified
    and refined on the lower-neck output of the *refined* trunk.
    """
    from .._refine import refine

    u = [b.normalise(jnp.asarray(x)) for x in us]
    y = [jnp.asarray(x) - b.y_mean[None, :] for x in ys]
    res = refine(
        b.model,
        u,
        y,
        x0=jnp.stack(x0s),
        max_radius=max_radius,
        regularisation=REFINE_REGULARISATION,
        max_steps=REFINE_MAX_STEPS,
        throw=False,
    )
    return eqx.tree_at(lambda blk: (blk.model, blk.x0), b, (res.model, res.x0[0])), list(res.x0)
