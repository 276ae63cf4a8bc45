"""The site's generated pages, built from the code and results/ at every build.

Each function returns ``{path inside the site: text or bytes}``; ``hooks.py`` hands them
to MkDocs, and ``tests/test_docs.py`` checks them without MkDocs. Nothing here is written
by hand twice: an env page is its class's docstring and its registration, a leaderboard
page is the result set's own Markdown and figures, the instructor's guide quotes the
README's Classroom section.
"""

from __future__ import annotations

import importlib
import pkgutil
import re
from pathlib import Path

from mdtext import demote_headings, docstring_markdown, figures_inline, mark_code_blocks

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results"
#: Env ids whose pages the site generates: every registered version of the benchmark.
ENV_PREFIX = "AMRTrack-"
#: The leaderboards, by protocol version: the result set and its main Markdown file. A
#: version whose directory does not exist yet is left out (v3 appears once it lands).
LEADERBOARDS = {
    "v1": ("leaderboard", "leaderboard.md"),
    "v2": ("leaderboard_v2", "README.md"),
    "v3": ("leaderboard_v3", "README.md"),
}
#: Seeds drawn per track family in the gallery.
GALLERY_SEEDS = (0, 1, 2)

Files = dict[str, str | bytes]


# ----------------------------------------------------------------------------- envs
def env_specs() -> list:
    """The registered versions of the benchmark (gymnasium's registry), oldest first."""
    import gymnasium as gym

    import amr_gym  # noqa: F401  (registers the envs)

    specs = [s for key, s in gym.registry.items() if key.startswith(ENV_PREFIX)]
    return sorted(specs, key=lambda s: (s.version is None, s.version or 0, s.id))


def _load(entry_point: str):
    module, _, attr = entry_point.partition(":")
    return getattr(importlib.import_module(module), attr)


def _registration_table(spec) -> str:
    rows = [
        ("id", f"`{spec.id}`"),
        ("entry point", f"`{spec.entry_point}`"),
        ("vector entry point", f"`{spec.vector_entry_point}`" if spec.vector_entry_point else "-"),
        ("max_episode_steps", str(spec.max_episode_steps)),
        ("registered kwargs", f"`{spec.kwargs}`" if spec.kwargs else "none"),
    ]
    return "| registration | |\n|---|---|\n" + "".join(f"| {k} | {v} |\n" for k, v in rows)


def env_page(spec) -> str:
    """The page of one registered version: the registration, a runnable example, the
    env class's docstring (Gymnasium's sections) and the vector env's.
    """
    cls = _load(spec.entry_point)
    doc = docstring_markdown(cls)
    summary, _, body = doc.partition("\n")
    text = f"# {spec.id}\n\n{summary}\n\n{_registration_table(spec)}\n"
    text += (
        "```python\nimport gymnasium as gym\n\nimport amr_gym  # noqa: F401  (registers it)\n\n"
        f'env = gym.make("{spec.id}")\nobs, info = env.reset(seed=0)\n'
        "obs, reward, terminated, truncated, info = env.step(env.action_space.sample())\n"
        "print(obs, reward, sorted(info))\n```\n\n"
    )
    text += body.lstrip("\n")
    if spec.vector_entry_point:
        vec = _load(spec.vector_entry_point)
        vdoc = docstring_markdown(vec, demote=1)
        vsummary, _, vbody = vdoc.partition("\n")
        text += f"\n## Many robots at once: `{vec.__name__}`\n\n{vsummary}\n{vbody}"
    return text


def env_pages() -> Files:
    """``envs/index.md`` and one page per registered version."""
    specs = env_specs()
    index = "# Environments\n\nOne page per registered version (gymnasium's registry):\n\n"
    files: Files = {}
    for spec in specs:
        index += f"- [{spec.id}]({spec.id}.md)\n"
        files[f"envs/{spec.id}.md"] = env_page(spec)
    files["envs/index.md"] = index
    return files


# ----------------------------------------------------------------------------- tracks
def _png(image) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", image[:, :, ::-1])
    if not ok:
        raise RuntimeError("cv2.imencode failed")
    return buf.tobytes()


def _track_picture(name: str) -> tuple[bytes, str]:
    from amr_gym.world.render import TopDownRenderer
    from amr_gym.world.tracks import make_track

    track = make_track(name)
    renderer = TopDownRenderer(track, width=360, margin=0.3)
    start = renderer.to_pixels(track.reference.xy[:1])[0]
    image = renderer.background.copy()
    import cv2

    cv2.circle(image, (int(start[0]), int(start[1])), 5, (255, 60, 60), -1, cv2.LINE_AA)
    kappa = track.max_abs_curvature
    caption = f"<code>{name}</code>: {track.length:.1f} m, max curvature {kappa:.2f} 1/m"
    return _png(image), caption


def gallery() -> Files:
    """``tracks.md``: every family of ``FAMILIES`` (and the named tracks), drawn by the
    project's own renderer at build time.
    """
    from amr_gym.world.tracks import FAMILIES

    files: Files = {}
    text = (
        "# Track gallery\n\n"
        "Drawn at build time by `amr_gym.world.render.TopDownRenderer` from "
        "`amr_gym.world.tracks.make_track`: the road's paint, the followed line (blue) and "
        "the start (red dot). Distributions over 200 seeds per family, curvature figures and "
        "P and lead laps: `results/tracks/README.md` (`amr-gym tracks`).\n\n"
    )
    groups = [("Named tracks", ["competition", "oval", "generated-0", "generated-1"])]
    groups += [(f"`{f}`", [f"{f}-{s}" for s in GALLERY_SEEDS]) for f in FAMILIES]
    for title, names in groups:
        text += f'## {title}\n\n<div class="grid" markdown>\n\n'
        for name in names:
            png, caption = _track_picture(name)
            files[f"tracks/{name}.png"] = png
            text += (
                f'<figure markdown="span">\n  ![{name}](tracks/{name}.png){{ width="300" }}\n'
                f"  <figcaption>{caption}</figcaption>\n</figure>\n\n"
            )
        text += "</div>\n\n"
    files["tracks.md"] = text
    return files


