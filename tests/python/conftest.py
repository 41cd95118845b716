"""Fixtures of the repository's checks: the workspace and its release orchestrator.

The flights are flown by the release build (``cargo build --release
--workspace`` first); ``QUADPIPE_ORCHESTRATOR`` names another binary.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def orchestrator() -> Path:
    """The release orchestrator (``QUADPIPE_ORCHESTRATOR`` names another); fails when it is not built."""
    given = os.environ.get("QUADPIPE_ORCHESTRATOR")
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    path = Path(given) if given else target / "release" / "orchestrator"
    assert path.exists(), f"no orchestrator at {path}: run `cargo build --release --workspace` first"
    return path
