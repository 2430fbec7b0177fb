"""The one error type of the readers: a malformed file, located to the line.

A FormatError is a ValueError, so code that guards user input with
``except ValueError`` catches it. Its message always starts with
``FILE:LINE:`` (or ``FILE:`` when no single line is to blame), so an editor
or a terminal can jump to the spot.
"""

from __future__ import annotations

import os


class FormatError(ValueError):
    """A file that does not follow its format, e.g. ``dump.lammpstrj:17: expected 4 atoms, ...``.

    ``path``, ``line`` (1-based, or None) and ``problem`` are kept as attributes
    so that callers and tests need not parse the message.
    """

    def __init__(self, path: str | os.PathLike[str], problem: str, line: int | None = None):
        self.path = os.fspath(path)
        self.line = line
        self.problem = problem
        where = self.path if line is None else f"{self.path}:{line}"
        super().__init__(f"{where}: {problem}")

    def __reduce__(self) -> tuple[type[FormatError], tuple[str, str, int | None]]:
        # Exceptions pickle as cls(*args); ours takes (path, problem, line).
        return (type(self), (self.path, self.problem, self.line))
