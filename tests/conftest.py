"""Fixtures shared by the tests: where ../shared is, and small helpers.

Tests that need ../shared find it beside the repository (or at $REAL2SIM_SHARED) and skip,
naming the missing path, only when it is absent. CI always has it.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("REAL2SIM_SHARED", REPO.parent / "shared"))


def _shared(relative: str) -> Path:
    path = SHARED / relative
    if not path.exists():
        pytest.skip(f"needs {path} (set REAL2SIM_SHARED to the shared/ folder)")
    return path


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    return _shared("")


@pytest.fixture(scope="session")
def mp3d_dir() -> Path:
    return _shared("data/mp3d")


@pytest.fixture(scope="session")
def tum_dir() -> Path:
    return _shared("data/tum_fr3_office")


@pytest.fixture(scope="session")
def fox_dir() -> Path:
    return _shared("data/fox")


@pytest.fixture(scope="session")
def yolo_model() -> Path:
    return _shared("models/yolov8n_int8.tflite")


@pytest.fixture(autouse=True, scope="session")
def _untagged_unless_a_model_is_named() -> Iterator[None]:
    """Builds in tests run without a detector (``REAL2SIM_MODEL=none``) unless a test names a
    model or removes the variable: most tests are about other stages, and tagging every build
    would add minutes. The shipped offline default has tests of its own (test_shipped_model).
    Session-wide, so module-scoped fixtures (and their subprocesses) see it too."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("REAL2SIM_MODEL", "none")
        yield
