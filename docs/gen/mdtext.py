"""Text transforms shared by the generated pages: docstrings and results/ Markdown to MkDocs.

The project's docstrings are Google style with reST roles (``:func:`x```) and doctests
(``>>>``); the result sets' Markdown links to files beside it. These functions turn both
into Markdown that MkDocs renders without a warning, so ``mkdocs build --strict`` holds.
"""

from __future__ import annotations

import inspect
import re
from pathlib import Path

#: A reST cross-reference role: ``:func:`~amr_gym.x.y```, ``:class:`Track```.
_ROLE = re.compile(r":(?:mod|class|func|meth|attr|data|obj|exc|const):`(~?)([^`]+)`")
#: The marker that excludes the next fenced code block from the docs' code-block test.
SKIP = "<!-- skip: {reason} -->"


def roles_to_code(text: str) -> str:
    """``:class:`~a.b.C``` -> ```C```, ``:mod:`a.b``` -> ```a.b``` (Markdown code spans)."""

    def code(match: re.Match) -> str:
        target = match.group(2)
        if match.group(1):
            target = target.rsplit(".", 1)[-1]
        return f"`{target}`"

    return _ROLE.sub(code, text)


#: The marker before a docstring's doctest on a page: the module whose globals it runs in.
DOCTEST = "<!-- doctest: {module} -->"


def _fence_doctests(lines: list[str], module: str | None) -> list[str]:
    """Wrap each run of ``>>>`` lines and their output (up to a blank line) in a
    ``pycon`` fence at their indentation; with ``module``, after a marker naming it: the
    docs' test runs such a block in that module's globals, as ``--doctest-modules`` does.
    """
    out: list[str] = []
    i = 0
    while i < len(lines):
        if lines[i].lstrip().startswith(">>>"):
            pad = lines[i][: len(lines[i]) - len(lines[i].lstrip())]
            block = []
            while i < len(lines) and lines[i].strip():
                block.append(lines[i])
                i += 1
            if module is not None:
                out += [pad + DOCTEST.format(module=module), ""]
            out += [pad + "```pycon", *block, pad + "```", ""]
        else:
            out.append(lines[i])
            i += 1
    return out


def fence_doctests(text: str) -> str:
    """``text`` with its doctests in ``pycon`` fences (for mkdocstrings' Markdown)."""
    return "\n".join(_fence_doctests(text.splitlines(), None))


def _is_row(line: str) -> bool:
    return line.lstrip().startswith("|") and line.rstrip().endswith("|")


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip()[1:-1].split("|")]


def _tidy_tables(lines: list[str]) -> list[str]:
    """Join a table split by a blank line, and merge continuation rows (empty first
    cell, as the docstrings wrap a long cell) into the row above.
    """
    joined: list[str] = []
    for i, line in enumerate(lines):
        if (
            not line.strip()
            and joined
            and _is_row(joined[-1])
            and i + 1 < len(lines)
            and _is_row(lines[i + 1])
        ):
            continue
        joined.append(line)
    out: list[str] = []
    for line in joined:
        if _is_row(line) and out and _is_row(out[-1]) and not set(out[-1]) <= set("|-: "):
            cells, above = _cells(line), _cells(out[-1])
            if not cells[0] and len(cells) == len(above) and not set(line) <= set("|-: "):
                merged = [f"{a} {c}".strip() for a, c in zip(above, cells, strict=True)]
                out[-1] = "| " + " | ".join(merged) + " |"
                continue
        out.append(line)
    return out


def docstring_markdown(obj: object, *, demote: int = 0) -> str:
    """The docstring of ``obj`` as Markdown: roles as code, doctests fenced, tables tidied;
    ``demote`` adds that many ``#`` to every heading.
    """
    doc = inspect.getdoc(obj) or ""
    lines = roles_to_code(doc).splitlines()
    lines = _tidy_tables(_fence_doctests(lines, obj.__module__))
    if demote:
        lines = [("#" * demote + line) if line.startswith("#") else line for line in lines]
    return "\n".join(lines) + "\n"


def demote_headings(text: str, levels: int = 1) -> str:
    """Add ``levels`` ``#`` to every ATX heading outside code fences."""
    out, fenced = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        if not fenced and re.match(r"#{1,5} ", line):
            line = "#" * levels + line
        out.append(line)
    return "\n".join(out) + "\n"


def mark_code_blocks(text: str, reason: str) -> str:
    """Quoted Markdown (the README's) made safe for the site: a skip marker with
    ``reason`` before every code block (for text the site does not own, whose commands
    its own tests run), indented code blocks fenced, and list items' continuation
    paragraphs indented by four spaces (Python-Markdown's list indent; the README uses
    three, as GitHub accepts).
    """
    lines = text.splitlines()
    out: list[str] = []
    marker = SKIP.format(reason=reason)
    i = 0
    while i < len(lines):
        line = lines[i]
        prev_blank = not out or not out[-1].strip()
        indent = len(line) - len(line.lstrip())
        if line.startswith("```"):
            out += ([] if prev_blank else [""]) + [marker, "", line]
            i += 1
            while i < len(lines) and not lines[i].startswith("```"):
                out.append(lines[i])
                i += 1
            out += lines[i : i + 1]
            i += 1
        elif line.strip() and indent >= 4 and prev_blank:
            block = []
            while i < len(lines) and (not lines[i].strip() or lines[i].startswith("    ")):
                block.append(lines[i])
                i += 1
            while block and not block[-1].strip():
                block.pop()
            base = min(len(b) - len(b.lstrip()) for b in block if b.strip())
            pad = "    " if _in_list(out) else ""
            body = [pad + b[base:] if b.strip() else "" for b in block]
            out += [pad + marker, "", pad + "```bash", *body, pad + "```", ""]
        elif indent == 3 and line.strip() and _in_list(out, ordered=True):
            out.append(" " + line)
            i += 1
        else:
            out.append(line)
            i += 1
    return "\n".join(out) + "\n"


def _in_list(out: list[str], ordered: bool = False) -> bool:
    """Whether the nearest unindented line above is a list item (an ordered one)."""
    pattern = r"\d+\. " if ordered else r"(?:[-*]|\d+\.) "
    for line in reversed(out):
        if not line.strip() or line.startswith(" "):
            continue
        return bool(re.match(pattern, line))
    return False


def figures_inline(text: str, src: Path, asset_dir: str) -> tuple[str, list[Path]]:
    """Replace list items that name a PNG of ``src`` (``- `fig.png` ``) by the picture,
    and append every other PNG of ``src`` under a "Figures" heading. Returns the text and
    the PNGs shown (to copy into ``asset_dir``).
    """
    shown: list[Path] = []

    def picture(match: re.Match) -> str:
        path = src / match.group(2)
        if not path.is_file():
            return match.group(0)
        shown.append(path)
        return f"{match.group(1)}![{path.stem}]({asset_dir}/{path.name})"

    text = re.sub(r"^(\s*- )`([\w.-]+\.png)`\s*$", picture, text, flags=re.M)
    rest = [p for p in sorted(src.glob("*.png")) if p not in shown]
    if rest:
        text += "\n## All figures\n\n" if shown else "\n## Figures\n\n"
        for path in rest:
            text += f"![{path.stem}]({asset_dir}/{path.name})\n\n"
            shown.append(path)
    return text, shown
