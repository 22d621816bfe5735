"""Gait figures: analytic stick walks with known answers, and recorded CMU trials
against the independent numpy checker ../shared/tools/walkcheck.py (own BVH reader and
forward kinematics)."""

import json
import math

import numpy as np
import pytest

from locojax import io
from locojax.locomotion import GaitStatistics, cadence_over_time, foot_skate, gait_statistics, straight_tilt

FPS = 120.0
NAMES = ("root", "ltoes", "rtoes", "lowerneck")
ROOT_HEIGHT = 0.9
NECK_HEIGHT = 0.5


def _stick(pos_m, fps=FPS, metres_per_unit=1.0, names=NAMES):
    """A Motion whose world joint positions are ``pos_m`` (time, joints, 3) in metres:
    every joint hangs off the root with identity rotations and per-frame offsets."""
    n, j, _ = pos_m.shape
    pos = np.asarray(pos_m, np.float64) / metres_per_unit
    channels = (("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"),) + ((),) * (j - 1)
    skel = io.Skeleton(
        names=names,
        parents=(-1,) + (0,) * (j - 1),
        offsets=pos[0] - np.concatenate([[np.zeros(3)], np.repeat(pos[:1, 0], j - 1, axis=0)]),
        channels=channels,
        end_sites={},
        metres_per_unit=metres_per_unit,
    )
    tr = pos.copy()
    tr[:, 1:] -= pos[:, :1]
    rot = np.broadcast_to(np.eye(3), (n, j, 3, 3)).copy()
    return io.Motion(skel, 1.0 / fps, rot, tr)


def _straight_walk(seconds=20.0, speed=1.2, f_stride=0.9, bob=0.02, sway=0.015, fps=FPS, f_of_t=None):
    """Root along +z at ``speed``, vertical bob at 2 f and lateral sway at f (amplitudes
    ``bob``, ``sway``: std = amplitude / sqrt 2); toes lead each other by
    +-0.35 sin(stride phase); the neck is straight above the root."""
    t = np.arange(int(round(seconds * fps))) / fps
    phase = 2 * np.pi * (np.cumsum(f_of_t(t)) / fps if f_of_t is not None else f_stride * t)
    pos = np.zeros((len(t), 4, 3))
    pos[:, 0] = np.stack([sway * np.sin(phase), ROOT_HEIGHT + bob * np.cos(2 * phase), speed * t], 1)
    for k, sgn in ((1, 1.0), (2, -1.0)):
        pos[:, k, 0] = sgn * 0.1
        pos[:, k, 1] = 0.02 + 0.05 * np.maximum(0.0, sgn * np.sin(phase))
        pos[:, k, 2] = speed * t + sgn * 0.35 * np.sin(phase)
    pos[:, 3] = pos[:, 0] + [0.0, NECK_HEIGHT, 0.0]
    line = np.stack([np.zeros_like(t), np.full_like(t, ROOT_HEIGHT), speed * t], 1)
    return pos, line


def _circle_walk(seconds=12.0, radius=2.0, speed=1.2, lean_deg=3.0, left=True, fps=FPS):
    """Root on a circle, starting at the origin heading +z, turning left (centre at
    +x) or right (mirrored); the neck tilts ``lean_deg`` toward the centre."""
    t = np.arange(int(round(seconds * fps))) / fps
    w = speed / radius
    s = 1.0 if left else -1.0
    x, z = s * radius * (1 - np.cos(w * t)), radius * np.sin(w * t)
    centre_dir = np.stack([s * np.cos(w * t), -np.sin(w * t)], 1)  # unit, root -> centre
    heading = np.stack([s * np.sin(w * t), np.cos(w * t)], 1)
    side = np.stack([heading[:, 1], -heading[:, 0]], 1)  # right of the heading
    phase = 2 * np.pi * 0.9 * t
    pos = np.zeros((len(t), 4, 3))
    pos[:, 0] = np.stack([x, np.full_like(t, ROOT_HEIGHT), z], 1)
    for k, sgn in ((1, -1.0), (2, 1.0)):
        lead = 0.35 * np.sin(phase) * (1 if k == 1 else -1)
        pos[:, k, [0, 2]] = pos[:, 0, [0, 2]] + sgn * 0.1 * side + lead[:, None] * heading
        pos[:, k, 1] = 0.02
    a = np.radians(lean_deg)
    pos[:, 3, [0, 2]] = pos[:, 0, [0, 2]] + NECK_HEIGHT * np.sin(a) * centre_dir
    pos[:, 3, 1] = ROOT_HEIGHT + NECK_HEIGHT * np.cos(a)
    return pos, pos[:, 0].copy()


