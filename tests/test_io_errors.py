"""Bad input gives MocapFormatError (a ValueError) naming file, line and problem, never
another exception type; hypothesis mutates real files to check that."""

import pathlib
import tempfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import locojax.io as lio
from locojax.io import MocapFormatError


def _bvh_lines(cmu_dir, frames=6):
    """07_01.bvh cut to a few frames (fast), as a list of lines, plus the MOTION data start."""
    lines = (cmu_dir / "bvh" / "07_01.bvh").read_text().split("\n")
    i = next(k for k, ln in enumerate(lines) if ln.startswith("Frame Time"))
    lines = lines[: i + 1 + frames]
    lines[i - 1] = f"Frames: {frames}"
    return lines, i + 1


def _expect(path, content, match, line=None, **kw):
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(MocapFormatError, match=match) as e:
        lio.read_bvh(path, **kw) if path.suffix == ".bvh" else lio.read_amc(path, kw["asf"])
    assert isinstance(e.value, ValueError)
    assert str(path) in str(e.value)
    assert e.value.line == line, str(e.value)
    if line is not None:
        assert f"line {line}:" in str(e.value)
    return e.value


def test_cut_file_reads(tmp_path, cmu_dir):
    lines, first = _bvh_lines(cmu_dir)
    (tmp_path / "ok.bvh").write_text("\n".join(lines) + "\n")
    m = lio.read_bvh(tmp_path / "ok.bvh")
    assert m.n_frames == 6 and m.skeleton.n_joints == 31


