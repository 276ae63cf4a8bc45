"""A griffe extension for the API reference: the docstrings' reST roles as code spans.

The project's docstrings cross-reference with Sphinx roles (``:func:`amr_gym.x```),
which Markdown would print as they are, and write doctests as bare ``>>>`` lines, whose
``x[0][0]`` Markdown would read as a link; mkdocstrings renders Markdown, so each role
becomes the code span of its target and each doctest a ``pycon`` block before the
docstring is parsed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import griffe

sys.path.insert(0, str(Path(__file__).resolve().parent))

from mdtext import fence_doctests, roles_to_code  # noqa: E402


class ReSTRoles(griffe.Extension):
    """Rewrites ``:role:`target``` and fences the doctests of every docstring griffe loads."""

    def on_instance(self, *, obj: griffe.Object, **kwargs) -> None:
        """Rewrite the docstring of each loaded object (module, class, function, ...)."""
        if obj.docstring is not None:
            obj.docstring.value = fence_doctests(roles_to_code(obj.docstring.value))
