"""Fixtures: the example controllers as modules (their ``run`` is behind ``__main__``)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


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
