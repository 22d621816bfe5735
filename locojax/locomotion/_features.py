"""Inputs of the locomotion model's blocks, computed from a path and recorded rotations.

The heading frame: for heading psi (0 walks along +z, positive turns left) a world
vector (x, y, z) has components (forward, left, up).
"""

import jax.numpy as jnp

from .. import rotations as _rot
from ._paths import phase_features
from ._preset import Preset


def yaw_matrix(psi):
    c, s = jnp.cos(psi), jnp.sin(psi)
    z, o = jnp.zeros_like(psi), jnp.ones_like(psi)
    return jnp.stack([jnp.stack([c, z, s], -1), jnp.stack([z, o, z], -1), jnp.stack([-s, z, c], -1)], -2)


def to_heading_frame(vectors, psi):
    """World vectors (T, 3) -> (forward, left, up) components for heading psi."""
    s, c = jnp.sin(psi), jnp.cos(psi)
    return jnp.stack(
        [vectors[:, 0] * s + vectors[:, 2] * c, vectors[:, 0] * c - vectors[:, 2] * s, vectors[:, 1]], axis=1
    )


def from_heading_frame(local, psi):
    s, c = jnp.sin(psi), jnp.cos(psi)
    f, l, up = local[:, 0], local[:, 1], local[:, 2]
    return jnp.stack([f * s + l * c, up, f * c - l * s], axis=1)


#: Bound (m/s^2) on the lateral-acceleration input: a recorded main path that slows to a
#: stop swings its heading fast at almost no speed; walking turns stay within ~2 m/s^2.
MAX_LATERAL_ACCELERATION = 3.0


def path_features(preset: Preset, phase, speed, turn):
    """Inputs the path gives the blocks: none (the paper's preset) or, heading-relative,
    the stride harmonics z = [cos k phi, sin k phi] (k = 1..harmonics) and, with
    ``preset.speed_inputs``, their speed modulation v z (so stride length and arm swing
    can grow with speed), the speed v (m/s) and the lateral acceleration v * turn rate
    (m/s^2, bounded by `MAX_LATERAL_ACCELERATION`; what leaning into a turn balances).
    The raw turn rate is left out: at low speed it is noise, and beside the lateral
    acceleration it only adds a nearly collinear input."""
    if preset.pelvis_frame == "absolute":
        return jnp.zeros((phase.shape[0], 0), phase.dtype)
    z = phase_features(phase, preset.harmonics)
    if not preset.speed_inputs:
        return z
    v = speed[:, None]
    lateral = jnp.clip(speed * turn, -MAX_LATERAL_ACCELERATION, MAX_LATERAL_ACCELERATION)[:, None]
    return jnp.concatenate([z, v * z, v, lateral], axis=1)


def ps_input(preset: Preset, full, feats):
    if preset.pelvis_frame == "absolute":
        return full  # the paper: Cartesian pelvis position
    return feats


def ps_target(preset: Preset, pelvis_R, psi):
    """The recorded pelvis rotation as PS output."""
    if preset.pelvis_frame == "absolute":
        return _rot.matrix_to_euler(pelvis_R, "YXZ", degrees=False)[:, 1:]
    rel = jnp.einsum("tba,tbc->tac", yaw_matrix(psi), pelvis_R)
    return _rot.make_expmap_continuous(_rot.matrix_to_expmap(rel))


def pelvis_rotation(preset: Preset, ps_out, psi):
    """PS output + heading -> pelvis rotation matrices (T, 3, 3)."""
    if preset.pelvis_frame == "absolute":
        angles = jnp.concatenate([psi[:, None], ps_out], axis=1)
        return _rot.euler_to_matrix(angles, "YXZ", degrees=False)
    return jnp.einsum("tab,tbc->tac", yaw_matrix(psi), _rot.expmap_to_matrix(ps_out))


def leg_trunk_input(preset: Preset, ps_out, pelvis_R, feats):
    if preset.pelvis_frame == "absolute":
        return _rot.make_expmap_continuous(_rot.matrix_to_expmap(pelvis_R))
    return jnp.concatenate([ps_out, feats], axis=1)


def arm_input(neck, feats):
    return jnp.concatenate([neck, feats], axis=1)


def chain_columns(preset: Preset, k: int) -> tuple[int, ...]:
    """Columns of the full chain input that chain k (0-based) is driven by.

    The full input of S1..S3 is [relative pelvis exp-map (3); path features] in the
    heading preset, [absolute pelvis exp-map (3)] in the paper's; the arms' is
    [lower neck (3); path features].
    """
    own = (0, 1, 2) if preset.pelvis_inputs[k] else ()
    feats = tuple(range(3, 3 + preset.n_features)) if preset.phase_inputs[k] else ()
    return own + feats