def test_bvh_errors_name_file_line_and_problem(tmp_path, cmu_dir):
    lines, first = _bvh_lines(cmu_dir)
    p = tmp_path / "bad.bvh"
    join = lambda ls: "\n".join(ls) + "\n"
    # Truncated mid-frame (the last line cut in half).
    cut = lines[:-1] + [lines[-1][: len(lines[-1]) // 2]]
    _expect(p, join(cut), "truncated", line=first + 6)
    # A frame with too few / too many numbers.
    few = list(lines)
    few[first + 1] = " ".join(few[first + 1].split()[:-2])
    _expect(p, join(few), "94 numbers, expected 96", line=first + 2)
    many = list(lines)
    many[first + 2] += " 1.0"
    _expect(p, join(many), "97 numbers, expected 96", line=first + 3)
    # Frames: count disagreeing with the data (both ways).
    for n in (5, 7):
        bad = list(lines)
        bad[first - 2] = f"Frames: {n}"
        _expect(p, join(bad), f"'Frames: {n}' disagrees with the data, which has 6 frames", line=first - 1)
    # Non-numeric, NaN and inf values.
    for token, what in (("abc", "not a number"), ("nan", "NaN or infinite"), ("-inf", "NaN or infinite")):
        bad = list(lines)
        toks = bad[first + 3].split()
        toks[10] = token
        bad[first + 3] = " ".join(toks)
        _expect(p, join(bad), what, line=first + 4)
    # Unknown channel name.
    bad = [ln.replace("Xrotation", "Wrotation", 1) if "CHANNELS 3" in ln else ln for ln in lines]
    k = next(i for i, ln in enumerate(lines) if "CHANNELS 3" in ln)
    _expect(p, join(bad), "unknown channel name 'Wrotation'", line=k + 1)
    # Unbalanced braces: one '}' removed, one added.
    k = max(i for i, ln in enumerate(lines[:first]) if ln.strip() == "}")
    _expect(p, join(lines[:k] + lines[k + 1 :]), "unbalanced braces", line=first - 3)
    _expect(p, join(lines[: k + 1] + ["}"] + lines[k + 1 :]), "unbalanced braces", line=k + 2)
    # Non-numeric OFFSET.
    k = next(i for i, ln in enumerate(lines) if "OFFSET" in ln and i > 10)
    bad = list(lines)
    bad[k] = bad[k].replace("OFFSET", "OFFSET x", 1)
    _expect(p, join(bad), "OFFSET: 'x' is not a number", line=k + 1)
    # Missing MOTION, empty and binary files.
    _expect(p, join(lines[: first - 4]), "no 'MOTION' section", line=first - 3)
    _expect(p, "", "file is empty")
    _expect(p, "  \n\r\n", "file is empty")
    _expect(p, b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "binary file")
    _expect(p, b"HIERARCHY\n\xff\xfe\xfa", "not UTF-8", line=2)
    _expect(p, "MOTION\nFrames: 1\n", "expected 'HIERARCHY'", line=1)


@pytest.mark.user_input
def test_amc_and_asf_errors(tmp_path, cmu_dir):
    asf = cmu_dir / "07" / "07.asf"
    text = (cmu_dir / "07" / "07_01.amc").read_text().split("\n")
    end = text.index("4")
    head = text[:end]  # three frames
    p = tmp_path / "bad.amc"
    join = lambda ls: "\n".join(ls) + "\n"
    assert lio.read_amc(_write(p, join(head)), asf).n_frames == 3
    bad = list(head)
    bad[5] = bad[5].replace("lowerback", "tail")
    _expect(p, join(bad), "bone 'tail' is not in the skeleton", line=6, asf=asf)
    bad = list(head)
    bad[6] += " 3.0"
    _expect(p, join(bad), "has 4 values, its ASF DOFs need 3", line=7, asf=asf)
    bad = list(head)
    bad[7] = bad[7].split()[0] + " 1 zz 3"
    _expect(p, join(bad), "'zz' is not a number", line=8, asf=asf)
    bad = list(head)
    bad[7] = bad[7].split()[0] + " 1 inf 3"
    _expect(p, join(bad), "NaN or infinite", line=8, asf=asf)
    _expect(p, join(head[:-5]), "frame 3 lacks bones", line=len(head) - 5, asf=asf)
    _expect(p, "", "file is empty", asf=asf)
    _expect(p, b"\x00\x01\x02", "binary file", asf=asf)
    # A broken ASF is reported against the ASF file.
    asf_lines = asf.read_text().split("\n")
    k = next(i for i, ln in enumerate(asf_lines) if ln.strip().startswith("length") and i > 20)
    bad_asf = list(asf_lines)
    bad_asf[k] = "     length twelve"
    pa = tmp_path / "bad.asf"
    pa.write_text("\n".join(bad_asf))
    with pytest.raises(MocapFormatError, match="length: 'twelve' is not a number") as e:
        lio.read_amc(_write(p, join(head)), pa)
    assert str(pa) in str(e.value) and e.value.line == k + 1
    k = next(i for i, ln in enumerate(asf_lines) if ln.strip() == "lfemur ltibia")
    bad_asf = list(asf_lines)
    bad_asf[k] = "    lfemur lknee"
    pa.write_text("\n".join(bad_asf))
    with pytest.raises(MocapFormatError, match="'lknee', which ':bonedata' lacks"):
        lio.read_asf(pa)


def _write(path, text):
    path.write_text(text)
    return path


# ----------------------------------------------------------------- property-based mutation

def _mutations():
    pos = st.floats(0, 1, allow_nan=False)
    garbage = st.sampled_from([b"x", b"{", b"}", b"\x00", b"\xff", b"nan", b"1e999", b"-", b"\r", b"\n", b"  ", b"JOINT", b"End Site", b"CHANNELS 9", b"OFFSET", b"Frames: 3", b":DEGREES", b"root", b"begin", b"end", b"-0.5"])
    return st.lists(
        st.one_of(
            st.tuples(st.just("delete_bytes"), pos, st.integers(1, 40)),
            st.tuples(st.just("delete_line"), pos, st.just(0)),
            st.tuples(st.just("duplicate_line"), pos, st.just(0)),
            st.tuples(st.just("insert"), pos, garbage),
        ),
        min_size=1,
        max_size=3,
    )


def _mutate(data: bytes, ops) -> bytes:
    for op, where, arg in ops:
        i = int(where * len(data))
        if op == "delete_bytes":
            data = data[:i] + data[i + arg :]
        elif op == "insert":
            data = data[:i] + arg + data[i:]
        else:
            lines = data.split(b"\n")
            k = min(int(where * len(lines)), len(lines) - 1)
            lines = lines[:k] + lines[k + 1 :] if op == "delete_line" else lines[: k + 1] + lines[k:]
            data = b"\n".join(lines)
    return data


_SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@_SETTINGS
@given(ops=_mutations())
def test_mutated_bvh_never_raises_other_errors(cmu_dir, ops):
    lines, _ = _bvh_lines(cmu_dir, frames=3)
    data = _mutate(("\n".join(lines) + "\n").encode(), ops)
    with tempfile.TemporaryDirectory() as d:
        path = pathlib.Path(d) / "m.bvh"
        path.write_bytes(data)
        try:
            m = lio.read_bvh(path)
        except MocapFormatError as e:
            assert str(path) in str(e)
        else:
            assert np.isfinite(m.rotations).all() and np.isfinite(m.translations).all()


@_SETTINGS
@given(ops=_mutations(), which=st.sampled_from(["amc", "asf"]))
def test_mutated_amc_asf_never_raise_other_errors(cmu_dir, ops, which):
    amc = (cmu_dir / "07" / "07_01.amc").read_text().split("\n")
    amc_data = ("\n".join(amc[: amc.index("3")]) + "\n").encode()
    asf_data = (cmu_dir / "07" / "07.asf").read_bytes()
    if which == "amc":
        amc_data = _mutate(amc_data, ops)
    else:
        asf_data = _mutate(asf_data, ops)
    with tempfile.TemporaryDirectory() as d:
        pa, ps = pathlib.Path(d) / "m.amc", pathlib.Path(d) / "m.asf"
        pa.write_bytes(amc_data)
        ps.write_bytes(asf_data)
        try:
            m = lio.read_amc(pa, ps)
        except MocapFormatError as e:
            assert str(pa) in str(e) or str(ps) in str(e)  # an ASF change can surface in the AMC
        else:
            assert np.isfinite(m.rotations).all() and np.isfinite(m.translations).all()
