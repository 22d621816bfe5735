"""Evaluation of a locomotion model on recorded trials."""

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from . import chains as _chains
from .. import rotations as _rot
from ..io import Motion
from ._identify import FRAME_TIME_RTOL, check_layout, check_motion, trial_signals
from ._model import LocomotionModel
from ._preset import CHAIN_NAMES
from ._footplant import clean_footplants
from ._synthesis import drive, walk


def chain_vaf(y: np.ndarray, y_hat: np.ndarray) -> float:
    """VAF of one chain over its exp-map channels, total-variance form (%):
    100 (1 - sum_j var(e_j) / sum_j var(y_j)), so near-constant channels do not dominate."""
    return float(100.0 * (1.0 - np.var(y - y_hat, axis=0).sum() / np.var(y, axis=0).sum()))


#: Gait figures `evaluate` reports for synthesis on each trial's main path (keys of
#: `GaitStatistics`), each beside the recording's.
SYNTHESIS_GAIT_KEYS = (
    "speed", "cadence", "stride_length", "bob", "bob_about_floor", "sway", "lean_into_turns", "foot_skate", "skate_gmd"
)
#: The foot-skate figures again after the foot-plant clean-up (what `synthesize` gives
#: by default), keyed ``<key>_cleaned``.
CLEANED_GAIT_KEYS = ("foot_skate", "skate_gmd")


def synthesis_gait(synthesised: Motion, recorded: Motion, cleaned: Motion | None = None) -> dict:
    """Gait figures of a synthesised walk beside the recording's, both measured with
    `gait_statistics` on all their frames: ``{key: value, key + "_recorded": value}``
    for each of `SYNTHESIS_GAIT_KEYS` (``lean_into_turns`` is ``None`` without a turn);
    with ``cleaned`` (the same walk after the foot-plant clean-up) also
    ``key + "_cleaned"`` and its ``key + "_cleaned_recorded"`` (the recording's) for each
    of `CLEANED_GAIT_KEYS`."""
    from ._metrics import gait_statistics

    mine, theirs = gait_statistics(synthesised).to_dict(), gait_statistics(recorded).to_dict()
    out = {}
    for key in SYNTHESIS_GAIT_KEYS:
        out[key] = mine[key]
        out[key + "_recorded"] = theirs[key]
    if cleaned is not None:
        after = gait_statistics(cleaned).to_dict()
        for key in CLEANED_GAIT_KEYS:
            out[key + "_cleaned"] = after[key]
            out[key + "_cleaned_recorded"] = theirs[key]
    return out


def _mean_gait(rows: list[dict]) -> dict:
    """Mean over trials of each figure, over the trials that have it (``None`` if none)."""
    out = {}
    for key in rows[0]:
        values = [r[key] for r in rows if r[key] is not None]
        out[key] = float(np.mean(values)) if values else None
    return out


@dataclasses.dataclass(frozen=True)
class TrialEvaluation:
    """`evaluate`'s figures for one trial (see `evaluate` for each field)."""

    vaf: dict[str, float]  # per chain S1..S5, %
    mean_vaf: float
    foot_skate: float
    foot_skate_recorded: float
    path_error: float  # m
    synthesis: dict  # `SYNTHESIS_GAIT_KEYS`, each beside its ``*_recorded`` value

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class EvaluationResult:
    """What `evaluate` returns: means over the trials, and each trial's figures."""

    mean_vaf: float
    chains: dict[str, float]
    stable: bool
    spectral_radius: dict[str, float]
    foot_skate: float
    foot_skate_recorded: float
    path_error: float
    synthesis: dict
    trials: tuple[TrialEvaluation, ...]
    preset: str

    def to_dict(self) -> dict:
        """Plain dicts, lists and floats, ready for ``json.dumps``."""
        out = dataclasses.asdict(self)
        out["trials"] = [trial.to_dict() for trial in self.trials]
        return out


