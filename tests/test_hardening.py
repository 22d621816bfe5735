"""Bad or unusual input: sizes, destinations, few or frozen trials, corrupt model files,
numerically extreme solver input, odd characters, and the XLA CPU deadlock."""

import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import textwrap
import time
import types
import warnings

import jax
import numpy as np
import pytest
from click.testing import CliRunner

import locojax
import locojax.locomotion as loco
from locojax.cli import cli
from locojax.locomotion._paths import PathSpecError, parse_path_spec, path_from_spec
from _cli_helpers import one_error_line, motion_along

REPO = pathlib.Path(__file__).resolve().parents[1]


def _limits():
    from locojax.locomotion import _limits as limits

    return limits


def _run(args, env=None):
    return CliRunner().invoke(cli, args, env=env or {"LOCOJAX_DEBUG": ""})






@pytest.fixture
def fake_model(monkeypatch):
    """A stand-in model at 60 Hz; ``calls`` counts the syntheses that started."""
    model = types.SimpleNamespace(pelvis_height=0.9, walking_speed=1.5, fps=60.0, calls=[])

    def synthesize(m, path, fps, cleanup=True, seed=0):
        model.calls.append(path.shape)
        return motion_along(path, fps)

    monkeypatch.setattr(loco, "load_pretrained", lambda: model, raising=False)
    monkeypatch.setattr(loco, "synthesize", synthesize, raising=False)
    return model


# --------------------------------------------------------------------------- 1. sizes


@pytest.mark.user_input
def test_size_check_names_the_numbers():
    with pytest.raises(ValueError) as info:
        _limits().check_synthesis_size(1e5, 1.25, 120.0)
    msg = str(info.value)
    frames = 1e5 / 1.25 * 120.0  # 9.6e6 frames
    assert f"{frames:.3g}" in msg and str(_limits().MAX_SYNTHESIS_FRAMES) in msg and "1.25 m/s" in msg
    _limits().check_synthesis_size(_limits().MAX_SYNTHESIS_FRAMES * 1.3 / 120 * 0.999, 1.3, 120.0)  # just fits
    with pytest.raises(ValueError, match="MAX_PATH_LENGTH_M"):
        _limits().check_synthesis_size(1e9, 1e9, 1.0)  # few frames, but a trace of 2e11 points


@pytest.mark.user_input
@pytest.mark.parametrize("spec", ["line 1e9", "arc 1.5 100000", "polyline 0 1e6", "bezier 0 1e6 0 2e6 0 3e6"])
def test_huge_paths_are_refused_before_tracing(spec):
    start = time.perf_counter()
    with pytest.raises(ValueError, match="frames|MAX_PATH_LENGTH_M"):
        path_from_spec(spec, speed=1.3, fps=120.0)
    assert time.perf_counter() - start < 5.0  # refused up front, not after a trace of 1e11 points


@pytest.mark.user_input
def test_polyline_and_bezier_api_are_bounded():
    with pytest.raises(ValueError, match="frames"):
        loco.polyline_path(np.array([[0.0, 0.0], [0.0, 1e4]]), speed=1.3, fps=120.0)
    with pytest.raises(ValueError, match="frames"):
        loco.bezier_path(np.array([[0.0, 0.0], [0.0, 1e3], [0.0, 2e3], [0.0, 3e3]]), speed=1.3, fps=120.0)


@pytest.mark.parametrize(
    "args, words",
    [
        (["--path", "line 1e9"], "frames"),
        (["--path", "arc 1.5 100000"], "frames"),
        (["--path", "line 3", "--fps", "1e6"], "frames"),
    ],
)
def test_cli_refuses_unbounded_work(tmp_path, fake_model, args, words):
    result = _run(["synthesize", *args, "--out", str(tmp_path / "w.bvh")])
    assert result.exit_code == 1
    line = one_error_line(result)
    assert words in line and str(_limits().MAX_SYNTHESIS_FRAMES) in line
    assert fake_model.calls == []  # nothing synthesised
    assert list(tmp_path.iterdir()) == []


