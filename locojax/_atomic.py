"""Atomic file writing: a reader sees either the old file or the complete new one.

Every output locojax writes (BVH, GIF, PNG, saved models, JSON) goes through here, so an
error or an interrupt half-way through never leaves a truncated file behind: the data go
to a hidden temporary file in the *same directory* (so the final ``os.replace`` is a
rename within one file system, which POSIX and Windows make atomic), and the temporary
file is removed if anything fails.

Signals: an exception (including ``KeyboardInterrupt`` from SIGINT) runs the clean-up,
but SIGTERM and SIGHUP kill a Python process without unwinding it. While a temporary file
exists, a handler for those two (installed from the main thread, only over the default
action) removes every pending temporary file and then lets the signal take its default
effect, so the process still dies of it (exit status 128 + signal number).
"""

import contextlib
import os
import pathlib
import signal
import tempfile
import threading
from collections.abc import Iterator
from typing import IO

_CLEANUP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))
_pending: set[str] = set()  # temporary files not yet renamed or removed
_previous: dict[int, object] = {}  # handlers replaced while files are pending
_lock = threading.Lock()


def _on_signal(signum, frame) -> None:
    for name in list(_pending):
        with contextlib.suppress(OSError):
            os.unlink(name)
    _pending.clear()
    # re-deliver with the default action: the process dies of the signal as it would have
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)


def _register(name: str) -> None:
    with _lock:
        _pending.add(name)
        if threading.current_thread() is not threading.main_thread():
            return  # signal handlers can only be set from the main thread
        for sig in _CLEANUP_SIGNALS:
            if sig not in _previous and signal.getsignal(sig) is signal.SIG_DFL:
                _previous[sig] = signal.signal(sig, _on_signal)


def _unregister(name: str) -> None:
    with _lock:
        _pending.discard(name)
        if _pending or threading.current_thread() is not threading.main_thread():
            return
        for sig, old in list(_previous.items()):
            if signal.getsignal(sig) is _on_signal:
                signal.signal(sig, old)
            del _previous[sig]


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
    try:
        fd, tmp_name = tempfile.mkstemp(dir=parent, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as err:  # name the user's path, not the temporary one
        raise type(err)(err.errno, f"cannot write ({err.strerror or err})", str(target)) from None
    os.close(fd)
    tmp = pathlib.Path(tmp_name)
    _register(tmp_name)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(2, "the writer did not create its output", str(target))
        # mkstemp makes the file 0600; give the result the permissions a plain open() would.
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except OSError as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if err.filename is not None and os.fspath(err.filename) == tmp_name:
            # an error on the hidden temporary file is an error writing the user's path
            raise type(err)(err.errno, f"cannot write ({err.strerror or err})", str(target)) from None
        raise
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    finally:
        _unregister(tmp_name)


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
