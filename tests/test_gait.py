"""The gait generator: cadence law, stride phase on the unit circle, zig-zag, speed checks.

Independent references: analytic phases and zig-zags built here with numpy, the
rotation-matrix recursion of the harmonic oscillator, and path geometry.
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import locojax.locomotion as loco
from locojax.locomotion import _gait

FPS = 120.0


def _synthetic_trial(rng, v, f, seconds=4.0, phi0=0.3):
    """A trial walking at v m/s with stride frequency f Hz: its phase and a zig-zag whose
    surge runs at twice the stride rate and whose sway runs at the stride rate."""
    t = np.arange(int(seconds * FPS)) / FPS
    phi = phi0 + 2 * np.pi * f * t
    zig = np.stack(
        [0.012 * np.cos(2 * phi + 0.4), 0.015 * np.sin(phi), 0.009 * np.cos(2 * phi - 1.0)], axis=1
    ) + 1e-4 * rng.standard_normal((t.size, 3))
    return phi, zig, np.full(t.size, v)


@pytest.fixture(scope="module")
def gait():
    rng = np.random.default_rng(0)
    speeds = [0.8, 1.0, 1.2, 1.4, 1.7]
    law = lambda v: 0.9 * (v / 1.2) ** 0.45
    trials = [_synthetic_trial(rng, v, law(v), phi0=0.1 * k) for k, v in enumerate(speeds)]
    return _gait.fit_gait(*(list(x) for x in zip(*trials)), FPS, harmonics=3), law


def test_cadence_law_recovered_from_trials_at_several_speeds(gait):
    g, law = gait
    for v in (0.8, 1.1, 1.7):
        assert float(g.stride_frequency(jnp.asarray(v))) == pytest.approx(law(v), rel=0.01)
    assert float(g.exponent) == pytest.approx(0.45, abs=0.03)
    assert np.allclose(np.asarray(g.speed_range), [0.8, 1.7])


def test_one_speed_keeps_the_prior_exponent():
    rng = np.random.default_rng(1)
    trials = [_synthetic_trial(rng, 1.3, 0.92, phi0=k) for k in range(4)]
    g = _gait.fit_gait(*(list(x) for x in zip(*trials)), FPS, harmonics=2)
    assert float(g.exponent) == pytest.approx(_gait.CADENCE_EXPONENT_PRIOR, abs=1e-6)
    assert float(g.stride_frequency(jnp.asarray(1.3))) == pytest.approx(0.92, rel=1e-3)


def test_generated_phase_is_a_harmonic_oscillator_on_the_unit_circle(gait):
    g, law = gait
    T = int(60 * FPS)
    v = 1.2
    phase = np.asarray(g.generate_phase(jnp.full(T, v), FPS))
    z = np.stack([np.cos(phase), np.sin(phase)], axis=1)
    # independent recursion: z_{t+1} = R(w) z_t with w = 2 pi f / fps
    w = 2 * np.pi * float(g.stride_frequency(jnp.asarray(v))) / FPS
    R = np.array([[np.cos(w), -np.sin(w)], [np.sin(w), np.cos(w)]])
    zr = [z[0]]
    for _ in range(T - 1):
        zr.append(R @ zr[-1])
    np.testing.assert_allclose(z, np.array(zr), atol=1e-6)
    zig = np.asarray(g.generate_zigzag(jnp.asarray(phase), jnp.full(T, v)))
    first, last = zig[: int(10 * FPS)].std(0), zig[-int(10 * FPS) :].std(0)
    np.testing.assert_allclose(last, first, rtol=0.02)
    assert first[1] == pytest.approx(0.015 / math.sqrt(2), rel=0.05)  # sway amplitude kept


def test_phase_estimated_from_a_zigzag_matches_the_true_phase(gait):
    g, _ = gait
    rng = np.random.default_rng(5)
    phi, zig, _ = _synthetic_trial(rng, 1.1, 0.87, seconds=5.0, phi0=2.0)
    est = np.asarray(g.phase_from_zigzag(jnp.asarray(zig), FPS))
    err = np.angle(np.exp(1j * (est - phi)))[60:-60]
    assert np.abs(err).max() < 0.15


def test_speed_profile_of_path_specs():
    p = loco.path_from_spec("line 4 @1.6; line 4; line 4 @0.8", speed=1.2, fps=FPS)
    v = np.linalg.norm(np.diff(p[:, [0, 2]], axis=0), axis=1) * FPS
    s = np.concatenate([[0], np.cumsum(v / FPS)])[:-1]
    np.testing.assert_allclose(v[s < 3.4], 1.6, rtol=1e-6)
    np.testing.assert_allclose(v[(s > 4.6) & (s < 7.4)], 1.2, rtol=1e-6)
    np.testing.assert_allclose(v[s > 8.6], 0.8, rtol=1e-6)
    assert np.all(np.abs(np.diff(v)) * FPS < 1.6)  # ramped, no jump (m/s^2)
    assert loco.path_length(p) == pytest.approx(12.0, abs=0.02)
    # the existing syntax still walks at the given speed
    q = loco.path_from_spec("line 3; arc 1.5 90", speed=1.3, fps=FPS)
    np.testing.assert_allclose(np.linalg.norm(np.diff(q[:, [0, 2]], axis=0), axis=1) * FPS, 1.3, rtol=1e-3)


@pytest.mark.user_input
@pytest.mark.parametrize("spec, words", [("line 3 @0", "must be positive"), ("line 3 @-1", "must be positive"),
                                         ("line 3 @abc", "not a number"), ("line 3 @1 @2", "one speed")])
def test_bad_segment_speeds(spec, words):
    with pytest.raises(loco.PathSpecError, match=words):
        loco.parse_path_spec(spec)


@pytest.mark.user_input
def test_speeds_outside_the_model_are_refused():
    model = loco.load_pretrained()
    lo, hi = model.gait.allowed_speeds()
    for v in (hi * 1.5, lo / 1.5):
        path = loco.path_from_spec("line 5", speed=v, fps=model.fps, height=float(model.pelvis_height))
        with pytest.raises(ValueError, match=r"identified on .* m/s and extrapolates to"):
            loco.synthesize(model, path)


def test_zigzag_without_speed_modulation_is_the_same_at_every_speed():
    rng = np.random.default_rng(2)
    trials = [_synthetic_trial(rng, 1.3, 0.92, phi0=k) for k in range(3)]
    phases, zigs, speeds = (list(x) for x in zip(*trials))
    speeds = [s + 0.01 * rng.standard_normal(s.shape) for s in speeds]  # speed noise only
    g = _gait.fit_gait(phases, zigs, speeds, FPS, harmonics=3, speed_modulation=False)
    W, H = np.asarray(g.zigzag), g.harmonics
    assert np.all(W[:, 1] == 0) and np.all(W[:, 2 + 2 * H :] == 0)
    phase = np.linspace(0.0, 20.0, 500)
    slow, fast = (g.on_host().generate_zigzag(phase, np.full(500, v)) for v in (0.9, 1.7))
    np.testing.assert_array_equal(slow, fast)
    # the [1, z] fit still reproduces the trials' zig-zag
    np.testing.assert_allclose(g.on_host().generate_zigzag(phases[0], speeds[0]), zigs[0], atol=5e-4)


@pytest.mark.parametrize("speed_inputs, turn_inputs", [(False, None), (True, None), (True, False), (False, True)])
def test_path_features_hold_the_inputs_the_preset_names(speed_inputs, turn_inputs):
    import dataclasses

    from locojax.locomotion._features import MAX_LATERAL_ACCELERATION, path_features

    p = dataclasses.replace(loco.PRESETS["heading"], speed_inputs=speed_inputs, turn_inputs=turn_inputs)
    turning = speed_inputs if turn_inputs is None else turn_inputs
    assert p.turning == turning
    # one stored form per setting: a turn flag equal to the speed flag is kept as None
    assert p.turn_inputs is (None if turning == speed_inputs else turning)
    assert loco.Preset.from_dict(p.to_dict()) == p
    assert ("turn_inputs" in p.to_dict()) == (turning != speed_inputs)

    T, H = 50, p.harmonics
    phase = np.linspace(0.0, 6.0, T)
    speed = np.linspace(0.8, 1.6, T)
    turn = np.linspace(-4.0, 4.0, T)
    f = path_features(p, phase, speed, turn)
    z = np.concatenate([np.stack([np.cos(k * phase), np.sin(k * phase)], 1) for k in range(1, H + 1)], 1)
    want = [z]
    if speed_inputs:
        want += [speed[:, None] * z, speed[:, None]]
    if turning:
        want.append(np.clip(speed * turn, -MAX_LATERAL_ACCELERATION, MAX_LATERAL_ACCELERATION)[:, None])
    np.testing.assert_allclose(f, np.concatenate(want, 1), atol=1e-12)
    assert f.shape[1] == p.n_features


def test_preset_files_written_before_turn_inputs_load_with_the_old_pairing():
    d = loco.PRESETS["gait"].to_dict()
    assert "turn_inputs" not in d
    p = loco.Preset.from_dict(d)
    assert p.speed_inputs and p.turning and p.n_features == 4 * p.harmonics + 2