@pytest.mark.user_input
def test_library_synthesize_refuses_huge_output_rate():
    model = loco.load_pretrained()
    path = path_from_spec("line 2", speed=1.3, fps=model.fps)
    with pytest.raises(ValueError, match="frames"):
        loco.synthesize(model, path, fps=1e6)


def test_bvh_frames_written_in_blocks(tmp_path, monkeypatch):
    from locojax.io import _bvh, read_bvh, write_bvh

    n = 50
    path = np.stack([np.zeros(n), np.full(n, 0.9), np.linspace(0, 2, n)], axis=1)
    motion = motion_along(path, 60.0)
    write_bvh(tmp_path / "one.bvh", motion)
    monkeypatch.setattr(_bvh, "_ROWS_PER_WRITE", 7)  # 8 blocks, the last one short
    write_bvh(tmp_path / "blocks.bvh", motion)
    assert (tmp_path / "blocks.bvh").read_bytes() == (tmp_path / "one.bvh").read_bytes()
    back = read_bvh(tmp_path / "blocks.bvh")
    assert back.n_frames == n
    np.testing.assert_allclose(back.root_positions, path, atol=1e-6)


# --------------------------------------------------------------------------- 3. destinations


def test_unwritable_destination_fails_first_and_names_it(tmp_path, fake_model, monkeypatch):
    import locojax.cli as cli_mod

    def refuse(*a, **k):
        raise PermissionError(13, "Permission denied", os.path.join(k.get("dir", "."), ".w.bvh.x.probe"))

    monkeypatch.setattr(cli_mod.tempfile, "mkstemp", refuse)
    out = tmp_path / "w.bvh"
    result = _run(["synthesize", "--path", "line 2", "--out", str(out)])
    assert result.exit_code == 1
    line = one_error_line(result)
    assert str(out) in line and "Permission denied" in line and ".probe" not in line
    assert fake_model.calls == []


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="needs a user whom permissions bind")
def test_read_only_directory_fails_first(tmp_path, fake_model):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        result = _run(["synthesize", "--path", "line 2", "--out", str(ro / "w.bvh")])
    finally:
        ro.chmod(0o700)
    assert result.exit_code == 1
    assert str(ro / "w.bvh") in one_error_line(result)
    assert fake_model.calls == []


@pytest.mark.user_input
def test_atomic_errors_name_the_target(tmp_path, monkeypatch):
    from locojax import _atomic

    def refuse(*a, **k):
        raise PermissionError(13, "Permission denied", os.path.join(k["dir"], ".x.bvh.abc.tmp"))

    monkeypatch.setattr(_atomic.tempfile, "mkstemp", refuse)
    with pytest.raises(PermissionError) as info:
        with _atomic.atomic_write(tmp_path / "x.bvh") as f:
            f.write("never")
    assert info.value.filename == str(tmp_path / "x.bvh") and ".tmp" not in str(info.value)


# The writer takes Ctrl-C as a foreground process does: a job started in the background
# by a non-interactive shell (as CI scripts may run) inherits SIGINT ignored.
_WRITER = textwrap.dedent(
    """
    import signal, sys, time
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from locojax._atomic import atomic_write
    with atomic_write(sys.argv[1]) as f:
        f.write("half a file")
        f.flush()
        print("writing", flush=True)
        time.sleep(60)
    """
)


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_mid_write_leaves_no_temporary_file(tmp_path, sig):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(tmp_path / "x.json")], stdout=subprocess.PIPE, env=env, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        assert len(list(tmp_path.iterdir())) == 1  # the hidden temporary file
        proc.send_signal(sig)
        proc.wait(timeout=30)
    finally:
        proc.kill()
        proc.wait()
    assert list(tmp_path.iterdir()) == []
    if sig == signal.SIGTERM:
        assert proc.returncode == -signal.SIGTERM  # still dies of the signal


# --------------------------------------------------------------------------- 4, 5. trials


