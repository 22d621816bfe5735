"""Identification, evaluation and synthesis compile nothing for a trial or path of a new length.

Counted with `jax.monitoring`: every trace of a function for jit and every XLA compilation
fires an event. After one call has compiled what a model's shapes need, trials (or paths)
of other lengths must add no trace and no compilation: the per-trial work (reading,
rotation conversions, features, PO-MOESP, simulation) runs in NumPy on the host.
"""

import contextlib
import functools

import jax.monitoring
import numpy as np
import pytest

import locojax.locomotion as loco
from locojax import rotations as rot
from locojax.io import read_amc
from locojax.locomotion import _features, _gait, _paths

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

_EVENTS = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/backend_compile_duration")


@contextlib.contextmanager
def _count_compilations():
    counts = {e: 0 for e in _EVENTS}

    def listener(event, duration, **kwargs):
        if event in counts:
            counts[event] += 1

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield counts
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


def _trim(motion, n):
    return motion.select_frames(slice(0, n))


@pytest.fixture(scope="module")
def trials07(cmu_dir):
    d = cmu_dir / "07"
    return [read_amc(d / f"{t}.amc", d / "07.asf") for t in ("07_01", "07_02")]


def test_identify_compiles_nothing_for_trials_of_new_lengths(trials07):
    first = [_trim(m, m.n_frames - 3) for m in trials07]
    loco.identify_locomotion(first)
    # two new lengths each; the same walks, so the same blocks need the stability constraint
    second = [_trim(m, m.n_frames - 11) for m in trials07]
    with _count_compilations() as counts:
        loco.identify_locomotion(second)
    assert counts == {e: 0 for e in _EVENTS}


def test_reading_a_file_compiles_nothing(cmu_dir):
    d = cmu_dir / "07"
    with _count_compilations() as counts:
        m = read_amc(d / "07_03.amc", d / "07.asf")
        m.positions()
    assert counts == {e: 0 for e in _EVENTS}


def test_evaluate_and_synthesis_compile_nothing_for_new_lengths(trials07):
    model = loco.load_pretrained()
    m = trials07[0]
    loco.evaluate(model, [_trim(m, m.n_frames - 5)])
    speed = float(model.walking_speed)
    loco.synthesize(model, loco.path_from_spec("line 2", speed=speed, fps=model.fps))
    with _count_compilations() as counts:
        loco.evaluate(model, [_trim(m, m.n_frames - 17), _trim(trials07[1], trials07[1].n_frames - 9)])
        # the foot-plant clean-up included: it runs on the host
        loco.synthesize(model, loco.path_from_spec("line 2.5", speed=speed, fps=model.fps))
    assert counts == {e: 0 for e in _EVENTS}


def test_host_features_equal_the_jax_ones():
    """The NumPy evaluation of each one-formula function equals its JAX (jitted) evaluation."""
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(0)
    T = 97
    t = np.arange(T) / 120.0
    path = np.stack([0.3 * np.sin(t), 0.9 + 0.01 * np.cos(9 * t), 1.2 * t], axis=1)
    psi = _paths.heading_from_path(path)
    assert isinstance(psi, np.ndarray)
    np.testing.assert_allclose(psi, _paths.heading_from_path(jnp.asarray(path)), rtol=0, atol=1e-12)
    lateral = np.sin(2 * np.pi * 0.9 * t) + 0.1 * rng.normal(size=T)
    np.testing.assert_allclose(
        _paths.gait_phase(lateral, 120.0), jax.jit(_paths.gait_phase, static_argnums=1)(jnp.asarray(lateral), 120.0),
        rtol=0, atol=1e-10,
    )
    speed, turn = _gait.path_speed_turn(path, psi, 120.0)
    jspeed, jturn = jax.jit(_gait.path_speed_turn, static_argnums=2)(jnp.asarray(path), jnp.asarray(psi), 120.0)
    np.testing.assert_allclose(speed, jspeed, rtol=0, atol=1e-12)
    np.testing.assert_allclose(turn, jturn, rtol=0, atol=1e-12)
    v = rng.normal(size=(T, 4, 3)) * 2.0
    R = rot.host.expmap_to_matrix(v)
    np.testing.assert_allclose(R, rot.expmap_to_matrix(v), rtol=0, atol=1e-14)
    for preset in loco.PRESETS.values():
        host = _features.ps_target(preset, R[:, 0], psi)
        assert isinstance(host, np.ndarray)
        np.testing.assert_allclose(
            host, jax.jit(functools.partial(_features.ps_target, preset))(jnp.asarray(R[:, 0]), jnp.asarray(psi)),
            rtol=0, atol=1e-12,
        )
    np.testing.assert_allclose(
        rot.host.make_expmap_continuous(v), rot.make_expmap_continuous(v), rtol=0, atol=1e-12
    )
    e = rng.uniform(-170, 170, size=(T, 3))
    np.testing.assert_allclose(
        rot.host.euler_to_matrix(e, "ZXY", degrees=True), rot.euler_to_matrix(e, "ZXY", degrees=True), rtol=0, atol=1e-14
    )
    np.testing.assert_allclose(
        rot.host.matrix_to_euler(R[:, 1], "XZY", degrees=False), rot.matrix_to_euler(R[:, 1], "XZY", degrees=False),
        rtol=0, atol=1e-12,
    )
