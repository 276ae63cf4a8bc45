"""The fenced code blocks of the site's pages, and how ``tests/test_docs.py`` runs them.

A block is run unless the line before it (blank lines aside) is a skip marker with a
reason, ``<!-- skip: why -->``. ``python`` blocks with a ``title="file.py"`` are
written to that file in the page's working directory (later blocks import or run it);
other ``python`` blocks run with the interpreter; ``bash`` blocks with ``bash -e``;
``pycon`` blocks after a ``<!-- doctest: module -->`` marker run as doctests in that
module's globals. The blocks of a page run in order, in one temporary directory.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_FENCE = re.compile(r"^(\s*)```(\w+)?(.*)$")
_SKIP = re.compile(r"^\s*<!-- skip: (.*?) -->\s*$")
_DOCTEST = re.compile(r"^\s*<!-- doctest: ([\w.]+) -->\s*$")
_TITLE = re.compile(r'title="([^"]+)"')


@dataclass(frozen=True)
class Block:
    """One fenced code block of a page."""

    page: str
    line: int
    lang: str
    code: str
    title: str | None = None
    skip: str | None = None
    doctest_module: str | None = None


def code_blocks(page: str, text: str) -> list[Block]:
    """Every fenced block of ``text`` (page ``page``), with its markers."""
    lines = text.splitlines()
    blocks: list[Block] = []
    i = 0
    while i < len(lines):
        match = _FENCE.match(lines[i])
        if not match:
            i += 1
            continue
        indent, lang, rest = match.group(1), match.group(2) or "", match.group(3)
        start = i
        body = []
        i += 1
        while i < len(lines) and not lines[i].strip().startswith("```"):
            body.append(lines[i][len(indent) :] if lines[i].startswith(indent) else lines[i])
            i += 1
        i += 1
        above = next((ln for ln in reversed(lines[:start]) if ln.strip()), "")
        skip = _SKIP.match(above)
        doctest = _DOCTEST.match(above)
        title = _TITLE.search(rest)
        blocks.append(
            Block(
                page=page,
                line=start + 1,
                lang=lang,
                code="\n".join(body) + "\n",
                title=title.group(1) if title else None,
                skip=skip.group(1).strip() if skip else None,
                doctest_module=doctest.group(1) if doctest else None,
            )
        )
    return blocks