def _cmu(cmu_dir, *names):
    from locojax.io import read_amc

    return [read_amc(cmu_dir / "07" / f"07_{k}.amc", cmu_dir / "07" / "07.asf") for k in names]


@pytest.mark.user_input
def test_block_horizon_adapts_or_names_block_frames_and_option():
    from locojax.locomotion._block import block_horizon

    assert block_horizon([400, 400], 8, 15, 21) == 15  # enough data: unchanged
    with pytest.warns(UserWarning, match="S4: 645 frames in 2 trials .* horizon 14"):
        assert block_horizon([316, 329], 8, 15, 21, "S4") == 14  # the two-trial example
    with pytest.raises(ValueError) as info:
        block_horizon([316], 8, 15, 21, "S4")
    msg = str(info.value)
    # order 8 needs horizon 9: 2*9*21 rows, and 316 - 2*9 + 1 = 299 columns of one trial
    need = 2 * 9 * 21 + (2 * 9 - 1)
    assert "S4" in msg and f"at least {need} frames" in msg and "have 316" in msg and "--max-order 6" in msg
    # what the message promises: order 6 fits, order 7 does not (PO-MOESP's own rule)
    with pytest.warns(UserWarning, match="horizon 7"):
        assert block_horizon([316], 6, 15, 21) == 7
    with pytest.raises(ValueError):
        block_horizon([316], 7, 15, 21)


