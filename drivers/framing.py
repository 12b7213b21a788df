"""Bytes to lines: where a device's raw byte stream becomes candidate sentences.

A serial port hands over bytes in chunks of any size, cut anywhere. :class:`LineFramer`
accepts such chunks and returns every complete line that holds a sentence (from ``$`` to
the line end, without the ``\\r\\n``). It never raises on bad bytes: everything that is not
a sentence is counted by kind and dropped.

Kinds (:data:`FRAMING_KINDS`):

* ``partial_first_line``: the bytes before the first line end after the port was opened
  (or reopened), when they do not start with ``$``: we joined the stream mid-line.
* ``truncated``: a sentence cut short, either by the start of another (a ``$`` before the
  line end: bytes were lost in between) or by the end of the stream (the device went away
  mid-line).
* ``binary``: bytes outside printable ASCII (line noise, a wrong baud rate, a binary
  protocol), either before a sentence or inside one.
* ``garbage``: printable text before a sentence's ``$``, or a whole line without one.
* ``overlong``: a line longer than ``max_line_bytes``, or as many bytes without a line
  end; the run is dropped up to the next sentence start or line end and counted once.

Blank lines (``\\r\\n\\r\\n``) carry nothing and are not counted. Checksums and fields are
checked later, by the sentence parsers (:mod:`gnss_ins.io.lines`), which count their own kinds.
"""

from __future__ import annotations

from dataclasses import dataclass

FRAMING_KINDS = ("partial_first_line", "truncated", "binary", "garbage", "overlong")
MAX_LINE_BYTES = 512
"""Longest line accepted: NMEA allows 82 characters, a ``$VNYMR`` line has 122 with CRLF."""

_PRINTABLE = bytes(range(0x20, 0x7F))


def is_printable(data: bytes) -> bool:
    """True when every byte is printable ASCII (0x20-0x7E)."""
    return not data.translate(None, _PRINTABLE)


@dataclass(frozen=True, slots=True)
class FramedLine:
    """One candidate sentence and where it ended.

    Attributes:
        line: the bytes from ``$`` up to the line end, without ``\\r\\n``; printable ASCII.
        end: offset, in the chunk that completed the line, just past its ``\\n`` (the bytes
            after it arrived later: see :class:`drivers.timing.LineStamper`).
    """

    line: bytes
    end: int


class LineFramer:
    """Split a byte stream, fed in arbitrary chunks, into sentences; count what is not one."""

    def __init__(self, max_line_bytes: int = MAX_LINE_BYTES) -> None:
        if max_line_bytes < 16:
            raise ValueError(f"max_line_bytes must be at least 16, got {max_line_bytes}")
        self.max_line_bytes = max_line_bytes
        self.counts: dict[str, int] = dict.fromkeys(FRAMING_KINDS, 0)
        """Dropped pieces per kind (keys fixed: safe to copy from another thread)."""
        self._buf = bytearray()
        self._first = True
        self._discarding = False

    def feed(self, chunk: bytes) -> list[FramedLine]:
        """The sentences completed by ``chunk`` (possibly none), in stream order."""
        out: list[FramedLine] = []
        before = len(self._buf)
        buf = self._buf
        buf += chunk
        pos = 0
        while (nl := buf.find(b"\n", pos)) >= 0:
            self._segment(bytes(buf[pos:nl]), nl + 1 - before, out)
            pos = nl + 1
        if pos:
            del buf[:pos]
        if len(buf) > self.max_line_bytes:
            self._overflow()
        return out

    def flush(self) -> None:
        """End of stream (device lost or closed): count the unfinished tail and reset."""
        tail = bytes(self._buf)
        if tail and not self._discarding:
            self._count_junk(tail, self._first)
        self.reset()

    def reset(self) -> None:
        """Forget buffered bytes without counting them (a port was just (re)opened)."""
        self._buf.clear()
        self._first = True
        self._discarding = False

    def _segment(self, seg: bytes, end: int, out: list[FramedLine]) -> None:
        if seg.endswith(b"\r"):
            seg = seg[:-1]
        first, self._first = self._first, False
        discarding, self._discarding = self._discarding, False
        if not seg:
            return
        if len(seg) > self.max_line_bytes:
            if not discarding:
                self.counts["overlong"] += 1
            return
        start = seg.rfind(b"$")
        junk, sentence = (seg, b"") if start < 0 else (seg[:start], seg[start:])
        if junk and not discarding:
            self._count_junk(junk, first)
        if sentence:
            if is_printable(sentence):
                out.append(FramedLine(sentence, end))
            else:
                self.counts["binary"] += 1

    def _count_junk(self, junk: bytes, first: bool) -> None:
        """Count the pieces of ``junk``: text before a ``$``, and each ``$...`` fragment."""
        head, *fragments = junk.split(b"$")
        if head:
            if first:
                self.counts["partial_first_line"] += 1
            else:
                self.counts["garbage" if is_printable(head) else "binary"] += 1
        for piece in fragments:
            # A "$..." fragment followed by another '$', or by the end of the stream, is a
            # sentence that lost its end.
            self.counts["truncated" if is_printable(piece) else "binary"] += 1

    def _overflow(self) -> None:
        buf = self._buf
        if not self._discarding:
            self.counts["overlong"] += 1
        self._first = False
        restart = buf.rfind(b"$", 1)
        if restart > 0 and len(buf) - restart <= self.max_line_bytes // 2:
            del buf[:restart]  # a sentence may be starting: keep it, the run before is dropped
            self._discarding = False
        else:
            buf.clear()
            self._discarding = True
