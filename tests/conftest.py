"""Shared test fixtures: the real clips in ../shared/motions (skipped with a reason where absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
MOTIONS = SHARED / "motions"


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    if not SHARED.is_dir():
        pytest.skip("../shared is absent beside this checkout")
    return SHARED


@pytest.fixture(scope="session")
def motions_dir(shared_dir: Path) -> Path:
    if not MOTIONS.is_dir():
        pytest.skip("../shared/motions is absent")
    return MOTIONS
