"""How the analysis writes a frame as CSV text: one format for every table the stages write (`frame_csv`).

Fixed formats make the same inputs give the same bytes: floats as `FLOAT_FORMAT`, NaN as `NAN_TEXT`, no index,
"\\n" line ends. It lives apart from the statistics so that every stage that writes a frame (statistics,
disentanglement, inference, identifiability, the studies) uses it without importing them.
(`benchmark.common.io.csv_text` is the other writer: rows of values, floats as ``repr``, for the runs' files.)
"""

from __future__ import annotations

import io

import pandas as pd

FLOAT_FORMAT = "%.6g"
"""CSV float format: six significant digits, enough for any reported number and immune to last-bit noise."""
NAN_TEXT = "nan"


def frame_csv(frame: pd.DataFrame) -> str:
    """A frame as CSV text, deterministically: no index, "\\n" line ends, floats as `FLOAT_FORMAT`, NaN as
    ``nan`` (which pandas reads back as NaN)."""
    buffer = io.StringIO()
    frame.to_csv(buffer, index=False, float_format=FLOAT_FORMAT, na_rep=NAN_TEXT, lineterminator="\n")
    return buffer.getvalue()
