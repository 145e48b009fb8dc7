"""Shared pytest fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real example data folder (``$KNEETRIBO_DATA``); tests needing it skip without it."""
    value = os.environ.get("KNEETRIBO_DATA")
    if not value or not Path(value).is_dir():
        pytest.skip("KNEETRIBO_DATA is not set to the example data folder")
    return Path(value).resolve()
