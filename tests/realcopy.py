"""Copies of real ROS1 bags with some messages changed or left out, for damaged inputs.

The copy keeps every connection (type, definition, topic) of the source; ``edit`` sees each
message (its connection, receive time, raw bytes and the reader, to deserialize) and returns
the (receive time, raw bytes) to write, or None to leave the message out.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.rosbag1 import Writer

Edit = Callable[[Any, int, bytes, AnyReader], tuple[int, bytes] | None]


def copy_ros1(src: Path, dst: Path, edit: Edit) -> Path:
    """``src`` written to ``dst`` through ``edit`` (see the module docstring)."""
    with AnyReader([src]) as r, Writer(dst) as w:
        out = {
            c.id: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest)
            for c in r.connections
        }
        for c, t, raw in r.messages():
            kept = edit(c, t, raw, r)
            if kept is not None:
                w.write(out[c.id], *kept)
    return dst