def evaluate(model: LocomotionModel, motions: Sequence[Motion], *, fit_seconds: float = 0.5) -> EvaluationResult:
    """Drive the model with each trial's real pelvis path and compare with the recording.

    Protocol: the trial's pelvis path goes through PS exactly as in synthesis; the
    initial states of PS and of the chains are fitted (eq. 16) to the first
    ``fit_seconds`` of the trial, and errors are counted on the rest.

    Returns an `EvaluationResult` (``to_dict()`` for JSON) with ``mean_vaf`` (mean over chains and trials), ``chains`` (VAF of
    S1..S5, mean over trials), ``trials`` (per-trial details), ``stable`` (PS and all
    chain models have spectral radius < 1), ``foot_skate`` (synthesised, see
    ``foot_skate``) beside ``foot_skate_recorded`` (the recordings measured the same
    way), and ``path_error``: the mean horizontal distance (m) between the synthesised
    root and the driving path when the model walks the trial's main path (eq. 19) as an
    artificial path, i.e. the size of the generated zig-zag plus any drift (driven by the
    real path the root *is* that path, so the distance would be zero by construction).

    ``synthesis`` (per trial, and averaged over trials in the top-level entry) is what
    the model does when it walks the trial's main path as an artificial path (the same
    walk as ``path_error``, at the trial's own speeds and without the foot-plant
    clean-up, so its foot skate is the model's own; ``foot_skate_cleaned`` and
    ``skate_gmd_cleaned`` are the same walk after the clean-up, as `synthesize` gives it
    by default), measured with `gait_statistics` beside the recording
    measured the same way (``*_recorded``; all frames of both): ``speed`` (m/s, median
    of the 1 s low-passed root path), ``cadence`` (steps/min, dominant 0.4-1.6 Hz
    frequency of the toes' separation along the walking direction, times 120),
    ``stride_length`` (m, speed / stride frequency), ``bob`` (m, std of the root
    height), ``bob_about_floor`` (m, the same about the root height's plane over the
    ground: a sloping capture floor left out), ``sway`` (m, std of the root's lateral
    offset from the low-passed path), ``lean_into_turns`` (deg, root -> lower neck tilt toward the turn centre over frames
    turning faster than 0.3 rad/s; ``None`` on a trial without such a turn, and averaged
    over the trials that have one), ``foot_skate`` (the project's measure, as above) and
    ``skate_gmd`` (the GMD skating ratio: a toe below 5 cm in two adjacent frames whose
    horizontal speed exceeds 0.5 m/s in that step and over a 5-step mean; frames where
    either toe skates / all frames).
    """
    from ._metrics import foot_skate, path_error

    if not motions:
        raise ValueError("evaluate: give at least one trial")
    rows = []
    for k, motion in enumerate(motions):
        check_layout(model.spec, motion.skeleton, f"evaluate: trial {k}")
        check_motion(motion, f"evaluate: trial {k}")  # a frozen trial has no variance to explain
        if not math.isclose(motion.frame_time, model.frame_time, rel_tol=FRAME_TIME_RTOL):
            raise ValueError(
                f"evaluate: trial {k} has frame time {motion.frame_time:.6g} s but the model was identified at "
                f"{model.frame_time:.6g} s; resample the trial"
            )
        t = trial_signals(motion, model.spec)
        n_fit = int(round(fit_seconds * t.fps))
        if t.main.shape[0] < n_fit + 10:
            raise ValueError(
                f"evaluate: trial {k} has {t.main.shape[0]} frames; it needs more than {n_fit + 10} "
                f"({fit_seconds} s to fit initial states, then frames to score)"
            )
        # On the host (numpy in, numpy out): nothing compiles per trial length.
        full, psi, pelvis_R, outs = drive(model, t.main, t.full, model.fps, n_fit, (t.pelvis_R, t.chains))
        vafs = [chain_vaf(y[n_fit:], yh[n_fit:]) for y, yh in zip(t.chains, outs)]
        data = _chains.ChainData(
            pelvis_position=full,
            pelvis_rotation=_rot.host.make_expmap_continuous(_rot.host.matrix_to_expmap(pelvis_R)),
            chains=tuple(outs),
            lower_neck=outs[2][:, model.spec.lower_neck_columns],
            frame_time=motion.frame_time,
        )
        synth = _chains.chains_to_motion(data, model.spec, motion.skeleton)
        art = walk(model, t.main)  # at the trial's own speeds, stops included
        rows.append(
            TrialEvaluation(
                vaf=dict(zip(CHAIN_NAMES, vafs)),
                mean_vaf=float(np.mean(vafs)),
                foot_skate=float(foot_skate(synth.select_frames(slice(n_fit, None)))),
                foot_skate_recorded=float(foot_skate(motion.select_frames(slice(n_fit, None)))),
                path_error=float(path_error(art.root_positions * art.skeleton.metres_per_unit, t.main)),
                synthesis=synthesis_gait(art, motion, clean_footplants(art, model.spec)),
            )
        )
    return EvaluationResult(
        mean_vaf=float(np.mean([r.mean_vaf for r in rows])),
        chains={c: float(np.mean([r.vaf[c] for r in rows])) for c in CHAIN_NAMES},
        stable=model.is_stable(),
        spectral_radius=model.spectral_radii(),
        foot_skate=float(np.mean([r.foot_skate for r in rows])),
        foot_skate_recorded=float(np.mean([r.foot_skate_recorded for r in rows])),
        path_error=float(np.mean([r.path_error for r in rows])),
        synthesis=_mean_gait([r.synthesis for r in rows]),
        trials=tuple(rows),
        preset=model.preset.name,
    )
