#!/usr/bin/env python3
"""Check the relative links of the repository's Markdown.

    python3 .ci/check_links.py [FILE.md ...]

Without arguments it checks README.md, CONTRIBUTING.md, CHANGELOG.md and
every docs/**/*.md but the built book (docs/book/). Every relative link
and image, inline (`[text](target)`), as a reference definition
(`[id]: target`) or as an HTML `href`/`src`, must name a file or folder of
the repository, and an `#anchor` on a Markdown page (or on the page
itself) must be one of that page's headings, slugged the way GitHub and
mdBook slug them: the heading's text in lower case, spaces as `-`, every
character dropped that is not a letter, a digit, `_` or `-`, and `-1`,
`-2`, ... after repeats. Links with a scheme (https:, mailto:) are not
followed. Code blocks and code spans are skipped.

Exit 0 when every link resolves, 1 naming each broken one as
`file:line: target: reason`. Standard library only.
"""

from __future__ import annotations

import re
import sys
import unicodedata
from pathlib import Path
from urllib.parse import unquote

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ["README.md", "CONTRIBUTING.md", "CHANGELOG.md"]

FENCE = re.compile(r"^ {0,3}(`{3,}|~{3,})")
ATX = re.compile(r"^ {0,3}(#{1,6})[ \t]+(.*?)[ \t]*#*[ \t]*$")
SETEXT = re.compile(r"^ {0,3}(=+|-+)[ \t]*$")
CODE_SPAN = re.compile(r"(`+)(.+?)\1")
INLINE_LINK = re.compile(r"!?\[((?:[^\[\]]|\[[^\[\]]*\])*)\]\(\s*<?([^)\s>]*)>?(?:\s+\"[^\"]*\")?\s*\)")
REF_DEF = re.compile(r"^ {0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+.*)?$")
HTML_ATTR = re.compile(r"""<(?:a|img)\b[^>]*?\b(?:href|src)\s*=\s*["']([^"']+)["']""", re.IGNORECASE)
HTML_ID = re.compile(r"""<[a-z]+\b[^>]*?\b(?:id|name)\s*=\s*["']([^"']+)["']""", re.IGNORECASE)
EXPLICIT_ID = re.compile(r"\s*\{#([^}\s]+)[^}]*\}\s*$")
SCHEME = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")


def heading_text(raw: str) -> str:
    """The text a heading renders to: code spans kept, markup dropped."""
    out = []
    pos = 0
    for m in CODE_SPAN.finditer(raw):
        out.append(strip_markup(raw[pos : m.start()]))
        out.append(m.group(2).strip())
        pos = m.end()
    out.append(strip_markup(raw[pos:]))
    return "".join(out)


def strip_markup(text: str) -> str:
    """Links to their text, images to their alt text, no tags, no emphasis."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", text)
    text = re.sub(r"<[^>]+>", "", text)
    text = text.replace("*", "")
    return re.sub(r"(?<![0-9A-Za-z])_+|_+(?![0-9A-Za-z])", "", text)


def slug(text: str) -> str:
    """GitHub's and mdBook's anchor of a heading's text."""
    keep = []
    for ch in text.strip().lower():
        if ch == " ":
            keep.append("-")
        elif ch in "_-" or unicodedata.category(ch)[0] in "LN":
            keep.append(ch)
    return "".join(keep)


def strip_code(lines: list[str]) -> list[tuple[int, str]]:
    """The lines outside fenced code blocks, numbered from 1."""
    kept: list[tuple[int, str]] = []
    fence = None
    for n, line in enumerate(lines, 1):
        m = FENCE.match(line)
        if fence is None and m:
            fence = m.group(1)[0] * len(m.group(1))
            continue
        if fence is not None:
            if m and m.group(1).startswith(fence):
                fence = None
            continue
        if line.startswith("    ") and (not kept or not kept[-1][1].strip()):
            continue  # an indented code block after a blank line
        kept.append((n, line))
    return kept


def anchors(path: Path, cache: dict[Path, set[str]]) -> set[str]:
    """Every anchor a Markdown page defines."""
    if path in cache:
        return cache[path]
    lines = strip_code(path.read_text(encoding="utf-8").splitlines())
    found: set[str] = set()
    seen: dict[str, int] = {}

    def add(text: str) -> None:
        m = EXPLICIT_ID.search(text)
        if m:
            found.add(m.group(1))
            return
        base = slug(heading_text(text))
        k = seen.get(base, 0)
        seen[base] = k + 1
        found.add(base if k == 0 else f"{base}-{k}")

    prev = ""
    for _, line in lines:
        m = ATX.match(line)
        if m:
            add(m.group(2))
        elif SETEXT.match(line) and prev.strip() and not re.match(r"^\s*([|>*+-]|\d+\.)", prev):
            add(prev.strip())
        for m in HTML_ID.finditer(line):
            found.add(m.group(1))
        prev = line
    cache[path] = found
    return found


def targets(line: str) -> list[str]:
    """The link targets of one line, code spans left out."""
    bare = CODE_SPAN.sub("", line)
    found = [m.group(2) for m in INLINE_LINK.finditer(bare)]
    m = REF_DEF.match(bare)
    if m:
        found.append(m.group(1))
    found += HTML_ATTR.findall(bare)
    return found


def check(path: Path, cache: dict[Path, set[str]]) -> list[str]:
    """`file:line: target: reason` for each broken link of `path`."""
    rel = path.relative_to(ROOT)
    broken = []
    for n, line in strip_code(path.read_text(encoding="utf-8").splitlines()):
        for target in targets(line):
            if not target or SCHEME.match(target) or target.startswith("//"):
                continue
            reason = resolve(path, target, cache)
            if reason:
                broken.append(f"{rel}:{n}: {target}: {reason}")
    return broken


def resolve(page: Path, target: str, cache: dict[Path, set[str]]) -> str | None:
    """None when `target` resolves from `page`, else why not."""
    file_part, _, anchor = target.partition("#")
    file_part = unquote(file_part)
    if file_part.startswith("/"):
        return "absolute path (link relative to the page)"
    dest = (page.parent / file_part).resolve() if file_part else page
    try:
        dest.relative_to(ROOT)
    except ValueError:
        return "outside the repository"
    if not dest.exists():
        return "no such file"
    if anchor and dest.suffix == ".md" and unquote(anchor) not in anchors(dest, cache):
        return f"no heading with anchor #{anchor} in {dest.relative_to(ROOT)}"
    return None


def pages(args: list[str]) -> list[Path]:
    """The pages to check: the arguments, or the repository's."""
    if args:
        return [Path(a).resolve() for a in args]
    found = [ROOT / f for f in DEFAULT if (ROOT / f).exists()]
    book = ROOT / "docs" / "book"
    found += sorted(p for p in (ROOT / "docs").rglob("*.md") if book not in p.parents)
    return found


def main() -> int:
    cache: dict[Path, set[str]] = {}
    checked = pages(sys.argv[1:])
    broken = [b for p in checked for b in check(p, cache)]
    for b in broken:
        print(b)
    if broken:
        print(f"{len(broken)} broken link(s) in {len(checked)} page(s)", file=sys.stderr)
        return 1
    print(f"links: {len(checked)} pages, every relative link resolves")
    return 0


if __name__ == "__main__":
    sys.exit(main())