# ------------------------------------------------------------------ analytic cases


@pytest.mark.parametrize("f_stride", [0.8, 0.9, 1.1])
def test_straight_stick_walk_known_figures(f_stride):
    pos, line = _straight_walk(f_stride=f_stride)
    g = gait_statistics(_stick(pos), main_path=line)
    assert isinstance(g, GaitStatistics)
    # a pure sinusoid's Hann peak falls within half a 0.0018 Hz bin: 0.11 steps/min
    assert g.cadence == pytest.approx(120 * f_stride, abs=0.15)
    assert g.stride_frequency == pytest.approx(f_stride, abs=0.0015)
    assert g.speed == pytest.approx(1.2, rel=1e-9)
    assert g.stride_length == pytest.approx(1.2 / f_stride, rel=2e-3)
    assert g.bob == pytest.approx(0.02 / math.sqrt(2), rel=1e-3)
    assert g.sway == pytest.approx(0.015 / math.sqrt(2), rel=1e-3)
    assert g.lean_left_turns is None and g.lean_right_turns is None and g.lean_into_turns is None
    assert g.seconds == pytest.approx(20.0) and g.frames == 2400


@pytest.mark.parametrize("tilt_deg", [-1.5, 0.0, 0.7])
@pytest.mark.parametrize("heading_deg", [0.0, 90.0, -135.0])
def test_straight_tilt_of_a_tilted_stick(tilt_deg, heading_deg):
    # The neck held tilt_deg toward the walker's left (+x when walking along +z) over a
    # straight walk in any direction: the walk rotated about y by heading_deg.
    pos, line = _straight_walk()
    a = np.radians(tilt_deg)
    pos[:, 3] = pos[:, 0] + [NECK_HEIGHT * np.sin(a), NECK_HEIGHT * np.cos(a), 0.0]
    c, s = np.cos(np.radians(heading_deg)), np.sin(np.radians(heading_deg))
    Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # heading_deg to the left
    pos, line = pos @ Ry.T, line @ Ry.T
    assert straight_tilt(_stick(pos), line) == pytest.approx(tilt_deg, abs=1e-9)
    # from the root's own 1 s box average: the sway barely turns the path
    assert straight_tilt(_stick(pos)) == pytest.approx(tilt_deg, abs=0.02)


def test_straight_tilt_skips_turns():
    # a walk that only turns (0.6 rad/s) has no straight frames; its lean is the turn's
    pos, main = _circle_walk(lean_deg=3.0)
    assert straight_tilt(_stick(pos), main) is None
    # a straight lead-in tilted 1 degree left, then the circle: only the lead-in counts
    lead, line = _straight_walk(seconds=5.0)
    lead[:, 3] = lead[:, 0] + [NECK_HEIGHT * np.sin(np.radians(1.0)), NECK_HEIGHT * np.cos(np.radians(1.0)), 0.0]
    circle = pos + lead[-1:, :1] - pos[:1, :1] + [0.0, 0.0, 1.2 / FPS]
    walk = np.concatenate([lead, circle])
    path = np.concatenate([line, main + line[-1:] - main[:1] + [0.0, 0.0, 1.2 / FPS]])
    assert straight_tilt(_stick(walk), path) == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize(("f_stride", "inside"), [(0.3, False), (2.0, False), (0.45, True), (1.5, True)])
