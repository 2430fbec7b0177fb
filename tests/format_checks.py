"""What the reader tests share: a file written in the test's folder, and the check that a
malformed file fails with a FormatError naming the file, the line and the problem."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import strategies as st

from cgt_drjit.io import FormatError
from cgt_drjit.particles import ParticleDataError

# Every finite float32 (to +-3e38), and the round-trip tests' particles made of them.
_BIG = float(np.float32(3e38))
FINITE32 = st.floats(-_BIG, _BIG, width=32, allow_nan=False, allow_infinity=False)
FLOAT32_POSITIONS = st.lists(st.tuples(FINITE32, FINITE32, FINITE32), min_size=1, max_size=20)
FLOAT32_RADII = st.floats(float(np.float32(1e-30)), float(np.float32(1e30)), width=32)


def write_as(default_name: str) -> Callable[..., Path]:
    """``write(tmp_path, text, name=default_name) -> path`` for one format's tests."""

    def write(tmp_path: Path, text: str, name: str = default_name) -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path

    return write


def raises_at(path: Path, line: int | None, pattern: str):
    """pytest.raises for a FormatError that names the file, the line and the problem."""
    where = re.escape(f"{path}:{line}: ") if line is not None else re.escape(f"{path}: ")
    return pytest.raises(FormatError, match="^" + where + pattern)


def check_malformed(tmp_path: Path, write: Callable[..., Path], text: str, line: int | None,
                    pattern: str, read: Callable[[Path], object]) -> None:  # fmt: skip
    """Writing ``text`` and reading it with ``read`` fails with a FormatError naming the
    file, ``line`` (None: no line) and the problem (``pattern``, a regular expression)."""
    path = write(tmp_path, text)
    with raises_at(path, line, pattern):
        read(path)


def case(name: str, text: str, read: Callable[[Path], object], line: int | None, pattern: str):
    """One malformed-file case for ``check_malformed``'s parametrized tests."""
    return pytest.param(text, read, line, pattern, id=name)


def malformed_files_test(cases: list, write: Callable[..., Path]) -> Callable[..., None]:
    """The parametrized test of one format's malformed-file ``cases`` (bind it to a
    ``test_*`` name in the format's test module)."""

    @pytest.mark.parametrize(("text", "read", "line", "pattern"), cases)
    def test(tmp_path: Path, text: str, read: Callable, line: int | None, pattern: str) -> None:
        """A malformed file fails with a one-line FormatError naming the file, the line and
        the problem."""
        check_malformed(tmp_path, write, text, line, pattern, read)

    return test


def record_parses(monkeypatch: pytest.MonkeyPatch, module: object) -> list[int]:
    """Spy on ``module.parse_columns`` (the atom-row parser of a text reader): the returned
    list collects the first line of every block it parses, so a test sees what was read."""
    parsed: list[int] = []
    real = module.parse_columns

    def spy(path_, data, first_line, *args, **kwargs):
        parsed.append(first_line)
        return real(path_, data, first_line, *args, **kwargs)

    monkeypatch.setattr(module, "parse_columns", spy)
    return parsed


def assert_read_back(written: list, series, attribute_names: tuple[str, ...]) -> None:
    """Each particle set read back equals the one written, bit for bit."""
    for a, b in zip(written, series, strict=True):
        assert np.array_equal(a.positions, b.positions)
        assert np.array_equal(a.radii, b.radii)
        assert b.attribute_names == attribute_names
        assert np.array_equal(a.attributes, b.attributes)


def particle_error_in(path: Path, where: str):
    """pytest.raises for a ParticleDataError that names the file and ``where`` in it (a
    regular expression: the step or frame)."""
    return pytest.raises(ParticleDataError, match=rf"^{re.escape(str(path))} \({where}\)")
