"""The one exception type the mocap readers raise for bad files."""

import os


class MocapFormatError(ValueError):
    """A motion-capture file could not be read.

    The message names the file, the 1-based line (when one is known) and the problem,
    e.g. ``walk.bvh, line 212: frame has 93 numbers, expected 96``.

    Attributes: ``path`` (str or None), ``line`` (int or None), ``problem`` (str).
    """

    def __init__(self, path: "str | os.PathLike | None", line: int | None, problem: str):
        self.path = None if path is None else os.fspath(path)
        self.line = line
        self.problem = problem
        where = self.path if self.path is not None else "<input>"
        if line is not None:
            where = f"{where}, line {line}"
        super().__init__(f"{where}: {problem}")

    def __reduce__(self):
        # Keep pickling (pytest-xdist, multiprocessing) working with the 3-argument init.
        return (type(self), (self.path, self.line, self.problem))
