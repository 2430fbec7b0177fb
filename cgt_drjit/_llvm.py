"""Find a libLLVM that Dr.Jit's LLVM backend can use without aborting.

drjit 1.5 lowers float ``dr.minimum``/``dr.maximum``/``dr.clip`` to LLVM's
``fminimum``/``fmaximum`` intrinsics. LLVM 15 and 16 cannot select them on
x86-64 and abort the whole process ("LLVM ERROR: Cannot select"), which no
Python ``try`` can catch. So the version is checked *before* the first kernel
runs: this module points ``DRJIT_LIBLLVM_PATH`` at the newest libLLVM it finds
(unless the user set it), imports drjit, and refuses to go on with an older
LLVM, saying what to install.

Verified here: LLVM 15 and 16 abort, LLVM 19 works. LLVM 18 added the x86
lowering of these intrinsics, hence the minimum below.
"""

from __future__ import annotations

import glob
import os
import re
import sys

MIN_LLVM_MAJOR = 18

_SEARCH_DIRS = (
    "/usr/lib/x86_64-linux-gnu",
    "/usr/lib/aarch64-linux-gnu",
    "/usr/lib64",
    "/usr/lib",
    "/usr/local/lib",
    "/usr/lib/llvm-*/lib",
    "/opt/homebrew/opt/llvm/lib",
    "/usr/local/opt/llvm/lib",
)
_NAME_PATTERNS = ("libLLVM-*.so*", "libLLVM.so.*", "libLLVM.dylib", "libLLVM-*.dylib")
_VERSION_RE = re.compile(r"libLLVM[-.](?:so\.)?(\d+)")

INSTALL_HINT = (
    "Install a newer LLVM shared library, e.g. on Debian/Ubuntu "
    "`apt-get install libllvm19` (macOS: `brew install llvm`), "
    "or point DRJIT_LIBLLVM_PATH at a libLLVM of version >= {min}."
)


class LLVMBackendError(ImportError):
    """Raised at import when no usable libLLVM is available for Dr.Jit."""


def _major_from_name(path: str) -> int | None:
    """LLVM major version from the file name, else from a versioned folder (llvm-17, llvm@18).

    The link target is tried too: Homebrew's .../opt/llvm/lib/libLLVM.dylib names its
    version only in where it points (.../Cellar/llvm/19.1.7/lib/libLLVM.dylib).
    """
    paths = (path, os.path.realpath(path))
    for candidate in paths:
        match = _VERSION_RE.search(os.path.basename(candidate))
        if match:
            return int(match.group(1))
    for candidate in paths:
        llvm_dir = re.search(r"llvm[-@/](\d+)", os.path.dirname(candidate))
        if llvm_dir:
            return int(llvm_dir.group(1))
    return None


def find_libllvm_candidates() -> list[tuple[int, str]]:
    """All libLLVM shared libraries found on the usual paths, newest first."""
    found: dict[str, int] = {}
    for directory_pattern in _SEARCH_DIRS:
        for directory in glob.glob(directory_pattern):
            for name_pattern in _NAME_PATTERNS:
                for path in glob.glob(os.path.join(directory, name_pattern)):
                    major = _major_from_name(path)
                    if major is not None and os.path.isfile(path):
                        real = os.path.realpath(path)
                        found.setdefault(real, major)
    return sorted(((major, path) for path, major in found.items()), reverse=True)


def choose_libllvm() -> str | None:
    """Path of the newest libLLVM with a usable version, or None."""
    for major, path in find_libllvm_candidates():
        if major >= MIN_LLVM_MAJOR:
            return path
    return None


def configure() -> tuple[int, int, int]:
    """Select a good libLLVM, import drjit and return the LLVM version it loaded."""
    user_choice = os.environ.get("DRJIT_LIBLLVM_PATH")
    if not user_choice and "drjit" not in sys.modules:
        chosen = choose_libllvm()
        if chosen is None:
            seen = ", ".join(f"{p} ({m})" for m, p in find_libllvm_candidates()) or "none"
            raise LLVMBackendError(
                f"cgt_drjit needs libLLVM >= {MIN_LLVM_MAJOR} for Dr.Jit's LLVM backend "
                f"(older versions abort the process on float min/max); found: {seen}. "
                + INSTALL_HINT.format(min=MIN_LLVM_MAJOR)
            )
        os.environ["DRJIT_LIBLLVM_PATH"] = chosen

    import drjit as dr

    try:
        version = tuple(dr.detail.llvm_version())
    except Exception as exc:  # backend could not be initialised at all
        raise LLVMBackendError(
            f"Dr.Jit's LLVM backend is unavailable ({exc}). "
            + INSTALL_HINT.format(min=MIN_LLVM_MAJOR)
        ) from exc
    where = os.environ.get("DRJIT_LIBLLVM_PATH", "drjit's default search")
    if not dr.has_backend(dr.JitBackend.LLVM):  # the library did not load (version -1.-1.-1)
        raise LLVMBackendError(
            f"Dr.Jit could not initialise its LLVM backend with {where}. "
            + INSTALL_HINT.format(min=MIN_LLVM_MAJOR)
        )
    if version[0] < MIN_LLVM_MAJOR:
        raise LLVMBackendError(
            f"Dr.Jit loaded LLVM {'.'.join(map(str, version))} from {where}; "
            f"cgt_drjit needs LLVM >= {MIN_LLVM_MAJOR} (older versions abort the process on "
            "float min/max). " + INSTALL_HINT.format(min=MIN_LLVM_MAJOR)
        )
    return version  # type: ignore[return-value]
