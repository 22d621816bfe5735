"""End-to-end command line with the real pretrained model (no stand-ins): synthesize,
evaluate --json, demo without data, and a foreign file passed as --model.

The written BVH is checked with a minimal parser written here (frame count, frame time,
root path) and the GIF with Pillow (an independent decoder).
"""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

import locojax.datasets as datasets
import locojax.locomotion as loco
from locojax.cli import cli

DEMO_SPEC = "line 3; arc 1.5 90; line 2"
KEYS = ("mean_vaf", "chains", "stable", "foot_skate", "foot_skate_recorded", "path_error")


def _run(args, env=None):
    return CliRunner().invoke(cli, args, env={"LOCOJAX_DEBUG": "", **(env or {})})


def _parse_bvh(path):
    lines = path.read_text().splitlines()
    i = lines.index("MOTION")
    root_ch = next(ln.split()[2:] for ln in lines[:i] if ln.strip().startswith("CHANNELS"))
    n_channels = sum(int(ln.split()[1]) for ln in lines[:i] if ln.strip().startswith("CHANNELS"))
    frames = int(lines[i + 1].split(":")[1])
    frame_time = float(lines[i + 2].split(":")[1])
    data = np.array([[float(x) for x in ln.split()] for ln in lines[i + 3 :] if ln.strip()])
    assert data.shape == (frames, n_channels)
    return frames, frame_time, data[:, [root_ch.index(a + "position") for a in "XYZ"]]


def _gif_frames(path):
    from PIL import Image

    with Image.open(path) as im:
        assert im.format == "GIF"
        return im.n_frames


def _check_walk(bvh, spec, fps, model):
    frames, dt, root = _parse_bvh(bvh)
    path = loco.path_from_spec(spec, speed=float(model.walking_speed), fps=fps, height=float(model.pelvis_height))
    assert frames == path.shape[0]
    assert dt == pytest.approx(1 / fps, rel=1e-12)
    root = root * model.skeleton.metres_per_unit
    assert np.all(np.isfinite(root))
    assert loco.path_error(root, path) < 0.05 * loco.path_length(path)


@pytest.fixture(scope="module")
def pretrained():
    return loco.load_pretrained()


def test_synthesize_writes_bvh_and_gif(tmp_path, pretrained):
    spec = DEMO_SPEC  # the demo's path: one compilation serves both tests
    out, gif = tmp_path / "w.bvh", tmp_path / "w.gif"
    result = _run(["synthesize", "--path", spec, "--out", str(out), "--gif", str(gif)])
    assert result.exit_code == 0, result.output
    assert str(out) in result.stdout and str(gif) in result.stdout and "120 fps" in result.stdout
    _check_walk(out, spec, 120.0, pretrained)
    assert _gif_frames(gif) > 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.bvh", "w.gif"]


def test_synthesize_at_60_fps_keeps_the_speed(tmp_path, pretrained):
    spec = "line 1.5; arc 1 90"
    out = tmp_path / "w.bvh"
    result = _run(["synthesize", "--path", spec, "--fps", "60", "--out", str(out)])
    assert result.exit_code == 0, result.output
    _check_walk(out, spec, 60.0, pretrained)


def test_synthesized_bvh_opens_in_pybvh(tmp_path):
    import pybvh

    out = tmp_path / "w.bvh"
    assert _run(["synthesize", "--path", DEMO_SPEC, "--out", str(out)]).exit_code == 0
    ref = pybvh.read_bvh_file(out, world_up="+y")
    assert ref.frame_count == _parse_bvh(out)[0]


def test_evaluate_json(cmu_dir, pretrained, tmp_path):
    model = tmp_path / "m.model"
    pretrained.save(model)
    d = cmu_dir / "07"
    result = _run(["evaluate", "--model", str(model), str(d / "07_06.amc"), "--asf", str(d / "07.asf"), "--json"])
    assert result.exit_code == 0, result.output
    lines = [ln for ln in result.stdout.splitlines() if ln.strip()]
    assert len(lines) == 1
    res = json.loads(lines[0])
    assert isinstance(res, dict)
    for key in KEYS:
        assert key in res
    assert set(res["chains"]) == {"S1", "S2", "S3", "S4", "S5"}
    assert res["stable"] is True
    numbers = [res[k] for k in KEYS if k not in ("chains", "stable")] + list(res["chains"].values())
    assert all(isinstance(v, float) and math.isfinite(v) for v in numbers)
    # a training trial of the pretrained model: it should fit well
    assert res["mean_vaf"] > 40


def test_demo_without_data(tmp_path, monkeypatch):
    empty, work = tmp_path / "empty", tmp_path / "work"
    empty.mkdir()
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("LOCOJAX_CMU_DATA", str(empty))
    # a fresh install: the package does not sit beside ../shared/data/cmu
    monkeypatch.setattr(datasets, "__file__", str(tmp_path / "site" / "locojax" / "datasets.py"))
    assert datasets.cmu_data_dir() is None
    result = _run(["demo"], env={"LOCOJAX_CMU_DATA": str(empty)})
    assert result.exit_code == 0, result.output
    assert "no CMU data found" in result.stdout and "pretrained" in result.stdout
    assert "demo.bvh" in result.stdout and "demo.gif" in result.stdout
    assert sorted(p.name for p in work.iterdir()) == ["demo.bvh", "demo.gif"]
    _check_walk(work / "demo.bvh", DEMO_SPEC, 120.0, loco.load_pretrained())
    assert _gif_frames(work / "demo.gif") > 10


def test_demo_data_dir_without_trials_is_one_line(tmp_path):
    result = _run(["demo", "--data", str(tmp_path), "--out-dir", str(tmp_path)])
    assert result.exit_code == 1
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("locojax: error: ") and "'16' folder" in lines[0]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["synthesize", "evaluate"])
def test_foreign_model_file_is_one_error_line(cmu_dir, tmp_path, command):
    bvh = cmu_dir / "bvh" / "07_01.bvh"
    out = tmp_path / "w.bvh"
    if command == "synthesize":
        args = ["synthesize", "--model", str(bvh), "--path", "line 2", "--out", str(out)]
    else:
        d = cmu_dir / "07"
        args = ["evaluate", "--model", str(bvh), str(d / "07_06.amc"), "--asf", str(d / "07.asf")]
    result = _run(args)
    assert result.exit_code == 1
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("locojax: error: ") and "not a locojax locomotion model" in lines[0]
    assert "Traceback" not in result.output
    assert list(tmp_path.iterdir()) == []


def test_evaluate_trial_with_wrong_layout_is_one_error_line(cmu_dir):
    """A cgspeed-named BVH given to the ASF-named pretrained model."""
    result = _run(["evaluate", str(cmu_dir / "bvh" / "07_01.bvh")])
    assert result.exit_code == 1
    lines = [ln for ln in result.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("locojax: error: ")
    assert "Traceback" not in result.output
