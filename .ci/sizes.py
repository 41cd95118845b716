#!/usr/bin/env python3
"""The layout rules of the project, checked: no non-test Rust source file over
700 lines, no non-test function over 80 lines (signature to closing brace);
no source, manifest or script that narrates history (issue numbers, dated runs:
history lives in commit messages, the changelog and the book's performance
chapter); and `#![warn(missing_docs)]` on every library crate.

Test code is left out: files under a `tests/` folder, `tests.rs`,
`*_tests.rs`, and `#[cfg(test)]` modules. Prints every breach and exits 1
if there is one; prints the largest file and function otherwise.
"""

from __future__ import annotations

import pathlib
import re
import sys

MAX_FILE = 700
MAX_FN = 80
FN = re.compile(r"^\s*(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?(extern\s+\"C\"\s+)?fn\s+(\w+)")


def strip(line: str) -> str:
    """The line without string literals, char literals and a // comment."""
    line = re.sub(r'"(\\.|[^"\\])*"', '""', line)
    line = re.sub(r"'(\\.|[^'\\])'", "''", line)
    return line.split("//", 1)[0]


def is_test_file(p: pathlib.Path) -> bool:
    return "tests" in p.parts or p.name == "tests.rs" or p.name.endswith("_tests.rs")


def functions(lines: list[str]) -> list[tuple[str, int, int]]:
    """(name, first line, length) of every function outside #[cfg(test)] modules."""
    out: list[tuple[str, int, int]] = []
    depth = 0
    test_depth: int | None = None
    pending_test = False
    open_fns: list[tuple[str, int, int]] = []  # name, start, depth at its body
    waiting: tuple[str, int] | None = None
    for i, raw in enumerate(lines, 1):
        line = strip(raw)
        if "#[cfg(test)]" in line:
            pending_test = True
        m = FN.match(line)
        if m and test_depth is None:
            waiting = (m.group(7), i)
        for ch in line:
            if ch == "{":
                depth += 1
                if pending_test and test_depth is None:
                    test_depth = depth
                    pending_test = False
                if waiting is not None:
                    open_fns.append((waiting[0], waiting[1], depth))
                    waiting = None
            elif ch == "}":
                if open_fns and open_fns[-1][2] == depth:
                    name, start, _ = open_fns.pop()
                    out.append((name, start, i - start + 1))
                if test_depth == depth:
                    test_depth = None
                depth -= 1
            elif ch == ";" and waiting is not None and depth >= 0:
                waiting = None  # a declaration without a body (trait method)
        if pending_test and line.strip().startswith(("fn ", "use ", "const ")):
            pending_test = False
    return out


# The words are split so that this file does not match its own pattern.
HISTORY = re.compile(r"\bissue #?[0-9]|\bsit" + "ting", re.IGNORECASE)
HISTORY_FILES = ("*.rs", "*.toml", "*.py", "*.pyi", "*.sh", "*.sbatch", "*.yaml", "*.yml", "Dockerfile")
SKIP = ("target", ".git", ".venv", "book")


def skipped(p: pathlib.Path, root: pathlib.Path) -> bool:
    """Build outputs, the venv and the book (where measurements are dated on purpose)."""
    rel = p.relative_to(root).parts
    return any(part in SKIP for part in rel) or (len(rel) > 0 and rel[0] == "docs")


def history(root: pathlib.Path) -> list[str]:
    """Lines of sources, manifests and scripts that cite issue numbers or dated runs."""
    out: list[str] = []
    for pattern in HISTORY_FILES:
        for p in sorted(root.rglob(pattern)):
            if skipped(p, root) or p.name == "sizes.py":
                continue
            for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
                if HISTORY.search(line):
                    out.append(
                        f"{p}:{i}: narrates history (say why the code is as it is now): {line.strip()}"
                    )
    return out


def undocumented_libraries(root: pathlib.Path) -> list[str]:
    """Library crates of the workspace whose lib.rs lacks #![warn(missing_docs)]."""
    out: list[str] = []
    for lib in sorted(root.glob("*/src/lib.rs")):
        if skipped(lib, root) or lib.parts[-3] == "tests":  # the e2e tests' helpers
            continue
        if "#![warn(missing_docs)]" not in lib.read_text():
            out.append(f"{lib}: a library crate without #![warn(missing_docs)]")
    return out


def main() -> int:
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    breaches: list[str] = []
    biggest_file = (0, "")
    biggest_fn = (0, "")
    for p in sorted(root.rglob("*.rs")):
        if any(part in ("target", ".git", ".venv") for part in p.parts) or is_test_file(p):
            continue
        lines = p.read_text().splitlines()
        biggest_file = max(biggest_file, (len(lines), str(p)))
        if len(lines) > MAX_FILE:
            breaches.append(f"{p}: {len(lines)} lines (limit {MAX_FILE})")
        for name, start, n in functions(lines):
            biggest_fn = max(biggest_fn, (n, f"{p}:{start} {name}"))
            if n > MAX_FN:
                breaches.append(f"{p}:{start}: fn {name} is {n} lines (limit {MAX_FN})")
    breaches += history(root) + undocumented_libraries(root)
    for b in breaches:
        print(b)
    print(
        f"largest file: {biggest_file[1]} ({biggest_file[0]} lines); "
        f"longest function: {biggest_fn[1]} ({biggest_fn[0]} lines)"
    )
    return 1 if breaches else 0


if __name__ == "__main__":
    sys.exit(main())
