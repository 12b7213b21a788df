"""Read a ROS1 bag's connections and every message's raw bytes, with numpy, not per message.

rosbags' ``Reader`` builds one Python object per message while it reads the index, and
another while it reads the message; for an hour at 40 Hz that alone takes seconds. This
reader reads the same ROS1 v2.0 records (`format <http://wiki.ros.org/Bags/Format/2.0>`_)
and keeps the index as arrays:

* the bag header record gives the index position and the connection and chunk counts;
* at the index position: the connection records (topic, type, md5sum, definition), then
  the chunk info records;
* each chunk record (compression ``none`` or ``bz2``) is followed by one index data record
  per connection: ``count`` times (``uint32`` sec, ``uint32`` nsec, ``uint32`` offset);
* at each offset in the decompressed chunk, a message data record: header (``op``=2,
  ``conn``, ``time``), ``uint32`` size, payload.

The file is mapped, not read: the index is read first, then the chunks a run at a time
(:meth:`Ros1Bag.segments`, about ``SEGMENT_BYTES`` each), so a caller decodes each run's
messages and keeps only their columns (the 4-hour drive's 0.44 GB bag is never held whole).

It reproduces rosbags' results: topic and type names normalised the same way, each
connection's messages in rosbags' order (a stable sort of the index entries by time), and
every check rosbags makes (record ops, versions, sizes, each message's connection and time
against its index entry). Whatever it does not handle (lz4 chunks, encryption, an
unindexed or empty bag, a message record whose header differs in layout from the others of
its connection, or any damage) raises :class:`~gnss_ins.io.columnar.FastPathError`; the
caller then reads the bag with rosbags, which reports real damage.
"""

from __future__ import annotations

import bz2
import mmap
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from rosbags.typesys.msg import normalize_msgtype

from gnss_ins.io.columnar import FastPathError, MessageBatch, rows, take

Int64Array = NDArray[np.int64]
Data = bytes | mmap.mmap

_MAGIC = b"#ROSBAG V2.0\n"
_OP_MSGDATA = 2
_OP_BAGHEADER = 3
_OP_INDEXDATA = 4
_OP_CHUNK = 5
_OP_CHUNKINFO = 6
_OP_CONNECTION = 7
_INDEX_HEADER_SIZE = 47  # rosbags reads index data records only with this header size
_INDEX_ENTRY = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("offset", "<u4")])
_U32 = np.dtype("<u4")

SEGMENT_BYTES = 32 << 20
"""Decompressed chunk bytes held at once while reading (a run of whole chunks)."""


@dataclass(frozen=True)
class Ros1Connection:
    """One connection record, named as rosbags names it."""

    id: int
    topic: str
    msgtype: str
    msgdef: str
    md5sum: str


def _u32(data: Data, pos: int) -> int:
    if pos + 4 > len(data):
        raise FastPathError("truncated record")
    value: int = struct.unpack_from("<I", data, pos)[0]
    return value


def _fields(data: Data, pos: int) -> tuple[dict[str, bytes], dict[str, int], int]:
    """A header block at ``pos``: ``{name: value}``, ``{name: value offset}``, end."""
    size = _u32(data, pos)
    pos += 4
    end = pos + size
    if end > len(data):
        raise FastPathError("truncated record header")
    values: dict[str, bytes] = {}
    offsets: dict[str, int] = {}
    while pos < end:
        n = _u32(data, pos)
        pos += 4
        if pos + n > end:
            raise FastPathError("header field runs past its header")
        name, sep, value = data[pos : pos + n].partition(b"=")
        if not sep:
            raise FastPathError("header field without '='")
        try:
            key = name.decode()
        except UnicodeDecodeError:
            raise FastPathError("header field name is not UTF-8") from None
        values[key] = value
        offsets[key] = pos + len(name) + 1
        pos += n
    return values, offsets, end


