"""The HTML walk viewer: a self-contained page, checked in a real browser (headless
Chromium over the DevTools protocol) against pybvh's forward kinematics, and the
``locojax view`` / ``synthesize --html`` command line.

Browser tests skip where no Chromium is installed, and fail under ``CI=true``.
"""

import html.parser
import importlib.util
import json
import os
import pathlib
import re
import types

import numpy as np
import pytest
from click.testing import CliRunner

import locojax.locomotion as loco
from locojax.cli import cli
from locojax.io import Motion, Skeleton, read_bvh
from locojax.viewer import scene_data, write_html

from _chromium import Browser, find_browser
from _cli_helpers import one_error_line

RGB_TOLERANCE = 40  # max |pixel - colour| (per channel) that counts as the walk's colour


# --------------------------------------------------------------------------- fixtures


def _need(what: str):
    msg = f"{what} (the viewer's browser tests need it)"
    if os.environ.get("CI") == "true":
        pytest.fail(msg + "; CI=true: .ci/run installs chromium")
    pytest.skip(msg)


@pytest.fixture(scope="module")
def browser():
    exe = find_browser()
    if exe is None:
        _need("no Chromium found: install Debian's 'chromium' package or set LOCOJAX_CHROMIUM")
    if importlib.util.find_spec("websocket") is None:
        _need("websocket-client is not installed: pip install '.[test]'")
    b = Browser(exe, width=1000, height=650)
    yield b
    b.close()


def _walker(n=240, fps=120.0, phase=0.0, speed=1.2, lateral=0.0) -> Motion:
    """A small walking skeleton (legs swing about x, root moves along +z), in metres."""
    names = ("Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
             "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase", "Spine", "Head")
    parents = (-1, 0, 1, 2, 3, 0, 5, 6, 7, 0, 9)
    offsets = np.array([[0, 0, 0], [0.1, 0, 0], [0, -0.42, 0], [0, -0.42, 0], [0, -0.06, 0.12],
                        [-0.1, 0, 0], [0, -0.42, 0], [0, -0.42, 0], [0, -0.06, 0.12],
                        [0, 0.5, 0], [0, 0.25, 0]], dtype=float)
    channels = (("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"),) + (
        ("Zrotation", "Yrotation", "Xrotation"),) * 10
    sk = Skeleton(names, parents, offsets, channels, {4: np.array([0, 0, 0.05]), 8: np.array([0, 0, 0.05]),
                                                      10: np.array([0, 0.12, 0])}, 1.0)
    t = np.arange(n) / fps
    rot = np.broadcast_to(np.eye(3), (n, len(names), 3, 3)).copy()
    for j, sign in ((1, 1.0), (5, -1.0)):
        a = sign * 0.45 * np.sin(2 * np.pi * 0.9 * t + phase)
        c, s = np.cos(a), np.sin(a)
        rot[:, j, 1, 1], rot[:, j, 1, 2], rot[:, j, 2, 1], rot[:, j, 2, 2] = c, -s, s, c
    tr = np.broadcast_to(offsets, (n, len(names), 3)).copy()
    tr[:, 0] = np.stack([np.full(n, lateral), 0.92 + 0.02 * np.cos(4 * np.pi * 0.9 * t), speed * t], axis=1)
    return Motion(sk, 1.0 / fps, rot, tr)


@pytest.fixture(scope="module")
def cmu_walks(cmu_dir):
    names = ("07_01.bvh", "16_15_motionbuilder.bvh")
    return {n: read_bvh(cmu_dir / "bvh" / n) for n in names}


def _pybvh_positions(path, motion) -> np.ndarray:
    """Joint positions (frames, joints, 3) in metres by pybvh, an independent BVH reader."""
    import pybvh

    ref = pybvh.read_bvh_file(path, world_up="+y")
    jp = ref.joint_positions
    pos = np.asarray(jp() if callable(jp) else jp, dtype=np.float64)
    names = [nd.name for nd in ref.nodes if not nd.name.startswith("EndSite")]
    assert names == list(motion.skeleton.names)
    return pos * motion.skeleton.metres_per_unit


# --------------------------------------------------------------------------- the file


class _Tags(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))


