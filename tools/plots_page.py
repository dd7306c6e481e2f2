"""Write the DVC plots page's HTML template with Vega inlined (`make plots-page`), so that `dvc plots show` makes a
page that draws offline.

DVC's own page loads Vega, Vega-Lite and vega-embed from a CDN (its ``{scripts}`` placeholder), and is blank
without a network. `.dvc/config` names this template instead (``plots.html_template``): it has no ``{scripts}``
placeholder, so no CDN tag is written, and carries the three libraries, at the versions DVC's renderer asks the CDN
for, in its head. The libraries come from the npm registry's tarballs, each checked against its pinned digest.

Usage: ``python tools/plots_page.py DIR``, DIR holding the three tarballs of `BUNDLES` (``npm pack`` writes them).
"""

from __future__ import annotations

import hashlib
import io
import os
import sys
import tarfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / ".dvc" / "plots_page.html"

BUNDLES = (
    # (npm tarball, the file inside it, the tarball's sha256, the file's sha256)
    ("vega-5.20.2.tgz", "package/build/vega.min.js",
     "d77deab01d6104b1239228720721f93003e60797d2faced7ffdd759fa70f989d",
     "4794d0169cb1f3ebad8117fe98ba5bd652dd725905ec0384e832391dbccb03be"),
    ("vega-lite-5.2.0.tgz", "package/build/vega-lite.min.js",
     "f64ca4745f043447ac86b67dc9e9592ec2b85ac8b8dafc35faf970f142463e4b",
     "d73157451b3978015ab31dacd55ff90d986ab8663fc0abed50f97b3cd90002cb"),
    ("vega-embed-6.18.2.tgz", "package/build/vega-embed.min.js",
     "93aeee312e92077b0252ef026c0fe0ec8fa430c19825aeada6cd3a6804e68e1b",
     "1ba9826431ddc9805e815ad92acc811c819f2bfd32bda2a128b8c4b5070fab5e"),
)
"""In load order: vega-embed needs the other two."""

PLACEHOLDERS = ("{plot_divs}", "{scripts}", "{refresh_tag}")
"""What DVC's renderer replaces in a template (dvc_render.html.HTML); no library may contain one."""


def page(libraries: list[tuple[str, str]]) -> str:
    """The template: each ``(name, source)`` inlined in order in the head, then DVC's plots in the body."""
    for name, source in libraries:
        found = [p for p in (*PLACEHOLDERS, "</script") if p in source]
        if found:
            raise ValueError(f"{name}: contains {found[0]!r}, which would break the page")
    scripts = "\n".join(f"<!-- {name} (BSD-3-Clause, University of Washington Interactive Data Lab) -->\n"
                        f"<script>{source}</script>" for name, source in libraries)
    return ("<!DOCTYPE html>\n<html>\n<head>\n<meta charset=\"utf-8\">\n{refresh_tag}\n<title>catal-bench plots"
            "</title>\n<!-- Written by tools/plots_page.py (make plots-page): Vega inlined, so the page draws "
            f"offline. -->\n{scripts}\n<style>table {{ border-spacing: 15px; }}</style>\n</head>\n<body>\n"
            "{plot_divs}\n</body>\n</html>\n")


def library(directory: Path, tarball: str, member: str, tar_digest: str, file_digest: str) -> str:
    data = (directory / tarball).read_bytes()
    if hashlib.sha256(data).hexdigest() != tar_digest:
        raise ValueError(f"{directory / tarball}: sha256 is not the pinned {tar_digest}")
    with tarfile.open(fileobj=io.BytesIO(data)) as archive:
        source = archive.extractfile(member).read()
    if hashlib.sha256(source).hexdigest() != file_digest:
        raise ValueError(f"{directory / tarball}: {member}'s sha256 is not the pinned {file_digest}")
    return source.decode("utf-8")


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 2
    directory = Path(argv[0])
    libraries = [(member.rsplit("/", 1)[1], library(directory, tarball, member, tar_digest, file_digest))
                 for tarball, member, tar_digest, file_digest in BUNDLES]
    partial = PAGE.with_suffix(".html.partial")
    partial.write_text(page(libraries), encoding="utf-8")
    os.replace(partial, PAGE)
    print(PAGE)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