def test_identify_help_example_works(tmp_path, cmu_dir):
    """The example of 'locojax identify --help': two subject-07 trials."""
    help_text = _run(["identify", "--help"]).stdout
    assert "07_01.amc 07_02.amc --asf 07.asf" in " ".join(help_text.split())
    d = cmu_dir / "07"
    out = tmp_path / "walk.model"
    result = _run(["identify", str(d / "07_01.amc"), str(d / "07_02.amc"), "--asf", str(d / "07.asf"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert all(ln.startswith("locojax: warning: ") for ln in result.stderr.splitlines() if ln.strip())
    model = loco.LocomotionModel.load(out)
    assert model.is_stable()
    result = _run(["evaluate", "--model", str(out), str(d / "07_03.amc"), "--asf", str(d / "07.asf"), "--json"])
    assert result.exit_code == 0, result.output
    assert np.isfinite(json.loads(result.stdout)["mean_vaf"])


def test_one_trial_error_names_model_frames_and_option(tmp_path, cmu_dir):
    d = cmu_dir / "07"
    result = _run(["identify", str(d / "07_01.amc"), "--asf", str(d / "07.asf"), "--out", str(tmp_path / "m.model")])
    assert result.exit_code == 1
    errors = [ln for ln in result.stderr.splitlines() if ln.startswith("locojax: error: ")]
    assert len(errors) == 1 and "Traceback" not in result.output
    assert re.search(r"(PS|S[1-5]) \(order \d+", errors[0]) and "have 316" in errors[0]
    assert list(tmp_path.iterdir()) == []
    # the option the message names makes it work (each try may name a wider model next)
    for _ in range(3):
        order = re.search(r"--max-order (\d+)", errors[0]).group(1)
        result = _run(["identify", str(d / "07_01.amc"), "--asf", str(d / "07.asf"), "--max-order", order,
                       "--out", str(tmp_path / "m.model")])
        errors = [ln for ln in result.stderr.splitlines() if ln.startswith("locojax: error: ")]
        if result.exit_code == 0:
            break
    assert result.exit_code == 0, result.output
    assert loco.LocomotionModel.load(tmp_path / "m.model").is_stable()


@pytest.mark.user_input
def test_short_trial_is_refused_with_its_frames(cmu_dir):
    (m,) = _cmu(cmu_dir, "01")
    with pytest.raises(ValueError, match=r"trial 1 has 5 frames .* at least 120 frames"):
        loco.identify_locomotion([m, m.select_frames(slice(0, 5))])


@pytest.mark.user_input
def test_motionless_trials_are_refused(cmu_dir):
    (m,) = _cmu(cmu_dir, "01")
    frozen = m.select_frames(np.zeros(300, dtype=int))  # one frame repeated
    with pytest.raises(ValueError, match="trial 0 has no motion"):
        loco.identify_locomotion([frozen, frozen, frozen])
    with pytest.raises(ValueError, match="no motion"):
        loco.evaluate(loco.load_pretrained(), [frozen])
    # joints moving but the pelvis walking in place
    rot = np.asarray(m.rotations)[:300]
    tr = np.asarray(m.translations)[:300].copy()
    tr[:, 0, [0, 2]] = tr[0, 0, [0, 2]]
    in_place = type(m)(m.skeleton, m.frame_time, rot, tr)
    with pytest.raises(ValueError, match="pelvis stays within"):
        loco.identify_locomotion([in_place])


@pytest.mark.user_input
def test_duplicate_trials_are_warned_about(cmu_dir, monkeypatch):
    from locojax.locomotion import _identify

    a, b = _cmu(cmu_dir, "01", "02")

    class Stop(Exception):
        pass

    def stop(*args, **kwargs):
        raise Stop

    monkeypatch.setattr(_identify, "trial_signals", stop)  # stop after the checks
    with pytest.warns(UserWarning, match="trial 2 is identical to trial 0"):
        with pytest.raises(Stop):
            loco.identify_locomotion([a, b, a])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(Stop):
            loco.identify_locomotion([a, b])


def test_cli_never_reports_nan_metrics(tmp_path, monkeypatch):
    nan = float("nan")
    result_with_nan = {"mean_vaf": nan, "chains": {"S1": nan, "S2": 50.0}, "stable": True, "trials": []}
    monkeypatch.setattr(loco, "load_pretrained", lambda: None, raising=False)
    stand_in = types.SimpleNamespace(to_dict=lambda: result_with_nan)  # an EvaluationResult's JSON view
    monkeypatch.setattr(loco, "evaluate", lambda model, motions: stand_in, raising=False)
    import locojax.cli as cli_mod

    monkeypatch.setattr(cli_mod, "load_trials", lambda files, asf, fps: [None])
    for extra in ([], ["--json"]):
        result = _run(["evaluate", "x.bvh", *extra])
        assert result.exit_code == 1
        line = one_error_line(result)
        assert "mean_vaf" in line and "chains.S1" in line and "S2" not in line
        assert result.stdout == ""


# --------------------------------------------------------------------------- 6. model files


def _data_offset(raw: bytes) -> int:
    magic_end = raw.index(b"\n") + 1
    return raw.index(b"\n", magic_end) + 1


@pytest.mark.user_input
def test_model_checksum_refuses_a_flipped_bit(tmp_path):
    model = loco.load_pretrained()
    path = tmp_path / "m.model"
    model.save(path)
    raw = bytearray(path.read_bytes())
    header = json.loads(raw[raw.index(b"\n") + 1 : _data_offset(raw) - 1])
    assert header["format_version"] == 3 and len(header["data_sha256"]) == 64
    loco.LocomotionModel.load(path)  # intact: loads
    for where in (0.1, 0.5, 0.99):
        bad = bytearray(raw)
        k = _data_offset(raw) + int(where * (len(raw) - _data_offset(raw)))
        bad[k] ^= 0x01  # one bit
        (tmp_path / "bad.model").write_bytes(bad)
        with pytest.raises(ValueError, match="corrupt.*checksum"):
            loco.LocomotionModel.load(tmp_path / "bad.model")
    result = _run(["synthesize", "--model", str(tmp_path / "bad.model"), "--path", "line 2", "--out", str(tmp_path / "w.bvh")])
    assert result.exit_code == 1 and "checksum" in one_error_line(result)


def test_files_without_checksum_still_load(tmp_path):
    """Format 2 (the gait generator's layout, before the checksum) loads unchecked."""
    model = loco.load_pretrained()
    path = tmp_path / "m.model"
    model.save(path)
    raw = path.read_bytes()
    start = raw.index(b"\n") + 1
    header = json.loads(raw[start : _data_offset(raw) - 1])
    del header["data_sha256"]
    header["format_version"] = 2
    old = raw[:start] + json.dumps(header).encode() + b"\n" + raw[_data_offset(raw) :]
    (tmp_path / "old.model").write_bytes(old)
    back = loco.LocomotionModel.load(tmp_path / "old.model")
    np.testing.assert_array_equal(np.asarray(back.chains[2].model.A), np.asarray(model.chains[2].model.A))


# --------------------------------------------------------------------------- 7. solver edge cases


def _unstable_problem(n, rows, seed, rho=1.3):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= rho / np.max(np.abs(np.linalg.eigvals(A)))
    X = rng.standard_normal((rows, n))
    return X, X @ A + 0.01 * rng.standard_normal((rows, n))


@pytest.mark.parametrize("scale", [1e200, 1e-200, 1e150])
def test_stable_lstsq_at_extreme_scales(scale):
    X, Y = _unstable_problem(4, 30, 0)
    ref = locojax.stable_lstsq(X, Y)
    res = locojax.stable_lstsq(X * scale, Y * scale)
    assert bool(res.certified) and np.isfinite(float(res.residual)) and np.isfinite(float(res.residual_ls))
    # X A ~ Y is homogeneous: the same A, residuals scaled; the LS residual checked by numpy
    np.testing.assert_allclose(np.asarray(res.A), np.asarray(ref.A), rtol=0, atol=1e-10)
    A_ls = np.linalg.lstsq(X, Y, rcond=None)[0]
    np.testing.assert_allclose(float(res.residual_ls) / scale, np.linalg.norm(X @ A_ls - Y), rtol=1e-10)
    np.testing.assert_allclose(float(res.residual) / scale, np.linalg.norm(X @ np.asarray(res.A) - Y), rtol=1e-9)
    np.testing.assert_allclose(float(res.relative_increase), float(ref.relative_increase), rtol=1e-8)
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(res.A)))) < 0.999