def test_page_is_self_contained(tmp_path):
    out = write_html([_walker(), _walker(phase=1.0)], tmp_path / "w.html", ["a", "b"])
    text = pathlib.Path(out).read_text(encoding="utf-8")
    parser = _Tags()
    parser.feed(text)
    tags = parser.tags
    assert [t for t, _ in tags].count("script") == 2  # the data and the inline renderer
    for tag, attrs in tags:
        assert "src" not in attrs and "href" not in attrs, (tag, attrs)
        assert tag not in ("link", "img", "iframe", "object", "embed"), tag
    assert not re.search(r"https?://|//cdn|@import|url\(", text, re.I)
    assert len(text) < 200_000  # 2 walks x 240 frames x 11 joints, rounded to mm
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.html"]


def test_scene_data_positions_and_layout():
    a, b = _walker(), _walker(phase=1.0, lateral=0.05)
    side = scene_data([a, b])
    pos = np.asarray(side["walks"][1]["positions"]).reshape(b.n_frames, -1, 3) / 1000
    np.testing.assert_allclose(pos, b.positions(), atol=0.0005 + 1e-12)
    # side by side: lanes across the walking direction (+z), ground extents apart
    ox = side["walks"][1]["offset"][0]
    xa, xb = a.positions()[..., 0], b.positions()[..., 0] + ox
    assert xb.min() > xa.max() + 0.5 or xb.max() < xa.min() - 0.5
    assert scene_data([a, b], layout="overlay")["walks"][1]["offset"] == [0.0, 0.0, 0.0]
    # footprints from foot_contacts: one per run of planted frames of each foot
    fc = loco.foot_contacts(a)
    runs = sum(int(np.sum(np.diff(np.concatenate([[0], c.astype(int), [0]])) == 1)) for c in fc.contact.T)
    assert runs > 0 and len(side["walks"][0]["footprints"]) == runs


@pytest.mark.user_input
@pytest.mark.parametrize(
    "kwargs, error, words",
    [
        (dict(motions=[]), ValueError, "motions is empty"),
        (dict(labels=["only one"]), ValueError, "one label per walk"),
        (dict(layout="stacked"), ValueError, "layout must be one of"),
        (dict(stride=0), ValueError, "stride"),
        (dict(paths=[np.zeros((5, 2)), None]), ValueError, r"paths\[0\]"),
        (dict(motions=[np.zeros((5, 3, 3))]), TypeError, "not a locojax.io.Motion"),
    ],
)
def test_bad_arguments_write_nothing(tmp_path, kwargs, error, words):
    args = dict(motions=[_walker(), _walker(phase=1.0)], labels=None)
    args.update(kwargs)
    with pytest.raises(error, match=words):
        write_html(args.pop("motions"), tmp_path / "w.html", **args)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.user_input
def test_overlay_needs_one_skeleton(tmp_path, cmu_walks):
    with pytest.raises(ValueError, match="layout='side'"):
        write_html(list(cmu_walks.values()), tmp_path / "w.html", layout="overlay")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- in the browser