def _record(data: Data, pos: int, op: int) -> tuple[dict[str, bytes], int, int]:
    """A record's header fields, and the offset and size of its data."""
    values, _, pos = _fields(data, pos)
    if values.get("op") != bytes([op]):
        raise FastPathError(f"expected a record of op {op}")
    size = _u32(data, pos)
    if pos + 4 + size > len(data):
        raise FastPathError("truncated record data")
    return values, pos + 4, size


def _int(values: dict[str, bytes], name: str, fmt: str) -> int:
    raw = values.get(name)
    if raw is None or len(raw) < struct.calcsize(fmt):
        raise FastPathError(f"record field {name} missing")
    value: int = struct.unpack_from(fmt, raw)[0]
    return value


def _text(values: dict[str, bytes], name: str) -> str:
    try:
        return values[name].decode()
    except (KeyError, UnicodeDecodeError):
        raise FastPathError(f"record field {name} missing or not UTF-8") from None


def _normalize_topic(name: str) -> str:
    """rosbags' topic normalisation: one leading slash kept, empty parts dropped."""
    return f"{'/' * (name[:1] == '/')}{'/'.join(x for x in name.split('/') if x)}"


def _connection(data: Data, pos: int) -> tuple[Ros1Connection, int]:
    values, start, size = _record(data, pos, _OP_CONNECTION)
    conn = _int(values, "conn", "<I")
    topic = _normalize_topic(_text(values, "topic"))
    info, _, end = _fields(data, start - 4)  # the data is itself a header block
    if end != start + size:
        raise FastPathError("connection data is not one header block")
    msgtype = normalize_msgtype(_text(info, "type"))
    return Ros1Connection(
        conn, topic, msgtype, _text(info, "message_definition"), _text(info, "md5sum")
    ), end


def _chunk_info(data: Data, pos: int) -> tuple[int, int, int]:
    """(chunk position, number of connections in it, end of the record)."""
    values, start, size = _record(data, pos, _OP_CHUNKINFO)
    if _int(values, "ver", "<I") != 1:
        raise FastPathError("chunk info version")
    count = _int(values, "count", "<I")
    if size != 8 * count:
        raise FastPathError("chunk info data size")
    return _int(values, "chunk_pos", "<Q"), count, start + size


def _chunk(data: mmap.mmap, pos: int) -> tuple[dict[str, bytes], int, int]:
    """A chunk record's header fields, and the offset and size of its (compressed) data."""
    values, start, size = _record(data, pos, _OP_CHUNK)
    compression = _text(values, "compression")
    if compression not in ("none", "bz2"):
        raise FastPathError(f"chunk compression {compression}")
    return values, start, size


def _chunk_bytes(data: mmap.mmap, place: _ChunkPlace) -> bytes | memoryview:
    """A chunk's decompressed bytes (a view into the mapped file when it is not
    compressed: no copy)."""
    raw = memoryview(data)[place.start : place.start + place.size]
    if place.compression == "none":
        return raw
    try:
        return bz2.decompress(raw)
    except (OSError, ValueError):
        raise FastPathError("bz2 chunk does not decompress") from None


def _index(data: Data, pos: int) -> tuple[int, NDArray[np.void], int]:
    """(connection id, index entries, end) of the index data record at ``pos``."""
    if _u32(data, pos) != _INDEX_HEADER_SIZE:
        raise FastPathError("index data header size")
    values, start, size = _record(data, pos, _OP_INDEXDATA)
    if _int(values, "ver", "<I") != 1:
        raise FastPathError("index data version")
    count = _int(values, "count", "<I")
    if size != 12 * count:
        raise FastPathError("index data size")
    entries = np.frombuffer(data, dtype=_INDEX_ENTRY, count=count, offset=start)
    return _int(values, "conn", "<I"), entries, start + size


def _stamps(entries: NDArray[np.void]) -> Int64Array:
    """The index entries' times, ns."""
    out: Int64Array = entries["sec"].astype(np.int64) * 1_000_000_000 + entries["nsec"].astype(
        np.int64
    )
    return out


