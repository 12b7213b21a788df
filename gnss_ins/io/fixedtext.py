"""Rows of numbers as text in one vectorised pass, the same characters as Python's ``%``.

The text exports write tens of thousands of rows of fixed-point numbers (a TUM file of an
hour at 10 Hz is 36 000 rows of 9 numbers); Python formats them at ~0.25 µs a number, most
of an export's time. :func:`format_rows` builds the same text with numpy: each number's
digits are computed for a whole column at once (integer division by 10), every column is a
block of characters right-aligned in its widest row, and the characters that belong to a
row are picked out with a mask.

A fixed-point conversion ``%.Nf`` rounds the exact binary value of a float to N decimals,
half to even. Here the value is scaled by 10^N in floating point first, which can move it
across a rounding boundary only when it lies within the scaling's error (2^-50 of the value)
of a half: such a number (a few in a million) is rounded by Python itself; a column holding
a NaN, an infinity or more than 18 digits makes Python format the whole text. So the text
is always exactly ``"".join(row_format % row for row in rows)``.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

# The conversions understood: %d, %0Wd (zero-padded to W characters, sign included), %.Nf
_CONVERSION = re.compile(r"%(?:0(\d+))?d|%\.(\d+)f")
_MAX_DIGITS = 18  # every integer part below 10^18 fits an int64 with room to spare
_MAX_DECIMALS = 15
_TIE_SLACK = 2.0**-50  # the scaling's relative error, with a factor 8 to spare
_POW10 = 10 ** np.arange(1, _MAX_DIGITS + 1, dtype=np.int64)  # 10 .. 10^18

Block = tuple[NDArray[np.uint8], NDArray[np.bool_]]  # characters (w, n), which are shown


def format_rows(row_format: str, columns: Sequence[NDArray[np.generic]]) -> str:
    """``"".join(row_format % row for row in zip(*columns))``, vectorised.

    Args:
        row_format: literal text and the conversions ``%d``, ``%0Wd`` (integer columns)
            and ``%.Nf`` (float columns), one per column, usually ending in a newline.
        columns: one array per conversion, all of the same length.

    Raises:
        ValueError: another conversion (or a ``%`` in the literal text), or the columns do
            not match the conversions in number, length or kind (an integer column for
            ``%d``).
    """
    literals: list[str] = []
    specs: list[tuple[bool, int]] = []  # (integer, zero-pad width or decimals)
    at = 0
    for m in _CONVERSION.finditer(row_format):
        literals.append(row_format[at : m.start()])
        specs.append((m.group(2) is None, int(m.group(1) or m.group(2) or 0)))
        at = m.end()
    literals.append(row_format[at:])
    if any("%" in lit for lit in literals):
        raise ValueError(f"row format {row_format!r}: only %d, %0Wd and %.Nf are understood")
    if len(columns) != len(specs):
        raise ValueError(
            f"row format {row_format!r} has {len(specs)} conversions, given {len(columns)} columns"
        )
    n = len(columns[0]) if columns else 0
    if any(len(c) != n for c in columns):
        raise ValueError(f"columns of {sorted({len(c) for c in columns})} rows: one length")
    blocks: list[Block] = []
    for k, lit in enumerate(literals):
        if lit:
            chars = np.frombuffer(lit.encode("utf-8"), dtype=np.uint8)
            blocks.append((np.tile(chars[:, None], (1, n)), np.ones((len(chars), n), bool)))
        if k == len(specs):
            break
        integer, width = specs[k]
        col = np.asarray(columns[k])
        if integer and not np.issubdtype(col.dtype, np.integer):
            raise ValueError(f"column {k} for %d holds {col.dtype}, not integers")
        block = _int_block(col, width) if integer else _fixed_block(col, width)
        if block is None:  # a value the fast path cannot promise to format exactly
            rows = zip(*(np.asarray(c).tolist() for c in columns), strict=True)
            return "".join([row_format % row for row in rows])
        blocks.append(block)
    if not blocks or n == 0:
        return ""
    chars = np.concatenate([b[0] for b in blocks]).T  # (n, width of a row)
    shown = np.concatenate([b[1] for b in blocks]).T
    return chars[shown].tobytes().decode("utf-8")


def _int_block(col: NDArray[np.generic], width: int) -> Block | None:
    v = col.astype(np.int64)
    if v.size and int(np.abs(v).max(initial=0)) >= 10**_MAX_DIGITS:
        return None
    neg = v < 0
    return _digits(np.abs(v), np.zeros_like(v), 0, neg, width)


def _fixed_block(col: NDArray[np.generic], decimals: int) -> Block | None:
    x = col.astype(np.float64)
    if decimals > _MAX_DECIMALS or not np.isfinite(x).all():
        return None
    scaled = x * 10.0**decimals
    if np.abs(scaled).max(initial=0.0) >= 10.0**_MAX_DIGITS:
        return None
    whole = np.abs(np.rint(scaled)).astype(np.int64)
    near_half = np.abs(scaled - np.floor(scaled) - 0.5) <= np.abs(scaled) * _TIE_SLACK
    for i in np.flatnonzero(near_half).tolist():  # rare: rounded by Python, exactly
        whole[i] = int(f"{abs(x[i]):.{decimals}f}".replace(".", ""))
    ip, fp = np.divmod(whole, np.int64(10) ** decimals)
    return _digits(ip, fp, decimals, np.signbit(x), 0)


def _digits(
    ip: NDArray[np.int64], fp: NDArray[np.int64], decimals: int, neg: NDArray[np.bool_], pad: int
) -> Block:
    """The characters of [-]ip[.fp] per row, right-aligned, as (width, n) blocks: ``decimals``
    fraction digits, the integer part's digits (at least one; zero-padded so the whole is
    ``pad`` wide)."""
    n = len(ip)
    shown_digits = np.searchsorted(_POW10, ip, side="right") + 1
    shown_digits = np.maximum(shown_digits, pad - neg.astype(np.int64))
    int_w = int(shown_digits.max(initial=1))
    tail = decimals + 1 if decimals else 0  # ".ddd"
    w = int(neg.any()) + int_w + tail
    chars = np.zeros((w, n), dtype=np.uint8)
    shown = np.zeros((w, n), dtype=bool)
    q = fp
    for j in range(decimals):
        q, d = np.divmod(q, 10)
        chars[w - 1 - j] = d
    if decimals:
        shown[w - tail :] = True
    last = w - tail - 1  # the integer part's last digit
    q = ip
    for j in range(int_w):
        q, d = np.divmod(q, 10)
        chars[last - j] = d
        shown[last - j] = j < shown_digits
    chars += 48  # the digits' characters
    if decimals:
        chars[w - tail] = ord(".")
    rows = np.flatnonzero(neg)
    at = last - shown_digits[rows]
    chars[at, rows] = ord("-")
    shown[at, rows] = True
    return chars, shown
