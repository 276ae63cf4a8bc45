"""The benchmarks' shared report writer: each script owns one marked section of
``results/benchmarks.md`` and replaces only that one, all or nothing.
"""

from __future__ import annotations

from pathlib import Path

from amr_gym.utils.atomic import write_text


def markers(name: str) -> tuple[str, str]:
    """The begin and end markers of script ``name``'s section."""
    return f"<!-- {name}: begin -->", f"<!-- {name}: end -->"


def write_section(path: Path, name: str, text: str) -> Path:
    """Replace ``name``'s section of ``path`` with ``text`` (which must carry its markers),
    or append it; the rest of the file is kept.
    """
    begin, end = markers(name)
    old = path.read_text(encoding="utf-8") if path.exists() else ""
    if begin in old and end in old:
        head, rest = old.split(begin, 1)
        new = head + text + rest.split(end, 1)[1]
    else:
        new = old.rstrip("\n") + ("\n\n" if old else "") + text + "\n"
    return write_text(path, new)
