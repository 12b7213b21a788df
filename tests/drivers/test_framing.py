"""LineFramer: any chunking gives the same lines; every kind of bad bytes counted once."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from drivers.framing import FRAMING_KINDS, LineFramer, is_printable

VN = b"$VNYMR,-015.739,+000.672,-003.275,+00.3535,+00.1071,-00.1040,+00.107,+00.545,-09.926,+00.000383,+00.000857,+00.000568*6A"  # noqa: E501
GGA = b"$GPGGA,175943.000,4220.2261,N,07105.3687,W,2,05,2.0,10.5,M,-33.8,M,2.0,0000*70"


def feed_all(framer: LineFramer, *chunks: bytes) -> list[bytes]:
    out = []
    for c in chunks:
        out += [f.line for f in framer.feed(c)]
    return out


def dropped(framer: LineFramer) -> dict[str, int]:
    return {k: v for k, v in framer.counts.items() if v}


def test_clean_lines() -> None:
    f = LineFramer()
    assert feed_all(f, VN + b"\r\n" + GGA + b"\r\n") == [VN, GGA]
    assert dropped(f) == {}


def test_end_offsets_point_past_each_newline() -> None:
    f = LineFramer()
    f.feed(VN[:50])
    chunk = VN[50:] + b"\r\n" + GGA + b"\r\n" + b"$GP"
    framed = f.feed(chunk)
    assert [x.end for x in framed] == [len(VN) - 50 + 2, len(chunk) - 3]


@given(st.lists(st.integers(1, 300), min_size=1, max_size=40))
def test_any_chunking_gives_the_same_lines_and_counts(cuts: list[int]) -> None:
    stream = (
        b"5,+00.000568*6A\r\n"  # partial first line
        + VN
        + b"\r\n\x00\xff garbage\r\n"
        + b"$VNYMR,-015.7"  # truncated by the next '$'
        + GGA
        + b"\r\n\r\nnoise\r\n"
        + VN
        + b"\r\n"
    )
    whole = LineFramer()
    expect = feed_all(whole, stream)
    chunks, pos = [], 0
    for c in cuts:
        chunks.append(stream[pos : pos + c])
        pos += c
    chunks.append(stream[pos:])
    parts = LineFramer()
    assert feed_all(parts, *chunks) == expect == [VN, GGA, VN]
    assert parts.counts == whole.counts
    assert dropped(whole) == {"partial_first_line": 1, "binary": 1, "truncated": 1, "garbage": 1}


def test_partial_first_line_only_once_and_again_after_reset() -> None:
    f = LineFramer()
    assert feed_all(f, b"00383,+00.000857*6A\r\n", b"tail\r\n") == []
    assert dropped(f) == {"partial_first_line": 1, "garbage": 1}
    f.reset()
    assert feed_all(f, b"9,+00.1*00\r\n" + GGA + b"\r\n") == [GGA]
    assert f.counts["partial_first_line"] == 2


def test_first_line_that_starts_a_sentence_is_kept() -> None:
    f = LineFramer()
    assert feed_all(f, GGA + b"\r\n") == [GGA]
    assert dropped(f) == {}


def test_garbage_before_a_sentence_on_its_line() -> None:
    f = LineFramer()
    feed_all(f, GGA + b"\r\n")
    assert feed_all(f, b"}" + VN + b"\r\n") == [VN]  # the garbage prefix seen in qian-wil
    assert dropped(f) == {"garbage": 1}


def test_binary_inside_a_sentence_drops_it() -> None:
    f = LineFramer()
    assert feed_all(f, GGA + b"\r\n", b"$GPGGA,1\x00\x02*00\r\n") == [GGA]
    assert dropped(f) == {"binary": 1}


def test_two_cut_sentences_before_a_good_one() -> None:
    f = LineFramer()
    feed_all(f, GGA + b"\r\n")
    assert feed_all(f, b"$VNYMR,+1$VNY" + VN + b"\r\n") == [VN]
    assert dropped(f) == {"truncated": 2}


def test_flush_counts_the_unfinished_tail() -> None:
    f = LineFramer()
    feed_all(f, GGA + b"\r\n", VN[:40])
    f.flush()
    assert dropped(f) == {"truncated": 1}
    f.flush()  # nothing left: nothing more counted
    assert dropped(f) == {"truncated": 1}


def test_flush_of_garbage_tail_and_of_first_partial() -> None:
    f = LineFramer()
    feed_all(f, b"half a line")
    f.flush()
    assert dropped(f) == {"partial_first_line": 1}
    feed_all(f, GGA + b"\r\n", b"\xff\xfe")
    f.flush()
    assert dropped(f) == {"partial_first_line": 1, "binary": 1}


def test_overlong_without_newline_counted_once_then_resync() -> None:
    f = LineFramer(max_line_bytes=200)
    feed_all(f, GGA + b"\r\n")
    assert feed_all(f, b"\xaa" * 150, b"\xbb" * 150, b"\xcc" * 400) == []
    assert dropped(f) == {"overlong": 1}
    assert feed_all(f, b"more junk\r\n" + GGA + b"\r\n") == [GGA]  # the run ends at the newline
    assert dropped(f) == {"overlong": 1}


def test_overlong_run_keeps_a_sentence_starting_at_its_end() -> None:
    f = LineFramer(max_line_bytes=200)
    feed_all(f, GGA + b"\r\n")
    assert feed_all(f, b"x" * 250 + GGA[:30], GGA[30:] + b"\r\n") == [GGA]
    assert dropped(f) == {"overlong": 1}


def test_overlong_complete_line() -> None:
    f = LineFramer(max_line_bytes=200)
    assert feed_all(f, GGA + b"\r\n", b"$VNYMR," + b"1" * 300 + b"*00\r\n", GGA + b"\r\n") == [
        GGA,
        GGA,
    ]
    assert dropped(f) == {"overlong": 1}


def test_blank_lines_and_bare_newlines_are_not_counted() -> None:
    f = LineFramer()
    assert feed_all(f, b"\r\n\n\r\n" + GGA + b"\n\n") == [GGA]  # LF-only endings work too
    assert dropped(f) == {}


def test_counts_have_fixed_keys() -> None:
    assert tuple(LineFramer().counts) == FRAMING_KINDS


def test_max_line_bytes_must_be_sensible() -> None:
    with pytest.raises(ValueError, match=r"at least 16, got 4"):
        LineFramer(max_line_bytes=4)


def test_is_printable() -> None:
    assert is_printable(GGA) and not is_printable(b"a\tb") and not is_printable(b"\x80")
