"""Removing a walker's straight-walk lateral tilt from a model (``identify_locomotion(upright=True)``).

A model reproduces the posture of the walker it was identified on, including a constant
sideways tilt of the trunk when walking straight (CMU subject 16: about 1 degree to the
right). The lean into a turn adds to that tilt, so such a model leans less into turns
toward one side than toward the other. `make_upright` removes the tilt with one constant:
it turns the mean exp-map of the trunk's first joint (``lowerback``) about the axis that
tilts the walker sideways, by the angle that makes the model's straight walk upright.
Every dynamic response, and every other joint's output, stays as identified.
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
    tilt = straight_tilt(synthesize(model, line, cleanup=False), line)
    if tilt is None:  # a straight line of STRAIGHT_SECONDS has only straight frames
        raise ValueError("model_straight_tilt: the synthesised line has no straight frames")
    return tilt


def _turned(model: LocomotionModel, axis: int, degrees: float) -> LocomotionModel:
    """``model`` with exp-map component ``axis`` of the trunk's first joint shifted by ``degrees``."""
    trunk = model.chains[2]
    return eqx.tree_at(lambda m: m.chains[2].y_mean, model, trunk.y_mean.at[axis].add(math.radians(degrees)))


def make_upright(model: LocomotionModel) -> LocomotionModel:
    """``model`` with its straight-walk lateral tilt removed.

    The tilt is `model_straight_tilt` (root -> lower neck, the lean of `gait_statistics`
    measured on a straight line at the training speed). It is removed by shifting one
    exp-map component of the trunk's first joint's mean output: the component that
    tilts the walker sideways most (probed by turning each by 1 degree; the joint's z
    axis on the CMU skeletons), by the angle that brings the tilt within
    `TOLERANCE_DEG` of zero (steps along the probed slope). Nothing else changes: the other joints and
    every dynamic response are as identified, so held-out VAF moves only through the
    initial-state fit (a constant offset on one channel leaves the variance of its error
    unchanged). The result records what was done in ``model.upright``; applied to an
    upright model it adds the (tiny) remaining correction to the record.

    ValueError when no component of that joint tilts the walker sideways.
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
    degrees, tilt = 0.0, s0
    for _ in range(MAX_STEPS):
        if abs(tilt) < TOLERANCE_DEG:
            break
        degrees -= tilt / gain
        tilt = model_straight_tilt(_turned(model, axis, degrees))
    if abs(tilt) >= TOLERANCE_DEG:
        raise ValueError(
            f"make_upright: the straight-walk tilt is still {tilt:.3g} deg after {MAX_STEPS} steps "
            f"(from {s0:.3g} deg); the model's tilt does not respond steadily to {joint}"
        )
    record = Upright(
        joint=joint,
        axis=axis,
        degrees=degrees + (0.0 if before is None else before.degrees),
        tilt=s0 if before is None else before.tilt,
    )
    return dataclasses.replace(_turned(model, axis, degrees), upright=record)
