"""The documentation site, built strictly, served on 127.0.0.1 and opened in headless
Chromium (Debian's ``chromium``, driven by playwright; no browser is downloaded).

For the env page, the gallery and the leaderboards: no console error, no failed
request, every image decoded, every link inside the site answers 200; the leaderboard's
tables sort by a click. Screenshots go to ``$AMR_GYM_DOCS_SCREENSHOTS`` (default: the
test's temporary directory).
"""

from __future__ import annotations

import contextlib
import functools
import http.server
import os
import re
import shutil
import subprocess
import sys
import threading
import urllib.request
from pathlib import Path
from urllib.parse import urldefrag

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
#: Debian's chromium in a container: no sandbox, no GPU, no network of its own.
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
PAGES = ("envs/AMRTrack-v0/", "tracks/", "leaderboards/v1/", "leaderboards/v2/")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """The site built with ``mkdocs build --strict`` and served over HTTP. CI builds it
    once, explicitly, and passes it as ``$AMR_GYM_DOCS_SITE``; else it is built here.
    """
    prebuilt = os.environ.get("AMR_GYM_DOCS_SITE")
    if prebuilt:
        site = Path(prebuilt).resolve()
        assert (site / "index.html").is_file(), f"AMR_GYM_DOCS_SITE={prebuilt}: no site"
    else:
        pytest.importorskip("mkdocs", reason="the docs extra: pip install -e '.[docs]'")
        site = tmp_path_factory.mktemp("site")
        command = [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)]
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stderr[-4000:]}"
    with _serve(site) as url:
        yield url


@contextlib.contextmanager
def _serve(directory: Path):
    handler = functools.partial(_QuietHandler, directory=str(directory))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:  # no request log in the test output
        pass


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    """A headless Chromium context (the system's binary, a fresh profile)."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="the docs extra")
    if not Path(CHROMIUM).exists():
        pytest.skip("no chromium: apt-get install chromium (.ci/run does)")
    profile = tmp_path_factory.mktemp("chromium-profile")
    with sync_api.sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(profile), executable_path=CHROMIUM, headless=True, args=FLAGS
        )
        yield context
        context.close()


def _screenshots(tmp_path) -> Path:
    out = Path(os.environ.get("AMR_GYM_DOCS_SCREENSHOTS", tmp_path))
    out.mkdir(parents=True, exist_ok=True)
    return out


def _open(browser, url: str):
    """The page at ``url``, with the console errors, page errors and failed requests."""
    page = browser.new_page()
    problems: list[str] = []
    page.on("console", lambda m: m.type == "error" and problems.append(f"console: {m.text}"))
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    page.on("requestfailed", lambda r: problems.append(f"request failed: {r.url}"))
    page.on("response", lambda r: r.status >= 400 and problems.append(f"HTTP {r.status}: {r.url}"))
    response = page.goto(url, wait_until="networkidle")
    assert response is not None and response.status == 200, url
    return page, problems


def _status(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=10) as r:  # noqa: S310 (our own server)
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


def test_site_builds_strictly(served):
    """``mkdocs build --strict`` (in the fixture) gave a site with every page."""
    assert _status(served) == 200
    for path in (
        *PAGES,
        "paper/",
        "classroom/",
        "controllers/",
        "reference/amr_gym.envs.amr_track/",
    ):
        assert _status(served + path) == 200, path


@pytest.mark.parametrize("path", PAGES)
def test_page_renders_without_broken_image_link_or_error(served, browser, path, tmp_path):
    page, problems = _open(browser, served + path)
    images = page.eval_on_selector_all(
        "article img", "els => els.map(e => [e.src, e.complete && e.naturalWidth > 0])"
    )
    if path in ("tracks/", "leaderboards/v1/", "leaderboards/v2/"):
        assert images, f"{path}: no figure"
    broken = [src for src, ok in images if not ok]
    hrefs = page.eval_on_selector_all("a[href]", "els => els.map(e => e.href)")
    inside = {urldefrag(h)[0] for h in hrefs if h.startswith(served)}
    dead = [h for h in sorted(inside) if _status(h) != 200]
    name = re.sub(r"\W+", "_", path).strip("_")
    page.screenshot(path=str(_screenshots(tmp_path) / f"{name}.png"), full_page=False)
    page.close()
    assert not broken, f"{path}: broken images {broken}"
    assert not dead, f"{path}: dead links {dead}"
    assert not problems, f"{path}: {problems}"
    assert len(inside) > 20, f"{path}: only {len(inside)} links (no nav?)"


def test_env_page_has_gymnasium_sections(served, browser):
    page, problems = _open(browser, served + "envs/AMRTrack-v0/")
    headings = page.eval_on_selector_all("article h2", "els => els.map(e => e.textContent)")
    page.close()
    for section in ("Description", "Action Space", "Observation Space", "Version History"):
        assert any(h.strip().startswith(section) for h in headings), (section, headings)
    assert not problems


def test_leaderboard_table_sorts_by_a_click(served, browser, tmp_path):
    page, problems = _open(browser, served + "leaderboards/v1/")
    table = page.locator("article table").first
    header = table.locator("th", has_text="RMS error, px")

    def column(i: int) -> list[float]:
        cells = table.locator(f"tbody tr td:nth-child({i})").all_text_contents()
        return [float(re.match(r"[-\d.]+", c.strip()).group(0)) for c in cells]

    index = 1 + table.locator("th").all_text_contents().index("RMS error, px")
    header.click()
    ascending = column(index)
    assert ascending == sorted(ascending) and header.get_attribute("aria-sort") == "ascending"
    header.click()
    descending = column(index)
    assert descending == sorted(ascending, reverse=True)
    page.screenshot(path=str(_screenshots(tmp_path) / "leaderboard_sorted.png"), full_page=True)
    page.close()
    assert not problems


def test_the_checks_catch_a_broken_page(browser, tmp_path):
    """The same checks on a page with a missing image, a dead link and a console error."""
    (tmp_path / "index.html").write_text(
        '<html><body><article><img src="missing.png"><a href="gone.html">x</a></article>'
        '<script>console.error("boom")</script></body></html>'
    )
    with _serve(tmp_path) as url:
        page, problems = _open(browser, url)
        images = page.eval_on_selector_all(
            "article img", "els => els.map(e => e.complete && e.naturalWidth > 0)"
        )
        href = page.eval_on_selector("a", "e => e.href")
        page.close()
        assert images == [False]
        assert _status(href) == 404
    assert any("boom" in p for p in problems), problems
    assert any("HTTP 404" in p and "missing.png" in p for p in problems), problems