def _locate(
    view: NDArray[np.uint8],
    pos: Int64Array,
    end: Int64Array,
    conn: int,
    time_ns: Int64Array,
    refs: dict[int, bytes],
) -> tuple[Int64Array, Int64Array]:
    """Check the message records at ``pos``; return their payloads' starts and lengths.

    Every record of a connection must have the same header bytes as the first, apart from
    its time, which must equal its index entry's (rosbags asserts that too). ``refs`` holds
    each connection's header bytes (time zeroed) from the runs of chunks checked before.
    """
    first = int(pos[0])
    if np.any(pos + 4 > end):
        raise FastPathError("message record past its chunk")
    size = take(view, pos, _U32).astype(np.int64)
    if np.any(size != size[0]):
        raise FastPathError("message headers differ in size")
    buf = view[first : first + 4 + int(size[0])].tobytes()
    values, offsets, head_end = _fields(buf, 0)
    if values.get("op") != bytes([_OP_MSGDATA]):
        raise FastPathError("index does not point at a message record")
    if len(values.get("conn", b"")) < 4 or struct.unpack_from("<I", values["conn"])[0] != conn:
        raise FastPathError("message record of another connection")
    if len(values.get("time", b"")) != 8:
        raise FastPathError("message time field")
    t = offsets["time"]
    if np.any(pos + head_end + 4 > end):
        raise FastPathError("message record past its chunk")
    same = rows(view, pos, head_end) == np.frombuffer(buf, dtype=np.uint8)[:head_end]
    same[:, t : t + 8] = True  # the time differs from message to message
    if not same.all():
        raise FastPathError("message headers differ in layout")
    ref = buf[:t] + bytes(8) + buf[t + 8 : head_end]
    if refs.setdefault(conn, ref) != ref:
        raise FastPathError("message headers differ in layout")
    sec = take(view, pos + t, _U32).astype(np.int64)
    nsec = take(view, pos + t + 4, _U32).astype(np.int64)
    if np.any(sec * 1_000_000_000 + nsec != time_ns):
        raise FastPathError("message time differs from its index entry")
    length = take(view, pos + head_end, _U32).astype(np.int64)
    start = pos + head_end + 4
    if np.any(start + length > end):
        raise FastPathError("message payload past its chunk")
    return start, length


@dataclass(frozen=True)
class _ChunkPlace:
    """Where a chunk's data lies in the file, and its index entries per connection."""

    start: int
    size: int
    compression: str
    entries: list[tuple[int, NDArray[np.void]]]  # (connection id, entries), as recorded


@dataclass
class Ros1Bag:
    """The connections of a bag and, per connection id, its receive stamps in rosbags'
    order; the messages themselves are read chunk by chunk (:meth:`segments`)."""

    connections: list[Ros1Connection]
    recv_ns: dict[int, Int64Array]
    order: dict[int, Int64Array]  # rosbags' order of the messages in file order
    file: mmap.mmap
    chunks: list[_ChunkPlace]

    def segments(self) -> Iterator[dict[int, MessageBatch]]:
        """Each run of consecutive chunks (about ``SEGMENT_BYTES`` of compressed data), as
        ``{connection id: its messages there, in file order}``, checked as in the module
        docstring. A connection's messages over all segments, put in ``order``, are its
        messages in rosbags' order."""
        refs: dict[int, bytes] = {}
        group: list[_ChunkPlace] = []
        size = 0
        for k, place in enumerate(self.chunks):
            group.append(place)
            size += place.size
            if size >= SEGMENT_BYTES or k == len(self.chunks) - 1:
                yield self._segment(group, refs)
                group, size = [], 0

    def _segment(self, group: list[_ChunkPlace], refs: dict[int, bytes]) -> dict[int, MessageBatch]:
        pieces = [_chunk_bytes(self.file, p) for p in group]
        sizes = [len(p) for p in pieces]
        joined = b"".join(pieces)
        del pieces
        if hasattr(self.file, "madvise"):  # the file's pages need not stay in memory
            self.file.madvise(mmap.MADV_DONTNEED)
        view = np.frombuffer(joined, dtype=np.uint8)
        parts: dict[int, list[tuple[Int64Array, Int64Array, Int64Array]]] = {}
        base = 0
        for place, size in zip(group, sizes, strict=True):
            for conn_id, found in place.entries:
                offset = found["offset"].astype(np.int64) + base
                end = np.full(len(found), base + size, dtype=np.int64)
                parts.setdefault(conn_id, []).append((offset, end, _stamps(found)))
            base += size
        out: dict[int, MessageBatch] = {}
        for c in self.connections:
            if c.id not in parts:
                continue
            pos, end, time_ns = (np.concatenate(x) for x in zip(*parts[c.id], strict=True))
            if not len(pos):  # index records without entries (elsewhere it has some)
                continue
            start, length = _locate(view, pos, end, c.id, time_ns, refs)
            out[c.id] = MessageBatch(joined, start, length)
        return out

    def batch(self, conn_id: int) -> MessageBatch:
        """All messages of one connection in rosbags' order (for the per-message path)."""
        messages: list[bytes] = []
        for segment in self.segments():
            got = segment.get(conn_id)
            if got is not None:
                messages += [got.message(i) for i in range(len(got.start))]
        return MessageBatch.from_messages([messages[i] for i in self.order[conn_id].tolist()])