# ----------------------------------------------------------------------------- results
def _copy(paths: list[Path], prefix: str) -> Files:
    return {f"{prefix}/{p.name}": p.read_bytes() for p in paths}


def paper_page() -> Files:
    """``paper.md``: results/paper/README.md (the table against the paper) and its figures."""
    src = RESULTS / "paper"
    text = (src / "README.md").read_text(encoding="utf-8")
    text = text.split("\n", 1)[1]  # its own title: the page has one
    text, pngs = figures_inline(text, src, "paper")
    head = (
        "# Paper reproduction\n\n"
        "Every number of *Identification and Control of an Autonomous Mobile Robot* "
        "against ours, read from `results/paper/README.md` at build time (regenerate it "
        "with `amr-gym paper-figures`).\n\n"
    )
    return {"paper.md": head + demote_headings(text, 0), **_copy(pngs, "paper")}


def _main_file(version: str) -> Path | None:
    """The result set's main Markdown file: the one named, else README.md or
    leaderboard.md; None while the result set does not exist.
    """
    directory, name = LEADERBOARDS[version]
    for candidate in dict.fromkeys((name, "README.md", "leaderboard.md")):
        if (RESULTS / directory / candidate).is_file():
            return RESULTS / directory / candidate
    return None


def leaderboard_versions() -> list[str]:
    """The protocol versions whose result set exists under results/."""
    return [v for v in LEADERBOARDS if _main_file(v) is not None]


def leaderboard_pages() -> Files:
    """``leaderboards/<version>.md`` for each result set present, tables and figures."""
    files: Files = {}
    index = (
        "# Leaderboards\n\nRead from `results/` at build time. Click a column's header to "
        "sort a table by it (again to reverse).\n\n"
    )
    for version in leaderboard_versions():
        main = _main_file(version)
        src, directory, name = main.parent, main.parent.name, main.name
        text = main.read_text(encoding="utf-8")
        text, pngs = figures_inline(text, src, version)
        note = (
            f"\n*Source: `results/{directory}/{name}`; per-episode rows and CSVs in "
            f"`results/{directory}/`.*\n"
        )
        files[f"leaderboards/{version}.md"] = text + note
        files.update(_copy(pngs, f"leaderboards/{version}"))
        title = text.splitlines()[0].lstrip("# ")
        index += f"- [Protocol {version}]({version}.md): {title}\n"
    files["leaderboards/index.md"] = index
    return files


# ----------------------------------------------------------------------------- classroom
def readme_section(title: str) -> str:
    """The README's ``## title`` section, without its heading, up to the next ``## ``."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", text, re.M | re.S)
    if match is None:
        raise ValueError(f"README.md has no section '## {title}'")
    return match.group(1)


def classroom_page(intro: str) -> Files:
    """``classroom.md``: ``intro`` (the site's own, tested), then the README's Classroom
    section quoted at build time, so the guide follows the grader as it changes.
    """
    quoted = mark_code_blocks(
        demote_headings(readme_section("Classroom")),
        "quoted from README.md's Classroom section at build time; an instructor's "
        "commands with a secret and a class's folder (tests/test_assignments.py runs the "
        "secret, batch and report paths)",
    )
    return {"classroom.md": intro + "\n## From the README\n" + quoted}


# ----------------------------------------------------------------------------- reference
#: Subpackages of the API reference, in the README's layer order.
LAYERS = (
    "amr_gym",
    "amr_gym.paper",
    "amr_gym.world",
    "amr_gym.plants",
    "amr_gym.envs",
    "amr_gym.baselines",
    "amr_gym.bench",
    "amr_gym.workflow",
    "amr_gym.train",
    "amr_gym.classroom",
    "amr_gym.utils",
    "amr_gym.cli",
)


def public_modules() -> list[str]:
    """Every module of amr_gym whose dotted path has no ``_``-prefixed part, in layer
    order (subpackage first, then its modules by name).
    """
    import amr_gym

    found = {"amr_gym"}
    for info in pkgutil.walk_packages(amr_gym.__path__, "amr_gym."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            found.add(info.name)

    def key(name: str) -> tuple[int, str]:
        layer = next(
            (
                i
                for i, p in reversed(list(enumerate(LAYERS)))
                if name == p or name.startswith(p + ".")
            ),
            len(LAYERS),
        )
        return layer, name

    return sorted(found, key=key)


def reference_pages() -> Files:
    """``reference/<module>.md`` (a mkdocstrings directive each) and an index."""
    modules = public_modules()
    files: Files = {}
    index = (
        "# API reference\n\nGenerated from the docstrings by mkdocstrings: every public "
        "module of `amr_gym` (no `_`-prefixed part), in the layer order of the README.\n\n"
    )
    for name in modules:
        files[f"reference/{name}.md"] = f"# `{name}`\n\n::: {name}\n"
        index += f"- [`{name}`]({name}.md)\n"
    files["reference/index.md"] = index
    return files


def reference_nav(modules: list[str]) -> list:
    """The reference's nav: one section per layer."""
    nav: list = ["reference/index.md"]
    groups: dict[str, list[str]] = {}
    for name in modules:
        layer = ".".join(name.split(".")[:2])
        groups.setdefault(layer, []).append(name)
    for layer, names in groups.items():
        entries = [{n.removeprefix(layer + ".") or n: f"reference/{n}.md"} for n in names]
        nav.append(entries[0] if len(entries) == 1 else {layer: entries})
    return nav
