"""The documentation site: its generated pages and every code block on it.

The pages come from docs/gen/ (the same functions the MkDocs hook calls), so these tests
need no MkDocs; the strict build itself runs in CI (``.ci/run``) and in
``tests/test_docs_browser.py`` (slow).
"""

from __future__ import annotations

import doctest
import importlib
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from gymnasium.envs.registration import register, registry

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "gen"))

import blocks  # noqa: E402
import mdtext  # noqa: E402
import pages  # noqa: E402

CONTENT = ROOT / "docs" / "content"
SECTIONS = (
    "Description",
    "Action Space",
    "Observation Space",
    "Rewards",
    "Starting State",
    "Episode End",
    "Arguments",
    "Version History",
)


@pytest.fixture(scope="module")
def site() -> dict[str, str | bytes]:
    """Every page of the site: the hand-written ones and the generated ones."""
    sys.path.insert(0, str(ROOT / "docs" / "gen"))
    hooks = importlib.import_module("hooks")
    files = hooks.generate()
    for path in CONTENT.rglob("*.md"):
        files[str(path.relative_to(CONTENT))] = path.read_text(encoding="utf-8")
    return files


def _markdown(site) -> dict[str, str]:
    return {k: v for k, v in site.items() if k.endswith(".md")}


# ----------------------------------------------------------------------------- env pages
def test_one_env_page_per_registered_version_with_gymnasium_sections(site):
    ids = [k for k in registry if k.startswith("AMRTrack-")]
    assert "AMRTrack-v0" in ids
    for env_id in ids:
        text = site[f"envs/{env_id}.md"]
        headings = [ln[3:].strip() for ln in text.splitlines() if ln.startswith("## ")]
        missing = [s for s in SECTIONS if s not in headings]
        assert not missing, f"{env_id}: sections missing {missing}"
        assert f'gym.make("{env_id}")' in text
        assert "AMRTrackVectorEnv" in text  # the vector entry point's docstring follows
        assert ":class:`" not in text and ":mod:`" not in text  # roles became code


def test_a_newly_registered_version_gets_its_page_and_nav_entry():
    hooks = importlib.import_module("hooks")
    register(
        id="AMRTrack-v98",
        entry_point="amr_gym.envs.amr_track:AMRTrackEnv",
        max_episode_steps=10,
        kwargs={"plant": "identified"},
    )
    try:
        files = pages.env_pages()
        assert "envs/AMRTrack-v98.md" in files
        assert "plant': 'identified'" in files["envs/AMRTrack-v98.md"]
        assert "[AMRTrack-v98](AMRTrack-v98.md)" in files["envs/index.md"]
        nav = hooks.nav({**files, "reference/amr_gym.md": ""})
        envs = next(item["Environments"] for item in nav if "Environments" in item)
        assert envs[-1] == "envs/AMRTrack-v98.md"
    finally:
        del registry["AMRTrack-v98"]


# ----------------------------------------------------------------------------- results pages
def test_gallery_draws_every_family(site):
    from amr_gym.world.tracks import FAMILIES

    for family in FAMILIES:
        for seed in pages.GALLERY_SEEDS:
            name = f"tracks/{family}-{seed}.png"
            image = cv2.imdecode(np.frombuffer(site[name], np.uint8), cv2.IMREAD_COLOR)
            assert image is not None and image.shape[1] == 360, name
            assert image.std() > 5, f"{name} is blank"
            assert f"]({name})" in site["tracks.md"]


def test_leaderboards_read_from_results(site):
    assert pages.leaderboard_versions()[:2] == ["v1", "v2"]
    v1 = site["leaderboards/v1.md"]
    table = (ROOT / "results/leaderboard/leaderboard.md").read_text(encoding="utf-8")
    first_row = next(ln for ln in table.splitlines() if ln.startswith("| PPO |"))
    assert first_row in v1
    assert "](v1/leaderboard.png)" in v1 and "leaderboards/v1/leaderboard.png" in site
    for png in (ROOT / "results/leaderboard_v2").glob("*.png"):
        assert f"leaderboards/v2/{png.name}" in site
        assert f"](v2/{png.name})" in site["leaderboards/v2.md"]


