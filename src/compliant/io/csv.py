"""CSV output of numeric tables: fast, streamed, and never ``nan`` or ``inf``.

A value that is not a finite number (a diverged grid point's final force, a
quantity that does not exist) is written as an empty field, the CSV form of
JSON's ``null`` (docs/conventions.md, "Output files"). Numbers are written
with ten significant digits (``%.10g``), booleans as ``1``/``0``.

The formatting is one ``%`` operation per block of rows rather than
``numpy.savetxt``'s Python call per row: writing the largest map a sweep
accepts costs less than computing it (``benchmarks/bench_csv.py``).
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

#: Rows formatted per block (bounds the memory of the text being built).
BLOCK = 50_000

_NON_FINITE = re.compile(r"(^|,)-?(?:nan|inf)(?=,|$)", re.MULTILINE)


def _blocks(table: np.ndarray) -> Iterator[str]:
    a = np.asarray(table, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    n, m = a.shape
    row = ",".join(["%.10g"] * m)
    for start in range(0, n, BLOCK):
        block = a[start : start + BLOCK]
        text = "\n".join([row] * len(block)) % tuple(block.ravel().tolist()) + "\n"
        if not np.isfinite(block).all():
            text = _NON_FINITE.sub(r"\1", text)
        yield text


def csv_text(header: Sequence[str], table: np.ndarray) -> str:
    """The whole CSV as one string: a header line, then one line per row of ``table``."""
    return ",".join(header) + "\n" + "".join(_blocks(table))


def write_csv(path: str | Path, header: Sequence[str], table: np.ndarray) -> None:
    """Stream the CSV of ``table`` to ``path`` block by block."""
    with open(path, "w", encoding="utf-8") as f:
        f.write(",".join(header) + "\n")
        for text in _blocks(table):
            f.write(text)
