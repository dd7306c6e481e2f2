"""The offline plots page (`make plots-page`, tools/plots_page.py): the committed template carries exactly the
pinned Vega libraries, and DVC's renderer fills it with the plots without adding a CDN script."""

from __future__ import annotations

import hashlib
import importlib.util
import re

import pytest
from dvc_render import VegaRenderer, render_html
from repo_paths import REPO

spec = importlib.util.spec_from_file_location("plots_page", REPO / "tools" / "plots_page.py")
plots_page = importlib.util.module_from_spec(spec)
spec.loader.exec_module(plots_page)


def test_the_committed_page_inlines_the_pinned_libraries_in_load_order():
    text = plots_page.PAGE.read_text(encoding="utf-8")
    inlined = re.findall(r"<script>(.*?)</script>", text, flags=re.DOTALL)
    assert [hashlib.sha256(s.encode("utf-8")).hexdigest() for s in inlined] == [b[3] for b in plots_page.BUNDLES]
    assert "{plot_divs}" in text and "{scripts}" not in text
    assert str(plots_page.PAGE.relative_to(REPO / ".dvc")) in (REPO / ".dvc" / "config").read_text()


def test_dvc_fills_the_page_with_the_plots_and_no_cdn_script(tmp_path):
    renderer = VegaRenderer([{"step": 1, "return": 2.0}, {"step": 2, "return": 3.0}], "curve.csv",
                            x="step", y="return")
    render_html([renderer], tmp_path / "index.html", html_template=plots_page.PAGE)
    page = (tmp_path / "index.html").read_text(encoding="utf-8")
    assert "<script src" not in page and "cdn.jsdelivr" not in page
    assert "vegaEmbed('#" in page and '"return"' in page


def test_a_library_that_would_end_its_script_early_is_refused():
    with pytest.raises(ValueError, match="lib.js: contains '</script'"):
        plots_page.page([("lib.js", "var s = '</script>';")])
