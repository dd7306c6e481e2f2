"""The offline plots page (`make plots-page`, tools/plots_page.py): the committed template carries exactly the
pinned Vega libraries, DVC's renderer fills it with the plots without adding a CDN script, and the inlined
libraries, run with no network, draw the project's plot template."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import re
import shutil
import subprocess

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


NODE_DRAW = """
const fs = require('fs'), vm = require('vm');
// Each library as the page's <script> runs it: a browser-style global, not a CommonJS module.
for (const file of process.argv.slice(2, 5)) vm.runInThisContext(fs.readFileSync(file, 'utf8'));
const spec = JSON.parse(fs.readFileSync(process.argv[5], 'utf8'));
new vega.View(vega.parse(vegaLite.compile(spec).spec), {renderer: 'none'}).toSVG()
  .then(svg => console.log(JSON.stringify({embed: typeof vegaEmbed, marks: (svg.match(/<path/g) || []).length})));
"""


@pytest.mark.skipif(shutil.which("node") is None, reason="needs Node.js to run the page's scripts")
def test_the_inlined_libraries_draw_the_projects_plot_template_offline(tmp_path):
    text = plots_page.PAGE.read_text(encoding="utf-8")
    files = []
    for index, source in enumerate(re.findall(r"<script>(.*?)</script>", text, flags=re.DOTALL)):
        files.append(tmp_path / f"library{index}.js")
        files[-1].write_text(source, encoding="utf-8")
    rows = [{"step": step, "rev": "workspace", "mean return": value} for step, value in ((500, 1.0), (1000, 2.0))]
    spec = VegaRenderer(rows, "curve", template="methods", template_dir=str(REPO / ".dvc" / "plots"), x="step",
                        y="mean return").get_filled_template()
    (tmp_path / "spec.json").write_text(json.dumps(spec), encoding="utf-8")
    (tmp_path / "draw.js").write_text(NODE_DRAW, encoding="utf-8")
    out = subprocess.run(["node", str(tmp_path / "draw.js"), *map(str, files), str(tmp_path / "spec.json")],
                         capture_output=True, text=True, timeout=60, check=True)
    drawn = json.loads(out.stdout)
    assert drawn["embed"] == "function" and drawn["marks"] > 10, drawn
