"""The docs render offline: MathJax comes from the built site itself, never from a CDN."""

from __future__ import annotations

import importlib.util
import re
import runpy
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import urlparse

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
BUILT = DOCS / "_build" / "html"
_CSS_URL = re.compile(r"""(?:url\(\s*['"]?|@import\s+['"])([^'")\s]+)""")


def _remote(url: str) -> bool:
    """Whether ``url`` points at another host (``http(s)://`` or protocol-relative ``//``)."""
    parsed = urlparse(url.strip())
    return parsed.scheme in ("http", "https") or (not parsed.scheme and bool(parsed.netloc))


class _Assets(HTMLParser):
    """Collects the scripts and stylesheets a page loads."""

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        if tag == "script" and a.get("src"):
            self.urls.append(a["src"])
        elif tag == "link" and "stylesheet" in a.get("rel", "").split() and a.get("href"):
            self.urls.append(a["href"])


def remote_assets(html: str) -> list[str]:
    """The scripts and stylesheets of one HTML page that load from another host."""
    parser = _Assets()
    parser.feed(html)
    return [u for u in parser.urls if _remote(u)]


def test_the_checker_finds_cdn_scripts_and_stylesheets():
    page = """<html><head>
    <script src="_static/mathjax/tex-chtml.js"></script>
    <script async src="https://cdn.example.org/mathjax/tex-chtml.js"></script>
    <link rel="stylesheet" href="//fonts.example.org/css">
    <link rel="stylesheet" href="_static/furo.css">
    <link rel="canonical" href="https://example.org/page.html">
    </head><body><a href="https://example.org">a link is not a load</a></body></html>"""
    assert remote_assets(page) == ["https://cdn.example.org/mathjax/tex-chtml.js",
                                   "//fonts.example.org/css"]


def test_conf_loads_mathjax_from_the_site_itself():
    pytest.importorskip("sphinx", reason="the docs builder is the 'docs' extra: "
                                         "pip install -e '.[docs]'")
    conf = runpy.run_path(str(DOCS / "conf.py"))
    assert "sphinx-mathjax-offline" in conf["extensions"]
    assert conf["mathjax_path"] == "mathjax/tex-chtml.js" and not _remote(conf["mathjax_path"])
    spec = importlib.util.find_spec("sphinx-mathjax-offline")
    if spec is None or spec.origin is None:
        pytest.skip("sphinx-mathjax-offline is not installed: pip install -e '.[docs]'")
    shipped = Path(spec.origin).parent / "static" / conf["mathjax_path"]
    assert shipped.is_file() and shipped.stat().st_size > 100_000
    fonts = list((shipped.parent / "output" / "chtml" / "fonts" / "woff-v2").glob("*.woff"))
    assert len(fonts) >= 20  # the CHTML output's fonts ship too


@pytest.mark.skipif(not BUILT.is_dir(), reason="docs not built (make docs)")
def test_no_built_page_loads_a_script_stylesheet_or_font_from_another_host():
    pages = sorted(BUILT.rglob("*.html"))
    assert len(pages) > 10
    offenders = {str(p.relative_to(BUILT)): r for p in pages
                 if (r := remote_assets(p.read_text(encoding="utf-8", errors="replace")))}
    assert offenders == {}
    css = [p for p in (BUILT / "_static").rglob("*.css")]
    remote_css = {str(p.relative_to(BUILT)): u for p in css
                  for u in _CSS_URL.findall(p.read_text(encoding="utf-8", errors="replace"))
                  if _remote(u)}
    assert remote_css == {}
    assert (BUILT / "_static" / "mathjax" / "tex-chtml.js").is_file()
    theory = [p for p in pages if "mathjax/tex-chtml.js" in p.read_text(encoding="utf-8")]
    assert theory  # the pages with math load the bundled MathJax
