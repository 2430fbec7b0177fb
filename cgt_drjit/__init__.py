"""cgt_drjit: coherent grid traversal of particle data on Dr.Jit's LLVM backend.

Importing the package first selects a libLLVM that Dr.Jit can use (see
:mod:`cgt_drjit._llvm`), so every later kernel runs on a working backend.
"""

from ._llvm import configure as _configure_llvm

LLVM_VERSION = _configure_llvm()

from .particles import ParticleDataError, ParticleSet, TimeSeries  # noqa: E402

__all__ = ["LLVM_VERSION", "ParticleDataError", "ParticleSet", "TimeSeries"]
__version__ = "0.1.0"