def _map(path: Path) -> mmap.mmap:
    """The file, mapped read-only (its pages are read as they are used)."""
    with path.open("rb") as f:
        if f.seek(0, 2) < len(_MAGIC):
            raise FastPathError("not a ROS1 v2.0 bag")
        return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)


def read_ros1(path: Path) -> Ros1Bag:
    """The connections and the index of a ROS1 v2.0 bag (the messages: :meth:`Ros1Bag.segments`).

    Raises:
        FastPathError: the bag needs rosbags' reader (see the module docstring); also from
            :meth:`Ros1Bag.segments`.
    """
    data = _map(path)
    if data[: len(_MAGIC)] != _MAGIC:
        raise FastPathError("not a ROS1 v2.0 bag")
    header, _, _ = _record(data, len(_MAGIC), _OP_BAGHEADER)
    if header.get("encryptor"):
        raise FastPathError("encrypted bag")
    index_pos = _int(header, "index_pos", "<Q")
    conn_count = _int(header, "conn_count", "<I")
    chunk_count = _int(header, "chunk_count", "<I")
    if index_pos == 0 or chunk_count == 0:
        raise FastPathError("unindexed or empty bag")
    pos = index_pos
    connections = []
    for _ in range(conn_count):
        conn, pos = _connection(data, pos)
        connections.append(conn)
    infos = []
    for _ in range(chunk_count):
        chunk_pos, n_conns, pos = _chunk_info(data, pos)
        infos.append((chunk_pos, n_conns))

    chunks: list[_ChunkPlace] = []
    entries: dict[int, list[NDArray[np.void]]] = {}
    for chunk_pos, n_conns in infos:
        values, start, size = _chunk(data, chunk_pos)
        pos = start + size
        found = []
        for _ in range(n_conns):
            conn_id, got, pos = _index(data, pos)
            found.append((conn_id, got.copy()))  # a copy: no view of the mapped file kept
            entries.setdefault(conn_id, []).append(found[-1][1])
        chunks.append(_ChunkPlace(start, size, _text(values, "compression"), found))

    recv: dict[int, Int64Array] = {}
    order: dict[int, Int64Array] = {}
    for c in connections:
        if c.id in recv:
            raise FastPathError("a connection listed twice")
        time_ns = (
            _stamps(np.concatenate(entries[c.id])) if c.id in entries else np.zeros(0, np.int64)
        )
        if c.id in entries and not len(time_ns):
            raise FastPathError("index records without entries")
        order[c.id] = np.argsort(time_ns, kind="stable")
        recv[c.id] = time_ns[order[c.id]]
    return Ros1Bag(connections, recv, order, data, chunks)
