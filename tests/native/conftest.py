"""The native library for tests/native: the checkout's build (`make setup`), built here first when
cmake and a C++ compiler are present and it is not; every test here is skipped, saying why, when
there is no compiler. The tests run on one xdist worker (`xdist_group("native")`), so that one build
serves them all."""

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / "native"
BUILD = SOURCE / "build"


def compiler_missing() -> str | None:
    """Why the library cannot be built here, or None."""
    if shutil.which("cmake") is None:
        return "no cmake on PATH: the native backend cannot be built here (make setup skips it too)"
    if shutil.which("c++") is None and shutil.which("g++") is None and shutil.which("clang++") is None:
        return "no C++ compiler on PATH: the native backend cannot be built here (make setup skips it too)"
    return None


def build(folder: Path = BUILD, *options: str) -> Path:
    """Configure and build native/ into `folder` (incremental: seconds when nothing changed)."""
    subprocess.run(["cmake", "-S", str(SOURCE), "-B", str(folder), "-DCMAKE_BUILD_TYPE=Release", *options], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(folder), "-j2"], check=True, capture_output=True)
    return folder


@pytest.fixture(scope="session")
def native_build() -> Path:
    """The build folder of native/, up to date with its sources."""
    reason = compiler_missing()
    if reason is not None:
        pytest.skip(reason)
    return build()


def pytest_collection_modifyitems(items):
    for item in items:
        if Path(str(item.fspath)).parent == Path(__file__).parent:
            item.add_marker(pytest.mark.xdist_group("native"))