@pytest.mark.user_input
def test_browser_reads_back_bvh(browser, cmu_dir, cmu_walks, tmp_path):
    out = write_html(list(cmu_walks.values()), tmp_path / "w.html", list(cmu_walks))
    browser.open(pathlib.Path(out).as_uri())
    assert browser.evaluate("locojaxViewer.walkCount") == 2
    attrs = browser.evaluate(
        "[...document.querySelectorAll('#legend .walk')].map(e => [e.dataset.label, +e.dataset.frameCount, +e.dataset.jointCount])")
    for w, (name, motion) in enumerate(cmu_walks.items()):
        ref = _pybvh_positions(cmu_dir / "bvh" / name, motion)
        assert browser.evaluate(f"locojaxViewer.frameCount({w})") == motion.n_frames == ref.shape[0]
        assert attrs[w] == [name, motion.n_frames, motion.skeleton.n_joints]
        assert browser.evaluate(f"locojaxViewer.jointNames({w})") == list(motion.skeleton.names)
        assert browser.evaluate(f"locojaxViewer.frameTime({w})") == pytest.approx(motion.frame_time)
        for f in (0, 1, motion.n_frames // 2, motion.n_frames - 1):
            got = np.asarray(browser.evaluate(f"locojaxViewer.jointPositions({w}, {f})"))
            np.testing.assert_allclose(got, ref[f], atol=0.0005 + 1e-9, err_msg=f"{name} frame {f}")
    with pytest.raises(RuntimeError, match="frame must be in"):
        browser.evaluate(f"locojaxViewer.jointPositions(0, {cmu_walks['07_01.bvh'].n_frames})")
    assert browser.exceptions == []


def _project(points, cam) -> np.ndarray:
    """Pinhole projection of world points (N, 3) with the page's camera, to CSS pixels."""
    eye, target = np.asarray(cam["eye"]), np.asarray(cam["target"])
    f = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(f, cam["up"])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.asarray(points) - eye
    z = d @ f
    assert np.all(z > 0.05), "a joint is behind the camera"
    return np.stack([cam["width"] / 2 + cam["focal"] * (d @ r) / z, cam["height"] / 2 - cam["focal"] * (d @ u) / z], 1)


def _colour_near(img, xy, rgb, radius=2) -> bool:
    x, y = int(round(xy[0])), int(round(xy[1]))
    h, w, _ = img.shape
    patch = img[max(0, y - radius): min(h, y + radius + 1), max(0, x - radius): min(w, x + radius + 1)].astype(int)
    return bool(patch.size) and bool(np.any(np.all(np.abs(patch - rgb) <= RGB_TOLERANCE, axis=-1)))


def test_screenshot_draws_the_skeleton_where_it_is(browser, cmu_dir, cmu_walks, tmp_path):
    name = "07_01.bvh"
    motion = cmu_walks[name]
    ref = _pybvh_positions(cmu_dir / "bvh" / name, motion)
    out = write_html([motion], tmp_path / "w.html", [name])
    browser.open(pathlib.Path(out).as_uri())
    frame = 200
    browser.evaluate(f"locojaxViewer.pause(); locojaxViewer.setFrame({frame}, 0); 0")
    cam = browser.evaluate("locojaxViewer.camera()")
    colour = json.loads(pathlib.Path(out).read_text().split('id="locojax-data" type="application/json">')[1]
                        .split("</script>")[0])["walks"][0]["colour"]
    rgb = np.array([int(colour[i: i + 2], 16) for i in (1, 3, 5)])
    bg = np.array([int(cam["background"][i: i + 2], 16) for i in (1, 3, 5)])
    shot = browser.screenshot()
    assert shot.shape[:2] == (650, 1000)
    canvas_h = cam["height"]

    joints = _project(ref[frame] + browser.evaluate("locojaxViewer.offset(0)"), cam)
    parents = motion.skeleton.parents
    mids = np.array([(joints[j] + joints[p]) / 2 for j, p in enumerate(parents) if p >= 0])
    hits = np.mean([_colour_near(shot, m, rgb) for m in mids])
    assert hits >= 0.85, f"only {hits:.0%} of bone midpoints are drawn in the walk's colour"
    # the figure fills a good part of the view, and is not a blank or one-colour page
    height_px = joints[:, 1].max() - joints[:, 1].min()
    assert height_px > canvas_h / 4
    coloured = np.all(np.abs(shot.astype(int) - rgb) <= RGB_TOLERANCE, axis=-1)
    ys = np.flatnonzero(coloured.any(axis=1))
    assert ys.max() - ys.min() >= 0.9 * height_px
    assert np.mean(np.all(shot == bg, axis=-1)) > 0.3  # mostly background, not a blank error page

    browser.evaluate("locojaxViewer.setVisible(0, false); 0")
    hidden = browser.screenshot()
    hits_hidden = np.mean([_colour_near(hidden, m, rgb) for m in mids])
    assert hits_hidden < 0.1, "the skeleton's pixels are still there with the walk hidden"
    assert browser.exceptions == []


def test_labels_are_text_not_markup(browser, tmp_path):
    labels = ["</script><script>document.title='pwned'</script>", 'a "quoted" & <b>bold</b> walk']
    out = write_html([_walker(), _walker(phase=1.0)], tmp_path / "w.html", labels, layout="overlay",
                     title="<i>title</i>")
    browser.open(pathlib.Path(out).as_uri())
    assert browser.evaluate("locojaxViewer.labels") == labels
    assert browser.evaluate("document.title") == "<i>title</i>"
    assert browser.evaluate("document.querySelectorAll('#legend b').length") == 0
    assert browser.evaluate("[locojaxViewer.offset(0), locojaxViewer.offset(1)]") == [[0, 0, 0], [0, 0, 0]]


def test_controls_drive_the_clock(browser, tmp_path):
    motion = _walker(n=240)
    out = write_html([motion], tmp_path / "w.html")
    browser.open(pathlib.Path(out).as_uri())
    browser.evaluate("locojaxViewer.pause(); locojaxViewer.setFrame(0, 0); 0")
    slider = browser.evaluate("+document.getElementById('time').max")
    assert slider == motion.n_frames - 1
    browser.evaluate("document.getElementById('time').value = 120;"
                     "document.getElementById('time').dispatchEvent(new Event('input')); 0")
    assert browser.evaluate("locojaxViewer.frame(0)") == 120
    before = browser.evaluate("locojaxViewer.camera().yaw")
    browser.evaluate("""(() => { const c = document.getElementById('view');
        const o = {bubbles: true, clientX: 500, clientY: 300, pointerId: 1, button: 0};
        c.dispatchEvent(new PointerEvent('pointerdown', o));
        c.dispatchEvent(new PointerEvent('pointermove', {...o, clientX: 600}));
        c.dispatchEvent(new PointerEvent('pointerup', {...o, clientX: 600})); return 0; })()""")
    browser.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    assert browser.evaluate("locojaxViewer.camera().yaw") != pytest.approx(before)
    browser.evaluate("locojaxViewer.play(); 0")
    browser.evaluate("new Promise(r => setTimeout(r, 300))")
    assert browser.evaluate("locojaxViewer.playing()") is True
    assert browser.evaluate("locojaxViewer.frame(0)") != 120  # the clock moved on
    browser.evaluate("window.dispatchEvent(new KeyboardEvent('keydown', {key: ' '})); 0")  # space: pause
    assert browser.evaluate("locojaxViewer.playing()") is False
    browser.evaluate("window.dispatchEvent(new KeyboardEvent('keydown', {key: 'ArrowRight'})); 0")
    frame = browser.evaluate("locojaxViewer.frame(0)")
    browser.evaluate("window.dispatchEvent(new KeyboardEvent('keydown', {key: 'ArrowRight'})); 0")
    assert browser.evaluate("locojaxViewer.frame(0)") == frame + 1
    assert browser.exceptions == []


def test_harness_sees_page_errors(browser, tmp_path):
    # the assertions above that no exception was thrown rely on this
    out = write_html([_walker(n=10)], tmp_path / "w.html")
    browser.open(pathlib.Path(out).as_uri())
    browser.evaluate("setTimeout(() => { throw new Error('boom'); }, 0); 0")
    browser.evaluate("new Promise(r => setTimeout(r, 50))")
    assert any("boom" in str(e) for e in browser.exceptions)


# --------------------------------------------------------------------------- command line


def _run(args):
    return CliRunner().invoke(cli, args, env={"LOCOJAX_DEBUG": ""})




def test_view_help():
    result = _run(["view", "--help"])
    assert result.exit_code == 0
    for opt in ("--out", "--overlay", "--label", "--asf", "--stride"):
        assert opt in result.stdout
    assert "--html" in _run(["synthesize", "--help"]).stdout


def test_view_command_writes_the_page(cmu_dir, tmp_path):
    files = [str(cmu_dir / "bvh" / n) for n in ("07_01.bvh", "35_01.bvh")]
    out = tmp_path / "walks.html"
    result = _run(["view", *files, "--overlay", "--label", "subject 07", "--label", "subject 35", "--out", str(out)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text().split('type="application/json">')[1].split("</script>")[0])
    assert data["layout"] == "overlay"
    assert [w["label"] for w in data["walks"]] == ["subject 07", "subject 35"]
    assert [w["frameCount"] for w in data["walks"]] == [read_bvh(f).n_frames for f in files]


def test_view_reads_amc_with_its_skeleton(cmu_dir, tmp_path):
    from locojax.io import read_amc

    amc, asf = cmu_dir / "16" / "16_15.amc", cmu_dir / "16" / "16.asf"
    out = tmp_path / "w.html"
    result = _run(["view", str(amc), "--asf", str(asf), "--stride", "2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    walk = json.loads(out.read_text().split('type="application/json">')[1].split("</script>")[0])["walks"][0]
    ref = read_amc(amc, asf)
    assert walk["frameCount"] == (ref.n_frames + 1) // 2
    assert walk["frameTime"] == pytest.approx(2 / 120)
    pos = np.asarray(walk["positions"]).reshape(walk["frameCount"], -1, 3) / 1000
    np.testing.assert_allclose(pos, ref.positions()[::2] * ref.skeleton.metres_per_unit, atol=0.0005 + 1e-9)


@pytest.mark.parametrize(
    "files, extra, words",
    [
        (["garbage.bvh"], [], "garbage.bvh, line 1"),
        (["notes.txt"], [], "notes.txt"),
        (["missing.bvh"], [], "missing.bvh"),
        (["DATA/07_01.bvh", "DATA/16_15_motionbuilder.bvh"], ["--overlay"], "--overlay needs walks on the same skeleton"),
        (["DATA/07_01.bvh"], ["--label", "a", "--label", "b"], "--label"),
        (["DATA/07_01.bvh"], ["--out", "OUT/no/such/dir/w.html"], "directory does not exist"),
        ([], [], "Missing argument"),
    ],
)
def test_view_bad_input_is_one_line(cmu_dir, tmp_path, files, extra, words):
    (tmp_path / "garbage.bvh").write_text("this is not a BVH file\n")
    (tmp_path / "notes.txt").write_text("HIERARCHY\n")
    before = sorted(p.name for p in tmp_path.iterdir())
    args = [f.replace("DATA", str(cmu_dir / "bvh")) if f.startswith("DATA") else str(tmp_path / f) for f in files]
    extra = [e.replace("OUT", str(tmp_path)) for e in extra]
    out = [] if "--out" in extra else ["--out", str(tmp_path / "w.html")]
    result = _run(["view", *args, *extra, *out])
    assert result.exit_code != 0
    assert words in one_error_line(result)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no page, no temporary file


def _line_motion(path, fps):
    return _walker(n=path.shape[0], fps=fps)


@pytest.fixture
def fake_model(monkeypatch):
    model = types.SimpleNamespace(pelvis_height=0.92, walking_speed=1.2, fps=60.0)
    monkeypatch.setattr(loco, "load_pretrained", lambda: model)
    monkeypatch.setattr(loco, "synthesize", lambda m, path, fps, cleanup=True, seed=0: _line_motion(path, fps))
    return model


def test_synthesize_html(tmp_path, fake_model):
    out, page = tmp_path / "w.bvh", tmp_path / "w.html"
    result = _run(["synthesize", "--path", "line 2", "--fps", "60", "--out", str(out), "--html", str(page)])
    assert result.exit_code == 0, result.output
    data = json.loads(page.read_text().split('type="application/json">')[1].split("</script>")[0])
    frames = read_bvh(out).n_frames
    assert data["walks"][0]["frameCount"] == frames
    path = np.asarray(data["walks"][0]["path"]).reshape(-1, 2) / 1000  # the intended path, (x, z)
    assert path[-1, 1] - path[0, 1] == pytest.approx(2.0, abs=0.05)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.bvh", "w.html"]


def test_synthesized_page_matches_its_bvh(browser, tmp_path):
    # the real pretrained model, end to end: the page shows what the BVH file holds
    out, page = tmp_path / "w.bvh", tmp_path / "w.html"
    result = _run(["synthesize", "--path", "line 1.5; arc 1 45", "--out", str(out), "--html", str(page)])
    assert result.exit_code == 0, result.output
    motion = read_bvh(out)
    ref = _pybvh_positions(out, motion)
    browser.open(page.as_uri())
    n = browser.evaluate("locojaxViewer.frameCount(0)")
    assert n == motion.n_frames == ref.shape[0]
    for f in (0, n // 3, n - 1):
        got = np.asarray(browser.evaluate(f"locojaxViewer.jointPositions(0, {f})"))
        # the BVH is written with 6 decimals in file units (about 0.06 mm here)
        np.testing.assert_allclose(got, ref[f], atol=0.0005 + 1e-4)
    assert browser.exceptions == []


def test_synthesize_failure_leaves_no_page(tmp_path, fake_model, monkeypatch):
    import locojax.plotting

    def broken(*a, **k):
        raise ValueError("GIF failed")

    monkeypatch.setattr(locojax.plotting, "animate_motion", broken)
    result = _run(["synthesize", "--path", "line 2", "--fps", "60", "--out", str(tmp_path / "w.bvh"),
                   "--gif", str(tmp_path / "w.gif"), "--html", str(tmp_path / "w.html")])
    assert result.exit_code == 1
    assert "GIF failed" in one_error_line(result)
    assert list(tmp_path.iterdir()) == []
