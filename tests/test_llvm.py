"""libLLVM discovery: version parsing, choice of library, and the import-time check.

The discovery functions are tested on empty fake files in temporary folders.
configure() and ``import cgt_drjit`` are tested in fresh Python processes, since
drjit binds its libLLVM once per process and this one has already done so.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import cgt_drjit._llvm as llvm
from cgt_drjit._llvm import MIN_LLVM_MAJOR, choose_libllvm, find_libllvm_candidates

LLVM15 = Path("/usr/lib/x86_64-linux-gnu/libLLVM-15.so")


@pytest.mark.parametrize(
    "path, major",
    [
        ("libLLVM-19.so", 19),
        ("libLLVM.so.19.1", 19),
        ("libLLVM-14.0.6.so.1", 14),
        ("/usr/lib/x86_64-linux-gnu/libLLVM-16.so.1", 16),
        ("/usr/lib/llvm-17/lib/libLLVM.so", 17),
        ("/opt/homebrew/opt/llvm@18/lib/libLLVM.dylib", 18),
        ("/usr/lib/libLLVM.so", None),
    ],
)
def test_version_from_file_name(path, major):
    assert llvm._major_from_name(path) == major


def test_version_from_link_target(tmp_path):
    """Homebrew's opt/llvm/lib/libLLVM.dylib names its version only in the link target."""
    real = touch(tmp_path / "Cellar" / "llvm" / "19.1.7" / "lib" / "libLLVM.dylib")
    (tmp_path / "opt").mkdir()
    (tmp_path / "opt" / "llvm").symlink_to(real.parent.parent)
    assert llvm._major_from_name(str(tmp_path / "opt" / "llvm" / "lib" / "libLLVM.dylib")) == 19


def touch(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.touch()
    return path


@pytest.fixture
def search(tmp_path, monkeypatch):
    """Point the search at tmp_path/sys and tmp_path/llvm-*/lib only."""
    monkeypatch.setattr(llvm, "_SEARCH_DIRS", (str(tmp_path / "sys"), str(tmp_path / "llvm-*/lib")))
    (tmp_path / "sys").mkdir()
    return tmp_path


def test_choose_newest_usable(search):
    for name in ("libLLVM-15.so", "libLLVM-16.so.1", "libLLVM-14.0.6.so.1", "libLLVM.so.20.1"):
        touch(search / "sys" / name)
    touch(search / "llvm-19" / "lib" / "libLLVM-19.so")
    touch(search / "sys" / "libLLVMSupport.a")  # a static component library, not libLLVM
    candidates = find_libllvm_candidates()
    assert [major for major, _ in candidates] == [20, 19, 16, 15, 14]
    assert choose_libllvm() == str(search / "sys" / "libLLVM.so.20.1")


def test_choose_from_versioned_folder(search):
    touch(search / "sys" / "libLLVM-16.so")
    touch(search / "llvm-18" / "lib" / "libLLVM-18.so")
    touch(search / "llvm-17" / "lib" / "libLLVM-17.so")
    assert choose_libllvm() == str(search / "llvm-18" / "lib" / "libLLVM-18.so")


def test_minimum_version_is_inclusive(search):
    touch(search / "sys" / f"libLLVM-{MIN_LLVM_MAJOR - 1}.so")
    touch(search / "sys" / f"libLLVM-{MIN_LLVM_MAJOR}.so")
    assert choose_libllvm() == str(search / "sys" / f"libLLVM-{MIN_LLVM_MAJOR}.so")


def test_none_when_only_old_versions(search):
    for name in ("libLLVM-14.so.1", "libLLVM-15.so", "libLLVM-16.so"):
        touch(search / "sys" / name)
    assert [major for major, _ in find_libllvm_candidates()] == [16, 15, 14]
    assert choose_libllvm() is None


def test_none_when_nothing_found(search):
    assert find_libllvm_candidates() == [] and choose_libllvm() is None


def test_symlinks_counted_once_and_resolved(search):
    real = touch(search / "sys" / "libLLVM.so.19.1")
    (search / "sys" / "libLLVM-19.so").symlink_to(real.name)
    (search / "sys" / "libLLVM-21.so").symlink_to("missing.so.21")  # broken: skipped
    assert find_libllvm_candidates() == [(19, str(real))]
    assert choose_libllvm() == str(real)


# -- fresh processes -------------------------------------------------------------


def clean_env() -> dict[str, str]:
    """This environment without DRJIT_LIBLLVM_PATH (importing cgt_drjit here set it)."""
    return {k: v for k, v in os.environ.items() if k != "DRJIT_LIBLLVM_PATH"}


def run_python(code: str, *args: str, env: dict[str, str] | None = None, cwd=None):
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        env=clean_env() if env is None else env,
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=60,
    )


# Loads the module by file path (not through the package, whose import would run
# configure() with the real search path), patches the search and calls configure().
CONFIGURE_WITH_SEARCH = """
import importlib.util, json, os, sys
spec = importlib.util.spec_from_file_location("llvm_under_test", sys.argv[1])
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
module._SEARCH_DIRS = (sys.argv[2],)
report = {"drjit_before": "drjit" in sys.modules}
try:
    module.configure()
except module.LLVMBackendError as exc:
    report["error"] = str(exc)
report["drjit_after"] = "drjit" in sys.modules
report["env"] = os.environ.get("DRJIT_LIBLLVM_PATH")
print(json.dumps(report))
"""


def configure_with_search(directory: Path) -> dict:
    result = run_python(CONFIGURE_WITH_SEARCH, llvm.__file__, str(directory))
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_configure_without_usable_library_says_what_to_install(tmp_path):
    old = touch(tmp_path / "libLLVM-15.so")
    report = configure_with_search(tmp_path)
    message = report["error"]
    assert f"libLLVM >= {MIN_LLVM_MAJOR}" in message
    assert "apt-get install libllvm19" in message and "DRJIT_LIBLLVM_PATH" in message
    assert f"{old} (15)" in message  # what it did find
    assert not report["drjit_before"] and not report["drjit_after"]  # refused before drjit
    assert report["env"] is None


def test_configure_with_unloadable_library_names_it(tmp_path):
    fake = touch(tmp_path / "libLLVM-19.so")  # found and chosen, but not a real library
    report = configure_with_search(tmp_path)
    assert report["env"] == str(fake)
    assert "could not initialise" in report["error"] and str(fake) in report["error"]
    assert "apt-get install libllvm19" in report["error"]


def test_import_in_clean_environment(tmp_path):
    result = run_python(
        "import os, cgt_drjit; print(list(cgt_drjit.LLVM_VERSION)); "
        "print(os.environ['DRJIT_LIBLLVM_PATH'])",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    version, path = result.stdout.strip().splitlines()[-2:]
    assert json.loads(version)[0] >= 18
    assert os.path.isfile(path) and llvm._major_from_name(path) >= 18


@pytest.mark.skipif(not LLVM15.exists(), reason=f"{LLVM15} not installed")
def test_import_with_llvm15_fails_cleanly(tmp_path):
    env = clean_env() | {"DRJIT_LIBLLVM_PATH": str(LLVM15)}
    result = run_python("import cgt_drjit", env=env, cwd=tmp_path)
    assert result.returncode == 1, (result.returncode, result.stderr)  # an exception, no signal
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("cgt_drjit._llvm.LLVMBackendError: Dr.Jit loaded LLVM 15.")
    assert str(LLVM15) in last and "apt-get install libllvm19" in last
    assert "LLVM ERROR" not in result.stderr
