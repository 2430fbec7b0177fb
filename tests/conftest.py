"""Test set-up: import cgt_drjit before any test module imports drjit or mitsuba.

The package chooses a libLLVM that Dr.Jit can use at import time; that choice
only takes effect if it happens before drjit itself is first imported.
"""

import cgt_drjit  # noqa: F401