def test_leaderboard_v3_appears_when_its_result_set_lands(tmp_path, monkeypatch):
    for directory, name in pages.LEADERBOARDS.values():
        (tmp_path / directory).mkdir()
        (tmp_path / directory / name).write_text(f"# {directory}\n\n| a | b |\n|---|---|\n")
    (tmp_path / "leaderboard_v3" / "tiers.png").write_bytes(b"png")
    monkeypatch.setattr(pages, "RESULTS", tmp_path)
    files = pages.leaderboard_pages()
    assert pages.leaderboard_versions() == ["v1", "v2", "v3"]
    assert "](v3/tiers.png)" in files["leaderboards/v3.md"]
    assert files["leaderboards/v3/tiers.png"] == b"png"
    (tmp_path / "leaderboard_v3" / "README.md").rename(
        tmp_path / "leaderboard_v3" / "leaderboard.md"
    )
    assert "# leaderboard_v3" in pages.leaderboard_pages()["leaderboards/v3.md"]
    (tmp_path / "leaderboard_v3" / "leaderboard.md").unlink()
    assert "leaderboards/v3.md" not in pages.leaderboard_pages()


def test_paper_page_has_the_table_and_every_figure(site):
    text = site["paper.md"]
    assert "| lead zero (IV) | 2 | 2 |" in text
    for png in (ROOT / "results/paper").glob("*.png"):
        assert f"](paper/{png.name})" in text
        assert site[f"paper/{png.name}"] == png.read_bytes()


def test_instructors_guide_quotes_the_readme(site):
    text = site["classroom.md"]
    section = pages.readme_section("Classroom")
    prose = [ln for ln in section.splitlines() if ln.strip() and not ln.startswith((" ", "#"))]
    assert len(prose) > 5 and all(ln in text for ln in prose)  # quoted as it is today
    with pytest.raises(ValueError, match="README.md has no section '## Nope'"):
        pages.readme_section("Nope")


def test_reference_covers_every_public_module(site):
    modules = pages.public_modules()
    assert {"amr_gym.envs.amr_track", "amr_gym.world.tracks", "amr_gym.classroom.grade"} <= set(
        modules
    )
    assert not [m for m in modules if "._" in m]
    for name in modules:
        assert site[f"reference/{name}.md"] == f"# `{name}`\n\n::: {name}\n"


# ----------------------------------------------------------------------------- text transforms
def test_roles_become_code_spans():
    text = "see :func:`~amr_gym.x.run` and :class:`Track` and :data:`amr_gym.tracks.FAMILIES`"
    assert mdtext.roles_to_code(text) == "see `run` and `Track` and `amr_gym.tracks.FAMILIES`"


def test_split_table_joined_and_continuation_rows_merged():
    lines = [
        "| a | b |",
        "|---|---|",
        "| x | long |",
        "|   | cell |",
        "",
        "| y | z |",
    ]
    assert mdtext._tidy_tables(lines) == [
        "| a | b |",
        "|---|---|",
        "| x | long cell |",
        "| y | z |",
    ]


def test_quoted_readme_code_is_fenced_marked_and_list_indent_fixed():
    text = "1. Make a secret:\n\n       python -c 'x'\n       chmod 600 f\n\n   It writes.\n"
    out = mdtext.mark_code_blocks(text, "why")
    assert out.splitlines() == [
        "1. Make a secret:",
        "",
        "    <!-- skip: why -->",
        "",
        "    ```bash",
        "    python -c 'x'",
        "    chmod 600 f",
        "    ```",
        "",
        "    It writes.",
    ]
    found = blocks.code_blocks("p", out)
    assert [(b.lang, b.skip, b.code) for b in found] == [
        ("bash", "why", "python -c 'x'\nchmod 600 f\n")
    ]


