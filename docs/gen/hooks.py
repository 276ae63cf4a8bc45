"""MkDocs hooks (``hooks:`` in mkdocs.yml): the generated pages and the nav that lists them.

``on_config`` builds the nav from what is registered and what exists under results/ (an
env version registered tomorrow, a leaderboard v3 once its directory lands: each gets
its page without an edit here); ``on_files`` adds the generated pages to the build.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import pages  # noqa: E402

_GENERATED: dict[str, str | bytes] = {}

#: The classroom guide's own opening (the README's section follows it).
_CLASSROOM_INTRO = Path(__file__).resolve().parent / "classroom_intro.md"


def generate() -> dict[str, str | bytes]:
    """Every generated file of the site, by its path in the docs."""
    files: dict[str, str | bytes] = {}
    files.update(pages.env_pages())
    files.update(pages.gallery())
    files.update(pages.paper_page())
    files.update(pages.leaderboard_pages())
    files.update(pages.classroom_page(_CLASSROOM_INTRO.read_text(encoding="utf-8")))
    files.update(pages.reference_pages())
    return files


def nav(files: dict[str, str | bytes]) -> list:
    """The site's navigation."""
    envs = ["envs/index.md", *sorted(p for p in files if p.startswith("envs/AMRTrack-"))]
    boards = ["leaderboards/index.md"]
    boards += [{f"Protocol {v}": f"leaderboards/{v}.md"} for v in pages.leaderboard_versions()]
    modules = [p[len("reference/") : -3] for p in files if p.startswith("reference/amr_gym")]
    return [
        {"Home": "index.md"},
        {"Environments": envs},
        {"Track gallery": "tracks.md"},
        {"Paper reproduction": "paper.md"},
        {"Leaderboards": boards},
        {"Controllers and entries": "controllers.md"},
        {"Classroom": [{"Instructor's guide": "classroom.md"}, {"Notebooks": "notebooks.md"}]},
        {"API reference": pages.reference_nav(modules)},
    ]


def on_config(config, **kwargs):
    """Generate the pages once per build and set the nav from them."""
    _GENERATED.clear()
    _GENERATED.update(generate())
    config["nav"] = nav(_GENERATED)
    return config


def on_files(files, config, **kwargs):
    """Add the generated pages and pictures to the build."""
    from mkdocs.structure.files import File  # here: generate() and nav() run without MkDocs

    for path, content in _GENERATED.items():
        files.append(File.generated(config, path, content=content))
    return files