def test_constant_output_channel_warns():
    from locojax._checks import warn_constant_outputs

    rng = np.random.default_rng(0)
    ys = [rng.standard_normal((50, 3)) for _ in range(2)]
    for y in ys:
        y[:, 1] = 2.5
    with pytest.warns(UserWarning, match=r"channel 1 is constant \(value 2.5\).*subtract"):
        assert warn_constant_outputs(ys) == [1]
    ys[1][7, 1] = 2.6  # not constant over all experiments
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert warn_constant_outputs(ys) == []
        assert warn_constant_outputs([np.zeros((20, 2))]) == []  # zero channels take no state


# --------------------------------------------------------------------------- 8. small surprises


@pytest.mark.user_input
@pytest.mark.parametrize("token", ["３", "1_000", "١", "infinity", "0x10", "3²"])
def test_numbers_are_ascii_decimals(token):
    with pytest.raises(PathSpecError, match="is not a number"):
        parse_path_spec(f"line {token}")


@pytest.mark.parametrize("token, value", [("3", 3.0), ("+2.5", 2.5), (".5", 0.5), ("2.", 2.0), ("1e1", 10.0), ("1E-1", 0.1)])
def test_ascii_numbers_still_parse(token, value):
    assert parse_path_spec(f"line {token}")[0].length == value


def test_gif_suffix_is_checked_first(tmp_path, fake_model):
    result = _run(["synthesize", "--path", "line 2", "--out", str(tmp_path / "w.bvh"), "--gif", str(tmp_path / "x.txt")])
    assert result.exit_code == 1
    assert "x.txt" in one_error_line(result) and ".gif" in one_error_line(result)
    assert fake_model.calls == [] and list(tmp_path.iterdir()) == []


def test_success_line_does_not_echo_a_long_spec(tmp_path, fake_model):
    spec = "; ".join(["line 0.01"] * 10_000)  # ~100 KB, 100 m
    result = _run(["synthesize", "--path", spec, "--out", str(tmp_path / "w.bvh")])
    assert result.exit_code == 0, result.output
    line = result.stdout.strip()
    assert len(line) < 300 and f"{len(spec)} characters" in line


