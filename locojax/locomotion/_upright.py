"""Removing a walker's straight-walk lateral tilt from a model (``identify_locomotion(upright=True)``).

A model reproduces the posture of the walker it was identified on, including a constant
sideways tilt of the trunk when walking straight (CMU subject 16: about 1 degree to the
right). The lean into a turn adds to that tilt, so such a model leans less into turns
toward one side than toward the other. `make_upright` removes the tilt on one exp-map
component of the trunk's first joint (``lowerback``), the one that tilts the walker
sideways: a constant, and a static gain on the walking-speed input where the trunk has
one, so that the model's straight walk is upright at every speed. Every other dynamic
response, and every other joint's output, stays as identified.
"""

import dataclasses
import math

import equinox as eqx
import numpy as np

from ._metrics import straight_tilt
from ._model import LocomotionModel, Upright
from ._paths import path_from_spec
from ._synthesis import synthesize

#: Length of the straight line the tilt is measured on, in seconds of walking.
STRAIGHT_SECONDS = 10.0
#: The tilt left after `make_upright` is below this (deg): far below what a viewer sees,
#: and far below the 1-6 degree leans into turns it is meant to balance.
TOLERANCE_DEG = 1e-3
#: Steps along the probed slope (the tilt is close to linear in the turn over a few
#: degrees, so a few steps reach TOLERANCE_DEG).
MAX_STEPS = 6
#: Probe turn (deg) of each exp-map component, to find the axis that tilts sideways and
#: the tilt's slope about it.
PROBE_DEG = 1.0
#: Below this slope (deg of tilt per deg of turn) no component of the trunk's first joint
#: tilts the walker sideways, and the tilt cannot be removed there.
MIN_GAIN = 0.2


def model_straight_tilt(model: LocomotionModel, speed: float | None = None) -> float:
    """Mean lateral tilt (deg, positive toward the walker's left) of ``model`` walking a
    straight line for `STRAIGHT_SECONDS` at ``speed`` (default: its training speed),
    without the foot-plant clean-up; `straight_tilt` on the synthesised walk."""
    v = float(model.walking_speed) if speed is None else float(speed)
    line = path_from_spec(
        f"line {v * STRAIGHT_SECONDS:.6g}", speed=v, fps=model.fps, height=float(model.pelvis_height)
    )
    tilt = straight_tilt(synthesize(model, line, cleanup=False, seed=None), line)
    if tilt is None:  # a straight line of STRAIGHT_SECONDS has only straight frames
        raise ValueError("model_straight_tilt: the synthesised line has no straight frames")
    return tilt


def _speed_column(model: LocomotionModel) -> int | None:
    """Column of the trunk block's input that is the walking speed (m/s), or None when
    the trunk is not driven by it (presets without speed inputs)."""
    p = model.preset
    if not (p.speed_inputs and p.phase_inputs[2]):
        return None
    # the trunk's input: [PS output (3), if pelvis-driven; path features], and the path
    # features are [z (2H), v z (2H), v, lateral acceleration] (`path_features`)
    col = (3 if p.pelvis_inputs[2] else 0) + 4 * p.harmonics
    if col >= model.chains[2].u_mean.shape[0]:
        raise ValueError(f"make_upright: the trunk has {model.chains[2].u_mean.shape[0]} inputs, no speed column {col}")
    return col


def _turned(model: LocomotionModel, axis: int, degrees: float, per_speed: float = 0.0) -> LocomotionModel:
    """``model`` with exp-map component ``axis`` of the trunk's first joint shifted by
    ``degrees + per_speed (v - v_ref)`` (v the walking speed, v_ref the trunk's mean
    training speed): a constant on the output mean, a static gain on the speed input."""
    trunk = model.chains[2]
    out = eqx.tree_at(lambda m: m.chains[2].y_mean, model, trunk.y_mean.at[axis].add(math.radians(degrees)))
    if per_speed:
        col = _speed_column(model)
        # y = y_mean + C x + D (u - u_mean) / u_scale: D[axis, col] u_scale[col] per m/s
        D = trunk.model.D.at[axis, col].add(math.radians(per_speed) * trunk.u_scale[col])
        out = eqx.tree_at(lambda m: m.chains[2].model.D, out, D)
    return out


