"""Shared fixtures: the real data folder and hypothesis profiles (1,000 cases a format in CI)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile(
    "dev", max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("ci" if os.environ.get("CI") else os.environ.get("HYPOTHESIS_PROFILE", "dev"))

ROOT = Path(__file__).resolve().parents[1]


def _find_data() -> Path | None:
    for candidate in (
        os.environ.get("MESHWRIGHT_DATA"),
        ROOT.parent / "shared" / "data",
        ROOT / "shared" / "data",
    ):
        if candidate and Path(candidate).is_dir():
            return Path(candidate)
    return None


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """``../shared/data`` (or $MESHWRIGHT_DATA). Required in CI; skipped elsewhere if absent."""
    found = _find_data()
    if found is None:
        if os.environ.get("CI"):
            pytest.fail("../shared/data is missing: CI must run beside shared/")
        pytest.skip("real data folder ../shared/data not found (set MESHWRIGHT_DATA)")
    return found
