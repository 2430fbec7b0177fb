"""A small progress bar on stderr for long command-line steps.

``with progress("loading jp8"):`` prints nothing for a step that ends within
``delay`` seconds (2 s by default); a longer one shows its label and the
elapsed seconds, redrawn in place, and ends the line when the step is done::

    loading jp8 ... 3.4 s

With ``steps`` the bar shows from the start, with the fraction done::

    with progress("rendering frames", steps=10) as bar:
        for _ in range(10):
            ...
            bar.advance()
    # rendering frames [######----]  6/10  1.2 s

Output goes to stderr only (stdout stays clean for ``--timing-json``), and only
when stderr is a terminal, unless forced: ``force=True``, or the environment
variable ``CGT_PROGRESS=1`` (``CGT_PROGRESS=0`` turns the bar off).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from types import TracebackType
from typing import Any, TextIO

__all__ = ["DEFAULT_DELAY", "Progress", "enabled", "progress"]

DEFAULT_DELAY = 2.0  # seconds a step without steps may take before the bar appears
REFRESH = 0.25  # seconds between redraws
WIDTH = 20  # characters of the bar itself


def enabled(stream: TextIO, force: bool | None = None) -> bool:
    """Whether to draw on ``stream``: forced, else ``CGT_PROGRESS``, else stream is a TTY."""
    if force is not None:
        return force
    env = os.environ.get("CGT_PROGRESS", "").strip().lower()
    if env in ("1", "true", "yes", "on"):
        return True
    if env in ("0", "false", "no", "off"):
        return False
    try:
        return stream.isatty()
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


class Progress:
    """One step's bar; use it through :func:`progress` (a context manager)."""

    def __init__(
        self,
        label: str,
        steps: int | None = None,
        *,
        stream: TextIO | None = None,
        force: bool | None = None,
        delay: float | None = None,
    ) -> None:
        if steps is not None and steps < 1:
            raise ValueError(f"progress: steps is {steps!r}; expected an int >= 1 or None")
        self.label = label
        self.steps = steps
        self.done = 0
        self.stream = stream if stream is not None else sys.stderr
        self.active = enabled(self.stream, force)
        self.delay = 0.0 if steps is not None else (DEFAULT_DELAY if delay is None else delay)
        self.shown = False  # whether anything has been written
        self._start = time.perf_counter()
        self._width = 0  # length of the last line drawn (to blank its tail on redraw)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def elapsed(self) -> float:
        """Seconds since the step began."""
        return time.perf_counter() - self._start

    def advance(self, n: int = 1) -> None:
        """Mark ``n`` more steps done (redraws at once if the bar is showing)."""
        self.done += n
        if self.steps is not None:
            self.done = min(self.done, self.steps)
        if self.shown or (self.active and self.elapsed >= self.delay):
            self._draw()

    def line(self, final: str = "") -> str:
        """The text of the bar now (``final`` is appended, e.g. "done")."""
        text = f"{self.label}"
        if self.steps is not None:
            filled = round(WIDTH * self.done / self.steps)
            digits = len(str(self.steps))
            text += f" [{'#' * filled}{'-' * (WIDTH - filled)}] {self.done:>{digits}}/{self.steps}"
        else:
            text += " ..."
        text += f" {self.elapsed:5.1f} s"
        return f"{text} {final}" if final else text

    def _draw(self, final: str = "", end: str = "") -> None:
        with self._lock:
            text = self.line(final)
            pad = " " * max(0, self._width - len(text))
            try:
                self.stream.write(f"\r{text}{pad}{end}")
                self.stream.flush()
            except (OSError, ValueError):  # a closed or broken stream: stop drawing
                self.active = False
                return
            self._width = len(text)
            self.shown = True

    def _run(self) -> None:
        if self._stop.wait(self.delay):
            return
        while self.active:
            self._draw()
            if self._stop.wait(REFRESH):
                return

    def __enter__(self) -> Progress:
        self._start = time.perf_counter()
        if self.active:
            self._thread = threading.Thread(target=self._run, name="progress", daemon=True)
            self._thread.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self.shown and self.active:
            self._draw("failed" if exc_type is not None else "done", end="\n")


def progress(label: str, steps: int | None = None, **options: Any) -> Progress:
    """A progress bar for one step (``with progress(label) [as bar]:``; module notes).

    ``options``: Progress' keywords ``stream``, ``force`` and ``delay``.
    """
    return Progress(label, steps, **options)
