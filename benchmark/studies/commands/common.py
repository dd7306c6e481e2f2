"""What the studies' commands share: their tables' cells and the profile they are measured around."""

from __future__ import annotations

import argparse

from benchmark.pipeline.commands.common import DEFAULT_PARAMS, text_value


def cell_text(value: object) -> str:
    """A table cell as the studies print it: floats to 3 significant digits."""
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def with_pilot_profile(sub: argparse.ArgumentParser, what: str) -> None:
    """``--params`` and ``--profile`` of a command measured around a profile: mini unless named (not the params
    file's selected profile, which is smoke)."""
    sub.add_argument("--params", type=text_value, default=DEFAULT_PARAMS, help="params file (default: %(default)s)")
    sub.add_argument("--profile", type=text_value, default="mini", help=f"{what} (default: %(default)s)")
