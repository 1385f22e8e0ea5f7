"""``report.html``: one self-contained page (no network resource), the headline table and figure, sortable tables,
and a real browser (headless Chromium) that renders it without a script error.

Chromium is the Debian package ``chromium`` (``.ci/run`` installs it); without it the browser tests skip with the
reason, except under ``CI=true``, where its absence is a failure.
"""

from __future__ import annotations

import html.parser
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from reports import html as html_mod
from tests.conftest import require
from tests.test_report import make_results

BROWSERS = ("chromium", "chromium-browser", "google-chrome")


class _Collect(html.parser.HTMLParser):
    """Tags, ids and external references of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.ids: dict[str, str] = {}
        self.tags: list[str] = []
        self.external: list[str] = []
        self.stack: list[str] = []
        self.inside: dict[str, list[str]] = {}

    def handle_starttag(self, tag: str, attrs: list) -> None:
        a = dict(attrs)
        self.tags.append(tag)
        if "id" in a:
            self.ids[a["id"]] = tag
        for key in ("src", "href"):
            if a.get(key) and not str(a[key]).startswith("#"):
                self.external.append(f"{tag} {key}={a[key]}")
        if tag == "link" or (tag == "script" and "src" in a):
            self.external.append(tag)
        for ident in self.stack:
            self.inside.setdefault(ident, []).append(tag)
        self.stack.append(a.get("id", ""))

    def handle_endtag(self, tag: str) -> None:
        if self.stack:
            self.stack.pop()


@pytest.fixture(scope="module")
def page(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("html")
    res = make_results(out)
    return html_mod.write(out, res)


def test_page_is_self_contained_with_the_headline(page):
    text = page.read_text(encoding="utf-8")
    p = _Collect()
    p.feed(text)
    assert not p.external, p.external  # nothing to fetch: readable offline
    assert p.ids.get("headline-table") == "table" and p.ids.get("headline-figure") == "figure"
    assert "svg" in p.inside.get("headline-figure", [])
    assert text.count("<table") >= 1 + 3 + 9  # headline, Tables III-V forms, the written tables
    assert "SIMULATED data (CURA6 twin)" in text and "Verdict" in text
    assert 'class="tb sortable"' in text and "data-sort=" in text
    assert re.search(r'<td class="num[^"]*failed[^"]*"[^>]*>FAILED</td>', text)


def _browser() -> str | None:
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.fixture(scope="module")
def browser() -> str:
    path = _browser()
    require(path is not None, "no headless Chromium on this machine (apt-get install chromium; .ci/run installs "
                              "the Debian package)")
    return path


def _run(browser: str, args: list[str], tmp: Path) -> subprocess.CompletedProcess:
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--disable-dev-shm-usage", f"--user-data-dir={tmp / 'profile'}", "--enable-logging=stderr", "--v=0",
             "--window-size=1400,1800", "--virtual-time-budget=5000"]
    return subprocess.run([browser, *flags, *args], capture_output=True, text=True, timeout=120)


def test_browser_renders_without_errors_and_sizes_the_headline(page, browser, tmp_path):
    shot = tmp_path / "shot.png"
    r = _run(browser, [f"--screenshot={shot}", page.as_uri()], tmp_path)
    assert shot.exists() and shot.stat().st_size > 20_000, r.stderr[-2000:]
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not re.search(r"Uncaught|SyntaxError|ReferenceError|TypeError", r.stderr), r.stderr[-2000:]
    dom = _run(browser, ["--dump-dom", page.as_uri() + "#selftest"], tmp_path)
    body = re.search(r"<body([^>]*)>", dom.stdout)
    assert body, dom.stderr[-2000:]
    attrs = dict(re.findall(r'(data-[\w-]+)="([^"]*)"', body.group(1)))
    assert attrs.get("data-ready") == "1", dom.stdout[:500]
    errors = re.search(r'<pre id="js-errors" data-count="(\d+)">(.*?)</pre>', dom.stdout, re.S)
    assert errors and errors.group(1) == "0", errors.group(2) if errors else dom.stdout[:500]
    tw, th = (int(v) for v in attrs["data-headline-table"].split("x"))
    fw, fh = (int(v) for v in attrs["data-headline-figure"].split("x"))
    assert tw > 600 and th > 150  # a real table, laid out
    assert fw > 800 and fh > 400  # the figure at (nearly) the page width
    keys = json.loads(html_mod_unescape(attrs["data-selftest"]))
    assert len(keys) > 5 and keys == sorted(keys)  # sorting by a click on the column head works


def html_mod_unescape(s: str) -> str:
    import html as h

    return h.unescape(s)
