"""The command line: help, one-line errors, exit codes, no partial outputs."""

import dataclasses
import json
import types

import numpy as np
import pytest
from click.testing import CliRunner

import locojax.locomotion as loco
from locojax._atomic import atomic_path, atomic_write
from locojax.cli import cli, main
from _cli_helpers import one_error_line, motion_along


def _run(args, env=None):
    return CliRunner().invoke(cli, args, env=env or {"LOCOJAX_DEBUG": ""})




@pytest.mark.parametrize(
    "cmd, options",
    [
        ([], ["identify", "synthesize", "evaluate", "demo"]),
        (["identify"], ["--asf", "--preset", "--refine", "--upright", "--keep-posture", "--out"]),
        (["synthesize"], ["--model", "--path", "--speed", "--fps", "--out", "--gif", "--swing-clearance"]),
        (["evaluate"], ["--model", "--asf", "--json"]),
        (["demo"], ["--data", "--out-dir"]),
    ],
)
def test_help(cmd, options):
    result = _run(cmd + ["--help"])
    assert result.exit_code == 0
    for opt in options:
        assert opt in result.stdout


@pytest.mark.parametrize(
    "args, words",
    [
        (["synthesize", "--path", "walk 3", "--out", "OUT/w.bvh"], "unknown keyword 'walk'"),
        (["synthesize", "--path", "line -3", "--out", "OUT/w.bvh"], "line -3"),
        (["synthesize", "--path", "line 3; arc 1.5", "--out", "OUT/w.bvh"], "arc 1.5"),
        (["synthesize", "--path", "line 3", "--speed", "-1", "--out", "OUT/w.bvh"], "--speed"),
        (["synthesize", "--out", "OUT/w.bvh"], "--path"),
        (["synthesize", "--path", "line 3", "--swing-clearance", "-0.1", "--out", "OUT/w.bvh"], "--swing-clearance"),
        (["synthesize", "--path", "line 3", "--no-cleanup", "--swing-clearance", "0", "--out", "OUT/w.bvh"],
         "only applies with the clean-up"),
        (["synthesize", "--path", "line 3", "--model", "OUT/none.model", "--out", "OUT/w.bvh"], "none.model"),
        (["identify", "OUT/missing.amc", "--out", "OUT/m.model"], "missing.amc"),
        (["identify", "OUT/x.c3d", "--out", "OUT/m.model"], "x.c3d"),
        (["evaluate", "OUT/missing.bvh"], "missing.bvh"),
        (["nonsense"], "nonsense"),
    ],
)
def test_bad_input_gives_one_line(tmp_path, monkeypatch, args, words):
    # stand-ins for the model API, so the input checks are reached whatever the build has
    for name in ("identify_locomotion", "evaluate", "load_pretrained", "synthesize"):
        monkeypatch.setattr(loco, name, lambda *a, **k: None, raising=False)
    (tmp_path / "x.c3d").write_text("")
    args = [a.replace("OUT", str(tmp_path)) for a in args]
    result = _run(args)
    assert result.exit_code != 0
    assert words in one_error_line(result)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.c3d"]  # nothing written




