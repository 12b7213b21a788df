"""Decode all messages of one connection at once: a columnar twin of rosbags' deserializers.

rosbags turns one serialized message into one Python object. For the sensor streams (40 Hz
IMU and magnetometer for an hour is half a million messages) that per-message work is most
of the reading time. This module walks a message **type** once and every message of a
connection together: it keeps one read offset per message in an integer array, so a field
is read for all messages with one numpy gather, whatever the strings before it hold.

It follows rosbags' wire rules exactly (``rosbags.serde.ros1`` and ``rosbags.serde.cdr``):

* ROS1: little endian, no padding; a string is a ``uint32`` length and that many UTF-8
  bytes; the message must end exactly at the last field.
* CDR (ROS2): a 4-byte encapsulation header (only little endian, ``00 01``, is decoded
  here); every primitive is aligned to its own size relative to the byte after the header;
  a string's length counts its NUL terminator; up to 3 padding bytes may follow the last
  field.

Whatever it cannot prove to decode exactly as rosbags would (big-endian CDR, arrays of
strings or messages, sequences of non-primitives, ``float128``, a bound exceeded, a string
that is not UTF-8 or lacks its terminator, a size mismatch) raises :class:`FastPathError`,
and the caller deserializes those messages one at a time with rosbags instead: the
decoded values are then the same either way.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rosbags.interfaces import Nodetype

Int64Array = NDArray[np.int64]
Column = NDArray[Any] | list[str]

_DTYPES: dict[str, np.dtype[Any]] = {
    "bool": np.dtype("<u1"),
    "byte": np.dtype("<u1"),
    "char": np.dtype("<u1"),
    "int8": np.dtype("<i1"),
    "uint8": np.dtype("<u1"),
    "int16": np.dtype("<i2"),
    "uint16": np.dtype("<u2"),
    "int32": np.dtype("<i4"),
    "uint32": np.dtype("<u4"),
    "int64": np.dtype("<i8"),
    "uint64": np.dtype("<u8"),
    "float32": np.dtype("<f4"),
    "float64": np.dtype("<f8"),
}
_U32 = np.dtype("<u4")
_EMPTY_MARKER = "structure_needs_at_least_one_member"  # rosbags' stand-in for empty messages
_CDR_LE = b"\x00\x01"


class FastPathError(Exception):
    """Not an error of the input: it cannot take a fast path; use the reference path."""


@dataclass
class MessageBatch:
    """The serialized messages of one connection, as slices of one buffer.

    ``data`` holds the bytes; message ``i`` is ``data[start[i]:start[i] + length[i]]``.
    """

    data: bytes
    start: Int64Array
    length: Int64Array
    view: NDArray[np.uint8] = field(init=False, repr=False)  # ``data`` without a copy

    def __post_init__(self) -> None:
        self.view = np.frombuffer(self.data, dtype=np.uint8)

    @classmethod
    def from_messages(cls, messages: list[bytes]) -> MessageBatch:
        """A batch of separately held messages (rosbags' ``messages()`` yields those)."""
        length = np.fromiter((len(m) for m in messages), dtype=np.int64, count=len(messages))
        start = np.zeros(len(messages), dtype=np.int64)
        if len(messages) > 1:
            np.cumsum(length[:-1], out=start[1:])
        return cls(b"".join(messages), start, length)

    def message(self, i: int) -> bytes:
        """Message ``i`` as bytes (for rosbags' one-at-a-time deserializers)."""
        s = int(self.start[i])
        return self.data[s : s + int(self.length[i])]


def rows(view: NDArray[np.uint8], pos: Int64Array, width: int) -> NDArray[np.uint8]:
    """The ``width`` bytes starting at each offset ``pos`` of ``view``, one row each."""
    windows = np.lib.stride_tricks.sliding_window_view(view, width)  # no copy
    out: NDArray[np.uint8] = windows[pos]
    return out


def take(view: NDArray[np.uint8], pos: Int64Array, dtype: np.dtype[Any]) -> NDArray[Any]:
    """The value of ``dtype`` starting at each byte offset ``pos`` of ``view``."""
    if dtype.itemsize == 1:
        return view[pos].view(dtype)
    out: NDArray[Any] = rows(view, pos, dtype.itemsize).view(dtype).reshape(-1)
    return out


def _decode(data: bytes, view: NDArray[np.uint8], begin: Int64Array, end: Int64Array) -> list[str]:
    """``data[b:e].decode()`` for each range (UTF-8, strict), at once when all are ASCII."""
    width = int(end[0] - begin[0]) if len(begin) else 0
    if width > 0 and np.all(end - begin == width):
        block = rows(view, begin, width)
        if int(block.max()) < 0x80:  # ASCII: UTF-8 decoding is byte for byte
            text = block.tobytes().decode("ascii")
            return [text[i : i + width] for i in range(0, len(text), width)]
    try:
        return [data[b:e].decode() for b, e in zip(begin.tolist(), end.tolist(), strict=True)]
    except UnicodeDecodeError:
        raise FastPathError("a string that is not UTF-8") from None


class _Walk:
    """One pass over a message type, carrying one read offset per message."""

    def __init__(
        self,
        defs: dict[str, Any],
        batch: MessageBatch,
        cdr: bool,
        want: Collection[str],
        max_sequence: int,
    ) -> None:
        self.defs = defs
        self.batch = batch
        self.cdr = cdr
        self.want = set(want)
        self.max_sequence = max_sequence
        header = 4 if cdr else 0
        self.base = batch.start + header  # offsets are relative to the payload start
        self.limit = batch.length - header  # payload size of each message
        self.rel = np.zeros(len(batch.start), dtype=np.int64)
        self.out: dict[str, Column] = {}

    def _align(self, size: int) -> None:
        if self.cdr and size > 1:
            self.rel = (self.rel + (size - 1)) & -size

    def _need(self, size: int | Int64Array) -> None:
        if np.any(self.rel + size > self.limit):
            raise FastPathError("a field runs past the end of its message")

    def _read(self, dtype: np.dtype[Any]) -> NDArray[Any]:
        self._align(dtype.itemsize)
        self._need(dtype.itemsize)
        value = take(self.batch.view, self.base + self.rel, dtype)
        self.rel = self.rel + dtype.itemsize
        return value

    def _string(self, path: str) -> None:
        length = self._read(_U32).astype(np.int64)
        if self.cdr and np.any(length < 1):
            raise FastPathError("a CDR string without its terminator")
        self._need(length)
        begin = self.base + self.rel
        end = begin + length
        if self.cdr:
            if np.any(self.batch.view[end - 1] != 0):
                raise FastPathError("a CDR string without its terminator")
            end = end - 1
        text = _decode(self.batch.data, self.batch.view, begin, end)
        if path in self.want:
            self.out[path] = text
        self.rel = self.rel + length

    def _base(self, path: str, typename: str) -> None:
        if typename == "string":
            self._string(path)
            return
        dtype = _DTYPES.get(typename)
        if dtype is None:
            raise FastPathError(f"base type {typename}")
        if path in self.want:
            self.out[path] = self._read(dtype)
        else:
            self._align(dtype.itemsize)
            self._need(dtype.itemsize)
            self.rel = self.rel + dtype.itemsize

    def _skip_primitives(self, typename: str, count: int | Int64Array) -> None:
        dtype = _DTYPES.get(typename)
        if dtype is None:
            raise FastPathError(f"array of {typename}")
        size = dtype.itemsize * count
        if isinstance(count, int):
            self._align(dtype.itemsize)
        elif self.cdr and dtype.itemsize > 1:  # rosbags aligns a sequence only when not empty
            aligned = (self.rel + (dtype.itemsize - 1)) & -dtype.itemsize
            self.rel = np.where(count > 0, aligned, self.rel)
        self._need(size)
        self.rel = self.rel + size

    def message(self, msgtype: str, prefix: str) -> None:
        for name, (node, detail) in self.defs[msgtype][1]:
            path = f"{prefix}{name}"
            if name == _EMPTY_MARKER:
                if self.cdr:
                    self._base(path, "uint8")
                continue
            if node == Nodetype.NAME:
                self.message(detail, path + ".")
            elif node == Nodetype.BASE:
                self._base(path, detail[0])
            elif node == Nodetype.ARRAY:
                (sub_node, sub_detail), count = detail
                if sub_node != Nodetype.BASE or sub_detail[0] == "string":
                    raise FastPathError("an array of strings or messages")
                self._skip_primitives(sub_detail[0], int(count))
            else:
                sub_node, sub_detail = detail[0]
                if sub_node != Nodetype.BASE or sub_detail[0] == "string":
                    raise FastPathError("a sequence of strings or messages")
                size = self._read(_U32).astype(np.int64)
                if np.any(size > self.max_sequence):
                    raise FastPathError("a sequence longer than rosbags accepts")
                self._skip_primitives(sub_detail[0], size)

    def finish(self) -> None:
        spare = self.limit - self.rel
        if np.any(spare < 0) or np.any(spare > (3 if self.cdr else 0)):
            raise FastPathError("messages are longer than their type")


def decode_columns(
    defs: dict[str, Any],
    msgtype: str,
    batch: MessageBatch,
    *,
    cdr: bool,
    want: Collection[str],
    max_sequence: int,
) -> dict[str, Column]:
    """Decode the fields ``want`` (dotted paths such as ``header.stamp.sec``) of a batch.

    Args:
        defs: rosbags field definitions (``typestore.fielddefs``).
        msgtype: the type of every message in the batch.
        batch: the serialized messages.
        cdr: True for ROS2 CDR messages, False for ROS1.
        want: the primitive or string fields to return.
        max_sequence: rosbags' ``typestore.max_sequence_length``.

    Returns:
        ``{path: column}``: a numpy array of the field's wire type, or a list of ``str``.

    Raises:
        FastPathError: the batch must be deserialized message by message.
    """
    if len(batch.start) == 0:
        raise FastPathError("no messages")
    if cdr:
        if np.any(batch.length < 4):
            raise FastPathError("a CDR message shorter than its header")
        view = batch.view
        if np.any(view[batch.start] != _CDR_LE[0]) or np.any(view[batch.start + 1] != _CDR_LE[1]):
            raise FastPathError("not little-endian CDR")
    walk = _Walk(defs, batch, cdr, want, max_sequence)
    walk.message(msgtype, "")
    walk.finish()
    missing = set(want) - set(walk.out)
    if missing:
        raise FastPathError(f"no primitive or string field {sorted(missing)}")
    return walk.out