def test_stride_outside_the_band_is_flagged(f_stride, inside):
    pos, line = _straight_walk(f_stride=f_stride)
    g = gait_statistics(_stick(pos), main_path=line)
    assert g.stride_peak_in_band is inside
    if inside:
        assert g.cadence == pytest.approx(120 * f_stride, abs=0.15)


@pytest.mark.parametrize("given_path", [True, False])
def test_bob_about_a_sloping_floor(given_path):
    # A walk up a 2 % slope (as CMU subject 07's capture floor) with the step-rate bob and
    # a stride-rate one in phase with the sway: the plane over the main path takes the
    # rise and leaves both bobs, whose std is the root of their halved squared amplitudes.
    pos, line = _straight_walk(seconds=10.0)
    phase = 2 * np.pi * 0.9 * np.arange(len(pos)) / FPS
    rise = 0.02 * pos[:, 0, 2]
    pos[:, :, 1] += (0.008 * np.sin(phase) + rise)[:, None]
    line[:, 1] += rise
    level = math.sqrt((0.02**2 + 0.008**2) / 2)
    g = gait_statistics(_stick(pos), main_path=line if given_path else None)
    assert g.bob_about_floor == pytest.approx(level, rel=2e-3 if given_path else 2e-2)
    # the std of the root height counts the rise, 0.24 m over the walk: 0.24 / sqrt 12
    assert g.bob == pytest.approx(math.sqrt(level**2 + 0.24**2 / 12), rel=2e-2)
    flat = gait_statistics(_stick(_straight_walk(seconds=10.0)[0]), main_path=line)
    assert flat.bob_about_floor == pytest.approx(flat.bob, rel=2e-3)


def test_bob_about_a_tilted_floor_on_a_circle():
    pos, main = _circle_walk()
    phase = 2 * np.pi * 0.9 * np.arange(len(pos)) / FPS
    floor = 0.01 * pos[:, 0, 0] - 0.03 * pos[:, 0, 2]
    pos[:, :, 1] += (floor + 0.02 * np.cos(2 * phase))[:, None]
    g = gait_statistics(_stick(pos), main_path=main)
    assert g.bob_about_floor == pytest.approx(0.02 / math.sqrt(2), rel=5e-3)
    assert g.bob > 3 * g.bob_about_floor


def test_sway_about_the_lowpassed_path():
    # A 1 s box filter averages a 1 Hz sway to exactly zero (away from the padded ends),
    # so without a main path the sway is still the amplitude / sqrt 2.
    pos, _ = _straight_walk(seconds=40.0, f_stride=1.0)
    g = gait_statistics(_stick(pos))
    assert g.sway == pytest.approx(0.015 / math.sqrt(2), rel=0.02)
    assert g.cadence == pytest.approx(120.0, abs=0.15)
    assert g.speed == pytest.approx(1.2, rel=1e-6)


def test_units_and_frame_rate_do_not_change_the_figures():
    pos, line = _straight_walk(seconds=20.0)
    ref = gait_statistics(_stick(pos), main_path=line)
    cm = gait_statistics(_stick(pos, metres_per_unit=0.01), main_path=line)
    for k in ("cadence", "speed", "bob", "sway", "stride_length"):
        assert getattr(cm, k) == pytest.approx(getattr(ref, k), rel=1e-9)
    pos60, line60 = _straight_walk(seconds=20.0, fps=60.0)
    slow = gait_statistics(_stick(pos60, fps=60.0), main_path=line60)
    for k in ("cadence", "speed", "bob", "sway"):
        assert getattr(slow, k) == pytest.approx(getattr(ref, k), rel=3e-3)


@pytest.mark.parametrize("left", [True, False])
@pytest.mark.parametrize("given_path", [True, False])
def test_lean_into_a_circular_turn(left, given_path):
    pos, circle = _circle_walk(lean_deg=3.0, left=left)
    g = gait_statistics(_stick(pos), main_path=circle if given_path else None)
    into, other = (g.lean_left_turns, g.lean_right_turns) if left else (g.lean_right_turns, g.lean_left_turns)
    # the low-passed circle has the same direction away from its padded ends
    tol = 1e-6 if given_path else 0.1  # one-sided differences at the two ends
    assert into == pytest.approx(3.0, abs=tol)
    assert g.lean_into_turns == pytest.approx(3.0, abs=tol)
    assert other is None
    # a 1 s mean of uniform circular motion (0.6 rad/s) is a circle sin(0.3)/0.3 as large
    speed = 1.2 if given_path else 1.2 * math.sin(0.3) / 0.3
    assert g.speed == pytest.approx(speed, rel=1e-5 if given_path else 1e-3)


