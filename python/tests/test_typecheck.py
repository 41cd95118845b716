"""The SDK type-checks from a user's own folder, as installed (``pip install -e python``).

An example controller copied to a folder of its own is checked there by
``mypy --strict`` with no ``MYPYPATH``: it passes, and a typo in a
parameter's name (``self.params.mas_kg``) or a look-up by string fails.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

PD = Path(__file__).resolve().parents[1] / "examples" / "pd.py"


def mypy_in_a_folder_of_its_own(folder: Path, text: str) -> subprocess.CompletedProcess[str]:
    (folder / "mine.py").write_text(text, encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k not in ("MYPYPATH", "PYTHONPATH")}
    return subprocess.run(
        # No configuration but the user's command line; the cache stays in the folder.
        [sys.executable, "-m", "mypy", "--strict", "--config-file=", "--cache-dir", ".mypy_cache", "mine.py"],
        cwd=folder,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A user's folder, outside the repository."""
    return tmp_path_factory.mktemp("user")


def test_an_example_copied_elsewhere_type_checks_against_the_installed_sdk(folder: Path) -> None:
    p = mypy_in_a_folder_of_its_own(folder, PD.read_text(encoding="utf-8"))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "Success: no issues found in 1 source file" in p.stdout


@pytest.mark.parametrize(
    ("wrong", "complaint"),
    [
        ("p.mas_kg", 'error: "QuadParams" has no attribute "mas_kg"'),
        ('p["mas_kg"]', 'error: Value of type "QuadParams" is not indexable'),
    ],
)
def test_a_misspelt_parameter_fails_the_type_check(folder: Path, wrong: str, complaint: str) -> None:
    text = PD.read_text(encoding="utf-8")
    assert text.count("p.mass_kg") == 1
    p = mypy_in_a_folder_of_its_own(folder, text.replace("p.mass_kg", wrong))
    assert p.returncode == 1, p.stdout + p.stderr
    assert complaint in p.stdout, p.stdout
    assert "import-not-found" not in p.stdout, p.stdout
