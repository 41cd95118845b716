"""Fixtures: the example controllers as modules, and the release orchestrator.

The examples' ``run`` is behind ``__main__``; the file and live-view tests fly the orchestrator.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "python" / "examples"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"quadpipe_example_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def pd_example() -> ModuleType:
    """``python/examples/pd.py``."""
    return _load("pd")


@pytest.fixture(scope="session")
def nsmc_example() -> ModuleType:
    """``python/examples/nsmc.py``."""
    return _load("nsmc")


@pytest.fixture(scope="session")
def orchestrator() -> Path:
    """The release orchestrator (``QUADPIPE_ORCHESTRATOR`` names another); fails when it is not built."""
    given = os.environ.get("QUADPIPE_ORCHESTRATOR")
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    path = Path(given) if given else target / "release" / "orchestrator"
    assert path.exists(), f"no orchestrator at {path}: run `cargo build --release --workspace` first"
    return path
