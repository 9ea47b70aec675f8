"""Shared test fixtures: where the BROAD trials are, and hypothesis profiles."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("default", max_examples=200, deadline=None)
settings.register_profile("ci", max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", max_examples=5000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci" if os.environ.get("CI") else "default"))

REPO = Path(__file__).resolve().parents[1]


def broad_path() -> Path | None:
    """The BROAD trial folder: ``$IMUFLOW_BROAD_DIR``, else ``../shared/data/broad`` beside the repo."""
    env = os.environ.get("IMUFLOW_BROAD_DIR")
    p = Path(env) if env else REPO.parent / "shared" / "data" / "broad"
    return p if p.is_dir() and any(p.glob("*.hdf5")) else None


@pytest.fixture(scope="session")
def broad_dir() -> Path:
    p = broad_path()
    if p is None:
        pytest.skip("BROAD trials not found: set IMUFLOW_BROAD_DIR or place them in ../shared/data/broad")
    return p