def _probe_speeds(model: LocomotionModel) -> tuple[float, ...]:
    """Speeds the tilt is measured at: the training speed alone when the trunk is not
    driven by speed, else two speeds a tenth inside the identified range."""
    if _speed_column(model) is None:
        return (float(model.walking_speed),)
    lo, hi = (float(v) for v in model.gait.speed_range)
    return (lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))


def make_upright(model: LocomotionModel) -> LocomotionModel:
    """``model`` with its straight-walk lateral tilt removed, at every walking speed.

    The tilt is `model_straight_tilt` (root -> lower neck, the lean of `gait_statistics`
    measured on a straight line). It is removed on one exp-map component of the trunk's
    first joint: the component that tilts the walker sideways most (probed by turning
    each by 1 degree at the training speed; the joint's z axis on the CMU skeletons).
    That component gets a constant, and, when the trunk is driven by the walking speed
    (the ``gait`` preset), a static gain on that input too, because an identified model's
    tilt can follow speed where the recordings' does not (the shipped model's went from
    +0.1 deg at 0.8 m/s to -2.2 deg at 1.6 m/s; subject 16's own straight walks tilt
    0.6-1.5 deg at every speed). Both are set, in steps along the probed slope, so that
    the straight walk is within `TOLERANCE_DEG` of upright at two speeds a tenth inside
    the identified range (the tilt is close to linear in speed, so the speeds between
    are upright to about 0.01 deg). Nothing else changes: the other joints and the other
    dynamic responses are as identified, so held-out VAF moves only through the
    initial-state fit and that one channel's response to speed. The result records what
    was done in ``model.upright``; applied to an upright model it adds the (tiny)
    remaining correction to the record.

    ValueError when no component of that joint tilts the walker sideways, or when the
    tilt does not settle.
    """
    s0 = model_straight_tilt(model)
    before = model.upright
    if before is None:
        gains = [model_straight_tilt(_turned(model, k, PROBE_DEG)) - s0 for k in range(3)]
        axis = int(np.argmax(np.abs(gains)))
    else:
        axis = before.axis
        gains = [0.0] * 3
        gains[axis] = model_straight_tilt(_turned(model, axis, PROBE_DEG)) - s0
    gain = gains[axis] / PROBE_DEG
    joint = model.spec.chains[2][1][0]
    if abs(gain) < MIN_GAIN:
        raise ValueError(
            f"make_upright: turning {joint} tilts the walker by at most {abs(gain):.3g} deg per deg "
            f"(at least {MIN_GAIN:g} needed); this skeleton's trunk cannot be set upright this way"
        )
    speeds = _probe_speeds(model)
    col = _speed_column(model)
    v_ref = float(model.chains[2].u_mean[col]) if col is not None else float(model.walking_speed)
    degrees, per_speed = 0.0, 0.0
    tilts = [model_straight_tilt(model, v) for v in speeds]
    for _ in range(MAX_STEPS):
        if max(abs(t) for t in tilts) < TOLERANCE_DEG:
            break
        # the tilt as a line in speed through the probes, removed at v_ref and in slope
        slope = (tilts[-1] - tilts[0]) / (speeds[-1] - speeds[0]) if len(speeds) > 1 else 0.0
        degrees -= (tilts[0] + slope * (v_ref - speeds[0])) / gain
        per_speed -= slope / gain
        tilts = [model_straight_tilt(_turned(model, axis, degrees, per_speed), v) for v in speeds]
    if max(abs(t) for t in tilts) >= TOLERANCE_DEG:
        raise ValueError(
            f"make_upright: the straight-walk tilt is still {max(tilts, key=abs):.3g} deg after {MAX_STEPS} steps "
            f"(from {s0:.3g} deg); the model's tilt does not respond steadily to {joint}"
        )
    record = Upright(
        joint=joint,
        axis=axis,
        degrees=degrees + (0.0 if before is None else before.degrees),
        tilt=s0 if before is None else before.tilt,
        degrees_per_speed=per_speed + (0.0 if before is None else before.degrees_per_speed),
        speed=v_ref,
    )
    return dataclasses.replace(_turned(model, axis, degrees, per_speed), upright=record)