# ----------------------------------------------------------------------------- code blocks
def _pages_with_code(site) -> list[str]:
    return sorted(p for p, t in _markdown(site).items() if "```" in t)


def _run(block: blocks.Block, cwd: Path, globs: dict[str, dict]) -> None:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(cwd), str(ROOT)])}
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env["PATH"]])
    env["MPLBACKEND"] = "Agg"
    where = f"{block.page}:{block.line}"
    if block.lang == "python" and block.title:
        (cwd / block.title).write_text(block.code, encoding="utf-8")
        return
    if block.lang == "pycon":
        assert block.doctest_module, f"{where}: a pycon block needs a doctest marker"
        module = block.doctest_module
        if module not in globs:  # one namespace per docstring, as doctest gives it
            globs[module] = dict(vars(importlib.import_module(module)))
        test = doctest.DocTestParser().get_doctest(block.code, globs[module], where, None, 0)
        test.globs = globs[module]
        runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
        runner.run(test, clear_globs=False)
        assert runner.failures == 0, f"{where}: doctest failed"
        return
    if block.lang == "python":
        command = [sys.executable, "-c", block.code]
    elif block.lang == "bash":
        command = ["bash", "-euo", "pipefail", "-c", block.code]
    else:
        raise AssertionError(f"{where}: a {block.lang!r} block can be neither run nor skipped")
    done = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"{where} failed:\n{block.code}\n{done.stdout}\n{done.stderr}"


def _code_pages() -> list[str]:
    """The pages with code blocks, known without generating the site: the hand-written
    ones, one per registered env version, the instructor's guide.
    """
    import amr_gym  # noqa: F401  (registers the envs)

    written = [str(p.relative_to(CONTENT)) for p in CONTENT.rglob("*.md") if "```" in p.read_text()]
    envs = [f"envs/{k}.md" for k in registry if k.startswith(pages.ENV_PREFIX)]
    return sorted([*written, *envs, "classroom.md"])


#: Pages whose blocks take more than ~20 s here (the grader, a leaderboard run).
SLOW_PAGES = {"classroom.md", "controllers.md"}


def test_every_page_with_code_is_run(site):
    assert set(_pages_with_code(site)) == set(_code_pages())


@pytest.mark.parametrize(
    "page",
    [pytest.param(p, marks=pytest.mark.slow) if p in SLOW_PAGES else p for p in _code_pages()],
)
def test_every_code_block_runs_or_says_why_not(site, page, tmp_path):
    """The page's blocks in order, in a directory of its own, unless marked."""
    (tmp_path / "assignments").symlink_to(ROOT / "assignments")
    globs: dict[str, dict] = {}
    ran = 0
    for block in blocks.code_blocks(page, site[page]):
        if block.skip is not None:
            assert len(block.skip) > 20, f"{page}:{block.line}: say why it is skipped"
            continue
        _run(block, tmp_path, globs)
        ran += 1
    assert ran >= 1, f"{page}: every block skipped"


# ----------------------------------------------------------------------------- project files
def test_changelog_and_citation_follow_the_package_version():
    import re

    import amr_gym

    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    versions = re.findall(r"^## \[(\d+\.\d+\.\d+)\] - (\d{4}-\d{2}-\d{2})$", changelog, re.M)
    assert changelog.index("## [Unreleased]") < changelog.index(f"## [{versions[0][0]}]")
    assert versions[0][0] == amr_gym.__version__, "the newest release is the package's version"
    assert [v for v, _ in versions] == sorted((v for v, _ in versions), reverse=True)
    headings = set(re.findall(r"^### (\w+)$", changelog, re.M))
    assert headings <= {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}
    citation = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    assert re.search(rf"^version: {re.escape(amr_gym.__version__)}$", citation, re.M)
    assert 'title: "Identification and Control of an Autonomous Mobile Robot"' in citation