# --------------------------------------------------------------------------- 9. XLA CPU deadlock

_LAPACK = {"eig", "eigh", "svd", "lu", "qr", "geqrf", "geqp3", "householder_product", "cholesky", "schur", "hessenberg", "tridiagonal"}


def _batched_lapack(jaxpr, found):
    from jax.extend import core as jcore

    for e in jaxpr.eqns:
        if e.primitive.name in _LAPACK and any(getattr(v.aval, "ndim", 0) > 2 for v in e.invars):
            found.add(e.primitive.name)
        for p in e.params.values():
            for q in p if isinstance(p, (list, tuple)) else [p]:
                if isinstance(q, jcore.ClosedJaxpr):
                    _batched_lapack(q.jaxpr, found)
                elif isinstance(q, jcore.Jaxpr):
                    _batched_lapack(q, found)
    return found


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="the CPU runtime's deadlock")
@pytest.mark.parametrize("solver", ["sqp", "fista"])
def test_vmapped_stable_lstsq_batches_no_lapack_kernel(solver):
    X = np.zeros((3, 20, 5))
    jaxpr = jax.make_jaxpr(jax.vmap(lambda x, y: locojax.stable_lstsq(x, y, 0.99, solver=solver)))(X, X)
    assert _batched_lapack(jaxpr.jaxpr, set()) == set()
    # and vmapped results equal the one-by-one ones
    Xs, Ys = zip(*(_unstable_problem(5, 20, k) for k in range(3)))
    res = jax.vmap(lambda x, y: locojax.stable_lstsq(x, y, 0.99, solver=solver))(np.stack(Xs), np.stack(Ys))
    for k in range(3):
        one = locojax.stable_lstsq(Xs[k], Ys[k], 0.99, solver=solver)
        np.testing.assert_allclose(np.asarray(res.A[k]), np.asarray(one.A), rtol=0, atol=1e-12)


def test_refine_batches_no_lapack_kernel():
    model = locojax.StateSpace(np.eye(2) * 0.5, np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1)))
    us, ys = [np.zeros((30, 1))] * 4, [np.zeros((30, 1))] * 4
    jaxpr = jax.make_jaxpr(lambda u, y: locojax.refine(model, list(u), list(y), throw=False))(np.stack(us), np.stack(ys))
    assert _batched_lapack(jaxpr.jaxpr, set()) == set()


_STRESS = textwrap.dedent(
    """
    import numpy as np, jax
    jax.config.update("jax_enable_x64", True)
    import locojax
    rng = np.random.default_rng(0)
    for rep in range(4):
        A = rng.standard_normal((32, 6, 6))
        A *= 1.3 / np.abs(np.linalg.eigvals(A)).max(-1)[:, None, None]
        X = rng.standard_normal((32, 20, 6))
        Y = X @ A + 0.01 * rng.standard_normal((32, 20, 6))
        res = jax.vmap(lambda x, y: locojax.stable_lstsq(x, y, 0.99))(X, Y)
        assert bool(res.certified.all())
    print("done", flush=True)
    """
)


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="the CPU runtime's deadlock")
def test_vmapped_batch_runs_without_the_xla_flag():
    """The batch that hung XLA's CPU pool, in fresh processes without the XLA flag."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["PYTHONPATH"] = str(REPO)
    for _ in range(3):
        out = subprocess.run([sys.executable, "-c", _STRESS], env=env, capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr[-2000:]
        assert out.stdout.strip() == "done"


def test_po_moesp_warns_on_a_constant_output_channel():
    import locojax

    rng = np.random.default_rng(1)
    u = rng.standard_normal((300, 1))
    y = np.concatenate([np.convolve(u[:, 0], [1.0, 0.5, 0.25])[:300, None], np.full((300, 1), 3.0)], axis=1)
    with pytest.warns(UserWarning, match="channel 1 is constant"):
        locojax.po_moesp([u], [y], order=2, horizon=5)
