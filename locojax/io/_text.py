"""Text parsing shared by the BVH and ASF/AMC readers."""

import math
import pathlib

from ._errors import MocapFormatError


def read_text(path) -> str:
    """The text of a mocap file, refusing directories, empty, binary and non-UTF-8 files."""
    try:
        raw = pathlib.Path(path).read_bytes()
    except IsADirectoryError:
        raise MocapFormatError(path, None, "is a directory, not a file") from None
    if not raw.strip():
        raise MocapFormatError(path, None, "file is empty")
    if b"\x00" in raw:
        raise MocapFormatError(path, None, "binary file (contains NUL bytes); expected a text mocap file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise MocapFormatError(path, line, "not UTF-8/ASCII text (binary or mis-encoded file)") from None
    # CRLF, lone CR and LF all end a line; mixed endings occur in real files (131_01.bvh).
    return text.replace("\r\n", "\n").replace("\r", "\n")


def read_number(path, line, token, what):
    """``float(token)``, or a MocapFormatError naming the file, line and field."""
    try:
        x = float(token)
    except ValueError:
        raise MocapFormatError(path, line, f"{what}: {token!r} is not a number") from None
    if not math.isfinite(x):
        raise MocapFormatError(path, line, f"{what}: {token!r} is not finite")
    return x
