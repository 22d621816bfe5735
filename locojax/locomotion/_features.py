"""Inputs of the locomotion model's blocks, computed from a path and recorded rotations.

The heading frame: for heading psi (0 walks along +z, positive turns left) a world
vector (x, y, z) has components (forward, left, up).

Every function takes NumPy or JAX arrays: on NumPy arrays it computes in NumPy (the
one-off features of recorded trials, no XLA program), otherwise in JAX (jit, vmap).
"""

import numpy as np

from .. import rotations as _rot
from .._xp import namespace as _xp
from ._paths import phase_features
from ._preset import Preset


def _rotations(xp):
    """The rotation maps for namespace ``xp``: their NumPy twins on the host."""
    return _rot.host if xp is np else _rot


def yaw_matrix(psi):
    xp = _xp(psi)
    s, c = _rot._sin_cos(psi)
    z, o = xp.zeros_like(psi), xp.ones_like(psi)
    return xp.stack([xp.stack([c, z, s], -1), xp.stack([z, o, z], -1), xp.stack([-s, z, c], -1)], -2)


def to_heading_frame(vectors, psi):
    """World vectors (T, 3) -> (forward, left, up) components for heading psi."""
    xp = _xp(vectors, psi)
    s, c = _rot._sin_cos(psi)
    return xp.stack(
        [vectors[:, 0] * s + vectors[:, 2] * c, vectors[:, 0] * c - vectors[:, 2] * s, vectors[:, 1]], axis=1
    )


def from_heading_frame(local, psi):
    xp = _xp(local, psi)
    s, c = _rot._sin_cos(psi)
    f, l, up = local[:, 0], local[:, 1], local[:, 2]
    return xp.stack([f * s + l * c, up, f * c - l * s], axis=1)


#: Bound (m/s^2) on the lateral-acceleration input: a recorded main path that slows to a
#: stop swings its heading fast at almost no speed; walking turns stay within ~2 m/s^2.
MAX_LATERAL_ACCELERATION = 3.0


def path_features(preset: Preset, phase, speed, turn):
    """Inputs the path gives the blocks: none (the paper's preset) or, heading-relative,
    the stride harmonics z = [cos k phi, sin k phi] (k = 1..harmonics); with
    ``preset.speed_inputs`` their speed modulation v z (so stride length and arm swing
    can grow with speed) and the speed v (m/s); with ``preset.turning`` the lateral
    acceleration v * turn rate (m/s^2, bounded by `MAX_LATERAL_ACCELERATION`; what
    leaning into a turn balances). The raw turn rate is left out: at low speed it is
    noise, and beside the lateral acceleration it only adds a nearly collinear input."""
    xp = _xp(phase, speed, turn)
    if preset.pelvis_frame == "absolute":
        return xp.zeros((phase.shape[0], 0), phase.dtype)
    z = phase_features(phase, preset.harmonics)
    cols = [z]
    if preset.speed_inputs:
        v = speed[:, None]
        cols += [v * z, v]
    if preset.turning:
        cols.append(xp.clip(speed * turn, -MAX_LATERAL_ACCELERATION, MAX_LATERAL_ACCELERATION)[:, None])
    return xp.concatenate(cols, axis=1)


def ps_input(preset: Preset, full, feats):
    if preset.pelvis_frame == "absolute":
        return full  # the paper: Cartesian pelvis position
    return feats


def ps_target(preset: Preset, pelvis_R, psi):
    """The recorded pelvis rotation as PS output."""
    xp = _xp(pelvis_R, psi)
    rot = _rotations(xp)
    if preset.pelvis_frame == "absolute":
        return rot.matrix_to_euler(pelvis_R, "YXZ", degrees=False)[:, 1:]
    rel = xp.einsum("tba,tbc->tac", yaw_matrix(psi), pelvis_R)
    return rot.make_expmap_continuous(rot.matrix_to_expmap(rel))


def pelvis_rotation(preset: Preset, ps_out, psi):
    """PS output + heading -> pelvis rotation matrices (T, 3, 3)."""
    xp = _xp(ps_out, psi)
    rot = _rotations(xp)
    if preset.pelvis_frame == "absolute":
        angles = xp.concatenate([psi[:, None], ps_out], axis=1)
        return rot.euler_to_matrix(angles, "YXZ", degrees=False)
    return xp.einsum("tab,tbc->tac", yaw_matrix(psi), rot.expmap_to_matrix(ps_out))


def leg_trunk_input(preset: Preset, ps_out, pelvis_R, feats):
    xp = _xp(ps_out, pelvis_R, feats)
    if preset.pelvis_frame == "absolute":
        rot = _rotations(xp)
        return rot.make_expmap_continuous(rot.matrix_to_expmap(pelvis_R))
    return xp.concatenate([ps_out, feats], axis=1)


def arm_input(neck, feats):
    return _xp(neck, feats).concatenate([neck, feats], axis=1)


def chain_columns(preset: Preset, k: int) -> tuple[int, ...]:
    """Columns of the full chain input that chain k (0-based) is driven by.

    The full input of S1..S3 is [relative pelvis exp-map (3); path features] in the
    heading preset, [absolute pelvis exp-map (3)] in the paper's; the arms' is
    [lower neck (3); path features].
    """
    own = (0, 1, 2) if preset.pelvis_inputs[k] else ()
    feats = tuple(range(3, 3 + preset.n_features)) if preset.phase_inputs[k] else ()
    return own + feats
