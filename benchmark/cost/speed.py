"""The machine's speed, read as the CPU seconds of one fixed piece of work, so that a prediction can be set to the
speed a run actually had (docs/performance.md, "The machine's speed").

On a shared virtual machine a core's speed drifts: an earlier probe's fixed work took 0.15 to 0.32 CPU s within
one hour of mini's run, and two quiet measurements of the units 13 minutes apart differed 2x in their training steps. A
units file is a sample of that speed. `measure_units` reads the speed after every unit and records the median
with the units; ``python -m benchmark speed`` reads it now, or every few seconds beside a run into a trace; and
``cost --speed`` scales the prediction by the trace's median over the units' own.

The work mixes what the stages spend their time on, without torch (the ``cost`` command is light): a Python
loop (the interpreter's glue around every environment step and update), and elementwise float32 arithmetic on a
64 x 256 array in NumPy. No matrix product: NumPy's OpenBLAS spreads one over idle-spinning threads, whose CPU
seconds rose 20x (0.12 to 2.4 s) when the machine's other core was busy. It is timed in CPU seconds of this
process, like the units: another process's work on the machine slows it only through the shared core.
"""

from __future__ import annotations

import csv
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from benchmark.common.errors import ConfigError

READINGS_PER_VALUE = 3
"""Repetitions of the work per reading, of which the median is the reading: one repetition is about 0.1 CPU s,
and a scheduler tick lands on one of them now and then."""
TRACE_FIELDS = ("time", "cpu_s")


def _work() -> None:
    import numpy as np

    x = 0
    for i in range(600_000):
        x = (x + i * i) % 1_000_003
    rng = np.random.default_rng(0)
    a = rng.standard_normal((64, 256), dtype=np.float32)
    b = rng.standard_normal((64, 256), dtype=np.float32)
    for _ in range(1500):
        a = np.tanh(a * 0.9 + b)


def speed_reading() -> float:
    """CPU seconds of the fixed work (the median of `READINGS_PER_VALUE` repetitions): larger is slower."""
    times = []
    for _ in range(READINGS_PER_VALUE):
        start = time.process_time()
        _work()
        times.append(time.process_time() - start)
    return statistics.median(times)


def trace_speed(path: str | Path, every_s: float, count: int | None = None,
                reading: Callable[[], float] = speed_reading) -> None:
    """Append a reading to the CSV trace ``path`` every ``every_s`` seconds, ``count`` times (None: until killed).
    Each line is flushed as it is written, so a killed probe leaves every reading it took."""
    path = Path(path)
    fresh = not path.exists() or path.stat().st_size == 0
    with path.open("a", encoding="utf-8", newline="") as out:
        writer = csv.writer(out)
        if fresh:
            writer.writerow(TRACE_FIELDS)
        taken = 0
        while count is None or taken < count:
            writer.writerow([time.strftime("%Y-%m-%dT%H:%M:%S"), f"{reading():.4f}"])
            out.flush()
            taken += 1
            if count is None or taken < count:
                time.sleep(every_s)


def read_trace(path: str | Path) -> list[float]:
    """The readings of a speed trace, refused in one line if it is missing, has another header or a reading that
    is not a positive number."""
    source = str(path)
    try:
        with Path(path).open(encoding="utf-8", newline="") as handle:
            rows = list(csv.reader(handle))
    except OSError as exc:
        raise ConfigError("trace", f"cannot be read ({exc.__class__.__name__})", source=source) from None
    if not rows or tuple(rows[0]) != TRACE_FIELDS:
        raise ConfigError("header", "must be the speed trace's", got=rows[0] if rows else None,
                          allowed=[",".join(TRACE_FIELDS)], source=source)
    readings = []
    for number, row in enumerate(rows[1:], start=2):
        try:
            value = float(row[1])
        except (IndexError, ValueError):
            value = float("nan")
        if not value > 0:
            raise ConfigError("cpu_s", f"line {number} must be a positive number of seconds",
                              got=row[1] if len(row) > 1 else None, source=source)
        readings.append(value)
    if not readings:
        raise ConfigError("cpu_s", "the trace has no readings", source=source)
    return readings


def speed_ratio(readings: Sequence[float], units_speed_s: float | None, source: str) -> float:
    """How much slower the traced machine was than the units' (the medians' ratio), refused in one line when the
    units file has no speed of its own (measured before it was recorded)."""
    if not units_speed_s:
        raise ConfigError("machine.speed_s", "the units file has no speed reading: measure it again with "
                          "`python -m benchmark cost --measure` to scale it to a trace", source=source)
    return statistics.median(readings) / units_speed_s
