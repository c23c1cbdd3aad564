"""Shared fixtures. The package is installed editable (pip install -e .); fall back to the source tree."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
if str(REPO / "workflow") not in sys.path:
    sys.path.insert(0, str(REPO / "workflow"))


@pytest.fixture
def repo() -> Path:
    return REPO