@pytest.mark.parametrize("flag, upright", [([], False), (["--upright"], True), (["--keep-posture"], False)])
def test_identify_passes_upright(tmp_path, monkeypatch, cmu_dir, flag, upright):
    # identification itself is tested in test_locomotion.py; here, what the flag passes on
    seen = {}
    record = loco.Upright(joint="lowerback", axis=2, degrees=-0.5, tilt=-0.5)
    stand_in = dataclasses.replace(loco.load_pretrained(), upright=None)

    def identify(motions, **kwargs):
        seen.update(kwargs)
        return dataclasses.replace(stand_in, upright=record if kwargs.get("upright") else None)

    monkeypatch.setattr(loco, "identify_locomotion", identify)
    d = cmu_dir / "07"
    out = tmp_path / "m.model"
    result = _run(["identify", str(d / "07_01.amc"), "--asf", str(d / "07.asf"), *flag, "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert seen["upright"] is upright
    assert ("removed a straight-walk tilt of -0.50 deg" in result.stdout) is upright
    assert loco.LocomotionModel.load(out).upright == (record if upright else None)


# the cgspeed "3dsMax-friendly" naming of 131_01.bvh, which no shipped spec fits
SPEC_3DSMAX = {
    "name": "cmu_3dsmax",
    "pelvis": "Hips",
    "lower_neck": "lowerneck",
    "chains": [
        {"name": "left_leg", "joints": ["LeftHip", "LeftKnee", "LeftAnkle", "LeftToe"]},
        {"name": "right_leg", "joints": ["RightHip", "RightKnee", "RightAnkle", "RightToe"]},
        {"name": "trunk", "joints": ["lowerback", "Chest", "Chest2", "lowerneck", "Neck", "Head"]},
        {"name": "left_arm", "joints": ["LeftCollar", "LeftShoulder", "LeftElbow", "LeftWrist"]},
        {"name": "right_arm", "joints": ["RightCollar", "RightShoulder", "RightElbow", "RightWrist"]},
    ],
    "dropped": ["LHipJoint", "RHipJoint", "lhand", "LFingers", "LThumb", "rhand", "RFingers", "RThumb"],
}


def test_identify_takes_a_chain_spec_file(tmp_path, cmu_dir):
    trial = cmu_dir / "bvh" / "131_01.bvh"
    out = tmp_path / "m.model"
    result = _run(["identify", str(trial), "--out", str(out)])
    assert result.exit_code != 0 and "no shipped chain spec fits" in one_error_line(result)
    assert "locojax identify --spec spec.json" in one_error_line(result)
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(SPEC_3DSMAX))
    result = _run(["identify", str(trial), "--spec", str(spec), "--out", str(out)])
    assert result.exit_code == 0, result.output
    # a stylised start-walk-stop trial: the model it gives is flagged
    assert "tilted -88 degrees sideways" in result.stderr and "speeds 0.07-1.30 m/s" in result.stderr
    model = loco.LocomotionModel.load(out)
    assert model.spec.name == "cmu_3dsmax"
    assert [c[1] for c in model.spec.chains] == [tuple(c["joints"]) for c in SPEC_3DSMAX["chains"]]


@pytest.mark.user_input
@pytest.mark.parametrize("text, words", [(None, "neither a shipped spec"), ('{"name": 3}', "missing keys")])
def test_identify_bad_chain_spec_is_one_line(tmp_path, cmu_dir, text, words):
    spec = tmp_path / "spec.json"
    if text is not None:
        spec.write_text(text)
    out = tmp_path / "m.model"
    result = _run(["identify", str(cmu_dir / "bvh" / "131_01.bvh"), "--spec", str(spec), "--out", str(out)])
    assert result.exit_code != 0
    assert words in one_error_line(result)
    assert not out.exists()


@pytest.fixture
def fake_model(monkeypatch):
    # a stand-in stepping at 60 Hz, so that --fps 60 needs no resampling
    model = types.SimpleNamespace(pelvis_height=0.9, walking_speed=1.5, fps=60.0)
    monkeypatch.setattr(loco, "load_pretrained", lambda: model, raising=False)
    monkeypatch.setattr(loco, "synthesize", lambda m, path, fps, cleanup=True, seed=0: motion_along(path, fps), raising=False)
    return model


def test_synthesize_writes_bvh_and_gif(tmp_path, fake_model):
    out, gif = tmp_path / "w.bvh", tmp_path / "w.gif"
    result = _run(["synthesize", "--path", "line 1; arc 0.5 90", "--fps", "60", "--out", str(out), "--gif", str(gif)])
    assert result.exit_code == 0, result.output
    import pybvh  # independent reader

    text = out.read_text()
    assert "Frame Time: 0.016666" in text
    n_expected = int((1 + 0.5 * np.pi / 2) / (1.5 / 60)) + 1
    assert f"Frames: {n_expected}" in text
    ref = pybvh.read_bvh_file(out, world_up="+y")
    assert ref.frame_count == n_expected
    assert gif.stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.bvh", "w.gif"]


@pytest.mark.parametrize("flags, cleanup, seed", [
    ([], True, 0),
    (["--no-cleanup"], False, 0),
    (["--swing-clearance", "0"], loco.FootplantOptions(swing_clearance=0.0), 0),
    (["--seed", "7"], True, 7),
    (["--seed", "7", "--no-variation"], True, None),
])
def test_synthesize_passes_the_cleanup_and_seed(tmp_path, fake_model, monkeypatch, flags, cleanup, seed):
    seen = {}

    def record(model, path, fps, cleanup=True, seed=0):
        seen["cleanup"], seen["seed"] = cleanup, seed
        return motion_along(path, fps)

    monkeypatch.setattr(loco, "synthesize", record)
    result = _run(["synthesize", "--path", "line 1", "--fps", "60", *flags, "--out", str(tmp_path / "w.bvh")])
    assert result.exit_code == 0, result.output
    assert seen["cleanup"] == cleanup and seen["seed"] == seed


@pytest.mark.parametrize("exc, code, words", [(ValueError("bad model"), 1, "bad model"), (TypeError("oops"), 3, "internal error")])
def test_failure_midway_leaves_no_output(tmp_path, fake_model, monkeypatch, exc, code, words):
    def broken(model, path, fps, cleanup=True, seed=0):
        raise exc

    monkeypatch.setattr(loco, "synthesize", broken)
    result = _run(["synthesize", "--path", "line 2", "--out", str(tmp_path / "w.bvh"), "--gif", str(tmp_path / "w.gif")])
    assert result.exit_code == code
    assert words in one_error_line(result)
    assert list(tmp_path.iterdir()) == []


def test_debug_keeps_the_traceback(tmp_path, fake_model, monkeypatch):
    monkeypatch.setattr(loco, "synthesize", lambda *a, **k: 1 / 0)
    result = _run(["synthesize", "--path", "line 2", "--out", str(tmp_path / "w.bvh")], env={"LOCOJAX_DEBUG": "1"})
    assert isinstance(result.exception, ZeroDivisionError)


@pytest.mark.user_input
def test_main_exits_with_the_code(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["synthesize", "--path", "line 0", "--out", str(tmp_path / "w.bvh")])
    assert info.value.code == 1
    assert capsys.readouterr().err.count("\n") == 1


@pytest.mark.user_input
def test_atomic_helpers(tmp_path):
    target = tmp_path / "a.txt"
    with atomic_write(target) as f:
        f.write("one")
    with pytest.raises(RuntimeError):
        with atomic_write(target) as f:
            f.write("two, half written")
            raise RuntimeError("crash")
    assert target.read_text() == "one"
    with atomic_path(tmp_path / "b.bin") as tmp:
        tmp.write_bytes(b"x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin"]
    with pytest.raises(FileNotFoundError):
        with atomic_path(tmp_path / "no" / "c"):
            pass


def test_persistent_compilation_cache(tmp_path):
    """The CLI turns on JAX's persistent compilation cache under $XDG_CACHE_HOME, keeps a
    directory the user set, and stays off with LOCOJAX_NO_CACHE=1 (fresh interpreters:
    the setting is process-global)."""
    import os
    import subprocess
    import sys

    probe = "import jax; from locojax.cli import _enable_compilation_cache as e; e(); print(jax.config.jax_compilation_cache_dir)"

    def run(**env):
        base = {k: v for k, v in os.environ.items() if k not in ("LOCOJAX_NO_CACHE", "JAX_COMPILATION_CACHE_DIR")}
        out = subprocess.run([sys.executable, "-c", probe], env={**base, **env}, capture_output=True, text=True, check=True)
        return out.stdout.strip()

    cache = tmp_path / "xdg"
    assert run(XDG_CACHE_HOME=str(cache)) == str(cache / "locojax" / "jax")
    assert (cache / "locojax" / "jax").is_dir()
    own = tmp_path / "mine"
    assert run(XDG_CACHE_HOME=str(cache), JAX_COMPILATION_CACHE_DIR=str(own)) == str(own)
    assert run(XDG_CACHE_HOME=str(tmp_path / "off"), LOCOJAX_NO_CACHE="1") == "None"
    assert not (tmp_path / "off").exists()
