"""Test set-up: import cgt_drjit before any test module imports drjit or mitsuba.

The package chooses a libLLVM that Dr.Jit can use at import time; that choice
only takes effect if it happens before drjit itself is first imported.
"""

import os

import pytest

import cgt_drjit  # noqa: F401


@pytest.fixture(scope="module")
def scratch_cwd(tmp_path_factory):
    """Run a module's tests in a scratch folder: cgt-render writes SCENE.png into the
    current folder when --out is missing."""
    here = os.getcwd()
    os.chdir(tmp_path_factory.mktemp("cwd"))
    yield
    os.chdir(here)
