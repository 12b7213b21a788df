"""The batch ``$VNYMR`` parser and unwrapper give exactly what the one-line functions give."""

from __future__ import annotations

import numpy as np
import pytest

from gnss_ins.io import lines as lines_module
from gnss_ins.io.lines import (
    LineStatus,
    format_vnymr,
    parse_vnymr,
    parse_vnymr_many,
    unwrap_raw,
    unwrap_raw_many,
    with_checksum,
)

GOOD = format_vnymr((10.5, -1.25, 0.5), (0.2, -0.1, 0.4), (0.1, 0.2, -9.8), (0.01, 0.0, -0.02))
BODY = GOOD[1:-3]

LINES = [
    GOOD,
    GOOD.lower(),  # checksum digits in lower case: still two hex digits
    f"  {GOOD}\r\n",
    GOOD[:-2] + "00",  # bad checksum
    GOOD[:-3],  # no checksum
    GOOD[:-2] + "XX",
    GOOD[:-2] + "+1",  # int("+1", 16) is 1
    GOOD[:-2] + "-1",
    GOOD[:-2] + "G1",
    GOOD + "*00",
    "$" + GOOD,
    "",
    "   ",
    "$VNYMR",
    with_checksum(BODY + ",1.0"),  # 14 fields
    with_checksum(BODY.replace("+010.500", "nan")),
    with_checksum(BODY.replace("+010.500", "1e999")),
    with_checksum(BODY.replace("+010.500", "1_0")),  # float() accepts underscores
    with_checksum(BODY.replace("+010.500", "abc")),
    with_checksum(BODY.replace("+010.500", " 7 ")),
    with_checksum(BODY.replace("VNYMR", "VNYPR")),
    with_checksum("GPGGA,1,2"),
    GOOD.replace("+010.500", "+010.5é0"),
    f"{GOOD[:-2]}{0xFFFF:04X}",  # a CRC-16 that fails
]


def _reference(lines: list[str]) -> tuple[np.ndarray, list[LineStatus]]:
    values = np.full((len(lines), 12), np.nan)
    statuses = []
    for i, line in enumerate(lines):
        parsed, status = parse_vnymr(line)
        statuses.append(status)
        if parsed is not None and status.usable:
            values[i] = (
                parsed.yaw_deg,
                parsed.pitch_deg,
                parsed.roll_deg,
                *parsed.mag_gauss,
                *parsed.accel_mps2,
                *parsed.gyro_radps,
            )
    return values, statuses


def test_batch_equals_line_by_line() -> None:
    for lines in (LINES, LINES[::-1], [GOOD] * 5, [LINES[17]] * 3 + [GOOD], [*LINES[15:17], GOOD]):
        values, statuses = parse_vnymr_many(lines)
        ref_values, ref_statuses = _reference(lines)
        assert statuses == ref_statuses
        assert np.array_equal(values, ref_values, equal_nan=True)
    assert set(parse_vnymr_many(LINES)[1]) >= {
        LineStatus.OK,
        LineStatus.BAD_CHECKSUM,
        LineStatus.NO_CHECKSUM,
        LineStatus.MALFORMED,
        LineStatus.WRONG_TYPE,
        LineStatus.EMPTY,
    }


@pytest.mark.parametrize("block", [1, 2, 5])
def test_blocks_equal_line_by_line(monkeypatch: pytest.MonkeyPatch, block: int) -> None:
    """Parsed a block at a time (a non-number in one block sends only that block through
    the line parser), the result is the same."""
    monkeypatch.setattr(lines_module, "VNYMR_BLOCK", block)
    lines = [GOOD] * 4 + LINES + [GOOD] * 3
    values, statuses = parse_vnymr_many(lines)
    ref_values, ref_statuses = _reference(lines)
    assert statuses == ref_statuses
    assert np.array_equal(values, ref_values, equal_nan=True)


def test_empty_batch() -> None:
    values, statuses = parse_vnymr_many([])
    assert values.shape == (0, 12) and statuses == []


def test_unwrap_many_equals_unwrap() -> None:
    values: list[str | bytes] = [
        *LINES,
        f"b'{GOOD}\\r\\n'",
        repr(GOOD.split(",")),
        "[not a list",
        "b",
        GOOD.encode(),
        b"\xff$VN",
    ]
    assert unwrap_raw_many(values) == [unwrap_raw(v) for v in values]


def test_formatting_many_lines_gives_the_one_line_format() -> None:
    """format_vnymr_many: the same characters as format_vnymr row by row, at the fields'
    edges too (-0, values wider than the field, nan, inf), and each line parses back."""
    from gnss_ins.io.lines import format_vnymr_many

    rng = np.random.default_rng(4)
    cols = [rng.normal(0.0, s, (400, 3)) for s in (120.0, 0.5, 20.0, 2.0)]
    for c in cols:
        c[:3] = [[-0.0, 0.0, np.nan], [np.inf, -np.inf, 1e6], [-0.00049, 0.00051, -999.9996]]
    many = format_vnymr_many(*cols)
    one = [format_vnymr(*(tuple(c[i]) for c in cols)) for i in range(400)]
    assert many == one
    assert [parse_vnymr(line)[1] for line in many[3:6]] == [LineStatus.OK] * 3
    assert format_vnymr_many(*(np.zeros((0, 3)) for _ in range(4))) == []


def test_checksums_of_many_bodies_are_each_ones() -> None:
    from gnss_ins.io.lines import xor_checksum, xor_checksums

    bodies = [BODY, "", "GPGGA,1,2", "A", BODY.lower(), ",,,"]
    assert xor_checksums(bodies).tolist() == [xor_checksum(b) for b in bodies]
    assert xor_checksums([]).tolist() == []
