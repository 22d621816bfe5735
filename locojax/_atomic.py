"""Atomic file writing: a reader sees either the old file or the complete new one.

Every output locojax writes (BVH, GIF, PNG, saved models, JSON) goes through here, so an
error or an interrupt half-way through never leaves a truncated file behind: the data go
to a hidden temporary file in the *same directory* (so the final ``os.replace`` is a
rename within one file system, which POSIX and Windows make atomic), and the temporary
file is removed if anything fails.
"""

import contextlib
import os
import pathlib
import tempfile
from collections.abc import Iterator
from typing import IO


def _umask() -> int:
    # os.umask can only be read by setting it; restore it at once.
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: "str | os.PathLike[str]") -> Iterator[pathlib.Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    For writers that want a file name (``PIL.Image.save``, ``savefig``,
    ``eqx.tree_serialise_leaves``). The temporary name ends in ``.tmp``, so pass the file
    format explicitly to writers that guess it from the suffix. If the body raises, the
    temporary file is deleted and ``path`` is left untouched.

    Raises ``FileNotFoundError`` if the directory of ``path`` does not exist.
    """
    target = pathlib.Path(path)
    parent = target.parent if str(target.parent) else pathlib.Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(
            2, f"cannot write {str(target)!r}: directory does not exist", str(parent)
        )
    fd, tmp_name = tempfile.mkstemp(dir=parent, prefix=f".{target.name}.", suffix=".tmp")
    os.close(fd)
    tmp = pathlib.Path(tmp_name)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(2, "the writer did not create its output", str(tmp))
        # mkstemp makes the file 0600; give the result the permissions a plain open() would.
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


@contextlib.contextmanager
def atomic_write(
    path: "str | os.PathLike[str]", mode: str = "w", *, encoding: str | None = "utf-8"
) -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing; rename it onto ``path`` on success.

    ``mode`` is ``"w"`` (text, ``encoding`` applies) or ``"wb"`` (binary). The data are
    flushed and fsync'ed before the rename, so a crash cannot leave an empty file under
    the final name.

    Example::

        with atomic_write("out.json") as f:
            json.dump(result, f)
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    with atomic_path(path) as tmp:
        kwargs = {"encoding": encoding} if mode == "w" else {}
        with open(tmp, mode, **kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