def test_leaning_out_of_a_turn_is_negative():
    pos, circle = _circle_walk(lean_deg=-2.0)
    assert gait_statistics(_stick(pos), main_path=circle).lean_left_turns == pytest.approx(-2.0, abs=1e-6)


def _sliding_toe(speed, n=240, lift=0.0):
    """Both toes on the ground (the root walks on); the left toe slides at ``speed``
    m/s over the second half, ``lift`` m above the ground."""
    pos, _ = _straight_walk(seconds=n / FPS)
    t = np.arange(n) / FPS
    half = t >= t[n // 2]
    for k in (1, 2):
        pos[:, k] = [0.1 if k == 1 else -0.1, 0.02, 0.3]
    pos[:, 1, 2] += np.where(half, speed * (t - t[n // 2]), 0.0)
    pos[:, 1, 1] += np.where(half, lift, 0.0)
    return pos


@pytest.mark.parametrize(
    ("speed", "lift", "gmd", "strict"),
    [(1.0, 0.0, 0.5, 0.5), (0.4, 0.0, 0.0, 0.5), (0.1, 0.0, 0.0, 0.0), (1.0, 0.04, 0.5, 0.0), (1.0, 0.08, 0.0, 0.0)],
)
def test_skating_ratio_thresholds(speed, lift, gmd, strict):
    g = gait_statistics(_stick(_sliding_toe(speed, lift=lift)))
    # the 5-step mean rises over 2-3 steps at the onset of sliding
    assert g.skate_gmd == pytest.approx(gmd, abs=4 / 240)
    assert g.skate_strict == pytest.approx(strict, abs=4 / 240)


def test_toe_vertical_accel_of_a_sine_lift():
    # toes at 5 + 5 sin(phase) cm: |y''| = 0.05 w^2 |sin|, whose 99th percentile is
    # 0.05 w^2 cos(pi / 200); central differences twice scale it by sinc(w / fps)^2
    pos, _ = _straight_walk(f_stride=0.9)
    t = np.arange(pos.shape[0]) / FPS
    w = 2 * np.pi * 0.9
    for k, sgn in ((1, 1.0), (2, -1.0)):
        pos[:, k, 1] = 0.05 + 0.05 * sgn * np.sin(w * t)
    g = gait_statistics(_stick(pos))
    h = w / FPS
    expected = 0.05 * w**2 * math.cos(math.pi / 200) * (math.sin(h) / h) ** 2
    assert g.toe_vertical_accel == pytest.approx(expected, rel=2e-3)
    # independent of the file unit
    g_cm = gait_statistics(_stick(pos, metres_per_unit=0.01))
    assert g_cm.toe_vertical_accel == pytest.approx(g.toe_vertical_accel, rel=1e-9)


def test_foot_skate_is_the_project_measure():
    m = _stick(_sliding_toe(1.0))
    assert gait_statistics(m).foot_skate == foot_skate(m)


def test_cadence_over_time_sees_a_change_of_cadence():
    # stride frequency 0.8 Hz for 15 s, then 1.0 Hz for 15 s
    pos, _ = _straight_walk(seconds=30.0, f_of_t=lambda t: np.where(t < 15.0, 0.8, 1.0))
    m = _stick(pos)
    starts, cad = cadence_over_time(m, 10.0, step=20.0)
    np.testing.assert_allclose(starts, [0.0, 20.0])
    np.testing.assert_allclose(cad, [96.0, 120.0], atol=0.6)
    whole_start, whole = cadence_over_time(m, 30.0)
    assert whole_start.tolist() == [0.0] and whole[0] == pytest.approx(gait_statistics(m).cadence, rel=1e-12)
    # a windowed walk measured on its own gives the same cadence
    first = gait_statistics(m.select_frames(slice(0, 1200))).cadence
    assert first == pytest.approx(96.0, abs=0.6)


def test_to_dict_is_json_ready():
    pos, line = _straight_walk(seconds=5.0)
    d = gait_statistics(_stick(pos), main_path=line).to_dict()
    back = json.loads(json.dumps(d))
    assert back["lean_into_turns"] is None and back["cadence"] == pytest.approx(108.0, abs=0.5)
    assert set(back) >= {"speed", "cadence", "stride_length", "bob", "sway", "foot_skate", "skate_gmd"}


@pytest.mark.user_input
def test_bad_input():
    pos, line = _straight_walk(seconds=5.0)
    m = _stick(pos)
    with pytest.raises(ValueError, match="main_path"):
        gait_statistics(m, main_path=line[:-1])
    with pytest.raises(ValueError, match="toe"):
        gait_statistics(_stick(pos, names=("root", "lfoot", "rfoot", "lowerneck")))
    # naming the toes explicitly works
    g = gait_statistics(_stick(pos, names=("root", "lfoot", "rfoot", "lowerneck")), toes=("lfoot", "rfoot"))
    assert g.cadence == pytest.approx(108.0, abs=0.5)
    with pytest.raises(ValueError, match="window"):
        cadence_over_time(m, 100.0)
    with pytest.raises(ValueError, match="frames"):
        gait_statistics(m.select_frames(slice(0, 4)))


def test_no_neck_means_no_lean():
    pos, circle = _circle_walk()
    g = gait_statistics(_stick(pos, names=("root", "ltoes", "rtoes", "head")), main_path=circle)
    assert g.lean_left_turns is None and g.lean_into_turns is None


# ------------------------------------------------------- recorded trials vs walkcheck


_KEYS = ("frames", "speed", "cadence", "stride_length", "bob", "sway", "skate_strict", "skate_gmd")


def _agree(ref: dict, g: GaitStatistics, rel: float, skate_abs: float = 0.0):
    for k in _KEYS:
        tol = dict(abs=skate_abs) if k.startswith("skate") else dict(rel=rel)
        assert getattr(g, k) == pytest.approx(ref[k], **tol), k
    for k in ("lean_left_turns", "lean_right_turns"):
        mine = getattr(g, k)
        if math.isnan(ref.get(k, math.nan)):
            assert mine is None, k
        else:
            assert mine == pytest.approx(ref[k], abs=max(rel, 1e-9) * 100), k


@pytest.mark.parametrize("name", ["07_01", "35_01", "131_01", "16_15_motionbuilder"])
def test_recorded_bvh_matches_walkcheck(cmu_dir, walkcheck, name):
    f = cmu_dir / "bvh" / f"{name}.bvh"
    _agree(walkcheck.measure(str(f)), gait_statistics(io.read_bvh(f)), rel=1e-9)


def test_walkcheck_reference_figures(cmu_dir):
    # The figures the tools README quotes for 07_01.bvh (2 significant digits there).
    g = gait_statistics(io.read_bvh(cmu_dir / "bvh" / "07_01.bvh"))
    assert g.cadence == pytest.approx(111, abs=0.5) and g.speed == pytest.approx(1.36, abs=0.005)
    assert g.bob == pytest.approx(0.024, abs=0.0005) and g.sway == pytest.approx(0.012, abs=0.0005)
    assert g.skate_strict == pytest.approx(0.028, abs=0.0005) and g.skate_gmd == pytest.approx(0.076, abs=0.0005)


@pytest.mark.parametrize(
    ("subject", "trial"), [("07", "07_01"), ("16", "16_17"), ("16", "16_19"), ("16", "16_21"), ("16", "16_27")]
)
def test_recorded_amc_matches_walkcheck(cmu_dir, walkcheck, tmp_path, subject, trial):
    # walkcheck reads BVH only: the AMC trial goes through write_bvh (9 decimals).
    motion = io.read_amc(cmu_dir / subject / f"{trial}.amc", cmu_dir / subject / f"{subject}.asf")
    bvh = tmp_path / f"{trial}.bvh"
    io.write_bvh(bvh, motion, precision=9)
    g = gait_statistics(motion)
    _agree(walkcheck.measure(str(bvh)), g, rel=1e-6, skate_abs=1.5 / motion.n_frames)


def test_recorded_turns_lean_inward(cmu_dir):
    # 16_17 turns left, 16_19 right, through 90 degrees at ~0.85 m/s.
    asf = cmu_dir / "16" / "16.asf"
    left = gait_statistics(io.read_amc(cmu_dir / "16" / "16_17.amc", asf))
    right = gait_statistics(io.read_amc(cmu_dir / "16" / "16_19.amc", asf))
    assert 0.5 < left.lean_left_turns < 8 and 0.5 < right.lean_right_turns < 8


def test_evaluate_reports_synthesis_beside_the_recording(cmu_dir):
    from locojax.locomotion import evaluate, load_pretrained, synthesize
    from locojax.locomotion._evaluate import CLEANED_GAIT_KEYS, SYNTHESIS_GAIT_KEYS
    from locojax.locomotion._identify import trial_signals

    model = load_pretrained()
    trial = io.read_amc(cmu_dir / "16" / "16_17.amc", cmu_dir / "16" / "16.asf")
    res = evaluate(model, [trial])
    row = res.trials[0].synthesis
    assert set(row) == {k + s for k in SYNTHESIS_GAIT_KEYS for s in ("", "_recorded")} | {
        k + s for k in CLEANED_GAIT_KEYS for s in ("_cleaned", "_cleaned_recorded")
    }
    rec = gait_statistics(trial)
    main = trial_signals(trial, model.spec).main
    art = gait_statistics(synthesize(model, main, cleanup=False))
    for k in SYNTHESIS_GAIT_KEYS:
        assert row[k + "_recorded"] == getattr(rec, k)
        assert row[k] == pytest.approx(getattr(art, k), rel=1e-6, abs=1e-9)
    # after the clean-up: what `synthesize` gives by default
    cleaned = gait_statistics(synthesize(model, main))
    for k in CLEANED_GAIT_KEYS:
        assert row[k + "_cleaned_recorded"] == getattr(rec, k)
        assert row[k + "_cleaned"] == pytest.approx(getattr(cleaned, k), rel=1e-6, abs=1e-9)
    assert row["foot_skate_cleaned"] < row["foot_skate"]
    assert res.synthesis == row  # one trial: the mean is that trial
    assert row["lean_into_turns_recorded"] > 0.5  # a 90-degree left turn, leaning in


def test_cli_evaluate_prints_the_synthesis_table(cmu_dir):
    from click.testing import CliRunner

    from locojax.cli import cli

    d = cmu_dir / "07"
    result = CliRunner().invoke(cli, ["evaluate", str(d / "07_06.amc"), "--asf", str(d / "07.asf")],
                                env={"LOCOJAX_DEBUG": ""})
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    head = next(i for i, ln in enumerate(lines) if "synthesised" in ln and "recorded" in ln)
    table = {ln.strip().split("  ")[0]: ln.split() for ln in lines[head + 1 : head + 9]}
    rec = gait_statistics(io.read_amc(d / "07_06.amc", d / "07.asf"))
    assert float(table["cadence"][-1]) == pytest.approx(rec.cadence, rel=5e-3)  # 3 significant digits
    assert float(table["pelvis bob (std)"][-1]) == pytest.approx(rec.bob * 1e3, rel=5e-3)
    # subject 07 walks up a sloping floor: its root rises ~2 cm per metre, not bob
    assert float(table["about the floor plane"][-1]) == pytest.approx(rec.bob_about_floor * 1e3, rel=5e-3)
    assert rec.bob_about_floor < 0.6 * rec.bob
    assert table["lean into turns"][-2:] == ["n/a", "n/a"]  # a straight walk
